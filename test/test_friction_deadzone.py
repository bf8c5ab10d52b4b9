"""Friction models (MODEL.md §2) and the deadzone with its pre-compensator (§3)."""
import math

from hypothesis import given, settings, strategies as st
import pytest
from rfnn_control.core import friction as fr
from rfnn_control.core.deadzone import deadzone, precompensate


def joint(model, **kw):
    p = {'sigma0': 775.0, 'sigma1': 20.8, 'sigma2': 32.0, 'Ts': 25.1, 'Tc': 20.7,
         'qdot_s': 0.13, 'a': 0.3, 'z_ba_ratio': 0.5, 'model': model}
    p.update(kw)
    return fr.JointFriction(**p)


def steady_torque_at(f, v, dt=1e-4):
    """Integrate ż at constant speed v until steady (20 time constants); return T_f."""
    z = 0.0
    alpha = f.a if f.model == fr.CONSTANT_ALPHA else 1.0
    rate = alpha * f.sigma0 * abs(v) / fr.stribeck(f.Ts, f.Tc, f.qdot_s, v)
    for _ in range(int(20.0 / rate / dt)):
        zd, _ = fr.zdot_and_torque(f, z, v)
        z += dt * zd
    return fr.zdot_and_torque(f, z, v)[1]


@pytest.mark.parametrize('model', [fr.LUGRE, fr.ELASTO_PLASTIC])
@pytest.mark.parametrize('v', [-0.5, -0.13, 0.05, 0.13, 0.3, 1.0])
def test_steady_sliding_friction_is_the_stribeck_curve(model, v):
    f = joint(model)
    assert steady_torque_at(f, v) == pytest.approx(fr.steady_state_torque(f, v), rel=1e-6)
    assert abs(steady_torque_at(f, v) - f.sigma2 * v) <= f.Ts + 1e-9


def test_constant_alpha_steady_friction_is_the_stribeck_level_over_a():
    """
    Check a documented consequence of the constant-α plant (docs/model.md).

    In steady sliding ż = 0 gives z = g/(a σ0), so T_f = g/a + σ2 v.
    """
    f = joint(fr.CONSTANT_ALPHA)
    v = 0.2
    g = fr.stribeck(f.Ts, f.Tc, f.qdot_s, v)
    assert steady_torque_at(f, v) == pytest.approx(g / f.a + f.sigma2 * v, rel=1e-6)


def test_stribeck_curve_runs_from_stiction_to_coulomb():
    assert fr.stribeck(25.1, 20.7, 0.13, 0.0) == 25.1
    assert fr.stribeck(25.1, 20.7, 0.13, 10.0) == pytest.approx(20.7)


def test_adhesion_map_is_continuous_and_piecewise():
    zss, zba = 0.03, 0.01
    assert fr.adhesion_map(0.005, 1.0, zss, zba) == 0.0      # elastic
    assert fr.adhesion_map(-0.02, 1.0, zss, zba) == 0.0      # unloading: sgn z ≠ sgn v
    assert fr.adhesion_map(0.04, 1.0, zss, zba) == 1.0       # plastic
    eps = 1e-9
    assert fr.adhesion_map(zba + eps, 1.0, zss, zba) == pytest.approx(0.0, abs=1e-6)
    assert fr.adhesion_map(zss - eps, 1.0, zss, zba) == pytest.approx(1.0, abs=1e-6)
    assert fr.adhesion_map(-0.02, -1.0, zss, zba) == pytest.approx(0.5)


@pytest.mark.parametrize('zss, zba', [(0.03, 0.005), (0.02, 0.0125), (1.0, 0.1)])
def test_adhesion_map_rises_from_0_to_1_as_a_half_sine_between_breakaway_and_steady(zss, zba):
    """(7): alpha = 1/2 [1 + sin(pi (|z| - mid) / (z_ss - z_ba))]: increasing, odd about mid."""
    mid, w = (zss + zba) / 2, zss - zba
    xs = [zba + w * i / 64 for i in range(65)]
    al = [fr.adhesion_map(x, 2.0, zss, zba) for x in xs]
    assert al[0] == 0.0 and al[-1] == 1.0
    assert all(b > a for a, b in zip(al, al[1:]))
    for d in (0.1 * w, 0.25 * w, 0.4 * w):
        assert (fr.adhesion_map(mid + d, 2.0, zss, zba) + fr.adhesion_map(mid - d, 2.0, zss, zba)
                == pytest.approx(1.0, abs=1e-12))
    assert fr.adhesion_map(zba + w / 4, 2.0, zss, zba) == pytest.approx(
        0.5 * (1 - math.sqrt(0.5)), abs=1e-12)
    assert fr.adhesion_map(-mid, -2.0, zss, zba) == pytest.approx(0.5, abs=1e-12)


