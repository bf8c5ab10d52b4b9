"""
The plant (core/plant.py) against the model it integrates: (1) with friction, deadzone, loads.

Its acceleration is M(q)⁻¹(τ − C(q, q̇) − G(q) − T_f − T_L) built from core/dynamics'
M, C, G (the arm's equations, independently coded) with τ the deadzone (12)-(14) of the
command; its integrator is classical RK4 (the error of a run falls 2⁴ = 16-fold when the
substep halves); the drive clips at its torque limits and counts the steps it clipped;
the case's scales, impulses, mass changes and sinusoidal loads act as config/cases.yaml
says; a bad command is refused naming its fault before the state changes.
"""
import math

import numpy as np
import pytest

from rfnn_control.core.conditions import ActuatorLag
from rfnn_control.core.dynamics import coriolis, gravity, mass_matrix
from rfnn_control.core.friction import zdot_and_torque
from rfnn_control.core.params import load_config
from rfnn_control.core.plant import (apply_case, ArmPlant, check_commands, command_fault,
                                     drive_limits, PlantState, saturate, saturate_commands)

BASE = load_config()['plant_node']


def plant_of(case=None, **params):
    """Return an ArmPlant of config/paper.yaml's plant with ``params`` replaced."""
    return ArmPlant(dict(BASE, **params), case)


def dead(tau, dp, dm):
    """Return the torque through the deadzone of (12)-(14) (restated)."""
    return tau - dp if tau > dp else tau + dm if tau < -dm else 0.0


# -- (1): the acceleration of one very short step --------------------------------------
STATES = [(-0.1403, 2.3549, 0.3, -0.2, 1e-4, -2e-4),
          (0.7, -1.1, -1.5, 2.0, -3e-3, 1e-3),
          (2.0, 0.4, 0.05, 0.9, 0.0, 5e-4)]


@pytest.mark.parametrize('x', STATES)
def test_a_short_step_accelerates_the_arm_by_equation_1(x):
    # joint i its own widths, masses, lengths; a load step on joint 1 from this step on
    # (an impulse event) and a sinusoid on each joint (Case III_ii's kind)
    h, k = 1e-7, 40000
    case = {'loads': [{'joint': 2, 'amplitude': 7.0, 'omega': 300.0},
                      {'joint': 1, 'amplitude': 5.0, 'omega': 200.0}],
            'events': [{'type': 'impulse', 't': k * h, 'joint': 1, 'torque': 4.0,
                        'duration': 10 * h}]}
    plant = plant_of(case, dt=h, substeps=1, m1=3.1, m2=0.9, L1=0.9, L2=0.7, g=9.7,
                     deadzone_plus=[6.0, 1.5], deadzone_minus=[5.0, 2.5])
    plant.state = PlantState(k, *x)
    cmd = (40.0, -30.0)
    tf = plant.friction_torque()
    plant.step(cmd)
    arm = plant.arm
    tau = (dead(cmd[0], 6.0, 5.0), dead(cmd[1], 1.5, 2.5))
    assert plant.applied == tau
    m11, m12, m22 = mass_matrix(arm, x[1])
    c, g = coriolis(arm, x[1], x[2], x[3]), gravity(arm, x[0], x[1])
    tl = (4.0 + 5.0 * math.sin(200.0 * k * h), 7.0 * math.sin(300.0 * k * h))
    b = [tau[i] - c[i] - g[i] - tf[i] - tl[i] for i in range(2)]
    det = m11 * m22 - m12 * m12
    acc = ((m22 * b[0] - m12 * b[1]) / det, (m11 * b[1] - m12 * b[0]) / det)
    s = plant.state
    assert s.k == k + 1
    # q(t + h) = q + q̇ h + q̈ h² / 2 to O(h³)
    assert ((s.q1 - x[0]) / h, (s.q2 - x[1]) / h) == pytest.approx(
        (x[2] + 0.5 * h * acc[0], x[3] + 0.5 * h * acc[1]), rel=1e-7)
    assert ((s.v1 - x[2]) / h, (s.v2 - x[3]) / h) == pytest.approx(acc, rel=1e-4)
    zdot = [zdot_and_torque(plant.friction[i], x[4 + i], x[2 + i])[0] for i in range(2)]
    assert ((s.z1 - x[4]) / h, (s.z2 - x[5]) / h) == pytest.approx(zdot, rel=1e-3)
    assert plant.load_torque()[0] == pytest.approx(4.0 + 5.0 * math.sin(200.0 * (k + 1) * h))


