"""
The controller's fault path: which state of the arm it may not answer, and when to stop.

:class:`Supervisor` applies docs/nodes.md's table "Faults" and the time jumps of
"Time base". ``period_mismatch`` needs the median and the mean period both off: a
loaded host publishes in bursts after a stall, bursts pull the median down, a stall
pulls the mean up, a wrong rate moves both. A fault is final until the next
activation. Times are integer ns of the controller's clock, injected by the caller
(test/test_controller_logic.py).
"""
from __future__ import annotations

from dataclasses import dataclass

PERIOD_WINDOW = 51      # stamp intervals the period check takes the median and mean of
PERIOD_MIN_SAMPLES = 21  # ... and how many it needs before it judges (a loaded host
#                          publishes in bursts: a few intervals say little)
JUMP_SLACK_NS = 1_000_000   # the clock going back by more than 1 ms is a time jump
# forward: the ROS clock advanced more than this many times the steady clock in one
# observation (a simulator runs at most a few times real time under a 1 kHz Python loop)
JUMP_RATIO = 10


@dataclass(frozen=True)
class Fault:
    """Why the controller stops: a kind (docs/nodes.md, "Faults") and the reason in words."""

    kind: str
    reason: str


def _s(ns: int) -> str:
    return f'{ns * 1e-9:.3f} s'


