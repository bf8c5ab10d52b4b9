"""The reference points the controller holds, by step k (t = k dt of reference time)."""
from __future__ import annotations

import math

from ...core.trajectories import ReferenceSample

NO_XY = (math.nan, math.nan)   # the controller does not use the Cartesian point
BELOW_KEPT = 2000              # points below the floor kept for a time jump back, at most


class ReferenceBuffer:
    """
    Reference samples by step, pruned behind the last answered state.

    Points at or after ``floor`` serve the states to come; points that arrive
    below it (a trajectory node that went back with its clock) wait in
    ``below``, where only a state behind the last answered one (a time jump
    back: a second run, a reset) looks for them, so a stray old-stamped state
    finds no reference there and changes nothing.

    Parameters
    ----------
    dt_ns : int
        The step (ns).

    """

    def __init__(self, dt_ns: int):
        self.dt_ns = dt_ns
        self.points = {}
        self.below = {}
        self.floor = 0
        self.received = 0           # chunks taken since the last reset

    def __len__(self) -> int:
        return len(self.points)

    def add(self, samples: dict):
        """Take ``{k: ReferenceSample}`` (one chunk)."""
        self.received += 1
        floor = self.floor
        if samples and min(samples) < floor:
            low = {k: s for k, s in samples.items() if k < floor}
            if len(self.below) + len(low) > BELOW_KEPT:
                self.below.clear()
            self.below.update(low)
            samples = {k: s for k, s in samples.items() if k >= floor}
        self.points.update(samples)

    def get(self, k: int):
        """Return the sample of step k at or after the floor (None if absent)."""
        return self.points.get(k)

    def behind(self, k: int):
        """Return the sample of a step below the floor that arrived late (None if none)."""
        return self.below.get(k)

    def at(self, t_ns: int):
        """
        Return the reference at reference time ``t_ns``, linear between two steps.

        Parameters
        ----------
        t_ns : int
            Reference time (ns), >= 0.

        Returns
        -------
        ReferenceSample or None
            The sample of step t/dt itself on the grid; else q, q̇, q̈
            interpolated between its two neighbours; None if one is missing.

        """
        k, rem = divmod(t_ns, self.dt_ns)
        a = self.points.get(k)
        if rem == 0 or a is None:
            return a
        b = self.points.get(k + 1)
        if b is None:
            return None
        f = rem / self.dt_ns
        g = 1.0 - f
        # written out, not generators: this runs for every state (docs/performance.md)
        return ReferenceSample(
            (g * a.q[0] + f * b.q[0], g * a.q[1] + f * b.q[1]),
            (g * a.qd[0] + f * b.qd[0], g * a.qd[1] + f * b.qd[1]),
            (g * a.qdd[0] + f * b.qdd[0], g * a.qdd[1] + f * b.qdd[1]), NO_XY)

    def prune(self, floor: int):
        """Drop the points before step ``floor`` (they serve no state to come)."""
        pts = self.points
        if floor <= self.floor:
            return
        if floor - self.floor > len(pts):
            self.points = {k: v for k, v in pts.items() if k >= floor}
        else:
            for k in range(self.floor, floor):
                pts.pop(k, None)
        self.floor = floor

    def restart(self, floor: int):
        """
        Start a new run of reference time at step ``floor`` (a time jump).

        The points that arrived below the old floor become the new run's
        (the trajectory node re-sent them as its clock went back); points
        after it stay: the reference is a function of k, and a re-sent chunk
        replaces what differs.
        """
        new = {k: s for k, s in self.below.items() if k >= floor}
        new.update({k: s for k, s in self.points.items() if k >= floor})
        self.points, self.below, self.floor = new, {}, floor

    def describe(self) -> str:
        """Return what the buffer covers, in steps and reference seconds."""
        if not self.points:
            return ('no reference point is buffered' + (
                '' if self.received else ' (none received: is trajectory_node running, and '
                                         'on the same time_base?)'))
        lo, hi = min(self.points), max(self.points)
        s = self.dt_ns * 1e-9
        return f'the buffered reference covers k={lo}..{hi} (t={lo * s:.3f}..{hi * s:.3f} s)'