def _final_state(substeps, T=0.2, dt=0.01):
    """Integrate a frictionless swinging arm for T s under sinusoidal loads; return x(T)."""
    case = {'loads': [{'joint': 1, 'amplitude': 40.0, 'omega': 30.0},
                      {'joint': 2, 'amplitude': 15.0, 'omega': 50.0}]}
    plant = plant_of(case, friction_model='none', dt=dt, substeps=substeps, qdot0=[3.0, -4.0],
                     deadzone_plus=[0.0, 0.0], deadzone_minus=[0.0, 0.0])
    for _ in range(int(round(T / dt))):
        plant.step((5.0, -2.0))
    s = plant.state
    return np.array([s.q1, s.q2, s.v1, s.v2])


def test_the_integrator_is_fourth_order():
    """Halving the substep divides the error by 2⁴ (classical RK4, loads varying in time)."""
    exact = _final_state(64)
    errors = [np.abs(_final_state(n) - exact).max() for n in (1, 2, 4)]
    ratios = [errors[0] / errors[1], errors[1] / errors[2]]
    assert errors[2] > 1e-12                    # still above round-off
    assert all(16.0 / 1.2 < r < 16.0 * 1.2 for r in ratios), (errors, ratios)


@pytest.mark.parametrize('sign', [1.0, -1.0])
def test_the_late_command_acts_over_its_substeps_and_the_applied_torque_is_their_mean(sign):
    """Switch at substep 3 of 4: the old command over 3/4 of the step, the new one after."""
    dp, dm = [6.0, 1.5], [5.0, 2.5]
    p = {'deadzone_plus': dp, 'deadzone_minus': dm, 'substeps': 4}
    cmd, prev = (-10.0 * sign, 20.0 * sign), (30.0 * sign, -8.0 * sign)
    late = plant_of(**p)
    late.step(cmd, prev, switch_substep=3)
    old = (dead(prev[0], dp[0], dm[0]), dead(prev[1], dp[1], dm[1]))
    new = (dead(cmd[0], dp[0], dm[0]), dead(cmd[1], dp[1], dm[1]))
    assert late.applied == pytest.approx((0.75 * old[0] + 0.25 * new[0],
                                          0.75 * old[1] + 0.25 * new[1]), rel=1e-15)
    # the same as stepping the old command over 3 substeps and the new over 1, by hand
    hand = plant_of(**dict(p, dt=0.25e-3, substeps=1))
    for c in (prev,) * 3 + (cmd,):
        hand.step(c)
    a, b = late.state.as_tuple()[1:], hand.state.as_tuple()[1:]
    assert a == pytest.approx(b, rel=1e-12, abs=1e-15)
    # a switch past the last substep keeps the old command all step; none before 0
    for switch, want in ((9, old), (-2, new), (0, new)):
        plant = plant_of(**p)
        plant.step(cmd, prev, switch_substep=switch)
        assert plant.applied == want, switch


@pytest.mark.parametrize('switch', [0, 2])
def test_with_actuator_lag_the_late_command_feeds_the_lag_over_its_substeps(switch):
    """The lag's input: the old command over the first ``switch`` substeps, then the new."""
    dp, dm = [6.0, 1.5], [5.0, 2.5]
    p = {'deadzone_plus': dp, 'deadzone_minus': dm, 'actuator_lag_s': 1e-4}
    case = {'loads': [{'joint': 1, 'amplitude': 50.0, 'omega': 2000.0}]}   # at the substeps' t
    cmd, prev = (40.0, -20.0), (-30.0, 25.0)
    late = plant_of(case, substeps=4, **p)
    late.step(cmd, prev, switch_substep=switch)
    hand = plant_of(case, dt=0.25e-3, substeps=1, **p)
    lag = ActuatorLag(1e-4, (0.0, 0.0))      # the lag alone, then (12)-(14) restated
    applied = []
    for c in (prev,) * switch + (cmd,) * (4 - switch):
        hand.step(c)
        applied.append(hand.applied)
        m = lag.advance(c, 0.25e-3)
        assert hand.applied == pytest.approx((dead(m[0], dp[0], dm[0]),
                                              dead(m[1], dp[1], dm[1])), rel=1e-15)
    assert late.state.as_tuple()[1:] == pytest.approx(hand.state.as_tuple()[1:], rel=1e-12,
                                                      abs=1e-15)
    assert late.applied == pytest.approx(np.mean(applied, axis=0), rel=1e-12)
    if switch:      # the lag's output crossed both widths of both joints
        assert (np.min(applied, axis=0) < 0.0).all() and (np.max(applied, axis=0) > 0.0).all()


