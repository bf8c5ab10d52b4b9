"""
The time base of a recording made with ``time_base: clock`` (an arm on its own clock).

docs/analysis.md, "Recordings of an arm on its own clock", gives the rules this module
implements. :func:`detect` says whether a bag is such a recording, :func:`build` maps its
columns onto the axis before ``grid.assemble`` and :meth:`ClockTime.fill_reference`
samples the reference after it.
"""
from __future__ import annotations

import numpy as np

from .grid import _named_value, _np, assign
from ..interfaces import (JOINT_NAMES, JOINT_STATES, REFERENCE_TIME_SIGNAL, SIGNALS,
                          TRUE_SIGNALS)

PERIOD_MATCH = 0.02     # a measured period within 2 % of dt: the grid is dt
WALL_CLOCK_NS = 10**17  # a stamp after 1973: wall-clock time, not k·dt from 0
NO_TIME = np.iinfo(np.int64).min   # a row or signal without a reference time


def recorded(meta: dict, parameters: dict, node: str, key: str):
    """
    Return a node's parameter as the bag records it (metadata config, else parameter events).

    Parameters
    ----------
    meta : dict
        The recording's metadata (``config``: {node: {param: value}}).
    parameters : dict
        {node: {param: value}} from /parameter_events.
    node, key : str
        The node and the parameter.

    Returns
    -------
    object or None
        The value, None where neither records it.

    """
    for src in ((meta.get('config') or {}).get(node) or {}, parameters.get(node) or {}):
        if isinstance(src, dict) and key in src:
            return src[key]
    return None


def detect(cols, meta: dict, parameters: dict) -> str | None:
    """
    Return how the bag shows a clock-mode run (None: a run on the step grid).

    Parameters
    ----------
    cols : rfnn_control.bag.grid.Columns
        The bag's messages.
    meta, parameters : dict
        As :func:`recorded` takes them.

    Returns
    -------
    str or None
        ``'t_ref'`` (the controller's signals carry the reference time),
        ``'inferred'`` (the recorded config says ``time_base: clock``, the
        signals do not carry it) or None.

    """
    if any(REFERENCE_TIME_SIGNAL in names for names in cols.states[SIGNALS].names):
        return 't_ref'
    for node in ('controller_node', 'trajectory_node'):
        if recorded(meta, parameters, node, 'time_base') == 'clock':
            return 'inferred'
    return None


def wall_stamps_note(cols) -> str | None:
    """Return a note when a bag read on the step grid has wall-clock state stamps."""
    st = _np(cols.states[JOINT_STATES].stamp, np.int64)
    if len(st) and int(np.median(st)) >= WALL_CLOCK_NS:
        return (f'{JOINT_STATES} is stamped with wall-clock time, not k·dt of a simulation, '
                "and the bag shows no clock-mode controller (its signals' t_ref or a recorded "
                'time_base: clock): the states and the reference do not meet on the step '
                'grid (docs/analysis.md, "Recordings of an arm on its own clock")')
    return None


class _Topic:
    """A stamped JointState topic's messages in publish order: stamps, walls, their rows."""

    def __init__(self, states):
        self.src = states
        wall = _np(states.wall, np.int64)
        self.order = np.argsort(wall, kind='stable')      # publish order
        self.stamp = _np(states.stamp, np.int64)[self.order]
        self.wall = wall[self.order]

    def put_axis(self, axis_ns):
        """Replace the topic's stamps (in its message order) by the axis times."""
        if len(axis_ns):
            np.frombuffer(self.src.stamp, dtype=np.int64)[self.order] = axis_ns


