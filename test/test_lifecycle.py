"""
The managed controller, driven from a foreign client through its lifecycle services.

The controller runs as its own process (``python -m
rfnn_control.ros.controller_node``, as ``ros2 run`` starts it); this test's
node calls ``/controller_node/get_state`` and ``/controller_node/change_state``
and plays plant and trajectory node: unconfigured -> configure -> activate (it
answers a state) -> deactivate (it stops publishing) -> cleanup -> shutdown.
A parameter the node cannot run with fails configure with the reason, which
the client reads on /rosout. The task check runs in-process.
"""
from __future__ import annotations

import contextlib
import math
import os
import subprocess
import sys
import threading
import time

import pytest

rclpy = pytest.importorskip('rclpy')

from rcl_interfaces.msg import Log  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.lifecycle import Node as LifecycleNode  # noqa: E402
from rclpy.lifecycle import TransitionCallbackReturn  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy  # noqa: E402
from rfnn_control import interfaces as ifc  # noqa: E402
from rfnn_control.core import params as P  # noqa: E402
from rfnn_control.core.trajectories import make_reference  # noqa: E402
from rfnn_control.ros import qos  # noqa: E402
from rfnn_control.ros.controller_node import ControllerNode  # noqa: E402
from rfnn_control.ros.lifecycle_client import LifecycleClient  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from std_msgs.msg import Float64MultiArray  # noqa: E402
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint  # noqa: E402

ROSOUT_QOS = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE,
                        durability=DurabilityPolicy.TRANSIENT_LOCAL)


def _domain():
    # conftest's domain (110..209) + 10: Fast DDS maps domain ids above 232 to no port
    return int(os.environ.get('ROS_DOMAIN_ID', '110')) + 10


@pytest.fixture()
def client_node():
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=_domain())
    node = rclpy.create_node('lifecycle_test_client', context=ctx)
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(node)
    yield node, ex
    node.destroy_node()
    rclpy.try_shutdown(context=ctx)


def _start_controller(*ros_args):
    env = dict(os.environ, ROS_DOMAIN_ID=str(_domain()))
    return subprocess.Popen([sys.executable, '-m', 'rfnn_control.ros.controller_node',
                             '--ros-args', *ros_args], env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True, start_new_session=True)


def _stop(proc):
    if proc.poll() is None:
        proc.send_signal(2)
        try:
            proc.wait(20)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(10)


def _spin_until(ex, cond, timeout=60.0, what='condition'):
    end = time.monotonic() + timeout
    while not cond():
        if time.monotonic() > end:
            raise TimeoutError(what)
        ex.spin_once(timeout_sec=0.02)


def _reference(n):
    sample = make_reference(P.load_config()['trajectory_node']).sample
    tr = JointTrajectory(joint_names=list(ifc.JOINT_NAMES))
    for i in range(n):
        s = sample(i * 1e-3)
        p = JointTrajectoryPoint(positions=s.q, velocities=s.qd, accelerations=s.qdd)
        p.time_from_start.nanosec = i * 1_000_000
        tr.points.append(p)
    return tr


def _state(k):
    m = JointState(name=list(ifc.JOINT_NAMES), position=[-0.14, 2.35], velocity=[0.0, 0.0])
    ifc.set_stamp(m.header.stamp, k, 1_000_000)
    return m


