"""
Start-up and shut-down of a node process: ``run_node`` and what it needs.

``run_node`` parses the node's own options, applies ``--realtime-priority``
before ``rclpy.init`` (so the middleware's threads inherit it), builds the
node, brings a managed node to active with ``--autostart``, spins it, and on
SIGINT/SIGTERM lets it finalise with the context still up. A bad parameter or
option ends the start-up with its message and exit code 2.
"""
from __future__ import annotations

import argparse
from contextlib import suppress
import ctypes
import gc
import os
import signal
import sys
import time

import rclpy
from rclpy.duration import Duration
from rclpy.executors import ExternalShutdownException
from rclpy.lifecycle import Node as LifecycleNode, TransitionCallbackReturn

from . import parameters
from .executor import NodeLoop
from .throttle import Throttle
from ..core import params as P

ACK_TIMEOUT = Duration(seconds=2.0)   # how long close() waits for subscribers to acknowledge


class StartupError(RuntimeError):
    """A node cannot start (bad option, missing file); the message says why."""


def precise_timers():
    """Ask Linux for 1 µs timer slack (default 50 µs) so 1 kHz deadlines hold."""
    with suppress(OSError, AttributeError):
        ctypes.CDLL(None, use_errno=True).prctl(29, 1000, 0, 0, 0)   # PR_SET_TIMERSLACK


# run_node spins this process's node: its heap is frozen after start-up and configure
_HEAP = {'own_process': False}


def freeze_heap():
    """
    Move everything allocated so far out of the cyclic collector's reach.

    What start-up and configure built (rclpy, numba, numpy, the core) lives
    for the whole run; frozen, a full collection scans only what the loop
    allocates (why it matters: docs/performance.md). Only in a node's own
    process (``run_node``); a test's process is left alone.
    """
    if _HEAP['own_process']:
        gc.collect()
        gc.freeze()


def thaw_heap():
    """Give frozen objects back to the collector (cleanup dropped the core objects)."""
    if _HEAP['own_process']:
        gc.unfreeze()


class ManagedNode(LifecycleNode):
    """
    What the managed nodes share: their parameters, their loop, why a transition failed.

    Parameters
    ----------
    name : str
        The node's name, and its schema in ``core.params.SCHEMAS``.
    live : tuple of str, optional
        The parameters it applies while running (``declare_parameters``).
    **node_kwargs
        Passed to ``rclpy.lifecycle.Node`` (e.g. ``parameter_overrides``).

    """

    def __init__(self, name: str, live=None, **node_kwargs):
        super().__init__(name, **node_kwargs)
        self.throttle = Throttle(self.get_logger())
        self.cfg = parameters.declare_parameters(self, name, live, self._on_params)
        self.transition_error = None   # why the last transition failed (autostart says it)
        self.active = False
        self.clock = time              # monotonic(), time_ns(): a test may set a fake
        self.loop = NodeLoop(self, defer_jobs=True)   # jobs after the hot work (executor.py)
        self.get_logger().info('unconfigured: configure and activate through ~/change_state '
                               '(rfnn sim does), or start with --autostart')

    def _on_params(self, cfg):
        self.cfg = cfg

    def _fail(self, transition: str, why) -> TransitionCallbackReturn:
        self.transition_error = str(why)
        self.get_logger().error(f'{transition} failed: {why}')
        return TransitionCallbackReturn.FAILURE


def set_realtime_priority(priority: int, name: str) -> bool:
    """
    Run this thread, and the threads it creates later, under SCHED_FIFO.

    As ros2_control's controller manager does for its loop. Without the
    permission (no CAP_SYS_NICE / rtprio limit) the node says so and runs on
    the normal scheduler.

    Parameters
    ----------
    priority : int
        1..99; 0 = leave the scheduler alone.
    name : str
        The node, for the messages.

    Returns
    -------
    bool
        True if SCHED_FIFO is in force.

    Raises
    ------
    SystemExit
        ``priority`` outside 0..99.

    """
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


class ShutdownSignals:
    """
    SIGINT/SIGTERM handling of one ``run_node`` call (what a user sees: docs/nodes.md).

    The first signal calls every registered stop function, or the first one
    registered if it came while the node was being built; a second raises
    KeyboardInterrupt into whatever runs. Each instance counts its own signals
    and restores the previous handlers on exit, so a second ``run_node`` in the
    same process starts from zero.
    """

    SIGNALS = (signal.SIGINT, signal.SIGTERM)

    def __init__(self):
        self.count = 0
        self.pending = False
        self._stops = []
        self._previous = {}

    def add(self, stop):
        """Call ``stop()`` on the first signal (at once if it already came)."""
        self._stops.append(stop)
        if self.pending:
            stop()

    def _on_signal(self, signum, frame):
        self.count += 1
        if self.count > 1:
            raise KeyboardInterrupt
        if not self._stops:
            self.pending = True
            return
        for stop in self._stops:
            stop()

    def __enter__(self):
        for s in self.SIGNALS:
            self._previous[s] = signal.signal(s, self._on_signal)
        return self

    def __exit__(self, *exc):
        for s, handler in self._previous.items():
            signal.signal(s, handler)
        self._previous.clear()
        return False


