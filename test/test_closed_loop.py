"""
Closed-loop behaviour of the controllers and their estimators (MODEL.md §4-6).

Bounds sit near the measured behaviour (the figures below, with a stated margin), so a
controller that stops learning, or tracks like the next-best one, fails them.
"""
import functools

import numpy as np
import pytest
from rfnn_control.core.control.backstepping import BacksteppingController
from rfnn_control.core.params import load_cases, load_config, ParameterError
from rfnn_control.core.plant import ArmPlant
from rfnn_control.core.simulation import rms, simulate

TRUE = {'sigma0': [775.0, 523.0], 'sigma4': [52.8, 17.0]}
RFNN_VARIANTS = ('RFNN', 'RFNN_WFO', 'RFNN_WDO', 'RFNN_WDFO')
# Case I, 1 s, config/paper.yaml, measured 2026-05 (UTC; deterministic, bit-equal run to
# run): max |y1| over the run, and max |y1| per joint after 0.5 s
MEASURED = {'PD': (1.149e-4, (1.149e-4, 4.50e-5)),
            'RFNN': (8.77e-5, (2.93e-7, 7.35e-7)),
            'RFNN_WFO': (8.73e-5, (5.00e-8, 1.40e-7)),
            'RFNN_WDO': (7.44e-5, (1.71e-7, 1.06e-7)),
            'RFNN_WDFO': (7.41e-5, (2.91e-8, 1.81e-8))}
MARGIN = 3.0       # a bound is the measured value times this
BEATS_PD = 20.0    # every RFNN variant's tail error is this many times below PD's, per joint
OBSERVER = {1: 0.0300, 2: 0.0149}   # measured max |ẑ − z| / max |z| per joint (WFO, WDFO)


@functools.lru_cache(maxsize=None)
def case_one(controller, eta=None):
    """Return (max |y1|, tail max |y1| per joint, run) of Case I over 1 s, once per module."""
    ov = {} if eta is None else {'controller_node': {'eta': eta}}
    r = simulate('I', controller, duration=1.0, overrides=ov)
    assert not r.diverged
    e = np.abs(r.error())
    return float(e.max()), tuple(e[500:].max(axis=0)), r


@pytest.mark.parametrize('controller', list(MEASURED))
def test_each_controller_keeps_case_I_bounded_and_tracking_near_its_measured_error(controller):
    worst, tail, _ = case_one(controller)
    m_worst, m_tail = MEASURED[controller]
    assert worst < 1.2 * m_worst               # the start-up transient (the same for all)
    for j in (0, 1):
        assert tail[j] < MARGIN * m_tail[j], (controller, j, tail[j])


@pytest.mark.parametrize('controller', RFNN_VARIANTS)
def test_every_rfnn_variant_beats_pd_by_a_clear_factor(controller):
    _, pd, _ = case_one('PD')
    _, tail, r = case_one(controller)
    _, _, r_pd = case_one('PD')
    for j in (0, 1):
        assert tail[j] * BEATS_PD < pd[j], (controller, j, tail[j], pd[j])
        # the RMS of Table 3 too, after the first 0.2 s
        assert rms(r.error()[200:, j]) * BEATS_PD < rms(r_pd.error()[200:, j])


def test_an_rfnn_that_does_not_learn_fails_the_rfnn_bound():
    """η = 0: the network's initial output only; it tracks like PD, not like the RFNN."""
    _, tail, _ = case_one('RFNN', eta=0.0)
    bound = [MARGIN * t for t in MEASURED['RFNN'][1]]
    assert tail[0] > 100 * bound[0] and tail[1] > 10 * bound[1], tail


def test_runs_are_bit_identical_with_the_same_seed_and_differ_with_another():
    a = simulate('I', 'RFNN_WDFO', 0.3)
    b = simulate('I', 'RFNN_WDFO', 0.3)
    c = simulate('I', 'RFNN_WDFO', 0.3, overrides={'controller_node': {'seed': 7}})
    for name in a.signals:
        assert np.array_equal(a[name], b[name]), name
    assert not np.array_equal(a['u_rfnn_1'], c['u_rfnn_1'])


def test_deadzone_estimate_moves_from_zero_toward_the_true_width():
    r = simulate('I', 'RFNN_WDO', 1.0)
    d = r['d_plus_hat_1']
    assert d[0] == 0.0
    # true d1+ = 60.5 Nm (Table 2). u1 never changes sign on the circle, so the
    # width and the RFNN's bias share one constant offset (docs/model.md): the
    # estimate approaches the width without being pinned to it
    assert abs(d[-1] - 60.5) < 0.33 * 60.5
    assert np.max(np.abs(r['d_plus_hat_2'])) < 10.0   # joint 2 has no deadzone


@pytest.mark.parametrize('controller', ['RFNN_WFO', 'RFNN_WDFO'])
def test_friction_observer_state_follows_the_true_bristle_state(controller):
    r = case_one(controller)[2]
    for i in (1, 2):
        z, zh = r[f'z_{i}'], r[f'z_hat_{i}']
        assert np.max(np.abs(zh - z)) < 1.5 * OBSERVER[i] * np.max(np.abs(z)), i


