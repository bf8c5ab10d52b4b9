"""
Reliability (issue 6) in one process.

Reliability (issue 6), in one process: every message handler fuzzed with
hypothesis, the plant's watchdog and lockstep timeout, parameters on change,
the recorder's restart segments and failing writes.
"""
from __future__ import annotations

import errno
import math
import os
import time
from types import SimpleNamespace

from hypothesis import example, given, HealthCheck, settings
from hypothesis import strategies as st
import pytest

rclpy = pytest.importorskip('rclpy')

from builtin_interfaces.msg import Time  # noqa: E402,I100
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy  # noqa: E402
from rclpy.serialization import deserialize_message, serialize_message  # noqa: E402
from rfnn_control import interfaces as ifc  # noqa: E402
from rfnn_control.bag import reader as bagio  # noqa: E402
from rfnn_control.core import params as P  # noqa: E402
from rfnn_control.core.trajectories import make_reference  # noqa: E402
from rfnn_control.ros.runtime import StartupError  # noqa: E402
from rfnn_control.ros.serialization import cdr_size  # noqa: E402
from rfnn_control.ros.throttle import Throttle  # noqa: E402
from rfnn_control.ros.controller_node import ControllerNode  # noqa: E402,I100
from rfnn_control.ros.plant_node import PlantNode  # noqa: E402
from rfnn_control.ros.recorder_node import RecorderNode  # noqa: E402
from rfnn_control.ros.trajectory_node import TrajectoryNode  # noqa: E402
from ros_support import active, capture, destroy, FakeClock, spin_until  # noqa: E402
from rosgraph_msgs.msg import Clock  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from std_msgs.msg import Float64MultiArray  # noqa: E402
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint  # noqa: E402

FUZZ = settings(max_examples=120, deadline=None,
                suppress_health_check=[HealthCheck.function_scoped_fixture,
                                       HealthCheck.too_slow])

# floats of every kind: NaN, ±Inf, subnormal, absurd magnitudes, ordinary values
any_float = st.one_of(st.floats(allow_nan=True, allow_infinity=True),
                      st.floats(-1e5, 1e5), st.sampled_from([0.0, -0.0, 1e300, -1e300, 2e4]))
names = st.lists(st.sampled_from(['joint1', 'joint2', 'joint3', '', 'JOINT1']), max_size=4)


def plant_opts():
    return SimpleNamespace(duration=None, wait_for=[], settle=0.0, progress=False)


def plant_state_finite(plant):
    s = plant.plant.state
    return all(math.isfinite(v) for v in (s.q1, s.q2, s.v1, s.v2, s.z1, s.z2))


# -- 1. bad messages ---------------------------------------------------------------
@pytest.fixture(scope='module')
def lockstep_plant(ros):
    plant = active(PlantNode(plant_opts()))
    plant.start()
    yield plant
    plant.destroy_node()


@FUZZ
@given(data=st.lists(any_float, max_size=5))
@example(data=[10001.0, math.inf])     # over the limit and non-finite: the non-finite is named
def test_fuzz_plant_command_handler(lockstep_plant, data):
    plant = lockstep_plant
    log = capture(plant, fresh=True)
    k, n_bad = plant.k, plant.stats.bad
    lim = plant.effort_limit
    ok = len(data) == 2 and all(math.isfinite(v) and abs(v) <= lim for v in data)
    for _ in range(3):      # a burst: logged once
        plant._on_command(Float64MultiArray(data=data), {'received_timestamp': time.time_ns()})
        if ok:
            break
    assert plant_state_finite(plant) and not plant.finished
    if ok:
        assert plant.k == k + 1 and plant.stats.bad == n_bad and plant.stepper.cmd_for_k is None
    else:
        assert plant.k == k and plant.stats.bad == n_bad + 3
        errs = log.errors()
        assert len(errs) == 1, errs                       # rate-limited
        assert errs[0].startswith(ifc.COMMANDS + ': ignored a command:')
        if len(data) != 2:
            assert f'{len(data)} values, expected 2' in errs[0]
        elif not all(math.isfinite(v) for v in data):
            assert 'entry' in errs[0] and ('nan' in errs[0] or 'inf' in errs[0])
        else:
            assert 'exceeds the effort limit' in errs[0]   # rejected at the handler
        # and the plant still takes the next good command
        plant._on_command(Float64MultiArray(data=[0.5, -0.5]), {})
        assert plant.k == k + 1 and plant_state_finite(plant)


def test_plant_rejects_commands_over_effort_limit_at_the_handler(ros):
    plant = active(PlantNode(plant_opts(),
                             parameter_overrides=[Parameter('effort_limit', value=50.0)]))
    log = capture(plant)
    plant.start()
    plant._on_command(Float64MultiArray(data=[50.5, 0.0]), {})
    assert plant.k == 0 and plant.stats.bad == 1 and not plant.finished
    assert 'entry 0 = 50.5 exceeds the effort limit 50' in log.errors()[0]
    plant._on_command(Float64MultiArray(data=[50.0, -50.0]), {})
    assert plant.k == 1 and plant_state_finite(plant)
    plant.destroy_node()


