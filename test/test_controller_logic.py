"""
The controller's rclpy-free logic, on injected clocks: joints, shaping, faults, the session.

``core.joints`` (joints by name, the command order), ``core.shaping`` (the
smooth approach and the output limits: off they return their argument to the
bit), ``core.supervision`` (each fault rule, its reason naming the value and
the parameter) and ``ros.controller.session`` (both time bases: stamps
answered as the in-process loop does, a stray stamp changes nothing, a time
jump back starts a fresh controller; the clock: the reference from the first
state, stamps off the clock rejected, the clock going back restarts). No ROS
graph: the session's port is a recorder, every time an integer passed in.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from rfnn_control.core import params as P
from rfnn_control.core.control.factory import make as make_task_controller
from rfnn_control.core.joints import JointError, JointSelector
from rfnn_control.core.shaping import _blend, Approach, OutputLimiter
from rfnn_control.core.simulation import run, simulate
from rfnn_control.core.supervision import Supervisor
from rfnn_control.core.trajectories import make_reference, ReferenceSample
from rfnn_control.ros.controller.references import ReferenceBuffer
from rfnn_control.ros.controller.session import ControllerSession

MS = 1_000_000
CONFIG = P.load_config()
REF = make_reference(CONFIG['trajectory_node'])


def cfg(**kw):
    """Return controller_node's validated parameters with ``kw`` on top."""
    return P.validate('controller_node', {**CONFIG['controller_node'], **kw})


# -- joints ------------------------------------------------------------------------------
def test_joints_are_picked_by_name_from_any_state():
    sel = JointSelector(['joint1', 'joint2'])
    q, qd, eff = sel.select(['gripper_joint', 'joint2', 'joint1'], [0.04, 2.3, -0.1],
                            [0.0, 0.5, 0.25], [1.0, 2.0, 3.0])
    assert q == (-0.1, 2.3) and qd == (0.25, 0.5) and eff == (3.0, 2.0)
    # no effort (optional in JointState), or a NaN one: None
    assert sel.select(['joint1', 'joint2'], [1, 2], [3, 4])[2] is None
    assert sel.select(['joint1', 'joint2'], [1, 2], [3, 4], [math.nan, 0])[2] is None


def test_a_state_without_the_joints_is_named_with_the_parameter():
    sel = JointSelector(['joint1', 'joint2'])
    with pytest.raises(JointError, match=r"\['shoulder', 'elbow'\] lack \['joint1', 'joint2'\]"
                                         r'.*parameter joints'):
        sel.select(['shoulder', 'elbow'], [0, 0], [0, 0])
    with pytest.raises(JointError, match='3 names but 2 positions'):
        sel.select(['a', 'joint1', 'joint2'], [0, 0], [0, 0, 0])
    named = JointSelector(['shoulder', 'elbow'])
    assert named.select(['elbow', 'shoulder'], [2.0, 1.0], [0.2, 0.1])[0] == (1.0, 2.0)


def test_the_command_goes_in_the_effort_controller_s_order():
    sel = JointSelector(['joint1', 'joint2'], ['joint2', 'joint1'])
    assert sel.command((10.0, -2.0)) == (-2.0, 10.0)
    assert JointSelector(['joint1', 'joint2']).command((10.0, -2.0)) == (10.0, -2.0)
    with pytest.raises(ValueError, match='command_joints'):
        JointSelector(['joint1', 'joint2'], ['joint1', 'gripper_joint'])
    with pytest.raises(P.ParameterError, match="'command_joints'.*'joints'"):
        cfg(command_joints=['joint1', 'joint3'])
    with pytest.raises(P.ParameterError, match='a name repeats'):
        cfg(joints=['joint1', 'joint1'], command_joints=['joint1', 'joint1'])


# -- shaping -----------------------------------------------------------------------------
def test_blend_basis_matches_value_slope_and_curvature_at_both_ends():
    h = np.array(_blend(0.0))
    np.testing.assert_allclose(h, np.eye(3), atol=1e-15)
    np.testing.assert_allclose(np.array(_blend(1.0)), 0.0, atol=1e-12)
    # the derivatives are those of the values (central differences)
    for x in (0.2, 0.5, 0.9):
        for j in range(3):
            f = [_blend(x + d)[j] for d in (-1e-6, 0.0, 1e-6)]
            assert f[1][1] == pytest.approx((f[2][0] - f[0][0]) / 2e-6, abs=1e-6)
            assert f[1][2] == pytest.approx((f[2][1] - f[0][1]) / 2e-6, abs=1e-5)