ROS_ARGS_HELP = (
    'ROS arguments follow --ros-args: --params-file FILE (config/paper.yaml, then any '
    'overlay), -p NAME:=VALUE, -r __ns:=/NS (every topic but /clock and /diagnostics is '
    'relative: the node runs in that namespace), -r __node:=NAME, -p use_sim_time:=true. '
    'Every parameter, its unit and range: docs/parameters.md or `ros2 param describe`.')


def _parser(name: str, managed: bool, description: str = '') -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog=name, description=description or None,
                                     epilog=ROS_ARGS_HELP)
    parser.add_argument('--realtime-priority', type=int, default=0, metavar='N',
                        help='run every thread of the node (its DDS threads too) under '
                             'SCHED_FIFO priority N (1-99; 0 = the normal scheduler)')
    parser.add_argument('--recorder-wait', type=float, default=0.0, metavar='S',
                        help='before declaring its parameters, wait up to S seconds for a '
                             'subscriber of /parameter_events (the recorder), so the '
                             'declarations are recorded (rfnn sim passes it; default 0)')
    if managed:
        parser.add_argument('--autostart', action='store_true',
                            help='configure and activate the node at start-up (default: it '
                                 'stays unconfigured until ~/change_state is called, e.g. by '
                                 'rfnn sim or `ros2 lifecycle set`)')
    return parser


def autostart(node, name: str) -> None:
    """
    Take a managed node from unconfigured to active.

    Parameters
    ----------
    node : rclpy.lifecycle.Node
        Its transition callbacks keep the reason of a failure in
        ``node.transition_error``.
    name : str
        The node, for the message.

    Raises
    ------
    StartupError
        A transition failed; the message says which and why.

    """
    for transition, trigger in (('configure', node.trigger_configure),
                                ('activate', node.trigger_activate)):
        if trigger() != TransitionCallbackReturn.SUCCESS:
            why = getattr(node, 'transition_error', None) or 'see the log'
            raise StartupError(f'--autostart: {transition} failed: {why}')


def _stop(node) -> None:
    node.loop.running = False


def run_node(node_factory, name: str, argv=None, add_arguments=None, managed=False) -> int:
    """
    Init rclpy, build the node, spin it, shut down cleanly on SIGINT/SIGTERM.

    Parameters
    ----------
    node_factory : callable
        ``node_factory(opts)`` builds the node from the parsed options.
    name : str
        The executable, for messages.
    argv : list of str, optional
        Defaults to ``sys.argv``. Arguments outside ``--ros-args`` are the
        node's own options.
    add_arguments : callable, optional
        ``add_arguments(parser)`` adds the node's options.
    managed : bool
        A lifecycle node: adds ``--autostart`` (configure and activate at
        start-up; without it the node waits unconfigured for ~/change_state).

    Returns
    -------
    int
        The exit code: 0, 1 (the node stopped on an error), 2 (start-up error).

    """
    from rclpy.signals import SignalHandlerOptions

    argv = list(sys.argv if argv is None else argv)
    with ShutdownSignals() as signals:
        doc = (sys.modules[node_factory.__module__].__doc__ or '').strip()
        parser = _parser(name, managed, doc.split('\n\n')[0])
        if add_arguments is not None:      # before any parsing: --help lists them too
            add_arguments(parser)
        early, _ = parser.parse_known_args(rclpy.utilities.remove_ros_args(argv)[1:])
        # before rclpy.init: the middleware's threads, created there, inherit it
        set_realtime_priority(early.realtime_priority, name)
        # rclpy's own handlers would shut the context down at once, losing what
        # is still queued (the recorder's tail); ours stop the spin instead
        rclpy.init(args=argv, signal_handler_options=SignalHandlerOptions.NO)
        try:
            return _run(node_factory, name, argv, parser, managed, signals)
        finally:
            rclpy.try_shutdown()


def _run(node_factory, name, argv, parser, managed, signals) -> int:
    opts = parser.parse_args(rclpy.utilities.remove_ros_args(argv)[1:])
    node = None
    code = 0
    try:
        _HEAP['own_process'] = True
        parameters.EVENT_READER_WAIT[0] = max(0.0, getattr(opts, 'recorder_wait', 0.0))
        node = node_factory(opts)
        if managed and opts.autostart:
            autostart(node, name)
        # everything built so far lives for the whole run (a managed node
        # freezes again at the end of each configure: rfnn sim configures later)
        freeze_heap()
        signals.add(lambda: _stop(node))
        code = node.loop.spin()
    except (P.ParameterError, StartupError) as exc:
        what = 'invalid parameter: ' if isinstance(exc, P.ParameterError) else ''
        print(f'{name}: {what}{exc}', file=sys.stderr, flush=True)
        code = 2
    except (KeyboardInterrupt, ExternalShutdownException):
        if node is None:
            print(f'{name}: interrupted while starting; nothing was built to close',
                  file=sys.stderr, flush=True)
            code = 130
    finally:
        if node is not None:
            code = _close(node, name, code)
    return code


def _close(node, name: str, code: int) -> int:
    try:
        node.close()
    except KeyboardInterrupt:
        pass
    except Exception as exc:   # noqa: BLE001 - report, keep shutting down
        print(f'{name}: error while closing: {exc!r}', file=sys.stderr, flush=True)
        code = code or 1
    node.destroy_node()
    return code
