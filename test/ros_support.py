"""
Helpers of the tests that run nodes: ROS domains, a fake clock, spinning, retries.

``DOMAINS`` hands out ROS domain ids that no other process on this machine
holds: one lock file per id (``fcntl.flock``) in a directory under the temp
dir, so concurrent pytest processes (other worktrees, CI jobs) never share a
domain, and a killed process's ids are free again at once (the kernel drops
its locks). Ids come from 100..232: Fast DDS's default ports exist up to 232,
and 1..99 are left for hand-started nodes. The next id is the one released
longest ago (lock-file mtime), so a domain a test just left is not reused
while its processes' discovery traffic may linger.

This module imports no ROS package at import time (conftest.py imports it).
"""
from __future__ import annotations

import errno
import fcntl
import functools
import os
from pathlib import Path
import tempfile
import time
from types import SimpleNamespace
import warnings

DOMAIN_IDS = range(100, 233)
LOCK_DIR = Path(tempfile.gettempdir()) / 'rfnn_control_ros_domains'


class DomainPool:
    """
    ROS domain ids held by this process alone, machine-wide (module docstring).

    Parameters
    ----------
    ids : range
        The ids to hand out.
    lock_dir : Path
        Where the lock files live (shared by every process that allocates).

    """

    def __init__(self, ids=DOMAIN_IDS, lock_dir=LOCK_DIR):
        self.ids, self.lock_dir = ids, lock_dir
        self.held = {}           # id -> fd of its locked file

    def _age(self, i):
        try:
            return (self.lock_dir / f'{i}.lock').stat().st_mtime
        except FileNotFoundError:
            return 0.0           # never used: first

    def take(self) -> int:
        """
        Lock and return the free id released longest ago.

        Returns
        -------
        int
            A domain id no other process holds until ``release`` (or this
            process's end).

        """
        self.lock_dir.mkdir(parents=True, exist_ok=True)
        for i in sorted((i for i in self.ids if i not in self.held), key=self._age):
            fd = os.open(self.lock_dir / f'{i}.lock', os.O_RDWR | os.O_CREAT, 0o666)
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError as exc:
                os.close(fd)
                if exc.errno in (errno.EAGAIN, errno.EACCES):
                    continue     # another process holds it
                raise
            os.utime(fd)
            self.held[i] = fd
            return i
        raise RuntimeError(f'no free ROS domain id in {self.ids.start}..{self.ids.stop - 1}: '
                           f'other processes hold all of them (lock files in {self.lock_dir})')

    def release(self, i: int):
        """Unlock id ``i``; stamped as just used, it is the last one handed out next."""
        fd = self.held.pop(i)
        os.utime(fd)
        os.close(fd)


DOMAINS = DomainPool()


class FakeClock:
    """
    A clock a test moves by hand, as the nodes read it (their ``clock``).

    ``monotonic()`` in seconds and ``time_ns()`` in wall ns share one time
    base, so a node comparing a message's wall stamp with its monotonic
    deadlines sees one consistent time.
    """

    def __init__(self, t: float = 1000.0):
        self.t = t

    def monotonic(self) -> float:
        """Return the current time, s."""
        return self.t

    def time_ns(self) -> int:
        """Return the current time, ns."""
        return round(self.t * 1e9)

    def monotonic_ns(self) -> int:
        """Return the current time, ns."""
        return round(self.t * 1e9)

    def advance(self, dt: float):
        """Move the clock ``dt`` seconds on."""
        self.t += dt


class Log:
    """Stands in for a node's logger: keeps (level, text)."""

    def __init__(self):
        self.lines = []

    def _log(self, level):
        return lambda text, *a, **k: self.lines.append((level, text))

    def __getattr__(self, level):
        if level in ('debug', 'info', 'warning', 'warn', 'error', 'fatal'):
            return self._log(level)
        raise AttributeError(level)

    def errors(self):
        """Return the error lines."""
        return [t for lv, t in self.lines if lv == 'error']

    def text(self, level=None) -> str:
        """Return the lines (of ``level``, if given) as one text."""
        return '\n'.join(t for lv, t in self.lines if level in (None, lv))


def capture(node, fresh=False) -> Log:
    """
    Collect what ``node`` logs.

    ``fresh``: its throttle forgets what it logged before, and its clock
    stands still (a burst is one burst, however slow the host).
    """
    log = Log()
    if fresh:
        node.throttle._last.clear()
        node.throttle._suppressed.clear()
        node.throttle.clock = FakeClock()
    if hasattr(node, 'throttle'):
        node.throttle.logger = log
    node.get_logger = lambda: log
    return log