def test_a_lagged_step_retried_after_a_refusal_applies_its_events_once():
    plant = plant_of({'events': [{'type': 'mass_scale', 't': 0.0, 'mass': 'm2',
                                  'factor': 3.0}]}, actuator_lag_s=1e-3)
    plant.state = PlantState(0, 0.1, 0.2, 0.3, 0.4, math.nan, 0.0)
    with pytest.raises(FloatingPointError):
        plant.step((1.0, 1.0))
    plant.state = PlantState(0, *BASE['q0'], 0.0, 0.0, 0.0, 0.0)
    plant.step((1.0, 1.0))
    assert plant.arm.m2 == 3.0 * BASE['m2']


def test_a_fresh_plant_has_applied_no_torque():
    plant = plant_of()
    assert plant.applied == (0.0, 0.0) and plant.saturated == (False, False)


def test_a_state_that_becomes_non_finite_is_refused_naming_the_step():
    plant = plant_of()
    plant.state = PlantState(7, 0.1, 0.2, 0.3, 0.4, math.nan, 0.0)   # a NaN bristle
    with pytest.raises(FloatingPointError, match='non-finite at step 7'):
        plant.step((1.0, 1.0))
    assert plant.state.k == 7


# -- the drive's torque limit ---------------------------------------------------------------
def test_saturate_clips_to_each_joints_limit_and_flags_only_what_it_clipped():
    out, flags = saturate((120.0, -90.0), (100.0, 50.0))
    assert out == (100.0, -50.0) and flags == (True, True)
    out, flags = saturate((-120.0, 49.0), (100.0, 50.0))
    assert out == (-100.0, 49.0) and flags == (True, False)
    out, flags = saturate((100.0, -50.0), (100.0, 50.0))     # at the limit: delivered
    assert out == (100.0, -50.0) and flags == (False, False)
    assert saturate((1e9, -1e9), (math.inf, math.inf)) == ((1e9, -1e9), (False, False))


def test_drive_limits_read_zero_as_none():
    assert drive_limits([0.0, 40.0]) == (math.inf, 40.0)
    assert drive_limits([25.0, 0.0]) == (25.0, math.inf)
    assert drive_limits([0.5, 1.0]) == (0.5, 1.0)          # a small limit is a limit


def test_a_previous_command_counts_as_clipped_only_if_it_was_in_force():
    lim = (50.0, 50.0)
    assert saturate_commands((10.0, 10.0), (80.0, -10.0), 2, lim) == (
        (10.0, 10.0), (50.0, -10.0), (True, False))
    assert saturate_commands((10.0, 70.0), (80.0, -10.0), 2, lim)[2] == (True, True)
    assert saturate_commands((10.0, 10.0), (-80.0, 10.0), 1, lim)[2] == (True, False)
    assert saturate_commands((10.0, 70.0), (10.0, -10.0), 2, lim)[2] == (False, True)
    # switch at substep 0: the previous command never acts, its clipping does not count
    assert saturate_commands((10.0, 10.0), (80.0, -10.0), 0, lim)[2] == (False, False)
    assert saturate_commands((-60.0, 10.0), None, 0, lim) == ((-50.0, 10.0), None,
                                                              (True, False))


def test_the_plant_delivers_the_clipped_torque_and_counts_the_clipped_steps():
    plant = plant_of(drive_torque_limit=[70.0, 5.0], deadzone_plus=[0.0, 0.0],
                     deadzone_minus=[0.0, 0.0])
    counts = []
    for cmd in ((100.0, 1.0), (-80.0, 8.0), (10.0, 1.0), (20.0, -9.0), (71.0, 4.0)):
        plant.step(cmd)
        want = tuple(max(-lim, min(lim, c)) for c, lim in zip(cmd, (70.0, 5.0)))
        assert plant.applied == want
        assert plant.saturated == tuple(a != c for a, c in zip(want, cmd))
        counts.append(list(plant.saturated_steps))
    # steps clipped on any joint, on joint 1, on joint 2, after each step
    assert counts == [[1, 1, 0], [2, 2, 1], [2, 2, 1], [3, 2, 2], [4, 3, 2]]
    free = plant_of()                             # no limit: nothing clipped, nothing counted
    free.step((5000.0, -5000.0))
    assert free.saturated == (False, False) and free.saturated_steps == [0, 0, 0]