class ClockTime:
    """
    The mapping of one clock-mode recording (docs/analysis.md has the rules).

    Attributes
    ----------
    source : str
        ``'t_ref'`` or ``'inferred'``.
    step_ns : int
        The grid step (ns).
    runs : list of dict
        Per run: ``t0_ns`` (the arm's stamp of reference time 0),
        ``start_s`` (axis time), ``signals``.

    """

    def __init__(self, source: str, dt_ns: int):
        self.source, self.dt_ns = source, dt_ns
        self.step_ns = dt_ns
        self.runs = []
        self.summary = {}

    # -- before assemble ---------------------------------------------------------------
    def map_columns(self, cols, notes: list) -> None:
        """Put the states, signals and true signals on the axis (their stamps replaced)."""
        js, sig, tru = (_Topic(cols.states[key]) for key in (JOINT_STATES, SIGNALS, TRUE_SIGNALS))
        arm = js if len(js.stamp) else sig            # the arm's own sequence of stamps
        self.arm, self.sig_topic = arm, sig
        seg, offset, period = self._segments(arm.stamp)
        self.period_ns = period
        t_ref = self._reference_times(sig)
        sig_seg = self._segment_of(arm, seg, sig.wall)
        sig_axis = sig.stamp + offset[sig_seg]
        t0, run = self._runs(sig, t_ref, sig_seg)
        zero = int(t0[0] + offset[sig_seg[0]]) if len(t0) else int(arm.stamp[0] if len(
            arm.stamp) else 0)
        self.zero_ns = zero
        arm_axis = arm.stamp + offset[seg]
        arm_run = self._state_runs(arm_axis, seg, sig_axis, sig_seg, run)
        self.arm_tau = np.where(arm_run >= 0, arm.stamp - t0[np.maximum(arm_run, 0)]
                                if len(t0) else 0, NO_TIME)
        self.arm_axis = arm_axis - zero
        self.arm_seg, self.arm_run, self.offset = seg, arm_run, offset
        self.sig_axis, self.sig_run = sig_axis - zero, run
        self.t0 = t0
        self.step_ns = self._step(period, notes)
        arm.put_axis(self.arm_axis)
        if arm is not sig and len(sig.stamp):
            sig.put_axis(self.sig_axis)
        if len(tru.stamp):
            tru.put_axis(tru.stamp + offset[self._segment_of(arm, seg, tru.wall)] - zero)
        self._describe_runs(notes)

    @staticmethod
    def _segments(stamp):
        """Return each state's segment (a new one at each step back), its offset, the period."""
        d = np.diff(stamp)
        fwd = d[d > 0]
        period = int(np.median(fwd)) if fwd.size else 0
        back = np.flatnonzero(d < 0) + 1                # first state of each later segment
        seg = np.zeros(len(stamp), dtype=np.int64)
        seg[back] = 1
        seg = np.cumsum(seg)
        offset = np.zeros(len(back) + 1, dtype=np.int64)
        for i, j in enumerate(back, start=1):
            offset[i] = offset[i - 1] + stamp[j - 1] - stamp[j] + period
        return seg, offset, period

    @staticmethod
    def _segment_of(arm, seg, wall):
        """Return the segment of the last arm message published before each of ``wall``."""
        if not len(arm.wall):
            return np.zeros(len(wall), dtype=np.int64)
        i = np.searchsorted(arm.wall, wall, side='right') - 1
        return seg[np.maximum(i, 0)]

    def _reference_times(self, sig):
        """Return each signal's t_ref in ns (publish order; min int64 where it has none)."""
        if self.source != 't_ref' or not len(sig.stamp):
            return np.full(len(sig.stamp), NO_TIME, dtype=np.int64)
        s = sig.src
        frozen = {'k': np.zeros(len(s.stamp), dtype=np.int64), 'names': s.names,
                  'name_id': _np(s.name_id, np.int64)[sig.order],
                  'position': s.fields['position'].freeze(sig.order)}
        v = _named_value(frozen, REFERENCE_TIME_SIGNAL)
        ok = np.isfinite(v)
        out = np.full(len(v), NO_TIME, dtype=np.int64)
        out[ok] = np.round(v[ok] * 1e9).astype(np.int64)
        return out

    def _runs(self, sig, t_ref, sig_seg):
        """Return (t0 per run, run of each signal): runs change where t0 does."""
        if not len(sig.stamp):
            return np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64)
        if self.source == 't_ref':
            t0 = np.where(t_ref != NO_TIME, sig.stamp - t_ref, NO_TIME)
            # a signal without t_ref (another layout) keeps the run before it
            for i in range(1, len(t0)):
                if t0[i] == NO_TIME:
                    t0[i] = t0[i - 1]
            if t0[0] == NO_TIME:
                t0[:] = np.where(t0 == NO_TIME, sig.stamp[0], t0)
        else:
            new = np.ones(len(sig.stamp), dtype=bool)
            new[1:] = (np.diff(sig.stamp) < 0) | (np.diff(sig_seg) != 0)
            starts = np.flatnonzero(new)
            t0 = np.repeat(sig.stamp[starts], np.diff(np.append(starts, len(sig.stamp))))
        change = np.ones(len(t0), dtype=bool)
        change[1:] = t0[1:] != t0[:-1]
        run = np.cumsum(change) - 1
        return t0[change], run

    @staticmethod
    def _state_runs(arm_axis, seg, sig_axis, sig_seg, run):
        """Return each state's run (-1: none): the last answered state's, within a segment."""
        out = np.full(len(arm_axis), -1, dtype=np.int64)
        if not len(sig_axis):
            return out
        i = np.searchsorted(sig_axis, arm_axis, side='right') - 1
        same = (i >= 0) & (sig_seg[np.maximum(i, 0)] == seg)
        out[same] = run[i[same]]
        # before the first answer of its segment: the run that starts in it
        first_of_seg = dict(zip(sig_seg[::-1].tolist(), run[::-1].tolist()))
        for j in np.flatnonzero(~same):
            out[j] = first_of_seg.get(int(seg[j]), -1)
        return out

    def _step(self, period, notes) -> int:
        if period and abs(period - self.dt_ns) > PERIOD_MATCH * self.dt_ns:
            step = int(round(period / 1000.0)) * 1000
            notes.append(f'{JOINT_STATES}: the arm sends every {period * 1e-6:.4f} ms (median), '
                         f'not dt = {self.dt_ns * 1e-6:g} ms: the grid steps by '
                         f'{step * 1e-6:g} ms, one row per state')
            return step
        return self.dt_ns

    def _describe_runs(self, notes):
        for r, t0 in enumerate(self.t0.tolist()):
            first = np.flatnonzero(self.sig_run == r)
            self.runs.append({'t0_ns': int(t0),
                              'start_s': float(self.sig_axis[first[0]] * 1e-9) if first.size
                              else None, 'signals': int(first.size)})
        if self.source == 'inferred' and self.runs:
            notes.append("time_base clock: the controller's signals carry no t_ref, so each run's "
                         "reference time is inferred: t0 is the first signal's stamp, and again "
                         'after every step back of the stamps (a re-activation that does not '
                         'step them back is not seen)')
        if not self.runs:
            notes.append(f'time_base clock: no signals of the controller ({SIGNALS}), so no '
                         'reference time: the reference cannot be placed against the states')

    # -- the summary (timing.clock in metrics.json) -------------------------------------------
    def describe(self, data: dict, timing: dict) -> dict:
        """
        Return how the time axis was made and the arm's timing, for ``timing.clock``.

        Parameters
        ----------
        data : dict
            The grid's columns (``_cmd_limited`` is read).
        timing : dict
            The Recording's timing (unused keys are left alone).

        Returns
        -------
        dict
            ``time_base``, ``reference_time_from``, ``dt_s``, ``step_s``,
            ``zero_stamp_ns``, ``runs``, ``restarts``, ``resets_of_the_stamps``,
            ``state_period``, ``answered``, ``turnaround_us``,
            ``commands_limited`` (docs/analysis.md).

        """
        arm, seg = self.arm, self.arm_seg
        d = np.diff(arm.stamp)
        d = d[np.diff(seg) == 0] if len(d) else d
        out = {'time_base': 'clock', 'reference_time_from': self.source,
               'dt_s': self.dt_ns * 1e-9, 'step_s': self.step_ns * 1e-9,
               'zero_stamp_ns': self.zero_ns, 'runs': self.runs,
               'restarts': max(len(self.runs) - 1, 0),
               'resets_of_the_stamps': int(seg[-1]) if len(seg) else 0,
               'state_period': _period(d), 'answered': None, 'turnaround_us': None,
               'commands_limited': data.get('_cmd_limited')}
        n_sig = len(self.sig_axis)
        if arm is not self.sig_topic and len(arm.stamp) and n_sig:
            # the states from the first answered to the last: before, the arm waited for
            # the controller; after, it had stopped (a fault) or the controller had
            lo, hi = self.sig_axis.min(), self.sig_axis.max()
            inside = int(np.sum((self.arm_axis >= lo) & (self.arm_axis <= hi)))
            out['answered'] = {'states': inside, 'answered': int(n_sig),
                               'share': float(n_sig / max(inside, 1)),
                               'before_first': int(np.sum(self.arm_axis < lo)),
                               'after_last': int(np.sum(self.arm_axis > hi))}
            out['turnaround_us'] = self._turnaround()
        return out

    def _turnaround(self):
        """Return the distribution of signal publish time minus its state's (µs)."""
        arm, sig = self.arm, self.sig_topic
        sent = {}
        for sg, st, w in zip(self.arm_seg.tolist(), arm.stamp.tolist(), arm.wall.tolist()):
            sent.setdefault((sg, st), w)
        sig_seg = self._segment_of(arm, self.arm_seg, sig.wall)
        keys = zip(sig_seg.tolist(), sig.stamp.tolist(), sig.wall.tolist())
        lat = [w - sent[(sg, st)] for sg, st, w in keys if (sg, st) in sent]
        if not lat:
            return None
        x = np.asarray(lat, dtype=float) / 1e3
        return {'median': float(np.median(x)), 'p99': float(np.percentile(x, 99)),
                'max': float(x.max()), 'count': int(len(x)),
                'note': "the controller's signals' publish time minus that of the state they "
                        'answer (DDS source timestamps: delivery to the controller plus '
                        'its computation)'}

    # -- after assemble -----------------------------------------------------------------
    def fill_reference(self, data: dict, k: np.ndarray, traj, point, notes: list) -> None:
        """
        Sample the reference at each row's reference time (``qref_i``, ``qdref_i``, ...).

        Parameters
        ----------
        data : dict
            The grid's columns (from ``grid.assemble``), changed in place.
        k : numpy.ndarray
            The grid's rows (axis steps).
        traj : rfnn_control.bag.grid._Trajectory
            The reference chunks' points (stamped in reference time).
        point : dict
            The reference point columns (stamped in reference time).
        notes : list
            Where a mismatch of t_ref and the mapping is reported.

        """
        n = len(k)
        tau = self._row_tau(k)
        times = _np(traj.stamp, np.int64) + _np(traj.offset, np.int64)
        for _, nm in traj.ARRAYS:
            for j in (1, 2):
                v, has = _np(traj.value[(nm, j)], float), _np(traj.present[(nm, j)],
                                                              np.int8).astype(bool)
                data[f'{nm}_{j}'] = self._sample(times[has], v[has], tau, n)
        pts = _np(point['stamp'], np.int64)
        for name, col in (('xref', 'x'), ('yref', 'y')):
            data[name] = self._sample(pts, _np(point[col], float), tau, n)
        if 't_ref' in data:
            have = np.isfinite(data['t_ref']) & (tau != NO_TIME)
            off = np.abs(np.round(data['t_ref'][have] * 1e9) - tau[have]) > 0
            if off.any():
                notes.append(f'time_base clock: {int(off.sum())} of {int(have.sum())} answered '
                             "states' t_ref differ from the mapped reference time (a state "
                             'sharing its grid row with another)')

    def _row_tau(self, k):
        """Return each row's reference time in ns (min int64 where it has none)."""
        tau = np.full(len(k), NO_TIME, dtype=np.int64)
        if not len(k) or not len(self.arm_axis):
            return tau
        kmin = int(k[0])
        rows = np.round(self.arm_axis / self.step_ns).astype(np.int64) - kmin
        inside = (rows >= 0) & (rows < len(k)) & (self.arm_tau != NO_TIME)
        assign(tau, rows[inside], self.arm_tau[inside])
        return tau

    def _sample(self, times, values, tau, n):
        """Return ``values`` (at reference ``times``, dt apart) sampled at ``tau`` per row."""
        out = np.full(n, np.nan)
        if not len(times):
            return out
        dt = self.dt_ns
        ks = np.round(times / dt).astype(np.int64)
        lo, hi = int(ks.min()), int(ks.max())
        dense = np.full(hi - lo + 2, np.nan)
        assign(dense, ks - lo, values)                 # of repeated points the last wins
        ok = tau != NO_TIME
        kq, rem = np.divmod(tau[ok], dt)
        idx = kq - lo
        inside = (idx >= 0) & (idx <= hi - lo)
        a = np.full(len(idx), np.nan)
        b = np.full(len(idx), np.nan)
        a[inside] = dense[idx[inside]]
        b[inside] = dense[idx[inside] + 1]
        f = rem / dt
        # as ReferenceBuffer.at: the point itself on the grid, else (1 - f) a + f b
        out[ok] = np.where(rem == 0, a, (1.0 - f) * a + f * b)
        return out


