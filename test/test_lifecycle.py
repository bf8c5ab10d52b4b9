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
from rfnn_control.ros.controller_node import ControllerNode, TASK_GRACE  # noqa: E402
from rfnn_control.ros.lifecycle_client import LifecycleClient  # noqa: E402
from ros_support import FakeClock, spin_until  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from std_msgs.msg import Float64MultiArray  # noqa: E402
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint  # noqa: E402

ROSOUT_QOS = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE,
                        durability=DurabilityPolicy.TRANSIENT_LOCAL)


@pytest.fixture()
def client_node(ros_domain):
    """Yield a client node in a context (and a domain) of the test's own, and its executor."""
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=ros_domain)
    node = rclpy.create_node('lifecycle_test_client', context=ctx)
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(node)
    yield node, ex
    node.destroy_node()
    rclpy.try_shutdown(context=ctx)


def _start_controller(domain, *ros_args):
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain))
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


def _graph_entry(node, ex, name, shown):
    """Wait until ``name``'s graph entry shows a publisher on ``shown``; return its readers."""
    def entry():
        try:
            return {t for t, _ in node.get_publisher_names_and_types_by_node(name, '/')}
        except rclpy.node.NodeNameNonExistentError:
            return set()
    spin_until(ex, lambda: shown in entry(), 60, f'{name} showing {shown}')
    return {t for t, _ in node.get_subscriber_names_and_types_by_node(name, '/')}


def _publish_until(ex, pub, msg, done, what):
    """Publish ``msg`` until ``done()``: a reliable volatile reader may match a writer late."""
    def sent():
        if done():
            return True
        pub.publish(msg)
        return False
    spin_until(ex, sent, 60, what)


def test_controller_transitions_from_a_foreign_client(client_node, ros_domain):
    node, ex = client_node
    lc = LifecycleClient(node)
    cmds = []
    node.create_subscription(Float64MultiArray, ifc.COMMANDS, cmds.append, qos.STATE_QOS)
    pub_js = node.create_publisher(JointState, ifc.JOINT_STATES, qos.STATE_QOS)
    pub_ref = node.create_publisher(JointTrajectory, ifc.TRAJECTORY, qos.reference_qos(10))
    pub_ref.publish(_reference(10))
    proc = _start_controller(ros_domain)
    try:
        lc.wait_for('controller_node', 60)
        assert lc.get_state('controller_node') == 'unconfigured'   # no --autostart
        assert lc.change_state('controller_node', 'configure', 60)
        assert lc.get_state('controller_node') == 'inactive'
        # not a consumer of states before activate: the node's graph entry that shows
        # the publisher configure made last holds every entity made before it
        assert ifc.JOINT_STATES not in _graph_entry(node, ex, 'controller_node', ifc.SIGNALS)
        assert lc.change_state('controller_node', 'activate')
        assert lc.get_state('controller_node') == 'active'
        spin_until(ex, lambda: pub_js.get_subscription_count() == 1
                   and node.count_publishers(ifc.COMMANDS) == 1, what='the graph')
        # the same state again until answered: the controller ignores a repeat
        _publish_until(ex, pub_js, _state(0), lambda: cmds, 'a command for state 0')
        assert len(cmds[0].data) == 2 and all(math.isfinite(v) for v in cmds[0].data)
        assert lc.change_state('controller_node', 'deactivate')
        assert lc.get_state('controller_node') == 'inactive'
        # inactive again: it left /joint_states, so state 1 reaches no one
        spin_until(ex, lambda: pub_js.get_subscription_count() == 0, 60, 'the unsubscription')
        pub_js.publish(_state(1))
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


