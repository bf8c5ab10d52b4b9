"""
The nodes' executor: a real-time loop written as an rclpy ``Executor``.

A node says what it needs (hot subscriptions, periodic jobs, a wake-up deadline,
hooks) through its :class:`NodeLoop`; :class:`RealtimeExecutor` serves it with one
reusable wait set, any other executor with steady-clock rclpy timers (why:
docs/nodes.md, "Performance"). This is the only module that uses a private rclpy
API (the C ``WaitSet``), and only for an rclpy version it was checked against.
"""
from __future__ import annotations

import importlib.metadata
import time

from rclpy.clock import Clock, ClockType
from rclpy.executors import (ConditionReachedException, ExternalShutdownException,
                             ShutdownException, SingleThreadedExecutor, TimeoutException)

# rclpy releases the lean path was checked with (major.minor; Jazzy's rclpy 7.1.5)
CHECKED_RCLPY = ('7.1',)
HOUSEKEEPING_MAX = 20      # standard-path callbacks run per housekeeping, at most
STANDARD_WAIT = 0.05       # s: the standard path's longest wait (notices stop() and signals)
# defer_jobs loops: housekeeping (~0.2 ms: rclpy rebuilds its wait set) and the periodic
# jobs wait for the slack right after the node's hot work (docs/performance.md)
DEADLINE_GUARD = 0.0004    # s: no job starts this close before a loop's deadline
JOB_SLACK = 0.005          # s: an idle node (no hot work) runs its due jobs this late
JOB_MAX_LATE = 0.02        # s: ... and a node never idle (deadlines ever near) this late


def rclpy_version() -> str:
    """
    Return the installed rclpy's version ('' if unknown).

    Returns
    -------
    str
        The version of the ``rclpy`` (pip) or ``ros-rclpy`` distribution.

    """
    for dist in ('rclpy', 'ros-rclpy'):
        try:
            return importlib.metadata.version(dist)
        except importlib.metadata.PackageNotFoundError:
            continue
    return ''


def _private_wait_set():
    """Return rclpy's C WaitSet class if this rclpy is a checked one, else None."""
    if '.'.join(rclpy_version().split('.')[:2]) not in CHECKED_RCLPY:
        return None
    try:
        from rclpy.impl.implementation_singleton import rclpy_implementation
    except ImportError:
        return None
    wait_set = getattr(rclpy_implementation, 'WaitSet', None)
    needed = ('clear_entities', 'add_subscription', 'add_guard_condition', 'wait',
              'get_ready_entities')
    if wait_set is None or not all(hasattr(wait_set, n) for n in needed):
        return None
    return wait_set


# rclpy's executor rebuilds its wait set per callback (~1 ms vs ~0.1 ms per message here)
_WAIT_SET = _private_wait_set()
LEAN_AVAILABLE = _WAIT_SET is not None