@pytest.fixture(scope='module')
def controller(ros):
    ctrl = ControllerNode()
    ctrl.trigger_configure()
    ctrl.trigger_activate()
    sent = []
    # the node publishes serialized bytes (serialization.CdrTemplate)
    ctrl.pub_cmd.publish = lambda m: sent.append(
        tuple(deserialize_message(m, Float64MultiArray).data))
    ctrl.pub_sig.publish = lambda m: None
    ctrl.sent = sent
    yield ctrl
    ctrl.destroy_node()


def _reference_msg(k0, n, tamper=None):
    sample = make_reference(P.load_config()['trajectory_node']).sample
    tr = JointTrajectory(joint_names=['joint1', 'joint2'])
    ifc.set_stamp(tr.header.stamp, k0, 1_000_000)
    for i in range(n):
        s = sample((k0 + i) * 1e-3)
        p = JointTrajectoryPoint(positions=s.q, velocities=s.qd, accelerations=s.qdd)
        p.time_from_start.nanosec = i * 1_000_000
        tr.points.append(p)
    return tr


def _controller_finite(ctrl):
    return all(math.isfinite(v) for v in ctrl.ctrl.signals()) and all(
        math.isfinite(v) for t in ctrl.sent for v in t)


@FUZZ
@given(nm=names, pos=st.lists(any_float, max_size=4), vel=st.lists(any_float, max_size=4),
       dk=st.integers(-3, 3))
def test_fuzz_controller_state_handler(controller, nm, pos, vel, dk):
    ctrl = controller
    log = capture(ctrl, fresh=True)
    k = max(ctrl.session.last_k + dk, 0)
    new_stamp = k > ctrl.session.last_k
    ctrl._on_reference(_reference_msg(k, 1))
    bad, sent = ctrl.session.n_bad_states, len(ctrl.sent)
    msg = JointState(name=nm, position=pos, velocity=vel)
    ifc.set_stamp(msg.header.stamp, k, 1_000_000)
    ctrl._on_state(msg)
    assert _controller_finite(ctrl)
    # well-formed (two distinct joints, two sensible values each, a new stamp): answered
    well_formed = (sorted(nm) == ['joint1', 'joint2'] and len(pos) == len(vel) == 2
                   and all(abs(v) <= 10.0 for v in pos + vel) and new_stamp)
    assert len(ctrl.sent) == sent + 1 or not well_formed
    if len(ctrl.sent) == sent + 1:
        # accepted: exactly two distinct joints, finite, not absurd, a new stamp
        assert sorted(nm) == ['joint1', 'joint2'] and len(pos) == len(vel) == 2
        assert all(math.isfinite(v) and abs(v) < 1e6 for v in pos + vel)
    elif ctrl.session.n_bad_states == bad and k < ctrl.session.last_k:
        # behind the last answered state: it waits quietly (a time jump back is answered
        # once its reference comes again; a stray never gets one)
        assert ctrl.session.pending[-1][0] == k and not log.errors()
    elif ctrl.session.n_bad_states == bad:
        # the state it already answered, again (a plant republishing): ignored quietly
        assert k == ctrl.session.last_k and ctrl.session.n_duplicates > 0 and not log.errors()
        assert any('received again' in t for _, t in log.lines)
    else:
        assert ctrl.session.n_bad_states == bad + 1
        errs = log.errors()
        assert len(errs) == 1 and errs[0].startswith(ifc.JOINT_STATES + ': ignored')
    ctrl.session.pending.clear()
    _answers_the_next_state(ctrl)


def _answers_the_next_state(ctrl):
    """After whatever came before, a good reference and state are answered."""
    k = ctrl.session.last_k + 1
    ctrl._on_reference(_reference_msg(k, 1))
    sent = len(ctrl.sent)
    ctrl._on_state_cdr(_valid_state_bytes(k))
    assert len(ctrl.sent) == sent + 1 and ctrl.session.last_k == k and _controller_finite(ctrl)


@FUZZ
@given(nm=names, pts=st.lists(st.tuples(st.lists(any_float, max_size=3),
                                        st.lists(any_float, max_size=3),
                                        st.lists(any_float, max_size=3)), max_size=3),
       sec=st.integers(0, 2**31 - 1), nsec=st.integers(0, 999_999_999))
