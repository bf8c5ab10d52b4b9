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