class Supervisor:
    """
    The fault rules of one activation, on an injected clock (ns).

    Parameters
    ----------
    params : dict
        Validated ``controller_node`` parameters.
    dt_ns : int
        The configured sample period (ns).

    """

    def __init__(self, params: dict, dt_ns: int):
        p = params
        self.clock_mode = p['time_base'] == 'clock'
        self.dt_ns = dt_ns
        self.state_timeout_ns = int(p['state_timeout'] * 1e9)
        self.reference_timeout_ns = int(p['reference_timeout'] * 1e9)
        self.stamp_tolerance_ns = int(p['stamp_tolerance'] * 1e9)
        self.period_tolerance = p['period_tolerance']
        self.position_min, self.position_max = tuple(p['position_min']), tuple(p['position_max'])
        self.velocity_limits = tuple(p['velocity_limits'])
        self.max_tracking_error = p['max_tracking_error']
        self.fault = None
        self.last_steady = None       # the steady clock at the last observation (ns)
        self.activate(0)

    def activate(self, now_ns: int):
        """Start watching afresh (activation, or a time jump's reset)."""
        self.fault = None
        self.t_active = now_ns
        self.last_state_ns = None     # arrival (controller clock) of the last valid state
        self.last_now = now_ns
        self.jump_ns = None           # a forward jump the arm has not yet shown it followed
        self._stamp_before_jump = None
        self.reset_period()
        self.reference_report = None  # stamps: the reference wait last reported

    def reset_period(self):
        """Forget the measured period (a new run of stamps)."""
        self._last_stamp = None
        self._intervals = []
        self.period_ns = None         # the last median judged (None: not yet)

    def trip(self, kind: str, reason: str) -> Fault:
        """Record a fault (the first one stays) and return it."""
        if self.fault is None:
            self.fault = Fault(kind, reason)
        return self.fault

    # -- time ------------------------------------------------------------------------
    def observe(self, now_ns: int, steady_ns: int | None = None) -> str | None:
        """
        Return how the controller's clock moved since the last observation.

        Parameters
        ----------
        now_ns : int
            The controller's clock now.
        steady_ns : int, optional
            A steady (monotonic) clock now; without it a forward jump is not
            told from time passing.

        Returns
        -------
        str or None
            ``'back'`` (back by more than ``JUMP_SLACK_NS``), ``'forward'`` (a jump: the state
            timeout then counts without it, :attr:`jump_ns` holds it until
            :meth:`followed` decides) or None.

        """
        last_now, last_steady = self.last_now, self.last_steady
        self.last_now, self.last_steady = now_ns, steady_ns
        if now_ns < last_now - JUMP_SLACK_NS:
            return 'back'
        if steady_ns is None or last_steady is None or not self.state_timeout_ns:
            return None
        d_ros, d_steady = now_ns - last_now, max(steady_ns - last_steady, 0)
        if d_ros <= self.state_timeout_ns or d_ros <= JUMP_RATIO * d_steady:
            return None
        excess = d_ros - d_steady
        if self.jump_ns is None:
            self.jump_ns, self._stamp_before_jump = 0, self._last_stamp
        self.jump_ns += excess
        self.t_active += excess
        if self.last_state_ns is not None:
            self.last_state_ns += excess
        return 'forward'

    def followed(self, stamp_ns: int) -> bool:
        """
        Return whether a valid state shows the arm jumped forward with the clock.

        Parameters
        ----------
        stamp_ns : int
            The stamp of a state on the controller's clock (not rejected).

        Returns
        -------
        bool
            True when a forward jump is pending and the state is stamped more
            than ``state_timeout`` after the last state before it (the session
            restarts the reference); False otherwise (a pending jump the
            arm's stamps did not make is dropped: a coarse clock).

        """
        if self.jump_ns is None:
            return False
        before, self.jump_ns = self._stamp_before_jump, None
        return before is None or stamp_ns - before > self.state_timeout_ns

    def stamp_rejected(self, now_ns: int, stamp_ns: int) -> str | None:
        """
        Return why a state's stamp is not on the controller's clock (None if it is).

        Only for ``time_base: clock``: a stamp further than ``stamp_tolerance``
        from the clock, ahead or behind, is another clock or a stray message;
        one such state is dropped and nothing else changes.
        """
        if not self.clock_mode or abs(stamp_ns - now_ns) <= self.stamp_tolerance_ns:
            return None
        ahead = stamp_ns > now_ns
        return (f'stamp {_s(stamp_ns)} is {_s(abs(stamp_ns - now_ns))} '
                f"{'ahead of' if ahead else 'behind'} the controller's clock {_s(now_ns)} "
                f'(stamp_tolerance {_s(self.stamp_tolerance_ns)}; another clock? set '
                'use_sim_time to the clock the arm stamps with)')

    def received(self, now_ns: int, stamp_ns: int) -> Fault | None:
        """
        Count a valid state that arrived at ``now_ns`` stamped ``stamp_ns``.

        Returns
        -------
        Fault or None
            ``period_mismatch`` once the median period is off.

        """
        self.last_state_ns = now_ns
        last, self._last_stamp = self._last_stamp, stamp_ns
        if last is None or stamp_ns <= last or self.period_tolerance <= 0:
            return None
        iv = self._intervals
        iv.append(stamp_ns - last)
        if len(iv) > PERIOD_WINDOW:
            del iv[0]
        if len(iv) < PERIOD_MIN_SAMPLES:
            return None
        mean, med = sum(iv) / len(iv), sorted(iv)[len(iv) // 2]
        self.period_ns = med
        tol = self.period_tolerance
        lo, hi = self.dt_ns / (1 + tol), self.dt_ns * (1 + tol)
        if not (lo <= mean <= hi or lo <= med <= hi):
            return self.trip('period_mismatch', (
                f'the states come every {med * 1e-6:.3f} ms (median; mean '
                f'{mean * 1e-6:.3f} ms, of the last {len(iv)} intervals) but dt = '
                f'{self.dt_ns * 1e-6:.3f} ms (period_tolerance {tol:g}): '
                'the law integrates with dt; set dt to the period of the arm'))
        return None

    # -- the state and the error ---------------------------------------------------------
    def state_fault(self, q, qd) -> Fault | None:
        """Return ``state_out_of_range`` if q or q̇ is beyond its limit (None if not)."""
        for i in range(2):
            if not self.position_min[i] <= q[i] <= self.position_max[i]:
                return self.trip('state_out_of_range', (
                    f'joint {i + 1} at q = {q[i]:.6g} rad, outside position_min '
                    f'{self.position_min[i]:g} .. position_max {self.position_max[i]:g}'))
            lim = self.velocity_limits[i]
            if lim and not abs(qd[i]) <= lim:
                return self.trip('state_out_of_range', (
                    f'joint {i + 1} at dq/dt = {qd[i]:.6g} rad/s, beyond velocity_limits '
                    f'{lim:g}'))
        return None

    def tracking_fault(self, y1) -> Fault | None:
        """Return ``tracking_error`` if some |y1_i| exceeds ``max_tracking_error``."""
        lim = self.max_tracking_error
        if lim:
            for i in range(2):
                if not abs(y1[i]) <= lim:
                    return self.trip('tracking_error', (
                        f'joint {i + 1} is {y1[i]:.6g} rad from its reference, beyond '
                        f'max_tracking_error {lim:g} rad (a frozen or diverging arm?)'))
        return None

    # -- the periodic check ------------------------------------------------------------------
    def poll(self, now_ns: int, waiting_since_ns=None, why_waiting: str = '',
             publishers: int = 1) -> Fault | None:
        """
        Return the fault that time alone reveals (None if none).

        Parameters
        ----------
        now_ns : int
            The controller's clock now.
        waiting_since_ns : int, optional
            Since when the newest state waits for its reference (None: it does not).
        why_waiting : str
            What the reference buffer holds, for the reason.
        publishers : int
            Publishers the state subscription has matched: before the first
            state, ``missing_state`` counts from the first match (discovery
            takes its time; with no arm at all nothing is commanded).

        Returns
        -------
        Fault or None
            ``missing_state``, ``stale_state`` or (clock) ``reference_missing``.

        """
        if self.fault is not None:
            return self.fault
        if self.last_state_ns is None and publishers == 0:
            self.t_active = now_ns
        if self.clock_mode and self.state_timeout_ns:
            since = self.last_state_ns if self.last_state_ns is not None else self.t_active
            if now_ns - since > self.state_timeout_ns:
                kind = 'stale_state' if self.last_state_ns is not None else 'missing_state'
                what = ('since the last one' if self.last_state_ns is not None
                        else 'since a publisher matched')
                jump = ('' if self.jump_ns is None else
                        f"; the controller's clock jumped forward by {_s(self.jump_ns)} and no "
                        'state stamped after the jump came (the arm did not jump with it)')
                return self.trip(kind, f'no valid state on joint_states for '
                                       f'{_s(now_ns - since)} {what} (state_timeout '
                                       f'{_s(self.state_timeout_ns)}){jump}')
        if (self.clock_mode and waiting_since_ns is not None and self.reference_timeout_ns
                and now_ns - waiting_since_ns > self.reference_timeout_ns):
            return self.trip('reference_missing', (
                f'no reference for the state for {_s(now_ns - waiting_since_ns)} '
                f'(reference_timeout {_s(self.reference_timeout_ns)}): {why_waiting}'))
        return None

    def reference_overdue(self, now_ns: int, waiting_since_ns) -> bool:
        """
        Stamps: return True once per wait longer than ``reference_timeout`` (report it).

        Parameters
        ----------
        now_ns : int
            The controller's clock now.
        waiting_since_ns : int or None
            Since when the newest state waits for its reference.

        """
        if (self.clock_mode or waiting_since_ns is None or not self.reference_timeout_ns
                or now_ns - waiting_since_ns <= self.reference_timeout_ns
                or self.reference_report == waiting_since_ns):
            return False
        self.reference_report = waiting_since_ns
        return True