class NodeLoop:
    """
    What a node asks of the executor that spins it.

    Besides its methods: ``on_wake`` is called at ``deadline``; ``on_taken`` runs
    once after a wake-up that took messages (``taking`` is True while that
    wake-up's callbacks run; under a standard executor it stays False).

    Parameters
    ----------
    node : rclpy.node.Node
        The node this loop belongs to (``node.loop`` is where executors look).
    housekeeping_period : float
        Seconds between two passes of the standard path (services, parameters).
    batch : float
        > 0: sleep this long before each wait and take messages in batches.
    defer_jobs : bool
        Run the due periodic jobs and housekeeping only right after hot work
        (a taken message, a deadline's ``on_wake``), never within
        ``DEADLINE_GUARD`` before the deadline (``on_wake`` first when both
        are due), at most ``JOB_SLACK`` late when idle: a 1 kHz loop's
        publication and answers keep the timer's timing.

    """

    def __init__(self, node, housekeeping_period: float = 0.05, batch: float = 0.0,
                 defer_jobs: bool = False):
        self.node = node
        self.housekeeping_period = housekeeping_period
        self.batch = batch
        self.defer_jobs = defer_jobs
        self._subs = []            # [handle, msg_type, raw, callback, with_info, subscription]
        self.periodic = []         # [period, next_due, fn, timer]
        self.version = 0           # bumped when the hot subscriptions change
        self.on_wake = None
        self.on_taken = None
        self.taking = False
        self.running = True
        self.exit_code = 0
        self.executor = None       # the RealtimeExecutor of spin() / spin_once()
        self._lean = False
        self._deadline = None
        self._deadline_timer = None
        self._clock = Clock(clock_type=ClockType.STEADY_TIME)

    # -- what the node declares ----------------------------------------------------
    def add_subscription(self, sub, with_info: bool = False):
        """
        Mark ``sub`` as hot: the lean path takes its messages directly.

        Parameters
        ----------
        sub : rclpy.subscription.Subscription
            A subscription of this node.
        with_info : bool
            The callback takes (message, message info), as rclpy gives it to a
            callback with two parameters.

        """
        self._subs.append([sub.handle, sub.msg_type, sub.raw, sub.callback, with_info, sub])
        self.version += 1

    def remove_subscription(self, sub):
        """Forget a hot subscription (before the node destroys it)."""
        self._subs = [s for s in self._subs if s[5] is not sub]
        self.version += 1

    def every(self, period: float, fn):
        """
        Call ``fn()`` every ``period`` seconds (wall, steady clock).

        Parameters
        ----------
        period : float
            Seconds between two calls.
        fn : callable
            The job; takes no arguments.

        """
        timer = self.node.create_timer(period, fn, clock=self._clock, autostart=not self._lean)
        self.periodic.append([period, time.monotonic() + period, fn, timer])
        self.version += 1

    def stop(self, code: int = 0):
        """End the spin; the first non-zero ``code`` becomes the exit code."""
        self.running = False
        self.exit_code = code or self.exit_code

    @property
    def deadline(self):
        """Monotonic time the node wants ``on_wake`` called at (None: no deadline)."""
        return self._deadline

    @deadline.setter
    def deadline(self, when):
        self._deadline = when
        if not self._lean:
            self._arm_deadline_timer()

    @property
    def lean(self) -> bool:
        """Whether a RealtimeExecutor's lean path drives this loop now."""
        return self._lean

    @lean.setter
    def lean(self, on: bool):
        self._lean = on
        for p in self.periodic:     # the lean path runs the jobs itself, not their timers
            if on:
                p[3].cancel()
            else:
                p[3].reset()
        if on and self._deadline_timer is not None:
            self._deadline_timer.cancel()
        elif not on:
            self._arm_deadline_timer()

    # -- the standard path: a one-shot steady timer for the deadline ---------------
    def _arm_deadline_timer(self):
        if self._deadline is None:
            if self._deadline_timer is not None:
                self._deadline_timer.cancel()
            return
        delay_ns = max(1000, int((self._deadline - time.monotonic()) * 1e9))
        if self._deadline_timer is None:
            self._deadline_timer = self.node.create_timer(delay_ns * 1e-9, self._deadline_due,
                                                          clock=self._clock)
            return
        self._deadline_timer.timer_period_ns = delay_ns
        self._deadline_timer.reset()

    def _deadline_due(self):
        self._deadline_timer.cancel()      # one-shot: on_wake sets the next deadline
        if self.on_wake is not None:
            self.on_wake()

    # -- spinning this node on its own ---------------------------------------------
    def spin(self) -> int:
        """
        Spin this node on a RealtimeExecutor until stopped.

        Returns
        -------
        int
            The exit code given to :meth:`stop` (0 if none).

        """
        if self.executor is None:
            self.executor = RealtimeExecutor(context=self.node.context)
            self.executor.add_node(self.node)
        return self.executor.spin()

    def spin_once(self, timeout: float):
        """Wait up to ``timeout`` s and take what is ready (no periodic jobs)."""
        if self.executor is None:
            self.executor = RealtimeExecutor(context=self.node.context)
            self.executor.add_node(self.node)
        self.executor.take_ready(timeout)


