"""Baselines beyond the paper (core/control/baselines.py): CT_LuGre, PID_FF, IDEAL, closed loop."""
import math

import numpy as np
import pytest
from rfnn_control.core.control import baselines
from rfnn_control.core.control.base import PLANT_MODEL, TRUE_FRICTION
from rfnn_control.core.control.factory import make as make_controller
from rfnn_control.core.params import load_config, ParameterError
from rfnn_control.core.simulation import rms, simulate
from rfnn_control.core.trajectories import make_reference

BASELINES = ('CT_LuGre', 'PID_FF', 'IDEAL')


def converges(result) -> bool:
    """Case I over 1 s: bounded by the initial offset's order and tracking at the end."""
    e = result.error()
    return (not result.diverged and len(result.t) == 1001
            and np.max(np.abs(e)) < 1e-4 and np.max(np.abs(e[500:])) < 1e-6)


@pytest.mark.parametrize('controller', BASELINES)
def test_each_baseline_tracks_case_I(controller):
    r = simulate('I', controller, 1.0)
    assert converges(r)
    assert r.settings['controller'] == controller


@pytest.mark.parametrize('controller', BASELINES)
def test_a_flipped_feedback_sign_fails_the_convergence_check(controller, monkeypatch):
    monkeypatch.setattr(baselines._Baseline, 'feedback_sign', -1.0)
    r = simulate('I', controller, 1.0)
    assert not converges(r)
    assert r.diverged


def test_ct_lugre_with_the_exact_nominal_model_approaches_ideal():
    ideal = simulate('I', 'IDEAL', 2.0).error()
    ct = simulate('I', 'CT_LuGre', 2.0).error()
    for i in range(2):
        assert rms(ct[:, i]) == pytest.approx(rms(ideal[:, i]), rel=0.1)


def test_ct_lugre_with_a_wrong_nominal_model_falls_behind_ideal():
    """The same comparison fails when the nominal masses are 15 % off (it can fail)."""
    ideal = simulate('I', 'IDEAL', 2.0).error()
    ct = simulate('I', 'CT_LuGre', 2.0,
                  overrides={'controller_node': {'m1_n': 3.0, 'm2_n': 0.64}}).error()
    assert rms(ct[:, 0]) > 2 * rms(ideal[:, 0])


def test_lugre_observer_state_follows_the_true_bristle_state():
    r = simulate('I', 'CT_LuGre', 1.0)
    for i in (1, 2):
        z, zh = r[f'z_{i}'], r[f'z_hat_{i}']
        assert np.max(np.abs(zh - z)) < 0.01 * np.max(np.abs(z))
        # and the compensation σ0 ẑ + σ1 dẑ/dt + σ2 q̇ is the true T_f once the start-up
        # error (q̇(0) = 0 against q̇_d(0), whose −σ1 k y2 is damping) has gone
        tf, tf_hat = r[f'Tf_{i}'][20:], r[f'Tf_hat_{i}'][20:]
        assert np.max(np.abs(tf_hat - tf)) < 0.05 * np.max(np.abs(tf))


def test_pid_integral_term_is_clamped_by_its_limit():
    r = simulate('I', 'PID_FF', 0.5,
                 overrides={'controller_node': {'pid_integral_limit': [5.0, 1.0]}})
    assert np.max(np.abs(r['u_r_1'])) <= 5.0 + 1e-9
    assert np.max(np.abs(r['u_r_2'])) <= 1.0 + 1e-9
    assert np.max(np.abs(r['u_r_1'])) == pytest.approx(5.0)   # it does wind up to the clamp


def test_ideal_needs_the_plant_and_is_marked_for_refusal_outside_the_simulator():
    cfg = load_config(overrides={'controller_node': {'controller': 'IDEAL'}})
    ctrl = make_controller(cfg['controller_node'])
    assert ctrl.needs == {PLANT_MODEL, TRUE_FRICTION}   # the controller node refuses such
    ref = make_reference(cfg['trajectory_node']).sample(0.0)
    with pytest.raises(ValueError, match='IDEAL'):
        ctrl.update((-0.1403, 2.3549), (0.0, 0.0), ref, None)
    for name in ('CT_LuGre', 'PID_FF'):
        cfg = load_config(overrides={'controller_node': {'controller': name}})
        assert not make_controller(cfg['controller_node']).needs