# -- commands the plant refuses ---------------------------------------------------------
def test_command_fault_names_the_first_fault():
    assert command_fault((1.0, 2.0), 2, 10.0) is None
    assert command_fault((10.0, -10.0), 2, 10.0) is None          # at the limit: applicable
    assert 'not a list of numbers' in command_fault(('a', 1.0))
    assert command_fault(None).startswith('not a list of numbers')
    assert command_fault((1.0,)) == '1 values, expected 2'
    assert command_fault((1.0, 2.0, 3.0), 3) is None
    # a non-finite entry is named before a magnitude over the limit beside it
    assert command_fault((50.0, math.nan), 2, 10.0) == 'entry 1 is nan'
    assert command_fault((math.inf, 1.0)) == 'entry 0 is inf'
    assert command_fault((1.0, -10.5), 2, 10.0) == 'entry 1 = -10.5 exceeds the effort limit 10'


@pytest.mark.parametrize('tau, prev', [((1e4 + 1, 0.0), None), ((0.0, -1e4 - 1), None),
                                       ((-1e4 - 1, 0.0), None), ((0.0, 1e4 + 1), None),
                                       ((0.0, 0.0), (0.0, math.nan)), ((0.0,), None),
                                       ((0.0, 0.0), (2e4, 0.0)), ((0.0, 0.0), (1.0,))])
def test_a_bad_command_is_refused_before_the_state_changes(tau, prev):
    plant = plant_of()
    before = plant.state.as_tuple()
    with pytest.raises(ValueError, match='torque command rejected') as err:
        plant.step(tau, prev, 1 if prev else 0)
    assert command_fault(prev if command_fault(tau, 2, 1e4) is None else tau, 2, 1e4) in str(
        err.value)
    assert plant.state.as_tuple() == before


def test_a_command_at_the_effort_limit_is_applied():
    plant = plant_of()
    plant.step((1e4, -1e4), (-1e4, 1e4), 1)
    assert plant.state.k == 1
    check_commands((1e4, -1e4), None, 1e4)     # no error


# -- the case: scales, events, loads --------------------------------------------------------
def test_a_case_scales_per_joint_or_all_joints_and_keeps_alpha_a_fraction():
    p = dict(BASE)
    out = apply_case(p, {'scale': {'sigma0': [2.0, 3.0], 'Tc': 0.5, 'a': 4.0}})
    assert out['sigma0'] == [2.0 * p['sigma0'][0], 3.0 * p['sigma0'][1]]
    assert out['Tc'] == [0.5 * p['Tc'][0], 0.5 * p['Tc'][1]]
    assert out['a'] == [1.0, 1.0]                         # 4 α clipped to 1
    assert apply_case(p, {'scale': {'a': 1.5}})['a'] == [min(1.0, 1.5 * a) for a in p['a']]
    assert p == BASE                                      # the input is not modified
    with pytest.raises(ValueError, match="unknown plant parameter 'mass'"):
        apply_case(p, {'scale': {'mass': 2.0}})


def test_an_impulse_loads_its_joint_for_its_duration_and_a_mass_change_acts_once():
    dt = BASE['dt']
    case = {'events': [{'type': 'impulse', 't': 2 * dt, 'joint': 2, 'torque': -3.0,
                        'duration': 3 * dt},
                       {'type': 'impulse', 't': 4 * dt, 'joint': 1, 'torque': 2.0},
                       {'type': 'mass_scale', 't': 3 * dt, 'mass': 'm2', 'factor': 4.0}]}
    plant = plant_of(case)
    seen = []
    for k in range(8):
        plant.step((0.0, 0.0))
        seen.append((plant.load_torque(), plant.arm.m2))
    m2 = BASE['m2']
    assert seen == [((0.0, 0.0), m2), ((0.0, 0.0), m2), ((0.0, -3.0), m2),
                    ((0.0, -3.0), 4 * m2), ((2.0, -3.0), 4 * m2), ((0.0, 0.0), 4 * m2),
                    ((0.0, 0.0), 4 * m2), ((0.0, 0.0), 4 * m2)]
    with pytest.raises(ValueError, match="unknown case event type 'kick'"):
        plant_of({'events': [{'type': 'kick', 't': 0.0}]})