def test_controller_transitions_from_a_foreign_client(client_node):
    node, ex = client_node
    lc = LifecycleClient(node)
    cmds = []
    node.create_subscription(Float64MultiArray, ifc.COMMANDS, cmds.append, qos.STATE_QOS)
    pub_js = node.create_publisher(JointState, ifc.JOINT_STATES, qos.STATE_QOS)
    pub_ref = node.create_publisher(JointTrajectory, ifc.TRAJECTORY, qos.reference_qos(10))
    pub_ref.publish(_reference(10))
    proc = _start_controller()
    try:
        lc.wait_for('controller_node', 60)
        assert lc.get_state('controller_node') == 'unconfigured'   # no --autostart
        time.sleep(0.5)
        assert pub_js.get_subscription_count() == 0
        assert lc.change_state('controller_node', 'configure', 60)
        assert lc.get_state('controller_node') == 'inactive'
        assert pub_js.get_subscription_count() == 0    # inactive: not a consumer of states
        assert lc.change_state('controller_node', 'activate')
        assert lc.get_state('controller_node') == 'active'
        _spin_until(ex, lambda: pub_js.get_subscription_count() == 1
                    and node.count_publishers(ifc.COMMANDS) == 1, what='the graph')
        time.sleep(0.3)      # matched both ways (a reliable volatile reader joins late otherwise)
        pub_js.publish(_state(0))
        _spin_until(ex, lambda: len(cmds) == 1, what='a command for state 0')
        assert len(cmds[0].data) == 2 and all(math.isfinite(v) for v in cmds[0].data)
        assert lc.change_state('controller_node', 'deactivate')
        assert lc.get_state('controller_node') == 'inactive'
        pub_js.publish(_state(1))                      # nobody answers it
        end = time.monotonic() + 1.0
        while time.monotonic() < end:
            ex.spin_once(timeout_sec=0.05)
        assert len(cmds) == 1
        assert lc.change_state('controller_node', 'cleanup')
        assert lc.get_state('controller_node') == 'unconfigured'
        # not a transition from unconfigured: refused without a call (rclpy's node would die)
        assert not lc.change_state('controller_node', 'deactivate')
        assert proc.poll() is None
        assert lc.change_state('controller_node', 'shutdown')
        # finalized: the process ends (a lifecycle node has nothing left to do)
        end = time.monotonic() + 30
        while proc.poll() is None and time.monotonic() < end:
            ex.spin_once(timeout_sec=0.05)
        assert proc.returncode == 0
    finally:
        _stop(proc)
    out = proc.stdout.read()
    assert 'active: answering states' in out and 'no more commands (1 sent)' in out, out


def test_configure_fails_with_the_reason_for_a_parameter_it_cannot_run(client_node):
    node, ex = client_node
    lc = LifecycleClient(node)
    logs = []
    node.create_subscription(Log, '/rosout', logs.append, ROSOUT_QOS)
    proc = _start_controller('-p', 'friction_adaptation:=oracle')
    try:
        lc.wait_for('controller_node', 60)
        assert not lc.change_state('controller_node', 'configure', 60)
        assert lc.get_state('controller_node') == 'unconfigured'
        _spin_until(ex, lambda: any('configure failed' in m.msg for m in logs), 20, '/rosout')
        err = next(m for m in logs if 'configure failed' in m.msg)
        assert err.name == 'controller_node' and err.level == Log.ERROR
        assert "friction_adaptation 'oracle'" in err.msg and "use 'y2'" in err.msg
    finally:
        _stop(proc)


def test_autostart_with_a_parameter_it_cannot_run_exits_2_naming_it():
    env = dict(os.environ, ROS_DOMAIN_ID=str(_domain() + 1))
    proc = subprocess.run([sys.executable, '-m', 'rfnn_control.ros.controller_node',
                           '--autostart', '--ros-args', '-p', 'friction_adaptation:=oracle'],
                          env=env, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2
    assert "controller_node: --autostart: configure failed: friction_adaptation 'oracle'" \
        in proc.stderr, proc.stderr[-2000:]


@pytest.fixture()
def ros():
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=_domain() + 2)
    yield ctx
    rclpy.try_shutdown(context=ctx)


def _active(ctrl):
    assert ctrl.trigger_configure() == TransitionCallbackReturn.SUCCESS, ctrl.transition_error
    assert ctrl.trigger_activate() == TransitionCallbackReturn.SUCCESS
    sent = []
    ctrl.pub_cmd.publish = sent.append
    ctrl.pub_sig.publish = lambda m: None
    ctrl.throttle.logger = _Log()
    return sent


class _Log:
    """Stands in for the controller's logger: keeps the errors."""

    def __init__(self):
        self.errors = []

    def error(self, text):
        self.errors.append(text)

    def info(self, text):
        pass

    warning = info