def spin_until(executor, cond, timeout=60.0, what='condition', plants=()):
    """
    Spin ``executor`` (None: just wait) until ``cond()`` holds.

    Parameters
    ----------
    executor : rclpy executor or None
        Spun 10 ms at a time between checks.
    cond : callable
        The observable state waited for.
    timeout : float
        Wall seconds before ``TimeoutError`` (a bound on a hang, never a barrier).
    what : str
        Named in the error.
    plants : sequence of PlantNode
        Their ``_check`` (start gate, timeouts) runs after each spin, as
        their loop's periodic job does.

    """
    end = time.monotonic() + timeout
    while not cond():
        if time.monotonic() > end:
            raise TimeoutError(f'{what}: not reached within {timeout:g} s')
        if executor is None:
            time.sleep(0.01)
        else:
            executor.spin_once(timeout_sec=0.01)
        for p in plants:
            p._check()


def active(node):
    """Configure and activate a managed node, as rfnn sim does through its services."""
    from rclpy.lifecycle import TransitionCallbackReturn
    if hasattr(node, 'trigger_configure'):
        assert node.trigger_configure() == TransitionCallbackReturn.SUCCESS, node.transition_error
        assert node.trigger_activate() == TransitionCallbackReturn.SUCCESS
    return node


def destroy(executor, *nodes):
    """Take ``nodes`` off ``executor`` and destroy them."""
    for n in nodes:
        executor.remove_node(n)
        n.destroy_node()


def plant_opts(duration, wait=None, settle=0.1):
    """Return the plant node's command-line options of a test run."""
    return SimpleNamespace(duration=duration, wait_for=wait, settle=settle, progress=False)


class Probe:
    """A test node that records what the suite publishes, per topic."""

    def __init__(self, ros_node_name='probe'):
        import rclpy
        from geometry_msgs.msg import PointStamped
        from rfnn_control import interfaces as ifc
        from rfnn_control.ros import qos
        from rosgraph_msgs.msg import Clock
        from sensor_msgs.msg import JointState
        from std_msgs.msg import Float64MultiArray
        from trajectory_msgs.msg import JointTrajectory

        self.node = rclpy.create_node(ros_node_name)
        self.got = {}
        for topic, mtype, profile in ((ifc.JOINT_STATES, JointState, qos.STATE_QOS),
                                      (ifc.COMMANDS, Float64MultiArray, qos.STATE_QOS),
                                      (ifc.SIGNALS, JointState, qos.STATE_QOS),
                                      (ifc.TRUE_SIGNALS, JointState, qos.STATE_QOS),
                                      (ifc.CLOCK, Clock, qos.CLOCK_QOS),
                                      (ifc.TRAJECTORY, JointTrajectory, qos.reference_qos(10)),
                                      (ifc.POINT, PointStamped, qos.reference_qos(1000))):
            self.got[topic] = []
            self.node.create_subscription(mtype, topic, self.got[topic].append, profile)


class FailedAttempt(UserWarning):
    """A failed attempt of a retried test (conftest.py lists them in the summary)."""


def retried(times=3):
    """
    Run a process-timing scenario up to ``times`` times in fresh directories.

    For end-to-end tests that kill and restart processes on a shared host.
    Every failed attempt is reported, also when a later one passes: as a
    ``FailedAttempt`` warning, which conftest.py lists at the end of the run,
    so a regression that fails half the time shows. An attempt after the first
    gets a fresh ``ros_domain`` if the test takes one.
    """
    def deco(fn):
        @functools.wraps(fn)
        def wrapper(tmp_path, **fixtures):
            errors = []
            for i in range(times):
                base = tmp_path / f'attempt{i}'
                base.mkdir()
                fresh = i > 0 and 'ros_domain' in fixtures
                if fresh:
                    fixtures['ros_domain'] = DOMAINS.take()
                try:
                    return fn(base, **fixtures)
                except (AssertionError, TimeoutError) as exc:
                    errors.append(f'attempt {i + 1} of {times}: {type(exc).__name__}: {exc}')
                    warnings.warn(FailedAttempt(errors[-1]), stacklevel=1)
                finally:
                    if fresh:
                        DOMAINS.release(fixtures['ros_domain'])
            raise AssertionError('every attempt failed:\n' + '\n'.join(errors))
        return wrapper
    return deco


class OutputLines:
    """The lines a process writes to its (text) stdout, collected by a thread as they come."""

    def __init__(self, proc):
        import threading
        self.lines = []
        self._thread = threading.Thread(target=self._read, args=(proc.stdout,), daemon=True)
        self._thread.start()

    def _read(self, stream):
        for line in stream:
            self.lines.append(line)

    def seen(self, text) -> bool:
        """Whether a line holding ``text`` came."""
        return any(text in line for line in self.lines)

    def text(self, timeout=20.0) -> str:
        """Return everything, once the process closed its output (or ``timeout`` s)."""
        self._thread.join(timeout)
        return ''.join(self.lines)
