"""
Each foreign-plant case of issue 22's table, and the ROS conventions, in one process.

The controller (and where needed the trajectory and plant nodes) run on one
executor with a test node that plays the foreign arm's side of the wire. Each
case ends in what a user sees: a clear error naming the parameter, the safe
command and the inactive state, or commands. The full loop against a
ros2_control-like arm in its own process is test/test_ros2_control.py; the
rules themselves, on injected clocks, test/test_controller_logic.py. Waits
poll what the nodes did, never a wall-clock window.
"""
from __future__ import annotations

import math
import subprocess
import sys
import time
from types import SimpleNamespace

import numpy as np
import pytest

rclpy = pytest.importorskip('rclpy')

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus  # noqa: E402,I100
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.lifecycle import TransitionCallbackReturn  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from rclpy.qos import QoSProfile, ReliabilityPolicy  # noqa: E402
from rfnn_control import interfaces as ifc  # noqa: E402
from rfnn_control.core import params as P  # noqa: E402
from rfnn_control.core.simulation import simulate  # noqa: E402
from rfnn_control.core.trajectories import make_reference  # noqa: E402
from rfnn_control.ros import qos  # noqa: E402
from rfnn_control.ros.controller_node import ControllerNode  # noqa: E402
from rfnn_control.ros.plant_node import PlantNode  # noqa: E402
from rfnn_control.ros.trajectory_node import TrajectoryNode  # noqa: E402
from ros_support import capture  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from std_msgs.msg import Float64MultiArray  # noqa: E402
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint  # noqa: E402

REF = make_reference(P.load_config()['trajectory_node'])
Q0 = REF.sample(0.0).q
# one thread runs the controller and the test's side: states every 2 ms, wide tolerances
# (timeouts of 5 s: a 2-core host under load starved this thread for > 0.5 s, and the tests
# that are about a timeout set their own 0.1 s)
CLOCK = {'time_base': 'clock', 'state_timeout': 5.0, 'reference_timeout': 5.0,
         'period_tolerance': 0.0, 'state_qos': 'best_effort', 'stamp_tolerance': 2.0}


@pytest.fixture(scope='module')
def ros():
    rclpy.init()
    yield
    rclpy.try_shutdown()


def controller(**params):
    """Return a configured, active controller with ``params`` (else config/paper.yaml's)."""
    node = ControllerNode(parameter_overrides=[Parameter(k, value=v) for k, v in params.items()])
    log = capture(node)
    assert node.trigger_configure() == TransitionCallbackReturn.SUCCESS, node.transition_error
    assert node.trigger_activate() == TransitionCallbackReturn.SUCCESS
    return node, log


class Arm:
    """The test's side of the wire: states out, commands in, a chunk of reference."""

    def __init__(self, best_effort=False, names=('joint1', 'joint2')):
        self.node = rclpy.create_node('foreign_side')
        rel = ReliabilityPolicy.BEST_EFFORT if best_effort else ReliabilityPolicy.RELIABLE
        self.pub = self.node.create_publisher(JointState, ifc.JOINT_STATES,
                                              QoSProfile(depth=1000, reliability=rel))
        self.pub_ref = self.node.create_publisher(JointTrajectory, ifc.TRAJECTORY,
                                                  qos.reference_qos(10))
        self.cmds = []
        self.node.create_subscription(Float64MultiArray, ifc.COMMANDS,
                                      lambda m: self.cmds.append(tuple(m.data)), qos.STATE_QOS)
        self.diags = []
        self.node.create_subscription(DiagnosticArray, ifc.ROS_DIAGNOSTICS,
                                      self.diags.append, qos.DIAG_QOS)
        self.names = list(names)

    def state(self, q=Q0, stamp_ns=None, names=None, qd=(0.0, 0.0)):
        names = list(names or self.names)
        m = JointState(name=names)
        where = {n: i for i, n in enumerate(names)}
        pos, vel = [0.04] * len(names), [0.0] * len(names)
        for j, n in enumerate(('joint1', 'joint2')):
            if n in where:
                pos[where[n]], vel[where[n]] = q[j], qd[j]
        if len(names) == 2 and 'joint1' not in where:        # other names: in order
            pos, vel = list(q), list(qd)
        m.position, m.velocity = pos, vel
        ns = time.time_ns() if stamp_ns is None else stamp_ns
        m.header.stamp.sec, m.header.stamp.nanosec = divmod(ns, 1_000_000_000)
        self.pub.publish(m)

    def reference(self, n=2000, names=('joint1', 'joint2'), k0=0):
        tr = JointTrajectory(joint_names=list(names))
        ifc.set_stamp(tr.header.stamp, k0, 1_000_000)
        for i in range(n):
            s = REF.sample((k0 + i) * 1e-3)
            p = JointTrajectoryPoint(positions=s.q, velocities=s.qd, accelerations=s.qdd)
            p.time_from_start.sec, p.time_from_start.nanosec = divmod(i * 1_000_000, 10**9)
            tr.points.append(p)
        self.pub_ref.publish(tr)