def test_baselines_are_refused_on_the_constrained_task_by_name():
    cfg = load_config(overrides={'controller_node': {'task': 'constrained',
                                                     'controller': 'PID_FF'}})
    with pytest.raises(ValueError, match="'controller' = 'PID_FF'"):
        make_controller(cfg['controller_node'])


def test_an_unknown_controller_is_an_error_naming_it():
    with pytest.raises(ParameterError, match="'controller' = 'LQR'.*CT_LuGre, PID_FF, IDEAL"):
        load_config(overrides={'controller_node': {'controller': 'LQR'}})


@pytest.mark.parametrize('name,value', [('pid_omega', [0.0, 500.0]), ('lugre_k', [-1.0, 1.0]),
                                        ('m1_n', -3.5), ('a_n', [1.5, 0.5])])
def test_bad_nominal_parameters_are_errors_naming_them(name, value):
    with pytest.raises(ParameterError) as e:
        load_config(overrides={'controller_node': {name: value}})
    assert f"'{name}'" in str(e.value) and repr(value) in str(e.value)


def test_baseline_rejects_a_non_finite_state_before_it_enters_the_observer():
    cfg = load_config(overrides={'controller_node': {'controller': 'CT_LuGre'}})
    ctrl = make_controller(cfg['controller_node'])
    ref = make_reference(cfg['trajectory_node']).sample(0.0)
    with pytest.raises(ValueError, match='non-finite'):
        ctrl.update((float('nan'), 2.35), (0.0, 0.0), ref)
    assert ctrl.z_hat == [0.0, 0.0]


# every nominal number its own value per joint, so a law or an index that took another shows
NOMINAL = {'m1_n': 3.0, 'm2_n': 0.9, 'g_n': 9.7, 'sigma0_n': [700.0, 400.0],
           'sigma1_n': [18.0, 11.0], 'sigma2_n': [30.0, 6.0], 'a_n': [0.35, 0.55],
           'Ts_n': [26.0, 23.0], 'Tc_n': [21.0, 17.0], 'qdot_s_n': [0.12, 0.09],
           'lugre_k': [2.0, 3.0], 'deadzone_plus_n': [7.0, 2.0],
           'deadzone_minus_n': [5.0, 1.0], 'pid_omega': [300.0, 200.0],
           'pid_integral_limit': [40.0, 30.0], 'Lambda1': [450.0, 550.0],
           'Lambda2': [480.0, 530.0]}


def _stepped(name, steps=3):
    """Return a baseline (NOMINAL) after ``steps`` updates at a state off its reference."""
    from rfnn_control.core.trajectories import ReferenceSample
    cfg = load_config(overrides={'controller_node': dict(NOMINAL, controller=name)})
    ctrl = make_controller(cfg['controller_node'])
    if PLANT_MODEL in ctrl.needs:
        from rfnn_control.core.plant import ArmPlant
        plant = ArmPlant(cfg['plant_node'])
        for _ in range(3):          # the bristles deflect: z ≠ 0
            plant.step((100.0, 30.0))
        ctrl.bind_plant(plant)
    ref = ReferenceSample((0.5, 0.5), (0.1, -0.1), (0.3, -0.2), (0.0, 0.0))
    for _ in range(steps):
        ctrl.update((0.5 - 1e-4, 0.5 + 2e-4), (0.12, -0.13), ref, Tf_true=(1.0, -1.0))
    return ctrl