def test_approach_starts_at_the_arm_and_ends_on_the_trajectory():
    T = 0.5
    ap = Approach(T)
    r0 = REF.sample(0.0)
    q, qd = (r0.q[0] + 0.3, r0.q[1] - 0.2), (0.1, -0.05)
    ap.start(0.0, q, qd, r0)
    s = ap.shape(0.0, r0)
    np.testing.assert_allclose(s.q, q, atol=1e-15)
    np.testing.assert_allclose(s.qd, qd, atol=1e-15)
    np.testing.assert_allclose(s.qdd, 0.0, atol=1e-12)      # no acceleration at the start
    # derivatives consistent along the way; exactly the trajectory (the same object) after T
    for t in (0.1, 0.25, 0.4):
        a, b = ap.shape(t - 1e-6, REF.sample(t - 1e-6)), ap.shape(t + 1e-6, REF.sample(t + 1e-6))
        m = ap.shape(t, REF.sample(t))
        np.testing.assert_allclose(m.qd, (np.array(b.q) - a.q) / 2e-6, atol=1e-5)
        np.testing.assert_allclose(m.qdd, (np.array(b.qd) - a.qd) / 2e-6, atol=1e-3)
    r = REF.sample(T)
    assert ap.shape(T, r) is r and not ap.active
    off = Approach(0.0)
    off.start(0.0, q, qd, r0)
    assert off.shape(0.0, r0) is r0


def test_output_limits_clamp_count_and_leave_the_rest_to_the_bit():
    lim = OutputLimiter([100.0, 0.0], [0.0, 1000.0])
    tau = (50.123456789, 3.0)
    assert lim.apply(tau, 1e-3) == tau                        # within: unchanged
    assert lim.apply((500.0, 3.5), 1e-3) == (100.0, 3.5)      # joint 1 clamped
    assert lim.apply((-500.0, 10.0), 1e-3) == (-100.0, 4.5)   # joint 2: 1000 Nm/s x 1 ms
    assert lim.n_effort == [2, 0] and lim.n_rate == [0, 1] and lim.saturated == 3
    off = OutputLimiter([0.0, 0.0], [0.0, 0.0])
    t = (1e9, -1e9)
    assert off.apply(t, 1e-3) is t


def test_shaping_off_leaves_the_in_process_run_bit_equal():
    """paper.yaml's shaping is off: run() through it equals the law alone, to the bit."""
    a = simulate('I', 'RFNN_WDFO', 0.3)
    plant_cfg = P.load_config()
    from rfnn_control.core.system import build
    plant, ctrl, ref = build(plant_cfg, 'I')
    for k in range(len(a.t)):
        q1, q2, v1, v2 = plant.joint_state()
        tau = ctrl.update((q1, q2), (v1, v2), ref.sample(k * 1e-3), None, plant.applied)
        assert (tau[0], tau[1]) == (a['tau_d_1'][k], a['tau_d_2'][k])
        if k < len(a.t) - 1:
            plant.step(tau)


def test_shaping_on_acts_in_process_too():
    """The approach from a start off the reference, and the limits, in simulation.run."""
    over = {'controller_node': {'approach_time': 0.5, 'effort_limits': [150.0, 30.0],
                                'effort_rate_limits': [2e4, 5e3], 'controller': 'PD'},
            'plant_node': {'q0': [-0.1403 + 0.05, 2.3549]}}
    res = run(P.load_config(overrides=over), 1.0)
    assert not res.diverged
    tau = np.stack([res['tau_d_1'], res['tau_d_2']], axis=1)
    # the first command is small (no step), the rate limit holds (signals: the law's τd,
    # the applied torque is what the limits let through, after the deadzone)
    assert abs(res['u_1'][0]) < 1.0 and abs(res['qref_1'][0] - res['q_1'][0]) < 1e-12
    assert np.all(np.abs(res['tau_1']) <= 150.0) and np.all(np.abs(res['tau_2']) <= 30.0)
    plain = run(P.load_config(overrides={'plant_node': over['plant_node'],
                                         'controller_node': {'controller': 'PD'}}), 0.05)
    assert abs(plain['tau_d_1'][0]) > 100 * abs(tau[0, 0]) + 100


