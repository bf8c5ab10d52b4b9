"""
What controller_node does between a decoded message and a published command.

The two time bases (parameter ``time_base``: stamps, the simulation, where a
lockstep run equals ``simulate()`` to the bit; clock, an arm on its own clock)
are described in docs/nodes.md, "Time base"; ``core.supervision`` decides the
faults, ``core.shaping`` shapes the reference and limits the command. The port
(the node) publishes: ``command(tau)`` (command_joints order),
``signals(stamp, values)``, ``progress(t_ns)`` (clock: the reference time the
trajectory node keeps ahead of), ``fault(fault)`` (the node sends the safe
command and goes inactive), ``log(level, key, text)`` (throttled).
"""
from __future__ import annotations

from .references import ReferenceBuffer
from ...core.command_path import LearningGate
from ...core.joints import JointError, JointSelector
from ...core.shaping import Shaping
from ...core.supervision import Supervisor
from ...interfaces import REFERENCE_TIME_SIGNAL

PROGRESS_EVERY_NS = 10_000_000   # clock: the reference time goes out every 10 ms of it
WALL_CLOCK_NS = 10**17           # a stamp after 1973: wall-clock time, not k dt from 0
PENDING_MAX = 10000              # states kept waiting for their reference, at most


class ControllerSession:
    """
    The states, the references and the controller of one configuration.

    Parameters
    ----------
    cfg : dict
        Validated ``controller_node`` parameters.
    make_ctrl : callable
        ``make_ctrl()`` returns a fresh core controller (configure's, and
        after a time jump).
    port : object
        The node's side (module docstring).
    state_topic : str
        The states' topic as the node resolved it, for the messages.
    steady : callable, optional
        ``steady()`` returns a steady clock in ns (the node's
        ``time.monotonic_ns``): with it a forward jump of the clock is told
        from time passing; without it (None) only jumps back are.

    """

    def __init__(self, cfg: dict, make_ctrl, port, state_topic: str = 'joint_states',
                 steady=None):
        self.cfg, self.make_ctrl, self.port = cfg, make_ctrl, port
        self.steady = steady or (lambda: None)
        self.topic = state_topic
        self.dt = cfg['dt']
        self.dt_ns = int(round(cfg['dt'] * 1e9))
        self.clock_mode = cfg['time_base'] == 'clock'
        self.joints = JointSelector(cfg['joints'], cfg['command_joints'])
        self.sup = Supervisor(cfg, self.dt_ns)
        self.refs = ReferenceBuffer(self.dt_ns)
        self.ctrl = make_ctrl()
        self.shaping = Shaping(cfg)
        self.n_commands = self.n_bad_states = self.n_skipped = self.n_duplicates = 0
        self.n_rejected = self.n_jumps = self.n_bad_refs = 0
        self.last_jump = ''          # the last time jump, in words (diagnostics)
        self.faulted = None
        self.ref_seen = False
        self._new_run(self.ctrl)
        self.pending = []

    def _new_run(self, ctrl):
        """Start the bookkeeping of a run of states with the controller ``ctrl``."""
        self.ctrl = ctrl
        self.gate = LearningGate(self.cfg['learning_max_gap'], self.cfg['learning_pause'])
        self.shaping.restart()
        self.last_k = -1          # stamps: the last answered step; clock: its t // dt
        self.last_t = None        # clock: reference time of the last answered state (ns)
        self.t0 = None            # clock: the stamp the reference time starts at
        self.last_stamp = None    # clock: the newest accepted stamp (ns)
        self.waiting_since = None  # the controller clock since a state waits for a reference
        self._progress = None

    @property
    def signal_names(self) -> tuple:
        """Return the names of the signals published per answer (``signals``' values)."""
        extra = (REFERENCE_TIME_SIGNAL,) if self.clock_mode else ()
        return (*self.ctrl.signal_names, *extra)

    # -- lifecycle ------------------------------------------------------------------
    def activate(self, now_ns: int):
        """
        Answer states from now on.

        With stamps the run goes on where it was (a lockstep plant waits
        across a deactivation); with the clock the reference starts again at
        the next state, from the arm's position, with a fresh controller.
        """
        self.pending = []
        self.faulted = None
        self.ref_seen = False         # no reference chunk yet since this activation
        self.sup.activate(now_ns)
        if self.clock_mode:
            self._new_run(self.make_ctrl() if self.n_commands else self.ctrl)
            self.refs.restart(0)
            self._send_progress(0)

    def clock_started(self, now_ns: int, stamp=None) -> bool:
        """
        Return whether the controller's clock (``time_base: clock``) has started.

        With use_sim_time the ROS clock reads 0 until the first /clock message,
        and a simulation that starts at 0 and waits for its first command (the
        project's plant in lockstep, a paused simulator) reads 0 too: a clock at
        0 has started once a state stamped within ``stamp_tolerance`` of 0 comes
        (``stamp``: builtin_interfaces/Time or None); a state of an arm on
        another clock (37.2 s, wall time) waits for the first /clock.
        """
        if now_ns != 0:
            return True
        if stamp is None:
            return False
        return abs(stamp.sec * 1_000_000_000 + stamp.nanosec) <= self.sup.stamp_tolerance_ns

    def _fault(self, fault):
        if self.faulted is None:
            self.faulted = fault
            self.pending = []
            # the effort controller holds the safe command: the next run ramps from it
            self.shaping.limiter.reset(tuple(self.cfg['safe_command']))
            self.port.fault(fault)

    def _bad_state(self, why):
        self.n_bad_states += 1
        self.port.log('error', 'state', f'{self.topic}: ignored a state: {why}')

    # -- states ---------------------------------------------------------------------------
    def on_state(self, now_ns: int, names, position, velocity, effort, sec: int,
                 nanosec: int) -> bool:
        """
        Take one decoded JointState that arrived at ``now_ns`` (controller clock).

        Returns
        -------
        bool
            True if it now waits to be answered (``process``).

        """
        if self.faulted is not None:
            return False
        stamp_ns = sec * 1_000_000_000 + nanosec
        if self.clock_mode:
            self._observe_clock(now_ns)
        why = self.sup.stamp_rejected(now_ns, stamp_ns)
        if why is not None:
            self.n_rejected += 1
            self.port.log('error', 'stamp', f'{self.topic}: ignored a state: {why}')
            return False
        try:
            q, qd, eff = self.joints.select(names, position, velocity, effort)
        except JointError as exc:
            return self._bad_state(str(exc)) or False
        L = 1e300     # NaN and inf fail the chained comparisons
        if not (-L < q[0] < L and -L < q[1] < L and -L < qd[0] < L and -L < qd[1] < L):
            return self._bad_state(f'non-finite values q={list(q)}, qdot={list(qd)}') or False
        fault = self.sup.state_fault(q, qd)
        if fault is not None:
            self._fault(fault)
            return False
        if self.clock_mode:
            if self.sup.jump_ns is not None:
                self._after_forward_jump(now_ns, stamp_ns)
            if stamp_ns == self.last_stamp:
                self.n_duplicates += 1      # the same state again: nothing new
                return False
            self.last_stamp = stamp_ns
            if self.last_t is None:
                # the reference starts at the first state answered: until then each
                # state is t = 0 (the reference may come later than the states)
                self.t0 = stamp_ns
            key = stamp_ns - self.t0
            if key < 0:                     # before the reference started: an old state
                self.n_duplicates += 1
                return False
        else:
            key = int(round(stamp_ns / self.dt_ns))
            if key == self.last_k:
                # a lockstep plant re-sends the state it waits for when a node joins
                self.n_duplicates += 1
                self.port.log('info', 'dup', f'{self.topic}: state k={key} received again '
                                             '(re-sent by a waiting plant?): ignored')
                return False
        fault = self.sup.received(now_ns, stamp_ns)
        if fault is not None:
            self._fault(fault)
            return False
        pending = self.pending
        pending.append((key, q, qd, (sec, nanosec), eff))
        if len(pending) > PENDING_MAX:
            del pending[0]
        return True

    def _observe_clock(self, now_ns: int):
        """Act on a jump of the controller's clock (``Supervisor.observe``)."""
        move = self.sup.observe(now_ns, self.steady())
        if move == 'back':
            self._restart_clock(now_ns, 'went back')
        elif move == 'forward':
            self.last_jump = f'forward {self.sup.jump_ns * 1e-9:.3f} s (pending)'
            self.port.log('warning', 'jump_fwd', (
                f"the controller's clock jumped forward by {self.sup.jump_ns * 1e-9:.3f} s "
                'in no time on the steady clock: a state stamped after the jump restarts '
                f"the reference; none within state_timeout {self.cfg['state_timeout']:g} s "
                'is stale_state'))

    def _after_forward_jump(self, now_ns: int, stamp_ns: int):
        """Take the first valid state after a forward jump: restart if the arm jumped too."""
        jump = self.sup.jump_ns * 1e-9
        if self.sup.followed(stamp_ns):
            # this state starts a new run (its stamp becomes t0)
            self._restart_clock(now_ns, f"jumped forward by {jump:.3f} s and the arm's "
                                        'stamps with it')
        else:
            self.last_jump = f"forward {jump:.3f} s of the clock alone (the arm's stamps went on)"

    def _restart_clock(self, now_ns: int, how: str = 'went back'):
        """Start the reference again with a fresh controller: the clock jumped (``how``)."""
        self.n_jumps += 1
        self.last_jump = how
        self.port.log('warning', 'jump', f"the controller's clock {how}: restarting the "
                                         "reference from the arm's position with a fresh "
                                         'controller')
        self.pending = []
        self.sup.activate(now_ns)
        self._new_run(self.make_ctrl())
        self.refs.restart(0)
        self._send_progress(0)

    # -- answering -------------------------------------------------------------------------
    def _reference(self, key):
        if self.clock_mode:
            return self.refs.at(key)
        if key < self.refs.floor:            # a time jump back, once its reference is here
            return self.refs.behind(key)
        return self.refs.get(key)

    def process(self, now_ns: int):
        """
        Answer the newest-arrived waiting state whose reference is here.

        The states that arrived before it are dropped (counted as skipped):
        behind a free-running plant only the newest state matters, and in
        lockstep one state at a time waits. With the clock, only the newest
        state is answered at all: an older one is the arm's past (a
        controller that waited for its reference answers where the arm is).
        """
        pending = self.pending
        if not pending or self.faulted is not None:
            return
        last = 0 if not self.clock_mode else len(pending) - 1
        for i in range(len(pending) - 1, last - 1, -1):
            ref = self._reference(pending[i][0])
            if ref is not None:
                break
        else:
            if self.waiting_since is None:
                self.waiting_since = now_ns
            return
        if i:
            self.n_skipped += i
            self.port.log('warning', 'skip', f'behind the plant: skipped {i} stale state(s), '
                                             f'answering the newest ({self.n_skipped} skipped '
                                             'so far)')
        key, q, qd, stamp, eff = pending[i]
        del pending[:i + 1]
        self.waiting_since = None if not pending else now_ns
        self._answer(key, q, qd, stamp, eff, ref)

    def _answer(self, key, q, qd, stamp, eff, ref):
        if self.clock_mode:
            k, t = key // self.dt_ns, key * 1e-9
            elapsed = self.dt if self.last_t is None else abs(key - self.last_t) * 1e-9
        else:
            if key < self.refs.floor:
                self._jump_back(key)
            k, t = key, key * self.dt
            elapsed = self.dt if self.last_k < 0 else abs(key - self.last_k) * self.dt
        r = self.shaping.reference(t, ref, q, qd)
        fault = self.sup.tracking_fault((r.q[0] - q[0], r.q[1] - q[1]))
        if fault is not None:
            return self._fault(fault)
        try:
            tau = self.ctrl.update(q, qd, r, None, eff, self.gate.learn(k))
        except (ValueError, FloatingPointError) as exc:
            self.last_k = k
            return self._bad_state(f'state k={k}, no command sent: {exc}')
        tau = self.shaping.limit(tau, elapsed)
        self.port.command(self.joints.command(tau))
        signals = self.ctrl.signals()
        if self.clock_mode:      # the reference time of this state: a recording's time base
            signals = (*signals, key / 1e9)
        self.port.signals(stamp, signals)
        self.n_commands += 1
        # the points behind the lower of the last two answered steps go: one stray
        # state stamped ahead never takes the reference of the states to come
        floor = min(k, self.last_k) if self.last_k >= 0 else k
        self.last_k = k
        if self.clock_mode:
            self.last_t = key
            self.refs.prune(floor)          # the next state may fall in the same step
            if self._progress is None or abs(key - self._progress) >= PROGRESS_EVERY_NS:
                self._send_progress(key)
        else:
            self.refs.prune(floor + 1)

    def _jump_back(self, k: int):
        """Stamps: a state behind the last answered one has its reference: a new run."""
        self.n_jumps += 1
        self.port.log('warning', 'jump', f'{self.topic}: state k={k} is behind the last '
                                         f'answered k={self.last_k} and its reference is '
                                         'here: a new run (restarted plant or reset '
                                         'clock); starting a fresh controller')
        self.refs.restart(k)
        self.sup.reset_period()
        self._new_run(self.make_ctrl())

    def on_references(self, samples: dict):
        """Take one chunk of reference points, ``{k: ReferenceSample}``."""
        self.ref_seen = True
        self.refs.add(samples)

    def _send_progress(self, t_ns: int):
        self._progress = t_ns
        self.port.progress(t_ns)

    # -- the periodic check -------------------------------------------------------------
    def check(self, now_ns: int, publishers: int = 1, ref_publishers: int = 1):
        """
        Apply the rules time alone reveals; report a reference that does not come.

        Parameters
        ----------
        now_ns : int
            The controller's clock now.
        publishers : int
            Publishers of states the node's subscription has matched.
        ref_publishers : int
            Publishers of the reference it has matched: before the first chunk
            the wait for the reference counts from a match (discovery).

        """
        if self.faulted is not None:
            return
        if self.clock_mode:
            self._observe_clock(now_ns)
        if not self.ref_seen and not ref_publishers and self.waiting_since is not None:
            self.waiting_since = now_ns
        fault = self.sup.poll(now_ns, self.waiting_since, self.refs.describe(), publishers)
        if fault is not None:
            return self._fault(fault)
        if self.clock_mode and self.waiting_since is not None and self._progress is not None:
            self.port.progress(self._progress)    # the trajectory node may have missed it
        if self.sup.reference_overdue(now_ns, self.waiting_since):
            self.port.log('error', 'stall', self.reference_report(now_ns))

    def reference_report(self, now_ns: int) -> str:
        """Return why the newest waiting state has no reference (stamps)."""
        k = self.pending[-1][0] if self.pending else self.last_k
        waited = (now_ns - self.waiting_since) * 1e-9 if self.waiting_since is not None else 0
        text = (f'no reference for state k={k} (t={k * self.dt:.3f} s) for {waited:.1f} s '
                f'(reference_timeout {self.cfg["reference_timeout"]:g} s); '
                f'{self.refs.describe()}')
        if k * self.dt_ns >= WALL_CLOCK_NS:
            text += ('; its stamp is wall-clock time, not k dt from the start of a '
                     'simulation: an arm on its own clock (ros2_control) needs time_base: '
                     'clock (config/ros2_control.yaml, docs/nodes.md)')
        elif self.refs.points and k > max(self.refs.points):
            text += '; the state is past every buffered point: is trajectory_node running?'
        elif self.refs.points and k < min(self.refs.points):
            text += ('; the buffered reference starts after it: was '
                     'reference/joint_trajectory lost?')
        return text

    # -- what the diagnostics show -------------------------------------------------------
    def values(self) -> dict:
        """Return the counters for /diagnostics, as strings."""
        lim = self.shaping.limiter
        period = self.sup.period_ns
        return {
            'time_base': self.cfg['time_base'],
            'commands': str(self.n_commands),
            'skipped_states': str(self.n_skipped),
            'bad_states': str(self.n_bad_states),
            'rejected_stamps': str(self.n_rejected),
            'duplicate_states': str(self.n_duplicates),
            'time_jumps': str(self.n_jumps),
            'last_time_jump': self.last_jump,
            'effort_saturated': ' '.join(str(n) for n in lim.n_effort),
            'rate_limited': ' '.join(str(n) for n in lim.n_rate),
            'state_period_ms': '' if period is None else f'{period * 1e-6:.3f}',
            'waiting_for_reference': 'yes' if self.waiting_since is not None else 'no',
            'fault': '' if self.faulted is None else
                     f'{self.faulted.kind}: {self.faulted.reason}',
        }
