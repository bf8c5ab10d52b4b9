"""Baselines beyond the paper (core/control/baselines.py): CT_LuGre, PID_FF, IDEAL, closed loop."""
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
        ctrl.bind_plant(ArmPlant(cfg['plant_node']))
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