def test_a_step_retried_after_a_refusal_applies_its_events_once():
    plant = plant_of({'events': [{'type': 'mass_scale', 't': 0.0, 'mass': 'm1',
                                  'factor': 2.0}]})
    plant.state = PlantState(0, 0.1, 0.2, 0.3, 0.4, math.nan, 0.0)
    with pytest.raises(FloatingPointError):
        plant.step((1.0, 1.0))          # the events of step 0 act, then the step fails
    plant.state = PlantState(0, *BASE['q0'], 0.0, 0.0, 0.0, 0.0)
    plant.step((1.0, 1.0))                  # step 0 again (a retry): m1 doubled once
    assert plant.arm.m1 == 2.0 * BASE['m1']


def test_the_sinusoidal_loads_add_on_their_joints():
    case = {'loads': [{'joint': 2, 'amplitude': 10.0, 'omega': 2.5},
                      {'joint': 2, 'amplitude': 1.0, 'omega': 7.0},
                      {'joint': 1, 'amplitude': 3.0, 'omega': 1.0}]}
    plant = plant_of(case)
    for _ in range(300):
        plant.step((0.0, 0.0))
    t = 300 * BASE['dt']
    assert plant.load_torque() == pytest.approx(
        (3.0 * math.sin(t), 10.0 * math.sin(2.5 * t) + math.sin(7.0 * t)), rel=1e-12)
    assert plant_of().load_torque() == (0.0, 0.0)


# -- what the compiled loop (core/fast.py) starts from -----------------------------------
def test_the_pack_is_the_plant_as_of_now_with_the_events_still_to_come():
    """ArmPlant.pack's fields, in its docstring's order, after two steps of a case."""
    dt = BASE['dt']
    case = {'loads': [{'joint': 2, 'amplitude': 7.0, 'omega': 3.0}],
            'events': [{'type': 'impulse', 't': 0.0, 'joint': 2, 'torque': 1.5,
                        'duration': 5 * dt},
                       {'type': 'mass_scale', 't': 4 * dt, 'mass': 'm1', 'factor': 1.5},
                       {'type': 'mass_scale', 't': 9 * dt, 'mass': 'm2', 'factor': 0.5},
                       {'type': 'impulse', 't': 7 * dt, 'joint': 1, 'torque': -2.0},
                       {'type': 'impulse', 't': dt, 'joint': 1, 'torque': 0.5,
                        'duration': 2 * dt}]}
    plant = plant_of(case, deadzone_plus=[6.0, 1.5], deadzone_minus=[5.0, 2.5], substeps=3,
                     drive_torque_limit=[80.0, 0.0])
    for _ in range(2):
        plant.step((90.0, -20.0))
    (x, arm, c, fp, loads, ev, widths, substeps, h, effort_limit, step_load,
     drive) = plant.pack()
    s = plant.state
    assert list(x) == [s.q1, s.q2, s.v1, s.v2, s.z1, s.z2] and s.z1 != 0.0
    assert list(arm) == [BASE['m1'], BASE['m2'], BASE['L1'], BASE['L2'], BASE['g']]
    m11, m12, m22 = (c[0] + 2.0 * c[1] * math.cos(0.3), c[2] + c[1] * math.cos(0.3), c[2])
    assert (m11, m12, m22) == pytest.approx(mass_matrix(plant.arm, 0.3), rel=1e-14)
    g = gravity(plant.arm, 0.2, 0.3)        # G = (c3 cos q1 + c4 cos(q1 + q2), c4 cos(q1 + q2))
    assert (c[3] * math.cos(0.2) + c[4] * math.cos(0.5), c[4] * math.cos(0.5)) == \
        pytest.approx(g, rel=1e-14)
    assert [list(r) for r in fp] == [list(f.packed()) for f in plant.friction]
    assert [list(r) for r in loads] == [[1.0, 7.0, 3.0]]
    # the loads of steps 0 and 1 went on already; to come: step 1's load off at 3, m1 at 4,
    # step 0's load off at 5, joint 1's one-step impulse at 7 (off at 8), m2 at 9
    assert [list(r) for r in ev] == [[3, 0, 0, -0.5], [4, 1, 1.5, 0.0], [5, 0, 1, -1.5],
                                     [7, 0, 0, -2.0], [8, 0, 0, 2.0], [9, 2, 0.5, 0.0]]
    assert list(widths) == [6.0, 1.5, 5.0, 2.5]
    assert (substeps, h, effort_limit) == (3, dt / 3, BASE['effort_limit'])
    assert list(step_load) == [0.5, 1.5] and list(drive) == [80.0, math.inf]
    x[0] = c[0] = 99.0                       # copies: the plant does not change
    assert plant.state.q1 != 99.0 and plant.pack()[2][0] != 99.0


