"""
Each friction estimate (47)-(50) moves toward its true value, alone, from either side.

The observer is driven as gradient descent on ½ T̃_f² (the oracle drive s = −κ T̃_f of
core/estimators.py; the y2 drive of the controller is the same code with y2 in place of
s): the true elasto-plastic friction of core/friction.py, integrated independently (RK4)
under a two-tone joint speed, supplies T_f. Only the estimate under test starts off its
true value, 40 % low or high, so a law with the wrong sign walks away from the truth
(into its projection bound) instead of toward it. The rates are the test's, chosen so
each estimate settles within the second simulated here (the paper's rates identify σ̂3
and â too slowly to see in a test: docs/testing.md).
"""
import math

import pytest

from rfnn_control.core.estimators import (A, DeadzoneEstimator, FrictionObserver, S0, S3, S4,
                                          TF, Z)
from rfnn_control.core.friction import JointFriction, zdot_and_torque

DT = 1e-3
KAPPA = 1e-3      # the oracle gain of config/paper.yaml: rad/s per Nm
JOINT1 = JointFriction(775.0, 20.8, 32.0, 25.1, 20.7, 0.13, 0.3)   # Table 2, joint 1
TRUTH = {S0: JOINT1.sigma0, S3: JOINT1.sigma0 * JOINT1.sigma1,
         S4: JOINT1.sigma1 + JOINT1.sigma2, A: JOINT1.a}
RATES = {S0: 1e7, S3: 1e11, S4: 1e5, A: 3e2}
NAMES = {S0: 'sigma0 (47)', S3: 'sigma3 (48)', S4: 'sigma4 (49)', A: 'a (50)'}
BOUNDS = (0.2, 5.0)     # config/paper.yaml estimate_bounds


def speed(k):
    """Return the joint speed at step k: two tones, so z and q̇ are not proportional."""
    t = k * DT
    return 0.5 * math.sin(2 * math.pi * t) + 0.2 * math.sin(2 * math.pi * 3.1 * t)


def true_friction(f, z, v):
    """Return (T_f at z, z one step later) under a constant speed v: RK4, two substeps."""
    tf = zdot_and_torque(f, z, v)[1]
    h = DT / 2
    for _ in range(2):
        k1 = zdot_and_torque(f, z, v)[0]
        k2 = zdot_and_torque(f, z + h / 2 * k1, v)[0]
        k3 = zdot_and_torque(f, z + h / 2 * k2, v)[0]
        k4 = zdot_and_torque(f, z + h * k3, v)[0]
        z += h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return tf, z


def identify(column, start, duration=1.0):
    """Run the observer with only ``column`` adapting from start × truth; return its history."""
    init = dict(TRUTH)
    init[column] = start * TRUTH[column]
    eta = {c: (RATES[c] if c == column else 0.0) for c in RATES}
    f = JOINT1
    obs = FrictionObserver([f.Ts], [f.Tc], [f.qdot_s], [init[S0]], [init[S3]], [init[S4]],
                           [init[A]], eta[S0], eta[S3], eta[S4], eta[A], BOUNDS)
    z, history, residual = 0.0, [], []
    for k in range(int(round(duration / DT))):
        v = speed(k)
        tf, z_next = true_friction(f, z, v)
        tf_hat = obs.estimate([v])[0]
        residual.append(abs(tf - tf_hat))
        obs.update([-KAPPA * (tf - tf_hat)], DT)
        history.append(obs.state[0, column])
        z = z_next
    return history, residual


@pytest.mark.parametrize('start', [0.6, 1.4])
@pytest.mark.parametrize('column', [S0, S3, S4, A], ids=lambda c: NAMES[c].split()[0])
def test_each_friction_estimate_converges_to_its_true_value_from_either_side(column, start):
    history, residual = identify(column, start)
    truth = TRUTH[column]
    err0 = abs(start - 1.0) * truth
    # measured 2026-05 (UTC): 3.6-3.9 % of the initial error left for σ̂0 (the truncated
    # gradient: ẑ depends on σ̂0 too), < 0.05 % for σ̂3, σ̂4 and â; the bound is 10 %
    assert abs(history[-1] - truth) < 0.1 * err0, (NAMES[column], history[-1], truth)
    # and it got there without ever walking away from the truth
    assert max(abs(h - truth) for h in history) <= err0 * (1 + 1e-9), NAMES[column]
    # the friction estimate itself improved: the tail residual is a fraction of the head's
    assert max(residual[-100:]) < 0.2 * max(residual[:100])