def test_free_controller_on_a_constrained_plant_is_told_and_stops(ros):
    plant = rclpy.create_node('fake_constrained_plant', context=ros)
    plant.create_publisher(JointState, ifc.FREE_COORDINATE, qos.STATE_QOS)
    ctrl = ControllerNode(context=ros)
    sent = _active(ctrl)
    end = time.monotonic() + 10
    while not ctrl.get_publishers_info_by_topic(ifc.FREE_COORDINATE):
        assert time.monotonic() < end
        time.sleep(0.01)
    ctrl._on_reference(_reference(3))
    ctrl._on_state(_state(0))
    assert sent == [] and ctrl.task_mismatch is not None
    msg = ctrl.throttle.logger.errors[0]
    assert "task 'free'" in msg and 'constrained task' in msg and ifc.FREE_COORDINATE in msg
    ctrl.destroy_node()
    plant.destroy_node()


def test_constrained_controller_on_a_free_plant_is_told(ros):
    raw = P.load_yaml(P.default_config_dir() / 'constrained.yaml')
    over = [Parameter(k, value=v)
            for k, v in raw['controller_node']['ros__parameters'].items()
            if k in P.SCHEMAS['controller_node']]
    ctrl = ControllerNode(context=ros, parameter_overrides=over)
    _active(ctrl)
    ctrl._on_state(_state(0))                  # no free coordinate: maybe not discovered yet
    assert ctrl.task_mismatch is None
    ctrl._first_state_mono -= 2.0              # ... still none after the grace period
    ctrl._check()
    msg = ctrl.throttle.logger.errors[0]
    assert "task 'constrained'" in msg and 'free task' in msg and 'no publisher' in msg
    ctrl.destroy_node()


class _SlowManaged(LifecycleNode):
    """A managed node whose configure takes longer than the client waits for a reply."""

    def __init__(self, name, ok, **kw):
        super().__init__(name, **kw)
        self.ok, self.configured = ok, 0

    def on_configure(self, state):
        self.configured += 1
        time.sleep(1.0)
        return TransitionCallbackReturn.SUCCESS if self.ok else TransitionCallbackReturn.FAILURE


@contextlib.contextmanager
def _served(context, name, ok=True, after=0.0):
    """Run a _SlowManaged node in a thread of its own, created ``after`` s from now."""
    made, stop = [], threading.Event()

    def serve():
        time.sleep(after)
        server = _SlowManaged(name, ok, context=context)
        ex = SingleThreadedExecutor(context=context)
        ex.add_node(server)
        made.append((server, ex))
        while not stop.is_set():
            ex.spin_once(0.05)

    thread = threading.Thread(target=serve)
    thread.start()
    try:
        yield made
    finally:
        stop.set()
        thread.join(10)
        for server, ex in made:
            ex.remove_node(server)
            server.destroy_node()


@pytest.mark.parametrize('ok', [True, False])
def test_a_reply_that_does_not_come_is_asked_about_not_waited_for(client_node, ok):
    """
    The client asks get_state when change_state's reply is late or lost, never resends.

    A Fast DDS server drops the reply to a client whose reply reader it has not
    discovered yet (ros2/ros2#1253) though it made the transition; here the reply
    is merely later than ``answer_wait``, which the client cannot tell apart.
    """
    node, _ = client_node
    name = f'slow_managed_{int(ok)}'
    with _served(node.context, name, ok) as made:
        client = LifecycleClient(node, answer_wait=0.3)
        client.wait_for(name, 20)
        t0 = time.monotonic()
        assert client.change_state(name, 'configure', 20) is ok
        assert client.lost_replies == 1 and 0.9 < time.monotonic() - t0 < 15
        assert client.get_state(name) == ('inactive' if ok else 'unconfigured')
        assert made[0][0].configured == 1            # asked about, never sent twice


def test_a_service_that_appears_late_is_waited_for_the_whole_timeout(client_node):
    """answer_wait bounds the wait for a reply only: a restarted node's services come later."""
    node, _ = client_node
    with _served(node.context, 'late_managed', after=1.0):
        client = LifecycleClient(node, answer_wait=0.3)
        assert client.get_state('late_managed', 20) == 'unconfigured'
        assert client.lost_replies == 0
