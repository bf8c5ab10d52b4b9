"""
The compiled metrics-only loop (core/fast.py) runs the baselines and conditions as logged.

Every baseline (CT_LuGre, PID_FF, IDEAL) in every case, with default and with
changed nominal models, gains, clamps, plants and references: the metrics of
``fast.run_metrics`` must equal those of ``simulate()`` to the bit, and so
must the step at which a diverging run stops. Every controller under each
real-arm condition (encoder, velocity estimate, noise, command delay, actuator
lag, all at once) likewise. The paper variants' equality is in test_study.py.
"""
import pytest

from rfnn_control.core import fast
from rfnn_control.core.control.registry import BASELINES
from rfnn_control.core.params import load_config
from rfnn_control.core.simulation import simulate

DURATION = 3.2      # s: past Case III_i's impulse (1 s) and its m2 x 20 (3 s)
VARIANTS = {
    'paper.yaml': {},
    # wrong nominal model and friction, a faster observer, other nominal widths
    'nominal': {'controller_node': {'m1_n': 3.0, 'm2_n': 1.0, 'g_n': 9.7,
                                    'sigma0_n': [600.0, 400.0], 'sigma1_n': [0.8, 0.5],
                                    'a_n': [0.5, 0.7], 'lugre_k': [50.0, 20.0],
                                    'deadzone_plus_n': [8.0, 2.0],
                                    'deadzone_minus_n': [5.0, 1.0],
                                    'Lambda1': [300.0, 400.0], 'Lambda2': [450.0, 350.0]}},
    # the integral clamp engaged all the time, other bandwidths
    'clamp': {'controller_node': {'pid_integral_limit': [0.5, 0.2],
                                  'pid_omega': [300.0, 200.0]}},
    # a robustness draw: another plant (IDEAL must follow it), line reference, 3 substeps
    'plant': {'plant_node': {'sigma0': [900.0, 400.0], 'Ts': [30.0, 20.0], 'm2': 1.5,
                             'deadzone_plus': [12.0, 1.0], 'deadzone_minus': [3.0, 6.0],
                             'substeps': 3},
              'trajectory_node': {'reference': 'line'}},
}


def _equal(a, b):
    return all(a[k] == b[k] or (a[k] != a[k] and b[k] != b[k]) for k in a)


def _overrides(controller, case, extra):
    ov = {k: dict(v) for k, v in extra.items()}
    ov.setdefault('controller_node', {})['controller'] = controller
    ov.setdefault('plant_node', {})['case'] = case
    return ov


@pytest.mark.parametrize('case', ['I', 'II', 'III_i', 'III_ii'])
@pytest.mark.parametrize('controller', BASELINES)
def test_compiled_baseline_equals_logged_path(controller, case):
    for name, extra in VARIANTS.items():
        ov = _overrides(controller, case, extra)
        cfg = load_config(overrides=ov)
        assert fast.unsupported(cfg, load_config()) is None
        a = fast.run_metrics(cfg, DURATION, case)
        b = fast.metrics_of(simulate(case, controller, DURATION, overrides=ov))
        assert a['steps'] == b['steps'] and (a['steps'] == 3201 or name != 'paper.yaml')
        assert _equal(a, b), (controller, case, name, a, b)


@pytest.mark.parametrize('controller, gains', [
    ('PID_FF', {'pid_omega': [3000.0, 3000.0]}),
    ('CT_LuGre', {'Lambda1': [5000.0, 5000.0], 'Lambda2': [5000.0, 5000.0]}),
    ('IDEAL', {'Lambda1': [5000.0, 5000.0], 'Lambda2': [5000.0, 5000.0]}),
])
def test_compiled_baseline_diverges_as_logged(controller, gains):
    ov = {'controller_node': {'controller': controller, **gains}}
    a = fast.run_metrics(load_config(overrides=ov), 1.0)
    b = fast.metrics_of(simulate('I', controller, 1.0, overrides=ov))
    assert a['diverged'] and b['diverged'] and a['steps'] == b['steps'] < 1001
    assert _equal(a, b), (a, b)


def test_baselines_track_in_the_compiled_loop():
    # the loop is not trivially equal: the three baselines differ, and track Case I
    rms = {c: fast.run_metrics(load_config(overrides={'controller_node': {'controller': c}}),
                               2.0)['rms_after_1'] for c in BASELINES}
    assert len(set(rms.values())) == 3 and all(0.0 < v < 1e-4 for v in rms.values()), rms
    assert rms['IDEAL'] < rms['CT_LuGre']


CONDITIONS = {
    'encoder': {'encoder_counts_per_rev': 4096},
    'difference': {'velocity_estimate': 'difference'},
    'filtered': {'velocity_estimate': 'filtered', 'velocity_filter_hz': 200.0},
    'noise': {'position_noise_std': 1e-5, 'noise_seed': 3},
    'delay': {'command_delay_steps': 2},
    'lag': {'actuator_lag_s': 0.002},
    'all': {'encoder_counts_per_rev': 65536, 'velocity_estimate': 'filtered',
            'position_noise_std': 1e-6, 'command_delay_steps': 1, 'actuator_lag_s': 0.001,
            'substeps': 3},
}


@pytest.mark.parametrize('condition', CONDITIONS)
@pytest.mark.parametrize('controller', ('PD', 'RFNN', 'RFNN_WFO', 'RFNN_WDO', 'RFNN_WDFO')
                         + BASELINES)