def test_fuzz_controller_reference_handler(controller, nm, pts, sec, nsec):
    """Garbled trajectories, references out of reach (absurd joint values)."""
    ctrl = controller
    log = capture(ctrl, fresh=True)
    n_refs, bad = len(ctrl.session.refs.points), ctrl.session.n_bad_refs
    tr = JointTrajectory(joint_names=nm)
    tr.header.stamp = Time(sec=sec, nanosec=nsec)
    for i, (q, qd, qdd) in enumerate(pts):
        p = JointTrajectoryPoint(positions=q, velocities=qd, accelerations=qdd)
        p.time_from_start.nanosec = i * 1_000_000
        tr.points.append(p)
    ctrl._on_reference(tr)
    if ctrl.session.n_bad_refs == bad + 1:
        errs = log.errors()
        assert len(errs) == 1 and errs[0].startswith(ifc.TRAJECTORY + ': ignored')
        assert len(ctrl.session.refs.points) == n_refs
    # whatever was stored, a state meeting it never lets a NaN in
    for k in list(ctrl.session.refs.points)[-2:]:
        ctrl.session.last_k = k - 1
        msg = JointState(name=['joint1', 'joint2'], position=[-0.14, 2.35], velocity=[0.0, 0.0])
        ifc.set_stamp(msg.header.stamp, k, 1_000_000)
        ctrl._on_state(msg)
    assert _controller_finite(ctrl)
    for e in log.errors():
        assert e.startswith((ifc.TRAJECTORY, ifc.JOINT_STATES)), e
    ctrl.session.refs.points.clear()
    ctrl.session.pending.clear()
    ctrl.session.last_k = -1
    _answers_the_next_state(ctrl)
    ctrl.session.last_k = -1


@settings(FUZZ, max_examples=40)      # a node per example: fewer
@given(sec=st.integers(-2**31, 2**31 - 1), nsec=st.integers(0, 2**32 - 1))
def test_fuzz_trajectory_clock_handler(ros, sec, nsec):
    """Any /clock (negative, far future): bounded work, never a flood of chunks."""
    traj = TrajectoryNode()
    capture(traj)
    published = []
    traj.pub_traj.publish = lambda m: published.append(   # CDR bytes (TrajectoryCdr)
        ifc.step_of(deserialize_message(m, JointTrajectory).header.stamp, traj.dt_ns))
    traj.pub_point.publish = lambda m: None
    traj._on_clock(Clock(clock=Time(sec=sec, nanosec=nsec)))
    k = ifc.step_of(Time(sec=sec, nanosec=nsec), traj.dt_ns)
    assert len(published) <= 3
    if k >= 0:
        assert traj.next_k > k + traj.horizon   # ahead of the clock
    # then a good clock past the published reference: chunks from the one holding it
    published.clear()
    k_good = max(k, 0) + 10 * traj.horizon
    sec_good, nsec_good = divmod(k_good * traj.dt_ns, 1_000_000_000)
    if sec_good < 2**31:
        traj._on_clock(Clock(clock=Time(sec=sec_good, nanosec=nsec_good)))
        assert published and published[0] == k_good // traj.horizon * traj.horizon
        assert traj.next_k > k_good + traj.horizon
    traj.destroy_node()


def _fake_pubs(reliable=True):
    qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE if reliable
                     else ReliabilityPolicy.BEST_EFFORT, durability=DurabilityPolicy.VOLATILE)
    return [SimpleNamespace(qos_profile=qos, topic_type_hash='')]


def _recorder(out, **kw):
    opts = SimpleNamespace(output=str(out), compression='zstd', chunk_size=4096,
                           metadata_file=None, exclude=None, batch=0.0, discovery_period=60.0,
                           **kw)
    rec = RecorderNode(opts)
    return rec


def test_fuzz_recorder_takes_garbled_cdr(ros, tmp_path):
    """
    Check that fuzz recorder takes garbled cdr.

    Raw bytes that are no valid CDR (or empty) are stored as they came;
    the analysis counts what it cannot decode instead of failing.
    """
    rec = _recorder(tmp_path / 'bag')
    rec._subscribe(ifc.JOINT_STATES, 'sensor_msgs/msg/JointState', _fake_pubs())
    cb = rec.loop._subs[-1][3]
    blobs = []

    @settings(max_examples=200, deadline=None)
    @given(st.binary(max_size=300))
    def feed(blob):
        cb(blob, {'received_timestamp': 1_000 + len(blobs)})
        blobs.append(blob)

    feed()
    good = _valid_state_bytes(7)            # and a good state after the junk
    cb(good, {'received_timestamp': 10**9})
    rec.close()
    rec.destroy_node()
    raw = bagio.open_raw(tmp_path / 'bag')
    assert raw.status == 'complete'
    # in log-time order: a blob's bytes where a stamp would be decide its place
    assert sorted(d for t, _, _, d in raw.messages if t == ifc.JOINT_STATES) == \
        sorted(blobs + [good])
    rec_ = bagio.read_bag(tmp_path / 'bag')
    assert any('could not be decoded' in n for n in rec_.notes)
    assert rec_.data['q_1'][list(rec_.k).index(7)] == -0.14     # the good one is read