@functools.lru_cache(maxsize=1)
def oracle_run():
    """Case I, 3 s, RFNN_WDFO with the printed T̃_f-driven laws."""
    return simulate('I', 'RFNN_WDFO', 3.0,
                    overrides={'controller_node': {'friction_adaptation': 'oracle'}})


@pytest.mark.parametrize('name,index',
                         [('sigma0', 0), ('sigma0', 1), ('sigma4', 0), ('sigma4', 1)])
def test_friction_estimates_move_toward_their_true_values_with_the_printed_laws(name, index):
    """The printed T~f-driven laws (oracle, simulation only) identify σ0 and σ4."""
    r = oracle_run()
    est = r[f'{name}_hat_{index + 1}']
    truth = TRUE[name][index]
    # measured 2026-05: 37 %, 17 % (σ̂0) and 71 %, 66 % (σ̂4) of the initial error left
    # after 3 s; the bound adds 10 % of the initial error. σ̂3 and â barely move in this
    # loop (the circle's slow joints excite them little): test_estimators.py has their law
    left = {('sigma0', 0): 0.37, ('sigma0', 1): 0.17, ('sigma4', 0): 0.71,
            ('sigma4', 1): 0.66}[name, index]
    assert abs(est[-1] - truth) < (left + 0.1) * abs(est[0] - truth)


def _run_with(params_update, duration=1.0, case='I', controller='RFNN_WDFO'):
    """Run with controller parameters that validation would refuse (wrong signs)."""
    cfg = load_config(overrides={'controller_node': {'controller': controller}})
    cp = dict(cfg['controller_node'], **params_update)
    plant = ArmPlant(cfg['plant_node'], load_cases()[case])
    ctrl = BacksteppingController(cp)
    from rfnn_control.core.trajectories import make_reference
    ref = make_reference(cfg['trajectory_node'])
    worst = 0.0
    for k in range(int(duration / 1e-3)):
        s, r = plant.state, ref.sample(k * 1e-3)
        tau = ctrl.update((s.q1, s.q2), (s.v1, s.v2), r, plant.friction_torque())
        worst = max(worst, abs(r.q[0] - s.q1), abs(r.q[1] - s.q2))
        if worst > 1e-2:
            return worst
        try:
            plant.step(tau)
        except FloatingPointError:
            return float('inf')
    return worst


@pytest.mark.parametrize('law,wrong', [
    ('RFNN learning (43)-(44), (70)-(73)', {'eta': -0.5}),
    ('deadzone width (46)', {'J_deadzone': -1.0e5}),
    ('backstepping feedback (19)', {'Lambda2': [-500.0, -500.0]}),
])
def test_a_law_with_the_wrong_sign_makes_the_loop_fail(law, wrong):
    right = _run_with({})
    bad = _run_with(wrong)
    assert right < 1e-4
    # 10x: projection (d̂ in [0, d_max]) keeps a wrong deadzone law bounded
    assert bad > 10 * right, f'{law}: flipping its sign did not hurt ({bad:.2e} vs {right:.2e})'


def test_case_data_are_applied_to_the_plant():
    cfg = load_config()
    cases = load_cases()
    p2 = ArmPlant(cfg['plant_node'], cases['II'])
    assert p2.friction[0].sigma0 == pytest.approx(1.5 * 775.0)
    assert p2.d_plus == [pytest.approx(1.5 * 60.5), 0.0]
    assert p2.d_minus[0] == 55.7
    p3 = ArmPlant(cfg['plant_node'], cases['III_i'])
    for _ in range(1000):          # steps k = 0..999 cover [0, 1) s
        p3.step((0.0, 0.0))
    v_before = p3.state.v2
    p3.step((0.0, 0.0))          # the step over [1.000, 1.001) carries the 2500 Nm impulse
    assert p3.state.v2 - v_before < -1.0
    for _ in range(2000):
        p3.step((0.0, 0.0))
    assert p3.arm.m2 == pytest.approx(20 * 0.75)


def test_bad_parameters_are_refused_naming_parameter_and_value():
    with pytest.raises(ParameterError, match=r"'sigma0'.*-1"):
        load_config(overrides={'plant_node': {'sigma0': [-1.0, 523.0]}})
    with pytest.raises(ParameterError, match=r"'a'.*1\.5"):
        load_config(overrides={'plant_node': {'a': [1.5, 0.5]}})
    with pytest.raises(ParameterError, match=r"'controller'.*'FOO'"):
        load_config(overrides={'controller_node': {'controller': 'FOO'}})
    with pytest.raises(ParameterError, match=r"'Lambda1'.*length 3"):
        load_config(overrides={'controller_node': {'Lambda1': [1.0, 2.0, 3.0]}})
    with pytest.raises(ParameterError, match='unknown parameter'):
        load_config(overrides={'plant_node': {'sigma_zero': 1.0}})