@pytest.mark.parametrize('name', BASELINES)
def test_the_pack_holds_each_number_at_the_index_its_name_gives(name):
    """core/fast.py reads a baseline's pack only by these names: each gives what it names."""
    bl = baselines
    ctrl = _stepped(name)
    pk = ctrl.pack()
    g, n = pk.gains, NOMINAL
    assert tuple(g[0:2]) == (450.0, 550.0) and tuple(g[bl.LAMBDA2:bl.LAMBDA2 + 2]) == (
        480.0, 530.0)
    assert (g[bl.SIGN], g[bl.DT]) == (1.0, 1e-3)
    nominal = name != 'IDEAL'        # IDEAL's widths and model are the plant's, not packed
    widths = ((7.0, 2.0), (5.0, 1.0)) if nominal else ((0.0, 0.0), (0.0, 0.0))
    assert (tuple(g[bl.D_PLUS:bl.D_PLUS + 2]), tuple(g[bl.D_MINUS:bl.D_MINUS + 2])) == widths
    assert tuple(pk.model) == ((3.0, 0.9, 1.0, 0.8, 9.7) if nominal else (0.0,) * 5)
    if name == 'CT_LuGre':
        for i in range(2):
            o = bl.EXTRA + bl.LUGRE_STRIDE * i
            assert tuple(g[o:o + 8]) == (n['a_n'][i], n['sigma0_n'][i], n['sigma1_n'][i],
                                         n['sigma2_n'][i], n['Ts_n'][i], n['Tc_n'][i],
                                         n['qdot_s_n'][i], n['lugre_k'][i])
        assert len(g) == bl.EXTRA + 2 * bl.LUGRE_STRIDE
        assert tuple(pk.state) == tuple(ctrl.z_hat) and ctrl.z_hat[0] != ctrl.z_hat[1]
    if name == 'PID_FF':
        assert tuple(g[bl.OMEGA:bl.OMEGA + 2]) == (300.0, 200.0)
        assert tuple(g[bl.OMEGA3:bl.OMEGA3 + 2]) == (300.0 ** 3, 200.0 ** 3)
        assert tuple(g[bl.I_LIMIT:bl.I_LIMIT + 2]) == (40.0, 30.0)
        assert tuple(pk.state) == tuple(ctrl.integral) and ctrl.integral[0] != 0.0
    if name == 'IDEAL':
        assert len(g) == bl.EXTRA and len(pk.state) == 0


# states off the reference: a joint at rest (β = 0: ẑ's Euler step), commands of both signs
REF_Q, REF_QD, REF_QDD = (0.5, 0.7), (0.1, -0.1), (0.3, -0.2)
OFFSETS = [((-1e-4, 2e-4), (0.12, -0.13)), ((3e-4, -1e-4), (0.0, 0.2)),
           ((-2e-4, 1e-4), (-0.3, 0.0))] + [((-1e-4, 2e-4), (0.1, -0.1))] * 5 + [
           ((1e-3, -1e-3), (0.1, -0.1))]
STATES = [((REF_Q[0] + d[0], REF_Q[1] + d[1]), qd) for d, qd in OFFSETS]


def _v(q, qd, L1, L2):
    """Return y1, ẏ1, y2 of (15), (17) and v = q̈_d + Λ1 ẏ1 − Λ2 y2 + y1 (19), per joint."""
    y1 = [REF_Q[i] - q[i] for i in range(2)]
    y1d = [REF_QD[i] - qd[i] for i in range(2)]
    y2 = [qd[i] - L1[i] * y1[i] - REF_QD[i] for i in range(2)]
    return y1, y1d, y2, [REF_QDD[i] + L1[i] * y1d[i] - L2[i] * y2[i] + y1[i] for i in range(2)]


def _model(arm, q, qd, v):
    """Return M(q) v + C(q, q̇) q̇ + G(q) (core/dynamics)."""
    from rfnn_control.core.dynamics import coriolis, gravity, mass_matrix
    m11, m12, m22 = mass_matrix(arm, q[1])
    c, g = coriolis(arm, q[1], qd[0], qd[1]), gravity(arm, q[0], q[1])
    return [m11 * v[0] + m12 * v[1] + c[0] + g[0], m12 * v[0] + m22 * v[1] + c[1] + g[1]]


def _run(name):
    """Yield (controller, state, its signals by name, the estimates before) over STATES."""
    from rfnn_control.core.trajectories import ReferenceSample
    ctrl = _stepped(name, steps=0)
    ref = ReferenceSample(REF_Q, REF_QD, REF_QDD, (0.0, 0.0))
    for q, qd in STATES:
        before = (list(getattr(ctrl, 'z_hat', ())), list(getattr(ctrl, 'integral', ())))
        tf = (1.5 * qd[0] + 0.5, -2.0 * qd[1] - 0.25)
        tau = ctrl.update(q, qd, ref, Tf_true=tf)
        sig = dict(zip(ctrl.signal_names, ctrl.signals()))
        assert (sig['tau_d_1'], sig['tau_d_2']) == tau
        yield ctrl, q, qd, tf, sig, before


def _pair(sig, name):
    return [sig[f'{name}_1'], sig[f'{name}_2']]


