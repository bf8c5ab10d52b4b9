"""
ROS glue shared by the nodes: parameters, stamps, QoS, the lean spin loop, main().

Nothing here knows physics or control; the nodes call the core
(ArmPlant.step, BacksteppingController.update, reference.sample).
"""
from __future__ import annotations

import argparse
import array
import contextlib
import ctypes
import gc
import math
import os
from pathlib import Path
import signal
import struct
import sys
import time

import rclpy
from rclpy.duration import Duration
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerGuardCondition

from .. import interfaces as I
from ..core import params as P
from ..interfaces import (cdr_stamp_ns, CLOCK, COMMANDS, DIAGNOSTICS, FREE_COORDINATE, JOINT_NAMES,
                          JOINT_STATES, POINT, set_stamp, SIGNALS, stamp_ns, step_ns, step_of,
                          TRAJECTORY, TRUE_SIGNALS)


def to_profile(spec: I.Qos) -> QoSProfile:
    """The rclpy QoSProfile of a contract Qos."""
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=spec.depth,
                      reliability=(ReliabilityPolicy.RELIABLE if spec.reliability == 'reliable'
                                   else ReliabilityPolicy.BEST_EFFORT),
                      durability=(DurabilityPolicy.TRANSIENT_LOCAL
                                  if spec.durability == 'transient_local'
                                  else DurabilityPolicy.VOLATILE))


STATE_QOS = to_profile(I.PER_STEP_QOS)
CLOCK_QOS = to_profile(I.QOS[CLOCK])
DIAG_QOS = to_profile(I.DIAGNOSTICS_QOS)
ACK_TIMEOUT = Duration(seconds=2.0)   # how long close() waits for subscribers to acknowledge


def latest_qos() -> QoSProfile:
    """Only the newest sample matters (matches a reliable publisher too)."""
    return to_profile(I.LATEST_QOS)


def reference_qos(depth: int) -> QoSProfile:
    """Reference topics are published ahead of time and latched (transient
    local), so a subscriber that joins before the plant starts gets them all."""
    return to_profile(I.reference_qos(depth))


def finite(values) -> bool:
    return all(math.isfinite(v) for v in values)


@contextlib.contextmanager
def _quiet_stderr():
    """Silence file descriptor 2 (C libraries' prints) for a moment."""
    saved, null = os.dup(2), os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(null, 2)
        yield
    finally:
        os.dup2(saved, 2)
        os.close(saved)
        os.close(null)


class CdrTemplate:
    """
    A message of fixed layout kept as its serialized CDR bytes.

    The hot loop patches the stamp and the float64 values in place and
    publishes the bytes: rclpy publishes ``bytes`` as a serialized message
    (~7 µs here) instead of converting a Python message (~17-22 µs for a
    JointState). The layout comes from serializing ``msg`` once with sentinel
    values, so the bytes are rclpy's own serialization of the same message.
    ``stamp`` names the builtin_interfaces/Time field ("header.stamp" or
    "clock", None for an unstamped message); ``arrays`` the float64 array
    fields, in the order ``set`` takes their values.
    """

    def __init__(self, msg, arrays=(), stamp='header.stamp'):
        from rclpy.serialization import serialize_message
        if stamp is not None:
            t = msg
            for part in stamp.split('.'):
                t = getattr(t, part)
            t.sec, t.nanosec = 0x5A5A5A5A, 0x3C3C3C3C
        n_values, sentinels = 0, []
        for name in arrays:
            a = getattr(msg, name)
            for i in range(len(a)):
                a[i] = 1e299 * (1.0 + (n_values + 1) / 4096.0)
                sentinels.append(a[i])
                n_values += 1
        cdr = self._exact(serialize_message(msg), type(msg))
        order = '<' if cdr[1] & 1 else '>'
        self.buf = bytearray(cdr)
        self._stamp = struct.Struct(order + 'iI')
        self._stamp_at = (None if stamp is None
                          else self._find(cdr, self._stamp.pack(0x5A5A5A5A, 0x3C3C3C3C)))
        at = [self._find(cdr, struct.pack(order + 'd', v)) for v in sentinels]
        # the values of one array are contiguous: pack runs of consecutive offsets at once
        self._runs = []
        i = 0
        while i < len(at):
            j = i
            while j + 1 < len(at) and at[j + 1] == at[j] + 8:
                j += 1
            self._runs.append((at[i], i, j + 1, struct.Struct(f'{order}{j + 1 - i}d')))
            i = j + 1
        self.n_values = n_values

    @staticmethod
    def _exact(cdr: bytes, msg_type) -> bytes:
        """``serialize_message`` in these wheels may return a few bytes of
        uninitialised memory after the message (seen: 108 bytes for a
        100-byte JointState), which strict readers (rosbags) reject. The real
        end is the shortest prefix that still deserialises."""
        from rclpy.serialization import deserialize_message

        def complete(n):
            try:
                deserialize_message(cdr[:n], msg_type)
                return True
            except Exception:       # truncated: the deserialiser ran out of bytes
                return False
        with _quiet_stderr():       # the C deserialiser prints each failure
            if not complete(len(cdr)):
                raise ValueError(f'CdrTemplate: {msg_type.__name__} does not deserialise')
            n = len(cdr)
            while n > 4 and complete(n - 1):
                n -= 1
        return cdr[:n]

    @staticmethod
    def _find(cdr: bytes, pattern: bytes) -> int:
        at = cdr.find(pattern)
        if at < 0 or cdr.find(pattern, at + 1) >= 0:
            raise ValueError('CdrTemplate: a sentinel is missing or repeated in the CDR')
        return at

    def set(self, sec: int, nanosec: int, values=()) -> bytes:
        """The message's bytes with this stamp and these float64 values."""
        buf = self.buf
        if self._stamp_at is not None:
            self._stamp.pack_into(buf, self._stamp_at, sec, nanosec)
        for at, i, j, packer in self._runs:
            packer.pack_into(buf, at, *values[i:j])
        return bytes(buf)


