"""
The nodes in one process on one executor.

The nodes in one process on one executor: closed loop, message contents,
bit-exactness against the in-process simulator, bad inputs, parameters.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

rclpy = pytest.importorskip('rclpy')

from rclpy.executors import SingleThreadedExecutor  # noqa: E402,I100
from rclpy.parameter import Parameter  # noqa: E402
from rfnn_control import interfaces as ifc  # noqa: E402
from rfnn_control.core import params as P  # noqa: E402
from rfnn_control.core.control.backstepping import SIGNAL_NAMES  # noqa: E402
from rfnn_control.core.control.factory import make as make_controller  # noqa: E402
from rfnn_control.core.simulation import simulate  # noqa: E402
from rfnn_control.core.trajectories import make_reference  # noqa: E402
from rfnn_control.ros import qos  # noqa: E402
from rfnn_control.ros.controller_node import ControllerNode  # noqa: E402
from rfnn_control.ros.plant_node import PlantNode  # noqa: E402
from rfnn_control.ros.trajectory_node import TrajectoryNode  # noqa: E402
from ros_support import active, destroy, FakeClock, plant_opts, Probe, spin_until  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from std_msgs.msg import Float64MultiArray  # noqa: E402
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint  # noqa: E402

STEPS = 300


def test_lockstep_closed_loop_matches_simulate(ros):
    probe = Probe()
    plant = active(PlantNode(plant_opts(STEPS * 1e-3, [f'{ifc.JOINT_STATES}=2'])))
    ctrl = active(ControllerNode())
    traj = TrajectoryNode()
    ex = SingleThreadedExecutor()
    for n in (probe.node, plant, ctrl, traj):
        ex.add_node(n)
    got = probe.got
    spin_until(ex, lambda: plant.finished and len(got[ifc.JOINT_STATES]) == STEPS + 1
               and len(got[ifc.SIGNALS]) == STEPS + 1, plants=[plant])
    destroy(ex, probe.node, plant, ctrl, traj)

    # one state, one clock, one true-signal message and one command per step
    js = got[ifc.JOINT_STATES]
    assert [ifc.step_of(m.header.stamp, 1_000_000) for m in js] == list(range(STEPS + 1))
    assert [ifc.stamp_ns(m.clock) for m in got[ifc.CLOCK]] == \
        [k * 1_000_000 for k in range(STEPS + 1)]
    assert len(got[ifc.COMMANDS]) == STEPS + 1 and len(got[ifc.TRUE_SIGNALS]) == STEPS + 1
    assert all(list(m.name) == ['joint1', 'joint2'] for m in js)
    assert list(js[0].effort) == [0.0, 0.0]
    true_names = list(got[ifc.TRUE_SIGNALS][0].name)
    assert true_names == list(ifc.TRUE_SIGNAL_NAMES)
    assert true_names[:6] == ['z_1', 'z_2', 'Tf_1', 'Tf_2', 'TL_1', 'TL_2']

    # bit for bit the in-process simulator
    ref = simulate('I', 'RFNN_WDFO', STEPS * 1e-3)
    q = np.array([list(m.position) for m in js])
    qd = np.array([list(m.velocity) for m in js])
    assert np.array_equal(q[:, 0], ref['q_1']) and np.array_equal(q[:, 1], ref['q_2'])
    assert np.array_equal(qd[:, 0], ref['qd_1']) and np.array_equal(qd[:, 1], ref['qd_2'])
    # effort at k = the torque over the step ending at t_k (SimResult's tau at k-1)
    eff = np.array([list(m.effort) for m in js])
    assert np.array_equal(eff[1:, 0], ref['tau_1'][:-1])
    cmd = np.array([list(m.data) for m in got[ifc.COMMANDS]])
    assert np.array_equal(cmd[:, 0], ref['tau_d_1']) and np.array_equal(cmd[:, 1], ref['tau_d_2'])

    # the controller's signals, stamped with the state they answer
    sig = got[ifc.SIGNALS]
    assert all(list(m.name) == list(SIGNAL_NAMES) for m in sig)
    assert [ifc.step_of(m.header.stamp, 1_000_000) for m in sig] == list(range(STEPS + 1))
    i = SIGNAL_NAMES.index('y1_1')
    assert np.array_equal(np.array([m.position[i] for m in sig]), ref['y1_1'])

    # the closed loop tracks
    e1 = ref['qref_1'] - q[:, 0]
    assert np.sqrt(np.mean(e1 ** 2)) < 1e-3 and np.all(np.isfinite(q))

    # the reference carries reference.sample(k dt) exactly, chunked, with its points
    sample = make_reference(P.load_config()['trajectory_node']).sample
    chunks = got[ifc.TRAJECTORY]
    assert chunks and all(len(c.points) == 100 for c in chunks)
    k0 = ifc.step_of(chunks[1].header.stamp, 1_000_000)
    assert k0 == 100
    for i, p in enumerate(chunks[1].points[:5]):
        s = sample((k0 + i) * 1e-3)
        assert tuple(p.positions) == s.q and tuple(p.velocities) == s.qd
        assert tuple(p.accelerations) == s.qdd
        assert p.time_from_start.nanosec == i * 1_000_000
    pts = {ifc.step_of(m.header.stamp, 1_000_000): m for m in got[ifc.POINT]}
    p150 = pts[150]      # the paper's (x_d, y_d) is (x_d, 0, y_d) in base_link
    assert p150.header.frame_id == ifc.BASE_FRAME
    assert ifc.plane_xy(p150.point.x, p150.point.y, p150.point.z) == sample(0.150).xy
    # ahead of the plant, but bounded: at most 3 chunks past the last step
    assert traj.next_k <= STEPS + 3 * 100


def test_bad_commands_are_ignored(ros):
    plant = active(PlantNode(plant_opts(None, [])))
    tester = rclpy.create_node('bad_commander')
    pub = tester.create_publisher(Float64MultiArray, ifc.COMMANDS, qos.STATE_QOS)
    ex = SingleThreadedExecutor()
    for n in (plant, tester):
        ex.add_node(n)
    spin_until(ex, lambda: plant.started, plants=[plant])
    for data in ([1.0], [1.0, 2.0, 3.0], [math.nan, 0.0], [0.0, math.inf], [-math.inf, 1.0],
                 [2e9, 0.0]):
        pub.publish(Float64MultiArray(data=data))
    spin_until(ex, lambda: plant.stats.bad == 6)
    assert plant.k == 0 and plant.stepper.cmd_for_k is None    # nothing was integrated
    pub.publish(Float64MultiArray(data=[1.0, -1.0]))
    spin_until(ex, lambda: plant.k == 1)
    s = plant.plant.state
    assert all(math.isfinite(v) for v in (s.q1, s.q2, s.v1, s.v2, s.z1, s.z2))
    destroy(ex, plant, tester)


def _state(k, names, pos, vel):
    m = JointState(name=names, position=pos, velocity=vel)
    ifc.set_stamp(m.header.stamp, k, 1_000_000)
    return m


def test_bad_states_are_ignored_and_permutations_reordered(ros):
    ctrl = active(ControllerNode())
    tester = rclpy.create_node('bad_states')
    pub_js = tester.create_publisher(JointState, ifc.JOINT_STATES, qos.STATE_QOS)
    pub_ref = tester.create_publisher(JointTrajectory, ifc.TRAJECTORY, qos.reference_qos(10))
    cmds = []
    tester.create_subscription(Float64MultiArray, ifc.COMMANDS, cmds.append, qos.STATE_QOS)
    ex = SingleThreadedExecutor()
    for n in (ctrl, tester):
        ex.add_node(n)
    spin_until(ex, lambda: pub_js.get_subscription_count() >= 1
               and pub_ref.get_subscription_count() >= 1
               and ctrl.pub_cmd.get_subscription_count() >= 1)
    sample = make_reference(P.load_config()['trajectory_node']).sample
    tr = JointTrajectory(joint_names=['joint1', 'joint2'])
    for i in range(3):
        s = sample(i * 1e-3)
        p = JointTrajectoryPoint(positions=s.q, velocities=s.qd, accelerations=s.qdd)
        p.time_from_start.nanosec = i * 1_000_000
        tr.points.append(p)
    pub_ref.publish(tr)
    bad = [_state(0, ['joint1', 'joint3'], [0.1, 2.3], [0.0, 0.0]),
           _state(0, ['joint1', 'joint2'], [math.nan, 2.3], [0.0, 0.0]),
           _state(0, ['joint1', 'joint2'], [0.1], [0.0]),
           _state(0, ['joint1', 'joint2'], [0.1, 2.3], [math.inf, 0.0])]
    for m in bad:
        pub_js.publish(m)
    spin_until(ex, lambda: ctrl.session.n_bad_states == 4)
    assert ctrl.n_commands == 0
    # names permuted: reordered by name; the command equals the core's
    pub_js.publish(_state(0, ['joint2', 'joint1'], [2.3549, -0.1403], [0.5, 0.25]))
    spin_until(ex, lambda: len(cmds) == 1)
    core = make_controller(P.load_config()['controller_node'])
    expected = core.update((-0.1403, 2.3549), (0.25, 0.5), sample(0.0))
    assert tuple(cmds[0].data) == tuple(expected)
    # an old stamp is not integrated into the controller's learning: it waits as a
    # possible time jump back (answered only if its reference comes again; a stray never
    # gets one) and the next state drops it; the same stamp again (a waiting lockstep
    # plant re-sends it) is ignored quietly
    pub_js.publish(_state(1, ['joint1', 'joint2'], [-0.1403, 2.3549], [0.25, 0.5]))
    spin_until(ex, lambda: len(cmds) == 2)
    pub_js.publish(_state(0, ['joint1', 'joint2'], [0.1, 2.3], [0.0, 0.0]))
    spin_until(ex, lambda: len(ctrl.session.pending) == 1)
    pub_js.publish(_state(1, ['joint1', 'joint2'], [0.1, 2.3], [0.0, 0.0]))
    spin_until(ex, lambda: ctrl.session.n_duplicates == 1)
    pub_js.publish(_state(2, ['joint1', 'joint2'], [-0.1403, 2.3549], [0.25, 0.5]))
    spin_until(ex, lambda: len(cmds) == 3)
    assert ctrl.session.n_bad_states == 4 and not ctrl.session.pending
    assert ctrl.session.n_jumps == 0 and ctrl.session.last_k == 2
    destroy(ex, ctrl, tester)


def test_parameters_validated_at_startup_and_on_change(ros):
    with pytest.raises(P.ParameterError, match='case'):
        PlantNode(plant_opts(None, []), parameter_overrides=[Parameter('case', value='IV')])
    with pytest.raises(P.ParameterError, match='Lambda1'):
        ControllerNode(parameter_overrides=[Parameter('Lambda1', value=[500.0])])
    # -p style overrides of another type are coerced (ints for floats)
    traj = TrajectoryNode(parameter_overrides=[Parameter('circle_radius', value=0.02),
                                               Parameter('horizon', value=50)])
    assert traj.cfg['circle_radius'] == 0.02 and traj.horizon == 50
    traj.destroy_node()
    plant = active(PlantNode(plant_opts(None, []),
                             parameter_overrides=[Parameter('real_time_factor', value=1)]))
    assert plant.timing.rtf == 1.0
    res = plant.set_parameters([Parameter('real_time_factor', value=-1.0)])[0]
    assert not res.successful and 'real_time_factor' in res.reason
    res = plant.set_parameters([Parameter('watchdog_timeout', value=0.1)])[0]
    assert res.successful and plant.timing.watchdog_timeout == 0.1
    res = plant.set_parameters([Parameter('m1', value=4.0)])[0]
    assert not res.successful and 'read-only' in res.reason     # start-up only (schema)
    plant.destroy_node()


def test_free_running_applies_commands_from_their_arrival_substep(ros):
    """
    Check that free running applies commands from their arrival substep.

    The command in force on a substep is the freshest that arrived before the
    substep began; the plant's step gets (new, previous, switch).
    """
    plant = PlantNode(plant_opts(None, []), parameter_overrides=[
        Parameter('lockstep', value=False), Parameter('real_time_factor', value=1.0),
        Parameter('watchdog_action', value='torque')])
    clock = plant.clock = FakeClock()           # each step exactly when due: no host stalls
    active(plant)
    st = plant.stepper
    calls = []
    real_step = plant.plant.step
    plant.plant.step = lambda *a: (calls.append(a), real_step(*a))[1]

    def step():
        clock.advance(plant.timing.period)
        st.step(clock.monotonic())

    plant.start()
    assert st.priming                       # state 0 held until its command
    plant._on_command(Float64MultiArray(data=[1.0, 2.0]), {'received_timestamp': 0})
    assert not st.priming and st.tau == (1.0, 2.0)
    h = plant.timing.period / plant.plant.substeps * 1e9       # 0.5 ms
    # no new command: the one in force applies over the whole step
    step()
    assert calls[-1] == ((1.0, 2.0),)
    # a command 0.3 ms into the step acts from substep 1 on
    t0 = st.step_wall_ns
    st.arrivals = [(t0 + int(0.6 * h), (3.0, 4.0))]
    step()
    assert calls[-1] == ((3.0, 4.0), (1.0, 2.0), 1)
    # one that arrives after the last substep began acts from the next step
    t0 = st.step_wall_ns
    st.arrivals = [(t0 + int(1.5 * h), (5.0, 6.0))]
    step()
    assert calls[-1] == ((3.0, 4.0),)
    step()
    assert calls[-1] == ((5.0, 6.0),)
    # the watchdog: silence longer than watchdog_timeout -> safe_command
    plant._check()
    assert not st.watchdog_tripped
    clock.advance(1.01 * plant.timing.watchdog_timeout)
    plant._check()
    assert st.watchdog_tripped and st.tau == plant.timing.safe_command
    step()
    assert calls[-1] == (tuple(plant.timing.safe_command),)
    plant._on_command(Float64MultiArray(data=[7.0, 8.0]), {'received_timestamp': 0})
    assert not st.watchdog_tripped
    plant.destroy_node()


def test_controller_behind_a_free_running_plant_answers_the_newest_state(ros):
    ctrl = active(ControllerNode())
    sample = make_reference(P.load_config()['trajectory_node']).sample
    for k in range(3):
        ctrl._on_state(_state(k, ['joint1', 'joint2'], [-0.14, 2.35], [0.0, 0.0]))
    assert ctrl.n_commands == 0 and len(ctrl.session.pending) == 3     # no reference yet
    tr = JointTrajectory(joint_names=['joint1', 'joint2'])
    for i in range(5):
        s = sample(i * 1e-3)
        p = JointTrajectoryPoint(positions=s.q, velocities=s.qd, accelerations=s.qdd)
        p.time_from_start.nanosec = i * 1_000_000
        tr.points.append(p)
    ctrl._on_reference(tr)
    assert ctrl.n_commands == 1 and ctrl.session.n_skipped == 2 and ctrl.session.last_k == 2
    ctrl._on_state(_state(3, ['joint1', 'joint2'], [-0.14, 2.35], [0.0, 0.0]))
    assert ctrl.n_commands == 2 and ctrl.session.n_skipped == 2      # one at a time: none skipped
    ctrl.destroy_node()
