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

from rfnn_control.core.estimators import A, FrictionObserver, S0, S3, S4, TF
from rfnn_control.core.friction import JointFriction, zdot_and_torque

DT = 1e-3
KAPPA = 1e-3      # the oracle gain of config/paper.yaml: rad/s per Nm
JOINT1 = JointFriction(775.0, 20.8, 32.0, 25.1, 20.7, 0.13, 0.3)   # Table 2, joint 1
TRUTH = {S0: JOINT1.sigma0, S3: JOINT1.sigma0 * JOINT1.sigma1,
         S4: JOINT1.sigma1 + JOINT1.sigma2, A: JOINT1.a}
RATES = {S0: 1e7, S3: 1e11, S4: 1e5, A: 3e2}
NAMES = {S0: 'sigma0 (47)', S3: 'sigma3 (48)', S4: 'sigma4 (49)', A: 'a (50)'}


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
                           [init[A]], eta[S0], eta[S3], eta[S4], eta[A])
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
                           0.0, 0.0, 0.0, 0.0)
    obs.state[0, 0] = 0.01                       # ẑ
    v = 0.2
    g = 20.0 + 5.0 * math.exp(-(v / 0.1) ** 2)
    want = 800.0 * 0.01 - 0.4 * 16000.0 * (v / g) * 0.01 + 50.0 * v
    assert obs.estimate([v])[0] == pytest.approx(want, rel=1e-12)
    assert obs.column(TF) == (pytest.approx(want, rel=1e-12),)