def drift_after(model, seconds=10.0):
    """Fig. 1: a small bias plus oscillation, below breakaway; net displacement."""
    f = joint(model)

    def torque(t):   # |T| < σ0 z_ba = 10.35 Nm
        return 3.0 + 5.0 * math.sin(2.0 * math.pi * t)

    ts, xs, _, _ = fr.simulate_block(f, 1.0, torque, seconds)
    per_cycle = [xs[i] for i, t in enumerate(ts) if abs(t - round(t)) < 1e-9]
    return per_cycle


def test_a_block_below_breakaway_moves_as_the_linear_spring_damper_of_presliding():
    """
    Elastic regime (|z| <= z_ba: alpha = 0, z = x): I x'' + (s1 + s2) x' + s0 x = T0 + r t.

    simulate_block's RK4 against the closed-form solution from rest, and its T_f against
    s0 x + (s1 + s2) x'.
    """
    f = joint(fr.ELASTO_PLASTIC)
    inertia = 2.0                                                # kg m^2
    k, c = f.sigma0 / inertia, (f.sigma1 + f.sigma2) / inertia   # per unit inertia
    T0, r = 1.0 / inertia, 8.0 / inertia                         # torque / I: 1 Nm + 8 Nm/s
    A, B = (T0 - c * r / k) / k, r / k                           # particular: A + B t
    a, wd = c / 2, math.sqrt(k - c * c / 4)                      # underdamped
    C1 = -A
    C2 = (a * C1 - B) / wd

    def exact(t):
        e, cs, sn = math.exp(-a * t), math.cos(wd * t), math.sin(wd * t)
        x = A + B * t + e * (C1 * cs + C2 * sn)
        v = B + e * ((wd * C2 - a * C1) * cs - (wd * C1 + a * C2) * sn)
        return x, v

    ts, xs, us, fs = fr.simulate_block(f, inertia, lambda t: 1.0 + 8.0 * t, 0.5)
    assert max(xs) < f.z_ba                                      # stayed elastic
    assert len(ts) == 501 and ts[-1] == pytest.approx(0.5)       # every 10 steps of 1e-4 s
    for t, x, u, tf in zip(ts, xs, us, fs):
        xe, ve = exact(t)
        assert u == 1.0 + 8.0 * t
        assert x == pytest.approx(xe, rel=1e-8, abs=1e-12), t
        assert tf == pytest.approx(inertia * (k * xe + c * ve), rel=1e-7, abs=1e-9), t


@pytest.mark.parametrize('z, v', [(0.0, 0.2), (0.01, 0.5), (-0.02, -3.0), (0.005, -1.0)])
def test_a_frictionless_joint_has_neither_bristle_motion_nor_torque(z, v):
    assert fr.zdot_and_torque(joint(fr.NONE), z, v) == (0.0, 0.0)
    assert fr.zdot_and_torque(joint(fr.LUGRE), z, v) != (0.0, 0.0)


def test_lugre_drifts_under_a_small_oscillating_load_and_elasto_plastic_does_not():
    lugre = drift_after(fr.LUGRE)
    ep = drift_after(fr.ELASTO_PLASTIC)
    # LuGre: displacement keeps growing cycle after cycle (plastic creep)
    lugre_steps = [b - a for a, b in zip(lugre[2:], lugre[3:])]
    assert min(lugre_steps) > 1e-6
    # elasto-plastic: after the first cycle it returns to the same place
    ep_steps = [abs(b - a) for a, b in zip(ep[2:], ep[3:])]
    assert max(ep_steps) < 1e-9
    assert lugre[-1] - lugre[2] > 1000 * (abs(ep[-1] - ep[2]) + 1e-12)