def _valid_state_bytes(k, names=('joint1', 'joint2')):
    msg = JointState(name=list(names), position=[-0.14, 2.35], velocity=[0.0, 0.0],
                     effort=[0.0, 0.0])
    ifc.set_stamp(msg.header.stamp, k, 1_000_000)
    return serialize_message(msg)[:cdr_size(msg)]


@FUZZ
@given(blob=st.binary(max_size=160), cut=st.integers(1, 115))
@example(blob=b'', cut=1)
def test_fuzz_controller_takes_garbled_state_bytes(controller, blob, cut):
    """The controller takes /joint_states raw: bad bytes are named and ignored, never raised."""
    ctrl = controller
    log = capture(ctrl, fresh=True)
    k = ctrl.session.last_k + 1
    for raw in (blob, _valid_state_bytes(k)[:-cut]):
        bad, sent = ctrl.session.n_bad_states, len(ctrl.sent)
        ctrl._on_state_cdr(raw)
        assert _controller_finite(ctrl) and len(ctrl.sent) == sent
        s = ctrl.session
        assert s.n_bad_states == bad + 1 or s.pending or s.n_duplicates
        assert all(e.startswith(ifc.JOINT_STATES + ': ignored') for e in log.errors())
        ctrl.session.pending.clear()
    assert any('bytes that are not a JointState' in e for e in log.errors())
    _answers_the_next_state(ctrl)


@pytest.mark.parametrize('names', [('joint1', 'joint2'), ('joint2', 'joint1')])
def test_controller_answers_state_bytes_of_the_plant_layout_and_of_another(controller, names):
    ctrl = controller
    k = ctrl.session.last_k + 1
    ctrl._on_reference(_reference_msg(k, 1))
    sent = len(ctrl.sent)
    ctrl._on_state_cdr(_valid_state_bytes(k, names))
    assert len(ctrl.sent) == sent + 1 and ctrl.session.last_k == k and _controller_finite(ctrl)


def test_controller_reference_bytes_give_what_the_message_gives(controller):
    """A chunk gathered at fixed offsets holds the same samples as the deserialised one."""
    ctrl = controller
    k0 = ctrl.session.last_k + 1000
    msg = _reference_msg(k0, 100)
    ctrl.session.refs.points.clear()
    ctrl._on_reference(msg)
    by_message = dict(ctrl.session.refs.points)
    ctrl.session.refs.points.clear()
    ctrl._on_reference_cdr(serialize_message(msg)[:cdr_size(msg)])
    assert ctrl.session.refs.points == by_message and len(by_message) == 100
    assert all(type(v) is float for s in ctrl.session.refs.points.values()
               for v in (*s.q, *s.qd, *s.qdd))
    ctrl.session.refs.points.clear()
    msg.points[5].accelerations[1] = math.nan          # the fast path checks too
    bad = ctrl.session.n_bad_refs
    ctrl._on_reference_cdr(serialize_message(msg)[:cdr_size(msg)])
    assert ctrl.session.n_bad_refs == bad + 1 and not ctrl.session.refs.points


@FUZZ
@given(blob=st.binary(max_size=300))
def test_fuzz_controller_takes_garbled_reference_bytes(controller, blob):
    ctrl = controller
    log = capture(ctrl, fresh=True)
    bad = ctrl.session.n_bad_refs
    ctrl._on_reference_cdr(blob)
    assert ctrl.session.n_bad_refs in (bad, bad + 1)
    assert all(e.startswith(ifc.TRAJECTORY + ': ignored') for e in log.errors())
    ctrl.session.refs.points.clear()
    # then a good chunk is taken whole
    msg = _reference_msg(ctrl.session.last_k + 1, 100)
    ctrl._on_reference_cdr(serialize_message(msg)[:cdr_size(msg)])
    assert ctrl.session.n_bad_refs in (bad, bad + 1) and len(ctrl.session.refs.points) == 100
    ctrl.session.refs.points.clear()


