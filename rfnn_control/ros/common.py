"""
Compatibility re-exports of the old ros/common.py, and LeanLoop until the executor lands.

The shared rclpy glue lives in modules of its own: ``qos`` (profiles from the
contract), ``serialization`` (CdrTemplate, darray), ``throttle``, ``graph``
(wait specs, subscription counts) and ``runtime`` (run_node, signals,
real-time priority, StartupError). Names of the contract come from
``rfnn_control.interfaces``. New code imports those modules directly.
"""
from __future__ import annotations

import time

from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.signals import SignalHandlerGuardCondition

from .graph import parse_wait_spec, subscriptions_in_graph, subscriptions_seen  # noqa: F401
from .qos import (CLOCK_QOS, DIAG_QOS, latest_qos, reference_qos, STATE_QOS,  # noqa: F401
                  to_profile)
from .runtime import (ACK_TIMEOUT, precise_timers, run_node, set_realtime_priority,  # noqa: F401
                      StartupError)
from .serialization import CdrTemplate, darray, finite  # noqa: F401
from .throttle import Throttle  # noqa: F401
from ..interfaces import (cdr_stamp_ns, CLOCK, COMMANDS, DIAGNOSTICS,  # noqa: F401
                          FREE_COORDINATE, JOINT_NAMES, JOINT_STATES, POINT, set_stamp, SIGNALS,
                          stamp_ns, step_ns, step_of, TRAJECTORY, TRUE_SIGNALS)


# -- the spin loop ------------------------------------------------------------
class LeanLoop:
    """
    A single-threaded spin loop for one node with one reusable wait set.

    rclpy's SingleThreadedExecutor rebuilds its wait set and walks every
    entity of the node on each callback (~1 ms per message here); this loop
    waits on the hot subscriptions only, takes every ready message and calls
    its callback directly (~0.1 ms per message), wakes at the node's
    deadlines, runs periodic jobs, and hands everything else (parameter
    services, graph) to a standard executor a few times a second.
    """

    def __init__(self, node, housekeeping_period: float = 0.05, batch: float = 0.0):
        self.node = node
        self.batch = batch         # > 0: sleep this long between waits, take in batches
        self.context = node.context
        self._sigint = SignalHandlerGuardCondition(self.context)   # wakes the wait on signals
        self._subs = []            # [handle, msg_type, raw, callback, with_info]
        self._wait_set = None
        self._periodic = []        # [period, next_due, fn]
        self._executor = None      # made on first use: tests may spin the node elsewhere
        self.every(housekeeping_period, self._housekeeping)
        self.deadline = None       # monotonic time the node wants to be woken at
        self.on_wake = None        # called after every wake-up
        self.on_taken = None       # called once after a wake-up that took messages
        self.taking = False        # True while the callbacks of one wake-up's messages run
        self.running = True
        self.exit_code = 0

    def add_subscription(self, sub, with_info: bool = False):
        self._subs.append([sub.handle, sub.msg_type, sub.raw, sub.callback, with_info])
        self._wait_set = None

    def remove_subscription(self, sub):
        """Forget a subscription (before the node destroys it)."""
        self._subs = [s for s in self._subs if s[0] is not sub.handle]
        self._wait_set = None

    def every(self, period: float, fn):
        self._periodic.append([period, time.monotonic() + period, fn])

    def stop(self, code: int = 0):
        self.running = False
        self.exit_code = code or self.exit_code

    def _housekeeping(self):
        if self._executor is None:
            self._executor = SingleThreadedExecutor(context=self.context)
            self._executor.add_node(self.node)
        try:
            self._executor.spin_once(timeout_sec=0)
        except ExternalShutdownException:
            self.running = False

    def _build(self):
        self._wait_set = _rclpy.WaitSet(len(self._subs), 1, 0, 0, 0, 0, self.context.handle)
        self._ready_map = {s[0].pointer: s for s in self._subs}

    def spin_once(self, timeout: float):
        if self._wait_set is None:
            self._build()
        ws = self._wait_set
        ws.clear_entities()
        for s in self._subs:
            ws.add_subscription(s[0])
        ws.add_guard_condition(self._sigint.handle)
        ws.wait(max(0, int(timeout * 1e9)))
        if not self.context.ok():
            self.running = False
            return
        n = 0
        self.taking = True
        try:
            for ptr in ws.get_ready_entities('subscription'):
                handle, msg_type, raw, cb, with_info = self._ready_map[ptr]
                while True:
                    taken = handle.take_message(msg_type, raw)
                    if taken is None:
                        break
                    n += 1
                    if with_info:
                        cb(taken[0], taken[1])
                    else:
                        cb(taken[0])
        finally:
            self.taking = False
        if n and self.on_taken is not None:
            self.on_taken()

    def spin(self):
        while self.running and self.context.ok():
            now = time.monotonic()
            due = min(p[1] for p in self._periodic)
            if self.deadline is not None and self.deadline < due:
                due = self.deadline
            if self.batch > 0:
                time.sleep(self.batch)
            self.spin_once(due - now)
            if not self.running:
                break
            now = time.monotonic()
            for p in self._periodic:
                if now >= p[1]:
                    p[1] = max(p[1] + p[0], now)
                    p[2]()
            if self.on_wake is not None:
                self.on_wake()
        return self.exit_code