def setup(arm=None, reference=2000, **params):
    """Return (controller, its log, the arm's side, an executor), wired, the reference sent."""
    ctrl, log = controller(**params)
    arm = arm or Arm()
    ex = executor(ctrl, arm.node)
    wired(ex, arm, ctrl)
    if reference:
        arm.reference(reference)
    return ctrl, log, arm, ex


def spin_until(ex, cond, timeout=30.0, what='condition'):
    end = time.monotonic() + timeout
    while not cond():
        if time.monotonic() > end:
            raise TimeoutError(what)
        ex.spin_once(timeout_sec=0.005)


def wired(ex, arm, ctrl):
    spin_until(ex, lambda: arm.pub.get_subscription_count() >= 1
               and ctrl.sub_ref.get_publisher_count() >= 1
               and ctrl.pub_cmd.get_subscription_count() >= 1, what='the graph')


def executor(*nodes):
    ex = SingleThreadedExecutor()
    for n in nodes:
        ex.add_node(n)
    return ex


def close(ex, *nodes):
    for n in nodes:
        ex.remove_node(n)
        n.destroy_node()


def drive(ex, arm, until, period=2e-3, timeout=30.0, **state):
    """Send a state every ``period`` s (the executor spinning between) until ``until()``."""
    end = time.monotonic() + timeout
    nxt = time.monotonic()
    while not until():
        now = time.monotonic()
        if now > end:
            raise TimeoutError('drive')
        if now >= nxt:
            arm.state(**state)
            nxt += period
        ex.spin_once(timeout_sec=max(0.0, min(period, nxt - time.monotonic())))


# -- the table -----------------------------------------------------------------------
def test_wall_clock_stamps_with_time_base_stamps_are_named_with_the_remedy(ros):
    # (states every 10 ms: no period check, it would fault first)
    ctrl, log, arm, ex = setup(reference=300, reference_timeout=0.1, period_tolerance=0.0)
    drive(ex, arm, lambda: 'time_base: clock' in log.text('error'), period=0.01)
    err = log.text('error')
    assert 'wall-clock time' in err and 'k=0..299' in err, err
    assert not arm.cmds
    close(ex, ctrl, arm.node)


@pytest.mark.parametrize('names', [('joint1', 'joint2', 'gripper_joint'),
                                   ('gripper_joint', 'joint2', 'joint1')])
def test_extra_joints_in_any_order_are_picked_by_name(ros, names):
    ctrl, log, arm, ex = setup(Arm(names=names), **CLOCK)
    drive(ex, arm, lambda: len(arm.cmds) >= 20)
    assert all(len(c) == 2 and all(math.isfinite(x) for x in c) for c in arm.cmds)
    assert not log.text('error')
    close(ex, ctrl, arm.node)