def test_controller_answers_a_fresh_state_at_once_and_a_queued_one_after_the_drain(controller):
    """While a queue is taken, only a state sent < half a step ago is answered before the end."""
    ctrl = controller
    clock = ctrl.clock = FakeClock()   # the handler runs at the clock's now, however slow
    ctrl.loop.taking = True            # as inside RealtimeExecutor._take
    try:
        k = ctrl.session.last_k + 1
        ctrl._on_reference(_reference_msg(k, 3))
        sent = len(ctrl.sent)
        sent_ns = clock.time_ns()
        clock.advance(0.49e-3)             # taken 0.49 ms after it was sent: fresh
        ctrl._on_state_cdr(_valid_state_bytes(k), {'source_timestamp': sent_ns})
        assert len(ctrl.sent) == sent + 1 and ctrl.session.last_k == k       # at once
        # behind a stalled plant or controller: old states wait for the drain (newest only)
        clock.advance(0.02e-3)             # 0.51 ms after it was sent: not fresh
        ctrl._on_state_cdr(_valid_state_bytes(k + 1), {'source_timestamp': sent_ns})
        ctrl._on_state_cdr(_valid_state_bytes(k + 2), {'source_timestamp': clock.time_ns()})
        # fresh, but not alone
        assert len(ctrl.sent) == sent + 1 and len(ctrl.session.pending) == 2
        ctrl._on_state_cdr(_valid_state_bytes(k + 3), {})              # no source time: waits
    finally:
        ctrl.loop.taking = False
        ctrl.clock = time
    ctrl._process()                                                    # the end of the take
    # the newest state with its reference is answered; k + 3 waits for its reference
    assert len(ctrl.sent) == sent + 2 and ctrl.session.last_k == k + 2
    assert [p[0] for p in ctrl.session.pending] == [k + 3]
    ctrl.session.pending.clear()
    ctrl.session.refs.points.clear()


@FUZZ
@given(blob=st.binary(max_size=60))
@example(blob=serialize_message(Float64MultiArray(data=[1.0])))
def test_fuzz_plant_takes_garbled_command_bytes(lockstep_plant, blob):
    """The plant takes commands raw: bytes that are no valid 2-vector never step it."""
    plant = lockstep_plant
    log = capture(plant, fresh=True)
    k, n_bad = plant.k, plant.stats.bad
    plant._on_command_cdr(blob, {'received_timestamp': time.time_ns()})
    assert plant_state_finite(plant) and not plant.finished and plant.k == k
    assert plant.stats.bad == n_bad + 1
    assert log.errors()[0].startswith(ifc.COMMANDS + ': ignored a command:')
    good = Float64MultiArray(data=[0.5, -0.5])
    plant._on_command_cdr(serialize_message(good)[:cdr_size(good)], {})
    assert plant.k == k + 1 and plant_state_finite(plant)


# -- 2. commands stop arriving ------------------------------------------------------
def test_watchdog_trips_reports_and_resumes(ros):
    plant = PlantNode(plant_opts(), parameter_overrides=[
        Parameter('lockstep', value=False), Parameter('real_time_factor', value=1.0),
        Parameter('watchdog_timeout', value=0.02), Parameter('safe_command', value=[0.5, -0.5]),
        Parameter('watchdog_action', value='torque')])
    clock = plant.clock = FakeClock()      # the silence is the clock's, not the host's
    active(plant)
    log = capture(plant)
    diags = []
    plant.pub_diag.publish = diags.append
    calls = []
    real_step = plant.plant.step
    plant.plant.step = lambda *a: (calls.append(a[0]), real_step(*a))[1]

    def step():
        clock.advance(1e-3)
        plant.stepper.step(clock.monotonic())

    plant.start()
    plant._on_command(Float64MultiArray(data=[1.0, 2.0]), {'received_timestamp': clock.time_ns()})
    step()
    clock.advance(0.017)                          # 18 ms since the command: not yet
    plant._check()
    assert not plant.stepper.watchdog_tripped
    clock.advance(0.004)                          # 22 ms > watchdog_timeout
    plant._check()
    assert plant.stepper.watchdog_tripped and plant.stepper.tau == (0.5, -0.5)
    assert any('watchdog: no command for 22 ms' in t and 'safe_command [0.5, -0.5]' in t
               for _, t in log.lines)
    step()
    assert calls[-1] == (0.5, -0.5)                     # the safe command was applied
    plant._diagnostics()
    st_ = diags[-1].status[0]
    vals = {kv.key: kv.value for kv in st_.values}
    assert st_.level == DiagnosticStatus.WARN and 'watchdog tripped' in st_.message
    assert vals['watchdog'] == 'tripped'
    # commands return: the plant resumes with them
    plant._on_command(Float64MultiArray(data=[3.0, 4.0]), {'received_timestamp': clock.time_ns()})
    assert not plant.stepper.watchdog_tripped
    assert any('commands resumed' in t and '0.023 s without commands' in t for _, t in log.lines)
    step()
    step()
    assert calls[-1] == (3.0, 4.0)
    plant._diagnostics()
    assert {kv.key: kv.value for kv in diags[-1].status[0].values}['watchdog'] == 'ok'
    assert diags[-1].status[0].level == DiagnosticStatus.OK
    assert isinstance(diags[-1], DiagnosticArray)
    plant.destroy_node()


def test_lockstep_timeout_fails_naming_the_topic(ros):
    plant = PlantNode(plant_opts(), parameter_overrides=[Parameter('command_timeout', value=0.05)])
    clock = plant.clock = FakeClock()
    active(plant)
    log = capture(plant)
    plant.start()
    clock.advance(0.049)
    plant._check()
    assert plant.loop.running
    clock.advance(0.002)
    plant._check()
    assert not plant.loop.running and plant.loop.exit_code == 1
    err = log.errors()[0]
    assert ifc.COMMANDS in err and 'k=0' in err and 'command_timeout=0.05' in err
    plant.destroy_node()