def test_ct_lugre_commands_the_computed_torque_with_the_lugre_observers_friction():
    """τd = D̂⁻¹(M̂ v + Ĉ q̇ + Ĝ + F̂), F̂ = σ0 ẑ + σ1 dẑ/dt + σ2 q̇ (Canudas de Wit 1995)."""
    from rfnn_control.core.deadzone import precompensate
    from rfnn_control.core.dynamics import ArmParameters
    n, dt = NOMINAL, 1e-3
    arm = ArmParameters(n['m1_n'], n['m2_n'], 1.0, 0.8, n['g_n'])
    branches, signs, starts = set(), set(), []
    for ctrl, q, qd, _, sig, (z, _) in _run('CT_LuGre'):
        starts.append(z)
        y1, _, y2, v = _v(q, qd, n['Lambda1'], n['Lambda2'])
        u_model = _model(arm, q, qd, v)
        f, z_next = [], []
        for i in range(2):
            names = ('sigma0_n', 'sigma1_n', 'sigma2_n', 'a_n', 'lugre_k')
            s0, s1, s2, a, k = (n[p][i] for p in names)
            g = n['Tc_n'][i] + (n['Ts_n'][i] - n['Tc_n'][i]) * math.exp(
                -(qd[i] / n['qdot_s_n'][i]) ** 2)                     # Stribeck g(q̇)
            beta = a * s0 * abs(qd[i]) / g
            zdot = qd[i] - beta * z[i] - k * y2[i]
            f.append(s0 * z[i] + s1 * zdot + s2 * qd[i])
            drive = qd[i] - k * y2[i]       # dẑ/dt = drive − β ẑ, solved over dt
            branches.add(beta == 0.0)
            z_next.append(z[i] + drive * dt if beta == 0.0 else
                          z[i] * math.exp(-beta * dt)
                          + drive * (1.0 - math.exp(-beta * dt)) / beta)
        u = [u_model[i] + f[i] for i in range(2)]
        tau = [precompensate(u[i], n['deadzone_plus_n'][i], n['deadzone_minus_n'][i])
               for i in range(2)]
        signs |= {(i, u[i] > 0.0) for i in range(2)}
        want = {'u_bs': u_model, 'u_rfnn': [0.0, 0.0], 'u_f': f, 'u_r': [0.0, 0.0], 'u': u,
                'tau_d': tau, 'y1': y1, 'y2': y2, 'sigma0_hat': n['sigma0_n'],
                'sigma3_hat': [n['sigma0_n'][i] * n['sigma1_n'][i] for i in range(2)],
                'sigma4_hat': [n['sigma1_n'][i] + n['sigma2_n'][i] for i in range(2)],
                'a_hat': n['a_n'], 'z_hat': z, 'Tf_hat': f,
                'd_plus_hat': n['deadzone_plus_n'], 'd_minus_hat': n['deadzone_minus_n']}
        for name, w in want.items():
            assert _pair(sig, name) == pytest.approx(w, rel=1e-12, abs=1e-12), name
        assert ctrl.z_hat == pytest.approx(z_next, rel=1e-12, abs=1e-15)
    assert branches == {True, False} and len(signs) == 4     # both widths on both joints
    assert starts[0] == [0.0, 0.0]                           # the observer starts at rest