class RealtimeExecutor(SingleThreadedExecutor):
    """
    Single-threaded executor with a lean wait on the nodes' hot subscriptions.

    As pendulum_control's RttExecutor, ``spin`` is a loop of ``spin_once``;
    each lean ``spin_once`` waits until a hot message, a node's deadline or a
    periodic job is due, takes every ready message and calls its callback
    directly, runs the due periodic jobs and, every ``housekeeping_period``,
    the ready services/timers/waitables through the standard executor path.
    Nodes without a :class:`NodeLoop` are spun by the standard path only.

    Parameters
    ----------
    context : rclpy.context.Context, optional
        The context (default: the global one).
    lean : bool, optional
        False forces the standard ``spin_once`` path; None (default) uses the
        lean path when this rclpy is one it was checked against.

    """

    def __init__(self, *, context=None, lean=None):
        super().__init__(context=context)
        self.lean = LEAN_AVAILABLE if lean is None else bool(lean) and LEAN_AVAILABLE
        self.loops = []
        self._wait_set = None
        self._built = None
        self._ready = {}
        self._own = set()
        self._next_housekeeping = time.monotonic()

    # -- nodes ---------------------------------------------------------------------
    def add_node(self, node) -> bool:
        """Add a node; its ``node.loop`` (a NodeLoop), if any, is driven by this executor."""
        added = super().add_node(node)
        loop = getattr(node, 'loop', None)
        if added and isinstance(loop, NodeLoop):
            self.loops.append(loop)
            loop.executor = loop.executor or self
            loop.lean = self.lean
            self._built = None
        return added

    def remove_node(self, node) -> None:
        """Stop managing ``node``; its loop returns to rclpy timers."""
        super().remove_node(node)
        loop = getattr(node, 'loop', None)
        if loop in self.loops:
            self.loops.remove(loop)
            loop.lean = False
            self._built = None

    def can_execute(self, entity) -> bool:
        """Whether the standard path may run ``entity`` (not if the lean path does)."""
        return entity not in self._own and super().can_execute(entity)

    @property
    def exit_code(self) -> int:
        """Return the first non-zero exit code a loop was stopped with."""
        return next((loop.exit_code for loop in self.loops if loop.exit_code), 0)

    # -- spinning ------------------------------------------------------------------
    def spin(self) -> int:
        """
        Spin until a node's loop stops, the context shuts down or ``shutdown()``.

        Returns
        -------
        int
            The exit code of the loop that stopped (0 if none).

        """
        while (self.context.ok() and not self._is_shutdown
               and all(loop.running for loop in self.loops)):
            self.spin_once()
        return self.exit_code

    def spin_once(self, timeout_sec=None) -> None:
        """
        Wait up to ``timeout_sec`` (None: until something is due) and do what is due.

        Parameters
        ----------
        timeout_sec : float, optional
            Longest wait in seconds.

        """
        if not self.lean or not self.loops:
            bound = STANDARD_WAIT if timeout_sec is None or timeout_sec < 0 else timeout_sec
            super().spin_once(min(bound, STANDARD_WAIT))
            return
        now = time.monotonic()
        defer = all(loop.defer_jobs for loop in self.loops)
        due = self._next_due(JOB_SLACK if defer else 0.0)
        if timeout_sec is not None and timeout_sec >= 0:
            due = min(due, now + timeout_sec)
        batch = max((loop.batch for loop in self.loops), default=0.0)
        if batch > 0:
            time.sleep(batch)
        taken = self.take_ready(due - now)
        if not all(loop.running for loop in self.loops):
            return
        now = time.monotonic()
        if not defer:
            self._run_jobs(now)
            self._wake_loops()
            return
        woke = any(loop.deadline is not None and now >= loop.deadline for loop in self.loops)
        self._wake_loops()
        now = time.monotonic()
        late = now - self._next_due(0.0, deadlines=False)
        if late < 0 or not (taken or woke or late >= JOB_SLACK):
            return
        if late < JOB_MAX_LATE and any(loop.deadline is not None
                                       and now < loop.deadline < now + DEADLINE_GUARD
                                       for loop in self.loops):
            return          # after the deadline's on_wake instead
        self._run_jobs(now)

    def _wake_loops(self):
        for loop in self.loops:
            if loop.on_wake is not None:
                loop.on_wake()

    def _run_jobs(self, now: float):
        """Run housekeeping and the periodic jobs that are due at ``now``."""
        if now >= self._next_housekeeping:
            self._next_housekeeping = now + min(
                (loop.housekeeping_period for loop in self.loops), default=STANDARD_WAIT)
            self._housekeeping()
        for loop in self.loops:
            for p in loop.periodic:
                if now >= p[1]:
                    p[1] = max(p[1] + p[0], now)
                    p[2]()

    def _next_due(self, job_slack: float, deadlines: bool = True) -> float:
        """Return when the next job (plus ``job_slack``) or deadline is due."""
        due = self._next_housekeeping
        for loop in self.loops:
            for p in loop.periodic:
                due = min(due, p[1])
        due += job_slack
        if deadlines:
            for loop in self.loops:
                if loop.deadline is not None:
                    due = min(due, loop.deadline)
        return due

    def take_ready(self, timeout: float) -> int:
        """
        Wait up to ``timeout`` s on the hot subscriptions; take and handle all ready.

        Parameters
        ----------
        timeout : float
            Longest wait in seconds.

        Returns
        -------
        int
            How many messages were taken.

        """
        if not self.lean:
            super().spin_once(max(0.0, timeout))
            return 0
        versions = tuple(loop.version for loop in self.loops)
        if self._wait_set is None or self._built != versions:
            self._build(versions)
        ws = self._wait_set
        ws.clear_entities()
        for handle in self._handles:
            ws.add_subscription(handle)
        for gc in (self._sigint_gc, self._guard):
            if gc is not None:
                ws.add_guard_condition(gc.handle)
        ws.wait(max(0, int(timeout * 1e9)))
        if not self.context.ok():
            for loop in self.loops:
                loop.running = False
            return 0
        return self._take(ws.get_ready_entities('subscription'))

    def _take(self, ready) -> int:
        taken, n = {}, 0
        for loop in self.loops:
            loop.taking = True
        try:
            for ptr in ready:
                handle, msg_type, raw, cb, with_info, loop = self._ready[ptr]
                while True:
                    msg = handle.take_message(msg_type, raw)
                    if msg is None:
                        break
                    taken[id(loop)] = loop
                    n += 1
                    if with_info:
                        cb(msg[0], msg[1])
                    else:
                        cb(msg[0])
        finally:
            for loop in self.loops:
                loop.taking = False
        for loop in taken.values():
            if loop.on_taken is not None:
                loop.on_taken()
        return n

    def _build(self, versions):
        entries = [(s, loop) for loop in self.loops for s in loop._subs]
        self._handles = [s[0] for s, _ in entries]
        self._ready = {s[0].pointer: (*s[:5], loop) for s, loop in entries}
        self._own = {s[5] for s, _ in entries}
        self._own.update(p[3] for loop in self.loops for p in loop.periodic)
        self._wait_set = _WAIT_SET(len(self._handles), 2, 0, 0, 0, 0, self.context.handle)
        self._built = versions

    def _housekeeping(self):
        """Run the ready services, timers and waitables the standard way."""
        for _ in range(HOUSEKEEPING_MAX):
            try:
                handler, _, _ = self.wait_for_ready_callbacks(0)
            except (TimeoutException, ShutdownException, ConditionReachedException):
                return
            except ExternalShutdownException:
                for loop in self.loops:
                    loop.running = False
                return
            handler()
            if handler.exception() is not None:
                raise handler.exception()