# -- supervision -------------------------------------------------------------------------
def test_each_fault_names_the_value_and_the_parameter():
    sup = Supervisor(cfg(time_base='clock', position_min=[-1.0, -1.0],
                         position_max=[1.0, 3.0], velocity_limits=[2.0, 0.0],
                         max_tracking_error=0.05), MS)
    assert sup.state_fault((0.5, 2.9), (1.9, 100.0)) is None
    f = sup.state_fault((0.5, 3.2), (0.0, 0.0))
    assert f.kind == 'state_out_of_range' and 'joint 2 at q = 3.2' in f.reason
    assert 'position_max 3' in f.reason
    sup.activate(0)
    f = sup.state_fault((0.5, 0.5), (-2.5, 0.0))
    assert 'dq/dt = -2.5' in f.reason and 'velocity_limits 2' in f.reason
    sup.activate(0)
    f = sup.tracking_fault((0.0, -0.06))
    assert f.kind == 'tracking_error' and 'max_tracking_error 0.05' in f.reason
    # the first fault stays
    assert sup.state_fault((5.0, 0.0), (0.0, 0.0)).kind == 'tracking_error'


def test_missing_and_stale_states_count_on_the_injected_clock():
    sup = Supervisor(cfg(time_base='clock', state_timeout=0.1), MS)
    sup.activate(1_000 * MS)
    # no publisher matched yet: nothing is missing (discovery), the wait starts at the match
    assert sup.poll(1_500 * MS, publishers=0) is None
    assert sup.poll(1_590 * MS) is None
    f = sup.poll(1_601 * MS)
    assert f.kind == 'missing_state' and 'state_timeout 0.100 s' in f.reason
    sup.activate(0)
    sup.received(10 * MS, 10 * MS)
    assert sup.poll(110 * MS) is None
    assert sup.poll(111 * MS).kind == 'stale_state'
    stamps = Supervisor(cfg(time_base='stamps', state_timeout=0.1), MS)
    assert stamps.poll(10**12) is None           # the plant owns time: a lockstep plant waits