@pytest.mark.parametrize('u', [-300.0, -55.7, -1.0, -1e-6, 1e-6, 0.3, 60.5, 500.0])
def test_deadzone_after_exact_precompensator_is_identity(u):
    tau = deadzone(precompensate(u, 60.5, 55.7), 60.5, 55.7)
    assert tau == pytest.approx(u, abs=1e-12)


def test_deadzone_zeroes_small_commands_and_shifts_large_ones():
    assert deadzone(30.0, 60.5, 55.7) == 0.0
    assert deadzone(-55.7, 60.5, 55.7) == 0.0
    assert deadzone(100.0, 60.5, 55.7) == pytest.approx(39.5)
    assert deadzone(-100.0, 60.5, 55.7) == pytest.approx(-44.3)


def test_smoothed_precompensator_is_continuous_at_zero():
    a = precompensate(-1e-9, 60.0, 50.0, smoothing=1.0)
    b = precompensate(1e-9, 60.0, 50.0, smoothing=1.0)
    assert abs(a - b) < 1e-6
    assert precompensate(2.0, 60.0, 50.0, smoothing=1.0) == 62.0


widths = st.floats(0.0, 200.0)
bands = st.floats(0.01, 50.0)


@settings(max_examples=200, deadline=None)
@given(dp=widths, dm=widths, eps=bands, a=st.floats(-1.5, 1.5), b=st.floats(-1.5, 1.5))
def test_smoothed_precompensator_is_continuous_and_increasing_across_the_band(dp, dm, eps, a, b):
    """
    (28) blended over |u| < smoothing: τd rises with u and meets u ± d̂ at the band's edges.

    The blend weight of d̂+ grows from 0 at u = −smoothing to 1 at +smoothing; reversed, τd
    would jump by d̂+ + d̂− at both edges and fall inside the band.
    """
    u1, u2 = sorted((a * eps, b * eps))
    assert precompensate(u1, dp, dm, eps) <= precompensate(u2, dp, dm, eps) + 1e-9
    tol = 1e-6 * (1.0 + dp + dm + eps)
    inside = eps * (1.0 - 1e-9)
    assert precompensate(inside, dp, dm, eps) == pytest.approx(eps + dp, abs=tol)
    assert precompensate(-inside, dp, dm, eps) == pytest.approx(-eps - dm, abs=tol)


@settings(max_examples=200, deadline=None)
@given(dp=widths, dm=widths, eps=bands, x=st.floats(-1.0, 1.0))
def test_smoothed_precompensator_never_delivers_torque_against_the_command(dp, dm, eps, x):
    """Through the true deadzone (exact widths) the band leaves less torque, never reversed."""
    u = x * eps
    tau = deadzone(precompensate(u, dp, dm, eps), dp, dm)
    assert tau * u >= 0.0 and abs(tau) <= abs(u) + 1e-9 * (1.0 + dp + dm)
    # the blend is linear in u: at the band's middle it offsets by the mean of the widths
    assert precompensate(0.5 * eps, dp, dm, eps) == pytest.approx(
        0.5 * eps + 0.75 * dp - 0.25 * dm, abs=1e-9 * (1.0 + dp + dm + eps))


def test_a_zero_command_asks_for_no_torque():
    """At u = 0 exactly the printed switch pushes neither way; the blend by (d̂+ − d̂−)/2."""
    assert precompensate(0.0, 60.5, 55.7) == 0.0
    assert precompensate(-0.0, 60.5, 55.7) == 0.0
    assert precompensate(0.0, 60.0, 50.0, smoothing=1.0) == pytest.approx(5.0)


def test_a_case_scales_per_joint_from_a_list_a_tuple_or_an_array_and_one_number_for_all():
    """Before, only a list was per joint: a tuple or a numpy array (a study's) was not."""
    import numpy as np

    from rfnn_control.core import params as P
    from rfnn_control.core.plant import apply_case

    plant = P.load_config()['plant_node']
    for factor in ([1.5, 1.0], (1.5, 1.0), np.array([1.5, 1.0])):
        out = apply_case(plant, {'scale': {'deadzone_plus': factor}})
        assert out['deadzone_plus'] == [1.5 * plant['deadzone_plus'][0],
                                        plant['deadzone_plus'][1]]
    assert apply_case(plant, {'scale': {'sigma0': np.float64(2.0)}})['sigma0'] == [
        2.0 * s for s in plant['sigma0']]
