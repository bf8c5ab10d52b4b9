"""The nodes' executor: lean and standard paths, and a NodeLoop under rclpy's own executor."""
from __future__ import annotations

import time

import pytest

rclpy = pytest.importorskip('rclpy')

from rcl_interfaces.srv import GetParameters  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rfnn_control.ros import executor as X  # noqa: E402
from ros_support import spin_until  # noqa: E402
from std_msgs.msg import Float64MultiArray  # noqa: E402


class Echo:
    """A node with a hot subscription, a periodic job, a deadline and hooks."""

    def __init__(self, name):
        self.node = rclpy.create_node(name)
        self.got, self.batches, self.ticks, self.wakes = [], [], 0, 0
        self.taking_seen = []
        sub = self.node.create_subscription(Float64MultiArray, '/executor_test', self._on_msg, 10)
        self.node.loop = X.NodeLoop(self.node, housekeeping_period=0.02)
        self.node.loop.add_subscription(sub, with_info=True)
        self.node.loop.every(0.01, self._tick)
        self.node.loop.on_taken = lambda: self.batches.append(len(self.got))
        self.node.loop.on_wake = self._wake
        self.pub = self.node.create_publisher(Float64MultiArray, '/executor_test', 10)
        self.node.declare_parameter('answer', 42)

    def _on_msg(self, msg, info):
        self.taking_seen.append(self.node.loop.taking)
        assert 'received_timestamp' in info
        self.got.append(msg.data[0])
        if msg.data[0] == 99.0:
            self.node.loop.stop(3)

    def _tick(self):
        self.ticks += 1

    def _wake(self):
        if self.node.loop.deadline is not None and time.monotonic() >= self.node.loop.deadline:
            self.wakes += 1
            self.node.loop.deadline = None


def exercise(ex, echo, name):
    """Messages, periodic job, deadline and a parameter service call, spun by ``ex``."""
    ex.add_node(echo.node)
    client_node = rclpy.create_node(name + '_client')
    ex.add_node(client_node)
    spin_until(ex, lambda: echo.pub.get_subscription_count() >= 1)
    for v in (1.0, 2.0, 3.0):
        echo.pub.publish(Float64MultiArray(data=[v]))
    spin_until(ex, lambda: len(echo.got) == 3)
    assert echo.got == [1.0, 2.0, 3.0]
    ticks = echo.ticks
    spin_until(ex, lambda: echo.ticks >= ticks + 3)
    echo.node.loop.deadline = time.monotonic() + 0.02
    spin_until(ex, lambda: echo.wakes == 1)
    # the services of the node (parameters here, lifecycle in the plant) still answer
    cli = client_node.create_client(GetParameters, f'/{echo.node.get_name()}/get_parameters')
    spin_until(ex, cli.service_is_ready)
    future = cli.call_async(GetParameters.Request(names=['answer']))
    spin_until(ex, future.done)
    assert future.result().values[0].integer_value == 42
    return client_node


@pytest.mark.parametrize('lean', [True, False])
def test_realtime_executor_runs_a_node_loop(ros, lean):
    if lean and not X.LEAN_AVAILABLE:
        pytest.skip(f'rclpy {X.rclpy_version()} is not one the lean path was checked with')
    ex = X.RealtimeExecutor(lean=lean)
    assert ex.lean == lean
    echo = Echo(f'echo_{int(lean)}')
    client = exercise(ex, echo, f'echo_{int(lean)}')
    if lean:
        # all of a wake-up's messages in one batch, with taking set, on_taken once after it
        assert echo.batches == [3] and all(echo.taking_seen)
    # stop(code) ends spin() with that exit code
    echo.pub.publish(Float64MultiArray(data=[99.0]))
    assert ex.spin() == 3 and not echo.node.loop.running
    ex.shutdown()
    client.destroy_node()
    echo.node.destroy_node()


def test_node_loop_under_rclpys_single_threaded_executor(ros):
    """Periodic jobs and the deadline become steady-clock timers; taking stays False."""
    ex = SingleThreadedExecutor()
    echo = Echo('echo_std')
    client = exercise(ex, echo, 'echo_std')
    assert not any(echo.taking_seen) and echo.batches == []
    ex.shutdown()
    client.destroy_node()
    echo.node.destroy_node()


def test_lean_path_only_for_checked_rclpy_versions(monkeypatch):
    monkeypatch.setattr(X, 'rclpy_version', lambda: '99.0.0')
    assert X._private_wait_set() is None
    monkeypatch.setattr(X, 'rclpy_version', lambda: '7.1.5')
    assert X._private_wait_set() is not None


def _lean_executor():
    if not X.LEAN_AVAILABLE:
        pytest.skip(f'rclpy {X.rclpy_version()} is not one the lean path was checked with')
    return X.RealtimeExecutor(lean=True)


def test_deferred_jobs_wait_for_the_deadlines_work(ros, monkeypatch):
    """A job due just before a defer_jobs loop's deadline runs after that deadline's on_wake."""
    monkeypatch.setattr(X, 'JOB_MAX_LATE', 10.0)       # only the order is under test
    ex = _lean_executor()
    node = rclpy.create_node('deferred_jobs')
    loop = node.loop = X.NodeLoop(node, defer_jobs=True)
    calls = []
    loop.every(0.05, lambda: calls.append('job'))

    def wake():
        if loop.deadline is not None and time.monotonic() >= loop.deadline:
            calls.append('wake')
            loop.deadline = time.monotonic() + 1.0     # the next period's deadline
    loop.on_wake = wake
    ex.add_node(node)
    for _ in range(3):
        calls.clear()
        job = loop.periodic[0]
        ex._next_housekeeping = job[1] + 1.0           # only the job and the deadline
        loop.deadline = job[1] + X.DEADLINE_GUARD / 2  # due inside the job's guard window
        spin_until(ex, lambda: 'job' in calls)
        assert calls == ['wake', 'job']
    ex.shutdown()
    node.destroy_node()