def test_configure_fails_with_the_reason_for_a_parameter_it_cannot_run(client_node, ros_domain):
    node, ex = client_node
    lc = LifecycleClient(node)
    logs = []
    node.create_subscription(Log, '/rosout', logs.append, ROSOUT_QOS)
    proc = _start_controller(ros_domain, '-p', 'friction_adaptation:=oracle')
    try:
        lc.wait_for('controller_node', 60)
        assert not lc.change_state('controller_node', 'configure', 60)
        assert lc.get_state('controller_node') == 'unconfigured'
        spin_until(ex, lambda: any('configure failed' in m.msg for m in logs), 20, '/rosout')
        err = next(m for m in logs if 'configure failed' in m.msg)
        assert err.name == 'controller_node' and err.level == Log.ERROR
        assert "friction_adaptation 'oracle'" in err.msg and "use 'y2'" in err.msg
    finally:
        _stop(proc)


def test_autostart_with_a_parameter_it_cannot_run_exits_2_naming_it(ros_domain):
    env = dict(os.environ, ROS_DOMAIN_ID=str(ros_domain))
    proc = subprocess.run([sys.executable, '-m', 'rfnn_control.ros.controller_node',
                           '--autostart', '--ros-args', '-p', 'friction_adaptation:=oracle'],
                          env=env, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2
    assert "controller_node: --autostart: configure failed: friction_adaptation 'oracle'" \
        in proc.stderr, proc.stderr[-2000:]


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
    spin_until(None, lambda: ctrl.get_publishers_info_by_topic(ifc.FREE_COORDINATE), 30,
               'the free coordinate publisher')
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
    clock = ctrl.clock = FakeClock()
    _active(ctrl)
    ctrl._on_state(_state(0))                  # no free coordinate: maybe not discovered yet
    clock.advance(0.99 * TASK_GRACE)
    ctrl._check()
    assert ctrl.task_mismatch is None
    clock.advance(0.02 * TASK_GRACE)           # ... still none after the grace period
    ctrl._check()
    msg = ctrl.throttle.logger.errors[0]
    assert "task 'constrained'" in msg and 'free task' in msg and 'no publisher' in msg
    ctrl.destroy_node()


class _SlowManaged(LifecycleNode):
    """A managed node whose configure ends only once ``release()`` holds."""

    def __init__(self, name, ok, release, **kw):
        super().__init__(name, **kw)
        self.ok, self.release = ok, release
        self.configured = self.finished = 0

    def on_configure(self, state):
        self.configured += 1
        spin_until(None, self.release, 60, 'the release of configure')
        self.finished += 1
        return TransitionCallbackReturn.SUCCESS if self.ok else TransitionCallbackReturn.FAILURE


@contextlib.contextmanager
def _served(context, name, ok=True, appear=lambda: True, release=lambda: True):
    """Run a _SlowManaged node in a thread of its own, created once ``appear()``."""
    made, stop = [], threading.Event()

    def serve():
        spin_until(None, lambda: appear() or stop.is_set(), 60, f'the cue to create {name}')
        server = _SlowManaged(name, ok, release, context=context)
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
    clients = []
    # configure ends only once the client gave up waiting for its reply
    with _served(node.context, name, ok,
                 release=lambda: clients and clients[0].lost_replies > 0) as made:
        client = LifecycleClient(node, answer_wait=0.3)
        clients.append(client)
        client.wait_for(name, 20)
        assert client.change_state(name, 'configure', 60) is ok
        server = made[0][0]
        # the answer is the state after the transition, not one asked for meanwhile
        assert client.lost_replies == 1 and server.finished == 1
        assert client.get_state(name) == ('inactive' if ok else 'unconfigured')
        assert server.configured == 1            # asked about, never sent twice


def test_a_service_that_appears_late_is_waited_for_the_whole_timeout(client_node):
    """answer_wait bounds the wait for a reply only: a restarted node's services come later."""
    node, _ = client_node
    asked = []          # the node appears 3 answer_waits after the client began to ask
    with _served(node.context, 'late_managed',
                 appear=lambda: asked and time.monotonic() > asked[0] + 0.9):
        client = LifecycleClient(node, answer_wait=0.3)
        asked.append(time.monotonic())
        assert client.get_state('late_managed', 20) == 'unconfigured'
        assert client.lost_replies == 0