def test_other_joint_names_need_the_joints_parameter_and_then_work(ros):
    ctrl, log, arm, ex = setup(Arm(names=('shoulder', 'elbow')), **CLOCK)
    drive(ex, arm, lambda: 'parameter joints' in log.text('error'), period=0.01)
    assert "['shoulder', 'elbow'] lack ['joint1', 'joint2']" in log.text('error')
    close(ex, ctrl)
    named, log = controller(**CLOCK, joints=['shoulder', 'elbow'],
                            command_joints=['elbow', 'shoulder'])
    ex.add_node(named)
    wired(ex, arm, named)
    arm.reference(names=('shoulder', 'elbow'))
    drive(ex, arm, lambda: len(arm.cmds) >= 20)
    # the chunk of joint1, joint2 sent before is latched: it comes too, and is refused
    assert 'ignored a state' not in log.text('error')
    close(ex, named, arm.node)


def test_the_plant_publishes_the_names_of_the_joints_parameter(ros):
    plant = PlantNode(SimpleNamespace(duration=0.002, wait_for=[], settle=0.0, progress=False),
                      parameter_overrides=[Parameter('joints', value=['shoulder', 'elbow'])])
    got = []
    probe = rclpy.create_node('names_probe')
    probe.create_subscription(JointState, ifc.JOINT_STATES, got.append, qos.STATE_QOS)
    ex = executor(plant, probe)
    assert plant.trigger_configure() == TransitionCallbackReturn.SUCCESS
    assert plant.trigger_activate() == TransitionCallbackReturn.SUCCESS
    spin_until(ex, lambda: plant.pubs[ifc.JOINT_STATES].get_subscription_count() >= 1)
    plant.start()
    spin_until(ex, lambda: got)
    assert list(got[0].name) == ['shoulder', 'elbow']
    close(ex, plant, probe)


def test_a_best_effort_publisher_is_named_or_taken_with_state_qos(ros):
    ctrl, log = controller(**{**CLOCK, 'state_qos': 'reliable'})
    arm = Arm(best_effort=True)
    ex = executor(ctrl, arm.node)
    spin_until(ex, lambda: 'state_qos: best_effort' in log.text('error'), what='the QoS event')
    assert 'RELIABILITY' in log.text('error')
    close(ex, ctrl)
    taker, log = controller(**CLOCK)                  # state_qos: best_effort
    ex.add_node(taker)
    wired(ex, arm, taker)
    arm.reference()
    drive(ex, arm, lambda: len(arm.cmds) >= 20)
    close(ex, taker, arm.node)


def _inactive(ctrl):
    return ctrl._state_machine.current_state[1] == 'inactive'


def test_a_frozen_state_gets_limited_torques_then_the_safe_command(ros):
    """The arm's sensor freezes: the torque grows to its limit (counted), then the fault."""
    ctrl, log, arm, ex = setup(reference=3000, **CLOCK, effort_limits=[60.0, 20.0],
                               max_tracking_error=0.003, safe_command=[1.5, -0.5])
    drive(ex, arm, lambda: _inactive(ctrl), q=Q0)
    spin_until(ex, lambda: arm.cmds[-1:] == [(1.5, -0.5)], what='the safe command')
    cmds = np.array(arm.cmds)
    assert np.all(np.abs(cmds[:-1, 0]) <= 60.0) and np.all(np.abs(cmds[:-1, 1]) <= 20.0)
    assert np.any(np.abs(cmds[:-1, 0]) == 60.0)             # saturated
    assert tuple(cmds[-1]) == (1.5, -0.5)                    # the safe command, last
    assert 'fault (tracking_error)' in log.text('error')
    err = DiagnosticStatus.ERROR

    def inactive_error():
        return [s for d in arm.diags for s in d.status if s.level == err
                and {kv.key: kv.value for kv in s.values}.get('lifecycle') == 'inactive']

    spin_until(ex, inactive_error, what='/diagnostics')
    status = inactive_error()[-1]
    assert 'tracking_error' in status.message
    values = {kv.key: kv.value for kv in status.values}
    assert int(values['effort_saturated'].split()[0]) > 0 and values['lifecycle'] == 'inactive'
    close(ex, ctrl, arm.node)