def test_pid_ff_commands_its_pole_placed_pid_with_the_nominal_feedforward():
    """τd = D̂⁻¹(M̂(q_d) q̈_d + Ĝ(q_d) + K_p y1 + K_d ẏ1 + K_i ∫y1), (s + ω)³ on M̂_ii(q_d)."""
    from rfnn_control.core.deadzone import precompensate
    from rfnn_control.core.dynamics import ArmParameters, gravity, mass_matrix
    n, dt = NOMINAL, 1e-3
    arm = ArmParameters(n['m1_n'], n['m2_n'], 1.0, 0.8, n['g_n'])
    m11, m12, m22 = mass_matrix(arm, REF_Q[1])
    grav = gravity(arm, *REF_Q)
    ff = (m11 * REF_QDD[0] + m12 * REF_QDD[1] + grav[0],
          m12 * REF_QDD[0] + m22 * REF_QDD[1] + grav[1])
    clamped, signs, starts = set(), set(), []
    for ctrl, q, qd, _, sig, (_, integral) in _run('PID_FF'):
        starts.append(integral)
        y1, y1d, y2, _ = _v(q, qd, n['Lambda1'], n['Lambda2'])
        u_model, u_int, nxt = [], [], []
        for i, J in enumerate((m11, m22)):
            w, lim = n['pid_omega'][i], n['pid_integral_limit'][i]
            kp, kd, ki = 3.0 * J * w * w, 3.0 * J * w, J * w ** 3
            u_model.append(ff[i] + kp * y1[i] + kd * y1d[i])
            u_int.append(min(max(ki * integral[i], -lim), lim))
            nxt.append(min(max(integral[i] + y1[i] * dt, -lim / ki), lim / ki))
            clamped.add((i, abs(nxt[i]) == lim / ki))        # ∫y1 at its bound
        u = [u_model[i] + u_int[i] for i in range(2)]
        tau = [precompensate(u[i], n['deadzone_plus_n'][i], n['deadzone_minus_n'][i])
               for i in range(2)]
        signs |= {(i, u[i] > 0.0) for i in range(2)}
        zero = [0.0, 0.0]
        want = {'u_bs': u_model, 'u_rfnn': zero, 'u_f': zero, 'u_r': u_int, 'u': u,
                'tau_d': tau, 'y1': y1, 'y2': y2, 'sigma0_hat': zero, 'sigma3_hat': zero,
                'sigma4_hat': zero, 'a_hat': zero, 'z_hat': zero, 'Tf_hat': zero,
                'd_plus_hat': n['deadzone_plus_n'], 'd_minus_hat': n['deadzone_minus_n']}
        for name, w in want.items():
            assert _pair(sig, name) == pytest.approx(w, rel=1e-12, abs=1e-12), name
        assert ctrl.integral == pytest.approx(nxt, rel=1e-12, abs=1e-18)
    assert (0, True) in clamped and (1, False) in clamped      # joint 1 winds up to its clamp
    assert len(signs) == 4 and starts[0] == [0.0, 0.0]         # ∫y1 starts at 0


def test_ideal_commands_the_law_19_with_the_plants_true_model_friction_and_deadzone():
    """τd = D⁻¹(M v + C q̇ + G + T_f) with the bound plant's arm, widths and T_f."""
    from rfnn_control.core.deadzone import precompensate
    n, signs = NOMINAL, set()
    for ctrl, q, qd, tf, sig, _ in _run('IDEAL'):
        plant = ctrl.plant
        y1, _, y2, v = _v(q, qd, n['Lambda1'], n['Lambda2'])
        u_model = _model(plant.arm, q, qd, v)
        u = [u_model[i] + tf[i] for i in range(2)]
        dp, dm = plant.d_plus, plant.d_minus
        assert dp[0] != dm[0] and dp != list(n['deadzone_plus_n'])
        assert 0.0 not in (plant.state.z1, plant.state.z2)
        tau = [precompensate(u[i], dp[i], dm[i]) for i in range(2)]
        signs |= {(i, u[i] > 0.0) for i in range(2)}
        zero = [0.0, 0.0]
        want = {'u_bs': u_model, 'u_rfnn': zero, 'u_f': list(tf), 'u_r': zero, 'u': u,
                'tau_d': tau, 'y1': y1, 'y2': y2, 'sigma0_hat': zero, 'sigma3_hat': zero,
                'sigma4_hat': zero, 'a_hat': zero, 'Tf_hat': list(tf),
                'z_hat': [plant.state.z1, plant.state.z2], 'd_plus_hat': dp,
                'd_minus_hat': dm}
        for name, w in want.items():
            assert _pair(sig, name) == pytest.approx(w, rel=1e-12, abs=1e-12), name
    assert len(signs) == 4


def test_ideal_refuses_to_run_without_either_the_plant_or_its_true_friction():
    from rfnn_control.core.trajectories import ReferenceSample
    ref = ReferenceSample(REF_Q, REF_QD, REF_QDD, (0.0, 0.0))
    bound = _stepped('IDEAL', steps=0)
    unbound = make_controller(load_config(overrides={'controller_node': {
        'controller': 'IDEAL'}})['controller_node'])
    for ctrl, tf in ((bound, None), (unbound, (1.0, 1.0)), (unbound, None)):
        with pytest.raises(ValueError, match="'IDEAL' needs the plant's true model"):
            ctrl.update(REF_Q, REF_QD, ref, Tf_true=tf)
    bound.update(REF_Q, REF_QD, ref, Tf_true=(1.0, 1.0))     # both: it runs