def _period(d) -> dict | None:
    """Return the arm's state period from its stamp intervals ``d`` (ns)."""
    d = np.asarray(d, dtype=float)
    d = d[d > 0]
    if not d.size:
        return None
    med = float(np.median(d))
    stall = d > 3 * med
    return {'median_ms': med * 1e-6, 'mean_ms': float(d.mean()) * 1e-6,
            'rate_hz': 1e9 / float(d.mean()), 'jitter_std_us': float(np.std(d - med)) * 1e-3,
            'jitter_max_us': float(np.max(np.abs(d - med))) * 1e-3,
            'stalls': {'count': int(stall.sum()),
                       'longest_ms': float(d[stall].max()) * 1e-6 if stall.any() else 0.0,
                       'rule': 'a stamp interval over 3 median periods'}}


def command_order(meta: dict, parameters: dict, notes: list) -> tuple | None:
    """
    Return (joints, command_joints) when the commands are not in ``joints`` order.

    Parameters
    ----------
    meta, parameters : dict
        As :func:`recorded` takes them.
    notes : list
        A note is appended when the commands are re-ordered.

    Returns
    -------
    tuple or None
        The recorded ``joints`` and ``command_joints``, or None when they
        agree (or are not recorded).

    """
    joints = recorded(meta, parameters, 'controller_node', 'joints') or list(JOINT_NAMES)
    cmd = recorded(meta, parameters, 'controller_node', 'command_joints')
    if not cmd or list(cmd) == list(joints) or sorted(cmd) != sorted(joints):
        return None
    notes.append(f'commands are in the order {list(cmd)} (command_joints), '
                 f'read as {list(joints)}')
    return list(joints), list(cmd)


def build(cols, meta: dict, parameters: dict, dt: float, notes: list) -> ClockTime | None:
    """
    Map a clock-mode recording's columns onto its time axis (docs/analysis.md's rules).

    Parameters
    ----------
    cols : rfnn_control.bag.grid.Columns
        The bag's messages; the stamped states' stamps are replaced in place.
    meta, parameters : dict
        As :func:`recorded` takes them.
    dt : float
        The configured step (s).
    notes : list
        What the mapping found.

    Returns
    -------
    ClockTime or None
        None for a bag on the step grid (a note if its stamps are wall-clock).

    """
    source = detect(cols, meta, parameters)
    if source is None:
        note = wall_stamps_note(cols)
        if note:
            notes.append(note)
        return None
    if not len(cols.states[JOINT_STATES]) and not len(cols.states[SIGNALS]):
        return None
    ct = ClockTime(source, int(round(dt * 1e9)))
    ct.map_columns(cols, notes)
    return ct


__all__ = ['build', 'ClockTime', 'command_order', 'detect', 'recorded', 'wall_stamps_note']