def test_states_at_100_hz_against_dt_1_ms_fault_with_the_period(ros):
    ctrl, log, arm, ex = setup(reference=3000, **{**CLOCK, 'period_tolerance': 0.5})
    drive(ex, arm, lambda: _inactive(ctrl), period=0.01)
    assert 'fault (period_mismatch)' in log.text('error'), log.text()
    assert 'dt = 1.000 ms' in log.text('error')
    spin_until(ex, lambda: arm.cmds[-1] == (0.0, 0.0), what='the safe command')
    assert len(arm.cmds) < 30, (len(arm.cmds), log.text())
    close(ex, ctrl, arm.node)


@pytest.mark.parametrize('ahead_ns', [4 * 10**9, 2**62])
def test_one_state_stamped_ahead_among_malformed_ones_silences_nothing(ros, ahead_ns):
    """3000 malformed states and one far ahead, then 1500 well-formed: all answered."""
    ctrl, log, arm, ex = setup(reference=1600)     # time_base stamps, the simulation's
    s = ctrl.session
    spin_until(ex, lambda: len(s.refs) >= 1600, what='the reference')
    bad = [{'names': ['joint1', 'jointX']}, {'q': (math.nan, 1.0)}, {'names': ['joint1']}]
    sent = 0
    for i in range(3000):
        arm.state(stamp_ns=i * 1_000_000, **bad[i % 3])
        sent += 1
        if i == 1500:
            arm.state(stamp_ns=ahead_ns)            # well-formed, far ahead
        if i % 100 == 99:
            spin_until(ex, lambda: s.n_bad_states >= sent, what='the malformed states')
    for k in range(1500):
        arm.state(stamp_ns=k * 1_000_000)
        if k % 50 == 49:
            spin_until(ex, lambda: len(arm.cmds) >= k + 1, what=f'the answer to k={k}')
    spin_until(ex, lambda: len(arm.cmds) >= 1500)
    assert len(arm.cmds) == 1500 and s.last_k == 1499 and s.n_jumps == 0
    close(ex, ctrl, arm.node)


def test_missing_state_and_state_out_of_range_send_the_safe_command(ros):
    ctrl, log, arm, ex = setup(reference=0, **{**CLOCK, 'state_timeout': 0.1})
    # a publisher, but no state comes
    spin_until(ex, lambda: _inactive(ctrl), what='the missing-state fault')
    assert 'fault (missing_state)' in log.text('error')
    spin_until(ex, lambda: arm.cmds == [(0.0, 0.0)], what='the safe command')
    close(ex, ctrl)
    ctrl, log = controller(**CLOCK, position_max=[1.0, 2.0])
    ex.add_node(ctrl)
    wired(ex, arm, ctrl)
    arm.reference()
    drive(ex, arm, lambda: _inactive(ctrl))             # q2 = 2.35 > 2.0
    assert 'fault (state_out_of_range)' in log.text('error')
    assert 'position_max 2' in log.text('error')
    spin_until(ex, lambda: arm.cmds and arm.cmds[-1] == (0.0, 0.0))
    close(ex, ctrl, arm.node)


def test_reference_exhausted_on_the_clock_sends_the_safe_command(ros):
    # 0.1 s of reference, no trajectory node
    ctrl, log, arm, ex = setup(reference=100, **{**CLOCK, 'reference_timeout': 0.1})
    drive(ex, arm, lambda: _inactive(ctrl))
    err = log.text('error')
    assert 'fault (reference_missing)' in err and 'the buffered reference covers' in err, err
    spin_until(ex, lambda: arm.cmds[-1] == (0.0, 0.0))
    close(ex, ctrl, arm.node)