def darray(n: int):
    """A float64 array for a message field, filled in place each step."""
    return array.array('d', bytes(8 * n))


# -- logging -------------------------------------------------------------------
class Throttle:
    """
    Rate-limited logging per key.

    rclpy's ``throttle_duration_sec`` walks the caller's frames with ``inspect`` on every call,
    throttled or not (~1 ms each): at 1 kHz that alone stalls a node, so the check comes first here
    and the logger is called at most once per ``period`` per key.
    """

    def __init__(self, logger, period: float = 1.0):
        self.logger, self.period = logger, period
        self._last = {}
        self._suppressed = {}

    def __call__(self, level: str, key: str, message):
        now = time.monotonic()
        last = self._last.get(key)
        if last is not None and now - last < self.period:
            self._suppressed[key] = self._suppressed.get(key, 0) + 1
            return
        self._last[key] = now
        n = self._suppressed.pop(key, 0)
        text = message() if callable(message) else message
        if n:
            text += f' ({n} more like this in the last {now - last:.1f} s)'
        _EMIT[level](self.logger, text)


# one call site per severity: rclpy's logger remembers the severity of each
# call site (file, line) and raises "Logger severity cannot be changed between
# calls" if one line logs at two levels, so Throttle must not call
# getattr(logger, level) from a single line
def _debug(logger, text):
    logger.debug(text)


def _info(logger, text):
    logger.info(text)


def _warning(logger, text):
    logger.warning(text)


def _error(logger, text):
    logger.error(text)


def _fatal(logger, text):
    logger.fatal(text)


_EMIT = {'debug': _debug, 'info': _info, 'warning': _warning, 'warn': _warning,
         'error': _error, 'fatal': _fatal}


# -- waiting for the graph ----------------------------------------------------
def parse_wait_spec(items) -> dict:
    """['/joint_states=2', ...] -> {'/joint_states': 2}."""
    out = {}
    for item in items or ():
        topic, _, n = item.partition('=')
        if not topic or not n.isdigit():
            raise ValueError(f'--wait-for expects TOPIC=N, got {item!r}')
        out[topic] = int(n)
    return out


def subscriptions_in_graph(node, topic: str) -> int:
    """Every subscription on ``topic`` the graph reports, this node's included."""
    return len(node.get_subscriptions_info_by_topic(topic))


def subscriptions_seen(node, topic: str, own_publishers: dict) -> int:
    """Subscriptions on ``topic`` other than this node's own: matched ones for
    a topic this node publishes, else as the graph reports them."""
    if topic in own_publishers:
        return own_publishers[topic].get_subscription_count()
    me = (node.get_name(), node.get_namespace())
    return sum(1 for i in node.get_subscriptions_info_by_topic(topic)
               if (i.node_name, i.node_namespace) != me)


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