def test_compiled_conditions_equal_logged_path(controller, condition):
    # the realtime gains (Λ = 100), which survive a delay; Case III_i: impulse at 1 s
    ov = {'plant_node': dict(CONDITIONS[condition], case='III_i'),
          'controller_node': {'controller': controller, 'Lambda1': [100.0, 100.0],
                              'Lambda2': [100.0, 100.0]}}
    if controller == 'RFNN_WDFO':
        ov['controller_node']['friction_adaptation'] = 'oracle'   # T_f of the true state
    cfg = load_config(overrides=ov)
    assert fast.unsupported(cfg, load_config()) is None
    a = fast.run_metrics(cfg, 1.2, 'III_i')
    b = fast.metrics_of(simulate('III_i', controller, 1.2, overrides=ov))
    assert a['steps'] == b['steps'] and _equal(a, b), (a, b)


def test_compiled_delay_diverges_as_logged_at_the_paper_gains():
    ov = {'plant_node': {'command_delay_steps': 1}, 'controller_node': {'controller': 'RFNN'}}
    a = fast.run_metrics(load_config(overrides=ov), 1.0)
    b = fast.metrics_of(simulate('I', 'RFNN', 1.0, overrides=ov))
    assert a['diverged'] and a['steps'] == b['steps'] < 1001 and _equal(a, b), (a, b)


def test_error_metrics_are_of_the_true_angles():
    # a coarse encoder: the measured error is quantized, the metric is of the true q
    ov = {'plant_node': {'encoder_counts_per_rev': 4096},
          'controller_node': {'controller': 'PID_FF'}}
    a = fast.run_metrics(load_config(overrides=ov), 1.0)
    res = simulate('I', 'PID_FF', 1.0, overrides=ov)
    measured = (res['qref_1'] - res['q_1']) ** 2
    assert a['rms_1'] == fast.metrics_of(res)['rms_1'] != measured.mean() ** 0.5


def test_every_pack_puts_each_named_number_where_the_loop_reads_it():
    # the loop reads the packs by these names only: a layout drifting from them would
    # step a wrong gain, and the bit-equality tests see that only for values that differ
    from rfnn_control.core.control import backstepping as bs, baselines as bl
    from rfnn_control.core.control.base import LAMBDA1
    from rfnn_control.core.system import build
    cfg = load_config()
    c = cfg['controller_node']
    c.update(Lambda1=[11.0, 12.0], Lambda2=[21.0, 22.0], M_bar=[0.3, 0.4], r=[1.5, 1.6],
             y2_scale=[0.01, 0.02], pid_omega=[31.0, 32.0], pid_integral_limit=[41.0, 42.0],
             lugre_k=[5.0, 6.0], effort_limits=[7.0, 8.0], effort_rate_limits=[900.0, 950.0],
             approach_time=0.25)
    for name in ('RFNN_WDFO', 'CT_LuGre', 'PID_FF', 'IDEAL'):
        c['controller'] = name
        plant, ctrl, _ = build(cfg)
        g = ctrl.pack().gains
        assert tuple(g[LAMBDA1:LAMBDA1 + 2]) == (11.0, 12.0), name
        if name == 'RFNN_WDFO':
            assert tuple(g[bs.LAMBDA2:bs.LAMBDA2 + 2]) == (21.0, 22.0)
            assert tuple(g[bs.M_BAR:bs.M_BAR + 2]) == (0.3, 0.4)
            k_r = tuple((r * r + 1) / (2 * r * r) for r in (1.5, 1.6))      # (45)
            assert tuple(g[bs.K_R:bs.K_R + 2]) == k_r
            assert tuple(g[bs.Y2_SCALE:bs.Y2_SCALE + 2]) == (0.01, 0.02)
            assert g[bs.ETA_DT] == c['eta'] * cfg['plant_node']['dt']
            assert tuple(g[bs.DZ_J:bs.DZ_J + 2]) == (c['J_deadzone'],) * 2
            assert tuple(ctrl.pack().flags[[bs.USE_RFNN, bs.USE_FO, bs.USE_DO]]) == (1, 1, 1)
        else:
            assert tuple(g[bl.LAMBDA2:bl.LAMBDA2 + 2]) == (21.0, 22.0)
            assert g[bl.DT] == cfg['plant_node']['dt'] and g[bl.SIGN] == 1.0
        if name == 'PID_FF':
            assert tuple(g[bl.OMEGA:bl.OMEGA + 2]) == (31.0, 32.0)
            assert tuple(g[bl.OMEGA3:bl.OMEGA3 + 2]) == (31.0 ** 3, 32.0 ** 3)
            assert tuple(g[bl.I_LIMIT:bl.I_LIMIT + 2]) == (41.0, 42.0)
        if name == 'CT_LuGre':
            k = bl.EXTRA + bl.LUGRE_STRIDE * 1 + 7          # joint 2's observer gain
            assert g[k] == 6.0
    from rfnn_control.core import shaping as sh
    from rfnn_control.core.shaping import Shaping
    s = Shaping(c).pack()
    assert s[sh.APPROACH_T] == 0.25 and s[sh.STARTED] == 0.0 and s[sh.LIMITS_OFF] == 0.0
    assert tuple(s[sh.EFFORT_LIMIT:sh.EFFORT_LIMIT + 2]) == (7.0, 8.0)
    assert tuple(s[sh.RATE_LIMIT:sh.RATE_LIMIT + 2]) == (900.0, 950.0)
    assert len(s) == sh.PREVIOUS + 2