# -- time jumps, namespaces, diagnostics ---------------------------------------------------
def _lockstep(namespace='', steps=200):
    kw = {'namespace': namespace} if namespace else {}
    plant = PlantNode(SimpleNamespace(duration=steps * 1e-3, wait_for=None, settle=0.05,
                                      progress=False), **kw)
    ctrl = ControllerNode(**kw)
    traj = TrajectoryNode(**kw)
    for n in (plant, ctrl):
        assert n.trigger_configure() == TransitionCallbackReturn.SUCCESS, n.transition_error
        assert n.trigger_activate() == TransitionCallbackReturn.SUCCESS
    return plant, ctrl, traj


def _run(ex, plant, cmds, n):
    end = time.monotonic() + 60
    while not (plant.finished and len(cmds) >= n):
        assert time.monotonic() < end, 'the lockstep run did not finish'
        ex.spin_once(timeout_sec=0.01)
        plant._check()


def test_a_second_lockstep_run_of_the_plant_equals_simulate_to_the_bit(ros):
    """The plant restarts at step 0 (cleanup, configure): the controller starts afresh."""
    plant, ctrl, traj = _lockstep(steps=150)
    log = capture(ctrl)
    cmds = []
    probe = rclpy.create_node('jump_probe')
    probe.create_subscription(Float64MultiArray, ifc.COMMANDS, lambda m: cmds.append(
        tuple(m.data)), qos.STATE_QOS)
    ex = executor(plant, ctrl, traj, probe)
    _run(ex, plant, cmds, 151)
    for tr in ('deactivate', 'cleanup', 'configure', 'activate'):
        assert getattr(plant, f'trigger_{tr}')() == TransitionCallbackReturn.SUCCESS
    _run(ex, plant, cmds, 302)
    ref = simulate('I', 'RFNN_WDFO', 0.150)
    expected = list(zip(ref['tau_d_1'], ref['tau_d_2']))
    assert cmds[:151] == expected and cmds[151:302] == expected
    assert ctrl.session.n_jumps == 1 and 'a new run' in log.text('warning')
    close(ex, plant, ctrl, traj, probe)


def test_namespaced_nodes_run_in_their_namespace_and_report_on_diagnostics(ros):
    plant, ctrl, traj = _lockstep('/arm', steps=50)
    cmds, diags = [], []
    probe = rclpy.create_node('ns_probe')
    probe.create_subscription(Float64MultiArray, '/arm/effort_controller/commands',
                              lambda m: cmds.append(m), qos.STATE_QOS)
    probe.create_subscription(DiagnosticArray, '/diagnostics', diags.append, qos.DIAG_QOS)
    ex = executor(plant, ctrl, traj, probe)
    _run(ex, plant, cmds, 51)
    assert ctrl.pub_cmd.topic_name == '/arm/effort_controller/commands'
    assert ctrl.sub_js.topic_name == '/arm/joint_states'
    assert plant.pubs[ifc.JOINT_STATES].topic_name == '/arm/joint_states'
    assert plant.pubs[ifc.CLOCK].topic_name == '/clock'          # global by convention
    assert traj.pub_traj.topic_name == '/arm/reference/joint_trajectory'
    ctrl._check()
    plant._diagnostics()
    spin_until(ex, lambda: {s.name for d in diags for s in d.status} >= {
        'plant_node: loop', 'controller_node: control'}, what='/diagnostics of both')
    close(ex, plant, ctrl, traj, probe)


@pytest.mark.parametrize('node, options', [
    ('plant_node', ['--duration', '--wait-for', '--settle', '--progress', '--autostart']),
    ('controller_node', ['--autostart', '--realtime-priority']),
    ('trajectory_node', ['--realtime-priority']),
    ('recorder_node', ['--output', '--exclude', '--compression', '--metadata-file']),
])
def test_every_executable_s_help_lists_its_own_options(node, options):
    proc = subprocess.run([sys.executable, '-m', f'rfnn_control.ros.{node}', '--help'],
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stderr
    for opt in options + ['--ros-args', '__ns']:
        assert opt in proc.stdout, (node, opt, proc.stdout)