def test_the_friction_estimate_is_the_printed_formula_26():
    """T̂_f = σ̂0 ẑ − â σ̂3 h(q̇) ẑ + σ̂4 q̇, h = |q̇| / g(q̇), on hand-picked values."""
    obs = FrictionObserver([25.0], [20.0], [0.1], [800.0], [16000.0], [50.0], [0.4],
                           0.0, 0.0, 0.0, 0.0, BOUNDS)
    obs.state[0, 0] = 0.01                       # ẑ
    v = 0.2
    g = 20.0 + 5.0 * math.exp(-(v / 0.1) ** 2)
    want = 800.0 * 0.01 - 0.4 * 16000.0 * (v / g) * 0.01 + 50.0 * v
    assert obs.estimate([v])[0] == pytest.approx(want, rel=1e-12)
    assert obs.column(TF) == (pytest.approx(want, rel=1e-12),)


@pytest.mark.parametrize('column', [S0, S3, S4, A], ids=lambda c: NAMES[c].split()[0])
@pytest.mark.parametrize('push', [1.0, -1.0])
def test_a_runaway_estimate_stops_at_its_projection_box(column, push):
    """σ̂0, σ̂3, σ̂4 stay in [lo, hi] × their initial value, â in [0, 1], whatever drives them."""
    init = [800.0, 16000.0, 50.0, 0.4]
    eta = [(1e13 if c == S3 else 1e9) if c == column else 0.0 for c in (S0, S3, S4, A)]
    obs = FrictionObserver([25.0], [20.0], [0.1], *([x] for x in init), *eta, (0.3, 4.0))
    obs.state[0, Z] = 0.01
    for _ in range(200):
        obs.estimate([0.2])
        obs.update([push * (1.0 if column in (S3, A) else -1.0)], 1e-3)
        obs.state[0, Z] = 0.01                  # hold ẑ: the drive keeps its sign
    got = obs.state[0, column]
    if column == A:
        assert got == (1.0 if push > 0 else 0.0)
    else:
        start = init[(S0, S3, S4).index(column)]
        assert got == pytest.approx((4.0 if push > 0 else 0.3) * start, rel=1e-12)


def test_without_adhesion_the_observed_bristle_is_the_integral_of_the_speed():
    """â = 0 in (24): ż = q̇ exactly, every step (no slip term)."""
    obs = FrictionObserver([25.0], [20.0], [0.1], [800.0], [16000.0], [50.0], [0.0],
                           0.0, 0.0, 0.0, 0.0, BOUNDS)
    z = 0.0
    for k in range(50):
        v = 0.3 * math.sin(0.2 * k) + 0.05
        obs.estimate([v])
        obs.update([0.0], 1e-3)
        z += 1e-3 * v
        assert obs.z_hat[0] == pytest.approx(z, rel=1e-12, abs=1e-18)


def test_the_observed_bristle_settles_where_the_slip_balances_the_speed():
    """Constant speed: ẑ → g(q̇) / (â σ̂0) · sgn(q̇), the steady state of (24)."""
    obs = FrictionObserver([25.0], [20.0], [0.1], [800.0], [16000.0], [50.0], [0.4],
                           0.0, 0.0, 0.0, 0.0, BOUNDS)
    for _ in range(10000):
        obs.estimate([-0.2])
        obs.update([0.0], 1e-3)
    g = 20.0 + 5.0 * math.exp(-4.0)
    assert obs.z_hat[0] == pytest.approx(-g / (0.4 * 800.0), rel=1e-9)