def test_lockstep_republishes_the_waiting_state_to_a_restarted_controller(ros):
    """
    Check that lockstep republishes the waiting state to a restarted controller.

    A controller that joins while the plant waits gets the state it must
    answer (the old one died with it): once, after a wait, never per check.
    """
    plant = active(PlantNode(plant_opts(),
                             parameter_overrides=[Parameter('command_timeout', value=10.0)]))
    capture(plant)
    sent = []
    real = plant.pubs[ifc.JOINT_STATES].publish
    # serialized bytes (serialization.CdrTemplate)
    plant.pubs[ifc.JOINT_STATES].publish = lambda m: (
        sent.append(round(ifc.cdr_stamp_ns(m) / plant.dt_ns)), real(m))
    counts = iter([1, 1, 0, 1, 1, 1])
    plant.pubs[ifc.JOINT_STATES].get_subscription_count = lambda: next(counts)
    plant.start()
    plant._on_command(Float64MultiArray(data=[0.0, 0.0]), {})
    assert sent == [0, 1]
    plant.stepper.last_pub_mono -= 1.0                 # waiting for k=1 for a while
    for _ in range(4):
        plant._check()
    assert sent == [0, 1, 1] and plant.stats.republished == 1
    plant._on_command(Float64MultiArray(data=[0.0, 0.0]), {})
    assert sent[-1] == 2
    plant.destroy_node()


# -- 5. parameters on change, every node -------------------------------------------
@pytest.mark.parametrize('node_cls,name,bad,expect', [
    (PlantNode, 'hold_timeout', 0.0, 'hold_timeout'),       # on the open bound: the schema's check
    (PlantNode, 'safe_command', [0.0, 1e9], 'safe_command'),
])
def test_parameters_rejected_on_change_with_name_value_and_range(ros, node_cls, name, bad, expect):
    node = node_cls(plant_opts()) if node_cls is PlantNode else node_cls()
    before = node.get_parameter(name).value
    res = node.set_parameters([Parameter(name, value=bad)])[0]
    assert not res.successful and f"'{expect}'" in res.reason, res.reason
    assert 'allowed:' in res.reason                      # the range
    assert str(bad if not isinstance(bad, list) else bad[1]).replace('1000000000.0', '1e+09') \
        in res.reason or repr(bad) in res.reason or str(bad) in res.reason, res.reason
    assert node.get_parameter(name).value == before
    node.destroy_node()
    # read-only and rclpy-range refusals of every node: test/test_parameters.py


def test_every_schema_parameter_has_a_range_in_its_message():
    for node, schema in P.SCHEMAS.items():
        for name, spec in schema.items():
            if getattr(spec, 'kind', None) in ('float', 'floats', 'int'):
                with pytest.raises(P.ParameterError) as exc:
                    P.check(node, name, [math.nan] if spec.kind == 'floats' else math.nan)
                assert f"'{name}'" in str(exc.value) and 'nan' in str(exc.value).lower()
                assert 'allowed:' in str(exc.value)