def precise_timers():
    """Ask Linux for 1 µs timer slack (default 50 µs) so 1 kHz deadlines hold."""
    try:
        ctypes.CDLL(None, use_errno=True).prctl(29, 1000, 0, 0, 0)   # PR_SET_TIMERSLACK
    except (OSError, AttributeError):
        pass


# -- main() -------------------------------------------------------------------
_LOOPS = []          # loops to stop on SIGINT/SIGTERM
_SIGNALS = [0]


def _on_signal(signum, frame):
    """First SIGINT/SIGTERM: stop the loops (they return within one wait,
    <= 50 ms) and let the node finalise with the context still up; a second
    one interrupts whatever runs."""
    _SIGNALS[0] += 1
    if _SIGNALS[0] > 1 or not _LOOPS:
        raise KeyboardInterrupt
    for loop in _LOOPS:
        loop.running = False


def set_realtime_priority(priority: int, name: str) -> bool:
    """SCHED_FIFO at ``priority`` for this thread and the threads it creates
    later, as ros2_control's controller manager does for its loop. Without
    the permission (no CAP_SYS_NICE / rtprio limit) the node says so and runs
    on the normal scheduler."""
    if not priority:
        return False
    if not 1 <= priority <= 99:
        raise SystemExit(f'{name}: --realtime-priority must be 1..99 (or 0 = off), '
                         f'got {priority}')
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    except (PermissionError, OSError, AttributeError) as exc:
        print(f'{name}: cannot run at SCHED_FIFO priority {priority} ({exc}); using the normal '
              'scheduler (grant CAP_SYS_NICE or an rtprio limit in /etc/security/limits.conf)',
              file=sys.stderr, flush=True)
        return False
    return True


def run_node(node_factory, name: str, argv=None, add_arguments=None) -> int:
    """
    Init rclpy, build the node, spin it, shut down cleanly on SIGINT/SIGTERM.

    Arguments outside ``--ros-args`` are the node's own options (parsed by
    ``add_arguments``); a bad parameter or option ends the start-up with its
    message and exit code 2.
    """
    from rclpy.signals import SignalHandlerOptions

    argv = list(sys.argv if argv is None else argv)
    signal.signal(signal.SIGINT, _on_signal)
    signal.signal(signal.SIGTERM, _on_signal)
    parser = argparse.ArgumentParser(prog=name)
    parser.add_argument('--realtime-priority', type=int, default=0, metavar='N',
                        help='run every thread of the node (its DDS threads too) under '
                             'SCHED_FIFO priority N (1-99; 0 = the normal scheduler)')
    early, _ = parser.parse_known_args(rclpy.utilities.remove_ros_args(argv)[1:])
    # before rclpy.init: the middleware's threads, created there, inherit it
    set_realtime_priority(early.realtime_priority, name)
    # rclpy's own handlers would shut the context down at once, losing what
    # is still queued (the recorder's tail); ours stop the loop instead
    rclpy.init(args=argv, signal_handler_options=SignalHandlerOptions.NO)
    if add_arguments is not None:
        add_arguments(parser)
    opts = parser.parse_args(rclpy.utilities.remove_ros_args(argv)[1:])
    node = None
    code = 0
    try:
        node = node_factory(opts)
        # everything built so far (rclpy, numba, numpy, the core) lives for the
        # whole run: move it out of the collector's reach, so a full cyclic
        # collection scans only what the loop allocates (in the 10-minute soak
        # the controller missed ~50 states every ~41 s: full collections)
        gc.collect()
        gc.freeze()
        _LOOPS.append(node.loop)
        code = node.loop.spin()
    except P.ParameterError as exc:
        print(f'{name}: invalid parameter: {exc}', file=sys.stderr, flush=True)
        code = 2
    except StartupError as exc:
        print(f'{name}: {exc}', file=sys.stderr, flush=True)
        code = 2
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            try:
                node.close()
            except KeyboardInterrupt:
                pass
            except Exception as exc:   # noqa: BLE001 - report, keep shutting down
                print(f'{name}: error while closing: {exc!r}', file=sys.stderr, flush=True)
                code = code or 1
            node.destroy_node()
        rclpy.try_shutdown()
    return code


class StartupError(RuntimeError):
    """A node cannot start (bad option, missing file); the message says why."""