# -- the deadzone widths (46) ---------------------------------------------------------------
def widths_after(steps, J=1e3, d_max=200.0, d0=(5.0, 5.0)):
    """Feed (u, y2, applied) steps at dt = 1 ms; return (d̂+, d̂−) after each."""
    est = DeadzoneEstimator(J, d_max, *d0)
    out = []
    for u, y2, applied in steps:
        est.update(u, y2, 1e-3, applied)
        out.append((est.d_plus_hat, est.d_minus_hat))
    return out


def test_deadzone_widths_start_at_zero_by_default():
    est = DeadzoneEstimator(1e3, 200.0)
    assert (est.d_plus_hat, est.d_minus_hat) == (0.0, 0.0)


def test_a_lagging_joint_under_a_positive_command_widens_d_plus_only():
    """After a command u ≥ 0 (even small, even 0) the joint lags: d̂+ grows by J |y2| dt."""
    for u in (30.0, 0.5, 0.0):
        out = widths_after([(u, -0.002, None)] * 3)
        assert out[0] == (5.0, 5.0)                     # no command before the first
        assert out[1] == pytest.approx((5.002, 5.0)) and out[2] == pytest.approx((5.004, 5.0))


def test_a_leading_joint_under_a_negative_command_widens_d_minus_only():
    out = widths_after([(-0.5, 0.003, None)] * 3)
    assert out[1] == pytest.approx((5.0, 5.003)) and out[2] == pytest.approx((5.0, 5.006))
    out = widths_after([(-30.0, -0.003, None)] * 2)     # leading the other way: narrower
    assert out[1] == pytest.approx((5.0, 4.997))


def test_the_width_learnt_is_the_previous_commands():
    """The y2 of t_k answers τd(t_{k-1}): after a sign change the old width learns once more."""
    out = widths_after([(10.0, 0.0, None), (-10.0, 0.001, None), (-10.0, 0.001, None)])
    assert out[1] == pytest.approx((4.999, 5.0))       # u_0 > 0: d̂+ (narrower: y2 > 0)
    assert out[2] == pytest.approx((4.999, 5.001))     # u_1 < 0: d̂−


@pytest.mark.parametrize('torque', [1e-9, 0.5, 1.0, 250.0])
def test_any_nonzero_measured_torque_selects_by_its_sign(torque):
    """However small or large: a positive torque over the step means d+, a negative one d−."""
    after_neg = widths_after([(-10.0, 0.0, None), (-10.0, -0.001, torque)])[1]
    assert after_neg == pytest.approx((5.001, 5.0))
    after_pos = widths_after([(10.0, 0.0, None), (10.0, 0.001, -torque)])[1]
    assert after_pos == pytest.approx((5.0, 5.001))


def test_the_measured_torque_sign_selects_the_width_when_not_zero():
    """The effort over the last step has the sign of the command in force; 0 falls back to ξ."""
    prev_neg = [(-10.0, 0.0, None)]
    assert widths_after(prev_neg + [(-10.0, -0.001, 2.0)])[1] == pytest.approx((5.001, 5.0))
    assert widths_after(prev_neg + [(-10.0, -0.001, 0.0)])[1] == pytest.approx((5.0, 4.999))
    prev_pos = [(10.0, 0.0, None)]
    assert widths_after(prev_pos + [(10.0, 0.001, -2.0)])[1] == pytest.approx((5.0, 5.001))


def test_the_widths_stay_in_zero_to_d_max_and_dt_zero_freezes_them():
    assert widths_after([(10.0, -1.0, None)] * 5, J=1e5, d_max=60.0)[-1] == (60.0, 5.0)
    assert widths_after([(-10.0, 1.0, None)] * 5, J=1e5, d_max=60.0)[-1] == (5.0, 60.0)
    assert widths_after([(10.0, 1.0, None)] * 5, J=1e5)[-1] == (0.0, 5.0)
    assert widths_after([(-10.0, -1.0, None)] * 5, J=1e5)[-1] == (5.0, 0.0)
    est = DeadzoneEstimator(1e5, 200.0, 5.0, 5.0)
    for u in (10.0, -10.0, 10.0):
        est.update(u, 1.0, 0.0)
    assert (est.d_plus_hat, est.d_minus_hat) == (5.0, 5.0)