# -- 3/4. recorder: restart into the same directory, failing writes, bad output dir --
def test_recorder_restarted_into_the_same_directory_writes_a_new_segment(ros, tmp_path):
    out = tmp_path / 'bag'
    for seg in range(2):
        rec = _recorder(out)
        assert rec.file_name == f'bag_{seg}.mcap'
        rec._subscribe('/x', 'std_msgs/msg/Float64MultiArray', _fake_pubs())
        cb = rec.loop._subs[-1][3]
        for i in range(3):
            cb(bagio.typestore().serialize_cdr(
                bagio.typestore().types['std_msgs/msg/Float64MultiArray'](
                    layout=bagio.typestore().types['std_msgs/msg/MultiArrayLayout'](
                        dim=[], data_offset=0), data=__import__('numpy').array([seg, i], float)),
                'std_msgs/msg/Float64MultiArray'), {'received_timestamp': (seg * 10 + i) * 10**9})
        rec.close()
        rec.destroy_node()
    assert (out / 'bag_0.mcap').stat().st_size > 0 and (out / 'bag_1.mcap').stat().st_size > 0
    raw = bagio.open_raw(out)
    xs = [d for t, _, _, d in raw.messages if t == '/x']
    assert raw.status == 'complete' and len(xs) == 6
    import yaml
    info = yaml.safe_load((out / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert info['relative_file_paths'] == ['bag_0.mcap', 'bag_1.mcap']
    counts = {e['topic_metadata']['name']: e['message_count']
              for e in info['topics_with_message_count']}
    assert counts['/x'] == 6


def test_recorder_behind_by_thousands_of_messages_still_records_every_one(ros, tmp_path):
    """
    A recorder whose Python loop falls behind keeps what its DDS reader took meanwhile.

    A lockstep plant runs as fast as the controller answers and never waits for
    the recorder, whose KEEP_LAST readers drop their oldest unread message past
    their depth (docs/reliability.md, "The recorder's transport and depth"). Here
    3000 messages are published while the recorder is not spun at all: at depth
    1000 it kept the last 1000.
    """
    from rfnn_control.ros.qos import STATE_QOS
    rec = _recorder(tmp_path / 'bag')
    rec._subscribe('/behind', 'std_msgs/msg/Float64MultiArray', _fake_pubs())
    node = rclpy.create_node('publisher_ahead')
    pub = node.create_publisher(Float64MultiArray, '/behind', STATE_QOS)
    sub = rec.topics['/behind']['sub']
    spin_until(None, lambda: pub.get_subscription_count() == 1 and sub.get_publisher_count() == 1,
               30, 'the recorder and the publisher to match')
    n = 3000
    for i in range(n):
        pub.publish(Float64MultiArray(data=[float(i)]))
        time.sleep(1e-4)          # the reader's DDS thread takes them; its Python does not
    assert pub.wait_for_all_acked(rclpy.duration.Duration(seconds=30))
    entry = rec.topics['/behind']

    def taken():      # written, or waiting for a /clock to be placed by (this run has none)
        return entry['count'] + sum(1 for _, item in rec.clock.pending if item[0] is entry)

    deadline = time.monotonic() + 60
    while taken() < n and time.monotonic() < deadline:
        rec.loop.spin_once(0.02)
    rec.close()
    rec.destroy_node()
    node.destroy_node()
    got = [bagio.typestore().deserialize_cdr(d, 'std_msgs/msg/Float64MultiArray').data[0]
           for t, _, _, d in bagio.open_raw(tmp_path / 'bag').messages if t == '/behind']
    assert got == [float(i) for i in range(n)], (len(got), got[:3])


class FailingFile:
    """A file whose writes fail as a full disk does."""

    def __init__(self, f):
        self._f = f

    def write(self, b):
        raise OSError(errno.ENOSPC, 'No space left on device')

    def __getattr__(self, name):
        return getattr(self._f, name)


def test_recorder_failing_write_is_reported_not_silent(ros, tmp_path):
    rec = _recorder(tmp_path / 'bag')
    log = capture(rec)
    rec._subscribe('/x', 'std_msgs/msg/String', _fake_pubs())
    cb = rec.loop._subs[-1][3]
    stream_attr = '_Writer__stream'
    setattr(rec.writer, stream_attr, FailingFile(getattr(rec.writer, stream_attr)))
    for i in range(200):           # > chunk size: the chunk is written and fails
        cb(b'\x00\x01\x00\x00' + b'y' * 64, {'received_timestamp': i})
        if not rec.loop.running:
            break
    rec._flush()                   # no /clock: what waited for one is written now
    assert not rec.loop.running and rec.loop.exit_code == 1
    err = log.errors()[0]
    assert 'No space left on device' in err and str(tmp_path / 'bag') in err
    assert 'messages' in err
    rec.close()
    rec.destroy_node()


def test_recorder_output_under_a_file_is_a_startup_error(ros, tmp_path):
    blocker = tmp_path / 'a_file'
    blocker.write_text('not a directory')
    with pytest.raises(StartupError) as exc:
        _recorder(blocker / 'bag')
    assert str(blocker / 'bag') in str(exc.value) and 'errno' in str(exc.value)
    assert 'Not a directory' in str(exc.value)


def test_recorder_read_only_directory_is_a_startup_error(ros, tmp_path):
    ro = tmp_path / 'ro'
    ro.mkdir()
    ro.chmod(0o500)
    try:
        if os.access(ro, os.W_OK):
            pytest.skip('running as root: permissions are not enforced')
        with pytest.raises(StartupError) as exc:
            _recorder(ro / 'bag')
        assert str(ro / 'bag') in str(exc.value) and 'Permission denied' in str(exc.value)
    finally:
        ro.chmod(0o700)


def test_find_gaps_reports_stamp_and_receive_gaps():
    from rfnn_control.bag import grid

    def js(k):
        stamp = SimpleNamespace(sec=0, nanosec=k * 10**6)
        return SimpleNamespace(header=SimpleNamespace(stamp=stamp), name=['joint1', 'joint2'],
                               position=[0.0, 0.0], velocity=[0.0, 0.0], effort=[0.0, 0.0])
    cols = grid.Columns()
    for k in [0] + list(range(1, 100)) + list(range(150, 200)) + [202, 203]:
        cols.add(bagio.JOINT_STATES, k * 10**6 + (3 * 10**9 if k >= 150 else 0), js(k))
    for k in range(10):
        cols.add(bagio.COMMANDS, k * 10**6, SimpleNamespace(data=[0.0, 0.0]))
    gaps = grid.find_gaps(cols, 1e-3)
    texts = [g[4] for g in gaps]
    assert '/joint_states: gap from t=0.099 s to t=0.150 s (50 steps missing)' in texts
    assert any('1 short gap(s)' in t and '2 steps missing' in t for t in texts)
    recv = [g for g in gaps if g[1] == 'receive']
    assert len(recv) == 1 and recv[0][0] == '/joint_states' and recv[0][3] - recv[0][2] > 3.0


@pytest.mark.parametrize('opt,value', [('chunk_size', 0), ('batch', -0.1),
                                       ('discovery_period', 0.0), ('batch', math.nan)])
def test_recorder_options_validated_at_startup(ros, tmp_path, opt, value):
    opts = dict(output=str(tmp_path / 'bag'), compression='zstd', chunk_size=4096,  # noqa: C408
                metadata_file=None, exclude=None, batch=0.0, discovery_period=1.0)
    opts[opt] = value
    with pytest.raises(StartupError) as exc:
        RecorderNode(SimpleNamespace(**opts))
    assert f"--{opt.replace('_', '-')}" in str(exc.value) and repr(value) in str(exc.value)
    assert 'out of range' in str(exc.value)
    assert not (tmp_path / 'bag').exists()      # nothing was created


def test_throttle_logs_several_severities_with_the_real_logger(ros):
    """
    Check that throttle logs several severities with the real logger.

    rclpy refuses two severities from one call site; a node that logged a
    warning through Throttle and then an error used to raise ValueError.
    """
    from rcl_interfaces.msg import Log as RosLog
    node = rclpy.create_node('throttle_levels')
    got = []
    # /rosout keeps its last messages for a late reader (transient local)
    node.create_subscription(RosLog, '/rosout', got.append, QoSProfile(
        depth=100, reliability=ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.TRANSIENT_LOCAL))
    th = Throttle(node.get_logger())
    levels = ('warning', 'error', 'info', 'error', 'warning')
    for i, level in enumerate(levels):
        th(level, f'key {i}', f'{level} message {i}')
    ex = SingleThreadedExecutor()
    ex.add_node(node)

    def mine():
        return [(m.level, m.msg) for m in got if m.name == 'throttle_levels']
    spin_until(ex, lambda: len(mine()) == len(levels), 30, '/rosout')
    level_of = {'warning': RosLog.WARN, 'error': RosLog.ERROR, 'info': RosLog.INFO}
    assert mine() == [(level_of[lv], f'{lv} message {i}') for i, lv in enumerate(levels)]
    destroy(ex, node)


def test_realtime_priority_is_applied_or_refused_with_a_message():
    """
    Check that realtime priority is applied or refused with a message.

    --realtime-priority: SCHED_FIFO for the node and the threads it starts
    (checked on a thread started afterwards), or a warning and the normal
    scheduler where the permission is missing; out-of-range values stop it.
    """
    import subprocess
    import sys
    code = ('import os, threading, sys\n'
            'from rfnn_control.ros.runtime import set_realtime_priority\n'
            "ok = set_realtime_priority(10, 'probe')\n"
            'pol = []\n'
            't = threading.Thread(target=lambda: pol.append(os.sched_getscheduler(0)))\n'
            't.start(); t.join()\n'
            'print(ok, pol[0] == os.SCHED_FIFO, os.sched_getparam(0).sched_priority)\n')
    proc = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stderr
    ok, fifo, prio = proc.stdout.split()
    if ok == 'True':
        assert fifo == 'True' and prio == '10'
    else:
        assert fifo == 'False' and 'cannot run at SCHED_FIFO priority 10' in proc.stderr
    bad = subprocess.run([sys.executable, '-c', code.replace('(10,', '(120,')],
                         capture_output=True, text=True, timeout=60)
    assert bad.returncode != 0 and 'must be 1..99' in bad.stderr


@pytest.mark.parametrize('preset, expect', [(None, 'UDPv4'), ('SHM', 'SHM')])
def test_recorder_main_puts_its_participant_on_udp_unless_the_user_chose(monkeypatch, preset,
                                                                         expect):
    """The recorder's transport (docs/reliability.md, "The recorder's transport and depth")."""
    from rfnn_control.ros import recorder_node
    seen = {}
    monkeypatch.delenv('FASTDDS_BUILTIN_TRANSPORTS', raising=False)
    if preset is not None:
        monkeypatch.setenv('FASTDDS_BUILTIN_TRANSPORTS', preset)
    monkeypatch.setattr(recorder_node, 'run_node', lambda *a: seen.setdefault(
        'transports', os.environ.get('FASTDDS_BUILTIN_TRANSPORTS')) and 0)
    with pytest.raises(SystemExit):
        recorder_node.main([])
    assert seen['transports'] == expect