def test_period_mismatch_from_the_mean_of_the_stamps():
    sup = Supervisor(cfg(period_tolerance=0.5), MS)
    t = 0
    for i in range(60):                 # bursts and gaps of a loaded host average out
        t += (MS // 4) if i % 4 else 13 * MS // 4
        assert sup.received(t, t) is None
    assert sup.period_ns == MS // 4      # the median: the bursts; the mean is 1 ms
    slow = Supervisor(cfg(period_tolerance=0.5), MS)
    faults = [slow.received(i * 10 * MS, i * 10 * MS) for i in range(30)]
    first = next(i for i, f in enumerate(faults) if f is not None)
    assert first == 21 and faults[first].kind == 'period_mismatch'
    assert 'every 10.000 ms' in faults[first].reason and 'dt = 1.000 ms' in faults[first].reason


def test_stamps_off_the_clock_and_the_clock_going_back():
    sup = Supervisor(cfg(time_base='clock', stamp_tolerance=0.5), MS)
    assert sup.stamp_rejected(10**18, 10**18 + 400 * MS) is None
    why = sup.stamp_rejected(37_200 * MS, 1_797_446_450_702 * MS)
    assert 'ahead of' in why and 'use_sim_time' in why
    assert sup.observe(5_000 * MS) is None and sup.observe(5_000 * MS) is None
    assert sup.observe(1_000 * MS) == 'back'
    assert Supervisor(cfg(), MS).stamp_rejected(0, 10**18) is None   # stamps: not checked


def test_reference_waits_fault_on_the_clock_and_are_reported_once_with_stamps():
    clock = Supervisor(cfg(time_base='clock', reference_timeout=0.1, state_timeout=0.0), MS)
    assert clock.poll(150 * MS, 100 * MS, 'x') is None
    f = clock.poll(201 * MS, 100 * MS, 'the buffered reference covers k=0..299')
    assert f.kind == 'reference_missing' and 'k=0..299' in f.reason
    stamps = Supervisor(cfg(reference_timeout=1.0), MS)
    assert stamps.poll(5_000 * MS, 0, '') is None
    assert stamps.reference_overdue(1_001 * MS, 0)
    assert not stamps.reference_overdue(2_000 * MS, 0)           # once per wait


# -- the reference buffer ----------------------------------------------------------------------
def _samples(k0, n):
    return {k: ReferenceSample(*REF.sample(k * 1e-3)[:3], (math.nan, math.nan))
            for k in range(k0, k0 + n)}


def test_reference_buffer_interpolates_between_steps_and_keeps_late_points_aside():
    buf = ReferenceBuffer(MS)
    buf.add(_samples(0, 100))
    assert buf.at(5 * MS) is buf.get(5)
    mid = buf.at(5 * MS + MS // 4)
    np.testing.assert_allclose(mid.q, 0.75 * np.array(buf.get(5).q) + 0.25 * np.array(
        buf.get(6).q), rtol=0, atol=1e-15)
    assert buf.at(99 * MS + 1) is None and buf.at(100 * MS) is None
    buf.prune(50)
    assert min(buf.points) == 50 and buf.get(49) is None
    buf.add(_samples(0, 100))            # a chunk re-sent from the start: kept aside
    assert min(buf.points) == 50 and buf.behind(10) is not None
    buf.restart(0)
    assert buf.get(10) is not None and buf.floor == 0
    assert 'k=0..99' in buf.describe()


# -- the session -------------------------------------------------------------------------------
class Port:
    """The node's side, recorded."""

    def __init__(self):
        self.commands, self.signal_stamps, self.progress_t = [], [], []
        self.faults, self.lines, self.signal_values = [], [], []

    def command(self, tau):
        self.commands.append(tau)

    def signals(self, stamp, values):
        self.signal_stamps.append(stamp)
        self.signal_values.append(values)

    def progress(self, t_ns):
        self.progress_t.append(t_ns)

    def fault(self, fault):
        self.faults.append(fault)

    def log(self, level, key, text):
        self.lines.append((level, text() if callable(text) else text))


def _session(**kw):
    c = cfg(**kw)
    port = Port()
    return ControllerSession(c, lambda: make_task_controller(c), port, '/joint_states'), port


def _state(s, now, k_or_ns, q, qd=(0.0, 0.0), names=('joint1', 'joint2'), clock=False):
    ns = k_or_ns if clock else k_or_ns * MS
    return s.on_state(now, list(names), list(q), list(qd), [], *divmod(ns, 1_000_000_000))


def test_stamps_session_answers_like_the_in_process_loop():
    """Lockstep through the session equals simulation.run's law, command for command."""
    s, port = _session()
    s.on_references(_samples(0, 300))
    res = simulate('I', 'RFNN_WDFO', 0.2)
    for k in range(len(res.t)):
        q = (res['q_1'][k], res['q_2'][k])
        qd = (res['qd_1'][k], res['qd_2'][k])
        assert _state(s, k, k, q, qd)
        s.process(k)
        assert port.commands[-1] == (res['tau_d_1'][k], res['tau_d_2'][k])
    assert s.n_skipped == 0 and port.signal_stamps[-1] == (0, (len(res.t) - 1) * MS)


def test_a_stray_stamp_far_ahead_or_behind_changes_nothing():
    s, port = _session()
    s.on_references(_samples(0, 300))
    q0 = REF.sample(0.0).q
    for k in range(5):
        _state(s, 0, k, q0)
        s.process(0)
    # one state stamped 2^62 ns, one far behind, between well-formed ones: every
    # well-formed state is answered, the strays never
    _state(s, 0, 2**62 // MS, q0)
    s.process(0)
    _state(s, 0, 5, q0)
    s.process(0)
    _state(s, 0, 0, q0)
    s.process(0)
    for k in range(6, 10):
        _state(s, 0, k, q0)
        s.process(0)
    assert len(port.commands) == 10 and s.last_k == 9 and s.n_jumps == 0
    assert [st[1] for st in port.signal_stamps] == [k * MS for k in range(10)]


def test_a_time_jump_back_starts_a_fresh_controller_once_its_reference_is_here():
    s, port = _session()
    s.on_references(_samples(0, 300))
    res = simulate('I', 'RFNN_WDFO', 0.05)
    for k in range(len(res.t)):
        _state(s, 0, k, (res['q_1'][k], res['q_2'][k]), (res['qd_1'][k], res['qd_2'][k]))
        s.process(0)
    n = len(port.commands)
    _state(s, 0, 0, (res['q_1'][0], res['q_2'][0]))          # a second run: state 0
    s.process(0)
    assert len(port.commands) == n                           # its reference is gone
    s.on_references(_samples(0, 100))                        # the trajectory node re-sends
    s.process(0)
    assert len(port.commands) == n + 1 and s.n_jumps == 1
    assert port.commands[-1] == (res['tau_d_1'][0], res['tau_d_2'][0])   # a fresh controller
    assert any('a new run' in t for _, t in port.lines)


def test_wall_clock_stamps_with_time_base_stamps_are_reported_with_the_remedy():
    s, port = _session(reference_timeout=1.0)
    s.on_references(_samples(0, 300))
    wall = 1_797_446_450_702
    _state(s, 0, wall, REF.sample(0.0).q)
    s.process(0)
    s.check(500 * MS)
    assert not port.commands and not port.lines
    s.check(1_001 * MS)
    (level, text), = port.lines
    assert level == 'error' and f'k={wall}' in text and 'time_base: clock' in text
    assert 'k=0..299' in text
    assert not port.faults                              # stamps: the plant owns time


def test_a_state_past_the_buffered_reference_is_reported_with_stamps():
    """Before, the controller said nothing when the state was ahead of every point."""
    s, port = _session(reference_timeout=0.5)
    s.on_references(_samples(0, 100))
    _state(s, 0, 500, REF.sample(0.0).q)
    s.process(0)
    s.check(501 * MS)
    (level, text), = port.lines
    assert 'k=500' in text and 'past every buffered point' in text and 'k=0..99' in text


def test_clock_session_starts_the_reference_at_the_first_state_from_the_arm():
    s, port = _session(time_base='clock', approach_time=1.0, stamp_tolerance=0.5)
    s.activate(37_200 * MS)
    assert port.progress_t == [0]
    s.on_references(_samples(0, 300))
    q_arm = (REF.sample(0.0).q[0] + 0.05, REF.sample(0.0).q[1] - 0.05)
    t0 = 37_200 * MS + 123_456            # sim time of a Gazebo-like arm, off the dt grid
    for i in range(50):
        assert _state(s, t0 + i * MS, t0 + i * MS, q_arm, clock=True)
        s.process(t0 + i * MS)
    assert len(port.commands) == 50
    # no torque step: the first command is the law at zero error (the RFNN's and the
    # observer's small terms), against hundreds of Nm from the reference's own start
    assert max(abs(x) for x in port.commands[0]) < 5.0
    assert port.signal_stamps[:2] == [divmod(t0, 10**9), divmod(t0 + MS, 10**9)]
    # the signals carry each state's reference time last (a recording's time base)
    assert s.signal_names[-1] == 't_ref' and len(s.signal_names) == len(port.signal_values[0])
    assert [v[-1] for v in port.signal_values[:3]] == [0.0, 0.001, 0.002]
    plain, _ = _session()
    assert plain.signal_names == tuple(plain.ctrl.signal_names)      # stamps: unchanged
    # a stamp off the controller's clock is dropped with the reason, nothing else changes
    assert not _state(s, t0 + 50 * MS, t0 + 50 * MS + 4 * 10**9, q_arm, clock=True)
    assert s.n_rejected == 1 and 'stamp_tolerance' in port.lines[-1][1]
    assert _state(s, t0 + 51 * MS, t0 + 51 * MS, q_arm, clock=True)


def test_clock_going_back_restarts_the_reference_with_a_fresh_controller():
    s, port = _session(time_base='clock')
    s.activate(0)
    s.on_references(_samples(0, 300))
    for i in range(20):
        _state(s, i * MS, i * MS, REF.sample(i * 1e-3).q, clock=True)
        s.process(i * MS)
    first = port.commands[0]
    s.on_references(_samples(0, 100))     # the trajectory node re-sends from 0 (progress 0)
    _state(s, 0, 0, REF.sample(0.0).q, clock=True)      # a reset simulation: clock back to 0
    s.process(0)
    assert s.n_jumps == 1 and port.progress_t[-1] == 0
    assert port.commands[-1] == first


def test_after_a_restart_the_command_ramps_from_the_one_the_arm_holds():
    """A reset restarts the approach, not the rate limit: no step from the held torque."""
    s, port = _session(time_base='clock', effort_rate_limits=[2e4, 5e3],
                       effort_limits=[200.0, 50.0])
    s.activate(0)
    s.on_references(_samples(0, 300))
    q = REF.sample(0.0).q[0] - 0.02, REF.sample(0.0).q[1]   # off the reference
    for i in range(40):
        _state(s, i * MS, i * MS, q, clock=True)
        s.process(i * MS)
    held = port.commands[-1]
    assert abs(held[0]) == 200.0                         # at its limit, held by the arm
    s.on_references(_samples(0, 100))
    _state(s, 0, 0, REF.sample(0.0).q, clock=True)       # the clock back: a reset
    s.process(0)
    step = np.abs(np.subtract(port.commands[-1], held))
    assert s.n_jumps == 1 and np.all(step <= np.array([2e4, 5e3]) * 1e-3 + 1e-9), step


def test_clock_faults_reach_the_port_once():
    s, port = _session(time_base='clock', state_timeout=0.05, reference_timeout=0.05)
    s.activate(0)
    s.on_references(_samples(0, 300))
    _state(s, 0, 0, REF.sample(0.0).q, clock=True)
    s.process(0)
    s.check(40 * MS)
    assert not port.faults
    s.check(51 * MS)
    s.check(60 * MS)
    (f,), = [port.faults]
    assert f.kind == 'stale_state'
    assert not _state(s, 61 * MS, 61 * MS, REF.sample(0.0).q, clock=True)   # faulted: ignored
    s.activate(100 * MS)                                 # activate again: it answers
    assert _state(s, 100 * MS, 100 * MS, REF.sample(0.0).q, clock=True)
    # past the buffered reference: reference_missing after reference_timeout
    r, port2 = _session(time_base='clock', state_timeout=0.0, reference_timeout=0.05)
    r.activate(0)
    r.on_references(_samples(0, 10))
    _state(r, 0, 0, REF.sample(0.0).q, clock=True)
    r.process(0)
    _state(r, 20 * MS, 20 * MS, REF.sample(0.0).q, clock=True)
    r.process(20 * MS)
    r.check(71 * MS)
    assert port2.faults[0].kind == 'reference_missing' and 'k=0..9' in port2.faults[0].reason


# -- forward jumps of the clock (core.supervision, module docstring) ----------------------------
def test_a_forward_jump_is_told_from_time_passing_by_the_steady_clock():
    sup = Supervisor(cfg(time_base='clock', state_timeout=0.5), MS)
    sup.activate(0)
    assert sup.observe(0, 0) is None
    sup.received(0, 0)
    # the clock ran on with the steady clock: time passed, the arm is stale
    assert sup.observe(600 * MS, 600 * MS) is None
    assert sup.poll(600 * MS).kind == 'stale_state'
    sup.activate(0)
    sup.observe(0, 0)
    sup.received(0, 0)
    # 10 s on the ROS clock in 1 ms of the steady clock: a jump, not a stale arm
    assert sup.observe(10_000 * MS, 1 * MS) == 'forward' and sup.jump_ns == 9_999 * MS
    assert sup.poll(10_000 * MS) is None
    assert sup.followed(10_000 * MS) and sup.jump_ns is None
    # a coarse sim clock (50 ms steps, state_timeout 20 ms): the arm's stamps went on
    coarse = Supervisor(cfg(time_base='clock', state_timeout=0.02), MS)
    coarse.activate(0)
    coarse.observe(0, 0)
    coarse.received(0, 49 * MS)
    assert coarse.observe(50 * MS, 50_000) == 'forward'
    assert not coarse.followed(50 * MS)
    assert coarse.poll(50 * MS) is None
    # without a steady clock a forward jump is not told from time passing (as before)
    plain = Supervisor(cfg(time_base='clock', state_timeout=0.5), MS)
    plain.activate(0)
    plain.received(0, 0)
    assert plain.observe(10_000 * MS) is None and plain.poll(10_000 * MS).kind == 'stale_state'


def _clock_session(**kw):
    steady = [0]
    c = cfg(time_base='clock', state_timeout=0.5, stamp_tolerance=0.5, **kw)
    port = Port()
    s = ControllerSession(c, lambda: make_task_controller(c), port, '/joint_states',
                          steady=lambda: steady[0])
    s.activate(0)
    s.on_references(_samples(0, 3000))
    return s, port, steady


def _run_states(s, steady, ros0, stamp0, n, q=None, steady0=None):
    """Send n states 1 ms apart from ROS time ros0 (stamps from stamp0), answer each."""
    for i in range(n):
        steady[0] = (steady0 if steady0 is not None else ros0) + i * MS
        now = ros0 + i * MS
        _state(s, now, stamp0 + i * MS, q or REF.sample(0.0).q, clock=True)
        s.process(now)
        s.check(now)


def test_a_forward_jump_the_arm_makes_too_restarts_the_reference_like_a_jump_back():
    """A simulator reset to a later time, a bag played from later on: no fault, a new run."""
    s, port, steady = _clock_session()
    _run_states(s, steady, 0, 0, 20)
    first = port.commands[0]
    # the clock jumps 10 s ahead in 1 ms of real time; the poll sees it before any state
    steady[0] += MS
    s.check(10_000 * MS)
    assert not port.faults and any('jumped forward by 9.980 s' in t for _, t in port.lines)
    assert s.values()['last_time_jump'].endswith('(pending)')
    # the arm's states come stamped after the jump: the reference restarts from the arm
    _state(s, 10_000 * MS, 10_000 * MS, REF.sample(0.0).q, clock=True)
    assert s.n_jumps == 1 and port.progress_t[-1] == 0
    s.on_references(_samples(0, 100))     # the trajectory node re-sends from 0 (progress 0)
    s.process(10_000 * MS)
    _run_states(s, steady, 10_001 * MS, 10_001 * MS, 4, steady0=steady[0])
    assert s.n_jumps == 1 and not port.faults
    assert port.commands[-5] == first                    # a fresh controller at t = 0
    assert "and the arm's stamps with it" in s.values()['last_time_jump']
    assert port.signal_stamps[-5] == divmod(10_000 * MS, 10**9)


def test_a_forward_jump_the_arm_does_not_make_is_a_stale_state_naming_the_jump():
    s, port, steady = _clock_session()
    _run_states(s, steady, 0, 0, 20)
    steady[0] += MS
    s.check(10_000 * MS)
    # states of the old clock still come: off the clock, rejected; none follows the jump
    for i in range(1, 700):
        steady[0] += MS
        now = 10_000 * MS + i * MS
        _state(s, now, 20 * MS + i * MS, REF.sample(0.0).q, clock=True)
        s.check(now)
    (f,) = port.faults
    assert f.kind == 'stale_state' and 'jumped forward by 9.980 s' in f.reason
    assert 'did not jump with it' in f.reason and s.n_jumps == 0
    # stale counted without the jump: 0.5 s after it, not at once
    assert s.n_rejected > 400


def test_a_paused_simulation_neither_faults_nor_restarts_and_a_stalled_arm_faults():
    """Paused: the sim clock stops with the states. Stalled: the clock runs on without them."""
    s, port, steady = _clock_session()
    _run_states(s, steady, 0, 0, 20)
    n = len(port.commands)
    for i in range(1, 50):                  # paused 5 s: the steady clock runs, the ROS not
        steady[0] += 100 * MS
        s.check(19 * MS)
    _run_states(s, steady, 20 * MS, 20 * MS, 10, steady0=steady[0])   # resumed
    assert not port.faults and s.n_jumps == 0 and len(port.commands) == n + 10
    assert s.last_t == 29 * MS                          # the reference time went on
    for i in range(1, 7):                   # stalled: both clocks run on, no state
        steady[0] += 100 * MS
        s.check(29 * MS + i * 100 * MS)
    (f,) = port.faults
    assert f.kind == 'stale_state' and 'jumped' not in f.reason


def test_a_sim_clock_at_0_starts_with_a_state_stamped_near_0_not_with_another_clock():
    """The project's plant starts at t = 0 and waits for its first command: clock 0 is time."""
    s, _ = _session(time_base='clock', stamp_tolerance=0.5)

    class T:

        def __init__(self, ns):
            self.sec, self.nanosec = divmod(ns, 10**9)

    assert s.clock_started(0, T(0)) and s.clock_started(0, T(400 * MS))
    assert not s.clock_started(0, T(37_200 * MS))       # a Gazebo-like arm: wait for /clock
    assert not s.clock_started(0, None) and s.clock_started(1, None)