def test_the_substeps_see_the_load_at_their_own_times():
    """One step of 4 substeps under a fast sinusoid = 4 steps of dt/4 (the load at t0 + j h)."""
    case = {'loads': [{'joint': 1, 'amplitude': 50.0, 'omega': 2000.0},
                      {'joint': 2, 'amplitude': 20.0, 'omega': 3000.0}]}
    coarse = plant_of(case, substeps=4)
    fine = plant_of(case, dt=BASE['dt'] / 4, substeps=1)
    for _ in range(3):
        coarse.step((70.0, 5.0))
        for _ in range(4):
            fine.step((70.0, 5.0))
    assert coarse.state.as_tuple()[1:] == pytest.approx(fine.state.as_tuple()[1:], rel=1e-12,
                                                        abs=1e-15)


CONDITION_KEYS = ('drive_torque_limit', 'safe_command', 'actuator_lag_s', 'velocity_filter_hz',
                  'position_noise_std', 'noise_seed', 'encoder_counts_per_rev',
                  'velocity_estimate', 'command_delay_steps')


def test_a_plant_without_the_condition_parameters_is_the_ideal_plant():
    """Parameter sets from before the real-arm conditions: no clip, delay, lag or sensor."""
    old = ArmPlant({k: v for k, v in BASE.items() if k not in CONDITION_KEYS})
    new = plant_of()
    for cmd in ((900.0, -700.0), (-800.0, 650.0), (100.0, 3.0)):
        old.step(cmd)
        new.step(cmd)
        assert old.applied == new.applied and old.saturated == (False, False)
        assert old.state.as_tuple() == new.state.as_tuple()
        assert old.joint_state() == new.joint_state()


def test_a_delay_without_a_safe_command_starts_with_zero_torque():
    p = {k: v for k, v in BASE.items() if k != 'safe_command'}
    plant = ArmPlant(dict(p, command_delay_steps=2, deadzone_plus=[0.0, 0.0],
                          deadzone_minus=[0.0, 0.0]))
    seen = []
    for cmd in ((5.0, -4.0), (6.0, -3.0), (7.0, -2.0)):
        plant.step(cmd)
        seen.append(plant.applied)
    assert seen == [(0.0, 0.0), (0.0, 0.0), (5.0, -4.0)]


def test_the_compiled_loop_steps_a_three_substep_plant_as_the_plant_does():
    """core/fast.py from ArmPlant.pack / pack_conditions: the same metrics, to the bit."""
    from rfnn_control.core import fast
    from rfnn_control.core.simulation import simulate
    ov = {'plant_node': {'substeps': 3, 'case': 'III_ii'},
          'controller_node': {'controller': 'RFNN_WDO', 'deadzone_selector': 'effort'}}
    cfg = load_config(overrides=ov)
    assert fast.unsupported(cfg, load_config()) is None
    a = fast.run_metrics(cfg, 0.3, 'III_ii')
    b = fast.metrics_of(simulate('III_ii', 'RFNN_WDO', 0.3, overrides=ov))
    assert a['steps'] == b['steps'] == 301       # the states, the start's included
    assert all(a[k] == b[k] or (a[k] != a[k] and b[k] != b[k]) for k in a), (a, b)


def test_the_plant_starts_at_q0_and_qdot0_of_each_joint():
    plant = plant_of(q0=[0.3, -0.4], qdot0=[1.5, -2.5])
    assert plant.state.as_tuple() == (0, 0.3, -0.4, 1.5, -2.5, 0.0, 0.0)
    assert plant.joint_state() == (0.3, -0.4, 1.5, -2.5)


def test_a_previous_command_without_a_switch_substep_never_acts():
    """switch_substep defaults to 0: the new command is in force over the whole step."""
    a, b = plant_of(), plant_of()
    a.step((90.0, -20.0), (-90.0, 20.0))
    b.step((90.0, -20.0))
    assert a.state.as_tuple() == b.state.as_tuple() and a.applied == b.applied
