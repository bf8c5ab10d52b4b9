"""
What a reader of /rfnn_controller/signals can check: every recorded signal obeys its law.

From a run's recorded state, reference and signals alone (SimResult: what a bag holds),
each step's y1, y2 (15), (17), u_bs (19), u_r (45), û_f = T̂_f (26), u (32), τd (28) and
each step-to-step change of the estimates (46)-(50) are recomputed from the paper's
formulas restated here, for PD and the four RFNN variants, in a case whose load makes
joint 2's command change sign (both selector branches of (46) run). The signals carry
the estimates a command used, i.e. before that step's learning.
"""
import functools
import math

import numpy as np
import pytest

from rfnn_control.core.deadzone import precompensate
from rfnn_control.core.params import load_config
from rfnn_control.core.simulation import simulate

DT = 1e-3
P = load_config()['controller_node']


# each joint its own gains, so a law that took the other joint's would show
GAINS = {'Lambda1': [450.0, 550.0], 'Lambda2': [480.0, 530.0], 'M_bar': [3.9, 0.5],
         'r': [0.5, 0.6]}
P = dict(P, **GAINS)
# the variants by their names (the paper's): the RFNN, the friction observer (FO) and the
# deadzone estimator (DO) each on or off
VARIANTS = {'PD': (False, False, False), 'RFNN': (True, False, False),
            'RFNN_WFO': (True, True, False), 'RFNN_WDO': (True, False, True),
            'RFNN_WDFO': (True, True, True)}


@functools.lru_cache(maxsize=None)
def run(controller):
    """Return a 0.4 s run of Case III_ii (a sinusoidal load on joint 2), recorded."""
    return simulate('III_ii', controller, duration=0.4,
                    overrides={'controller_node': dict(GAINS)})


def sig(r, name, j):
    return r[f'{name}_{j + 1}']


@pytest.mark.parametrize('controller', list(VARIANTS))
def test_the_recorded_command_is_the_law_of_its_variant(controller):
    use_rfnn, use_fo, use_do = VARIANTS[controller]
    r = run(controller)
    for j in range(2):
        q, qd = sig(r, 'q', j), sig(r, 'qd', j)
        qr, qdr, qddr = sig(r, 'qref', j), sig(r, 'qdref', j), sig(r, 'qddref', j)
        L1, L2, Mb = P['Lambda1'][j], P['Lambda2'][j], P['M_bar'][j]
        y1 = qr - q                                                        # (15)
        y2 = qd - L1 * y1 - qdr                                            # (17)
        assert np.array_equal(sig(r, 'y1', j), y1) and np.allclose(sig(r, 'y2', j), y2,
                                                                   rtol=0, atol=1e-12)
        ff = qddr if use_rfnn else 0.0
        u_bs = Mb * (ff + L1 * (qdr - qd) - L2 * y2 + y1)                  # (19)
        assert np.allclose(sig(r, 'u_bs', j), u_bs, rtol=1e-12, atol=1e-9)
        k_r = (P['r'][j] ** 2 + 1.0) / (2.0 * P['r'][j] ** 2)
        u_r = -k_r * y2 if use_rfnn else 0.0 * y2                          # (45)
        assert np.allclose(sig(r, 'u_r', j), u_r, rtol=1e-12, atol=1e-12)
        u_f = sig(r, 'Tf_hat', j) if use_fo else 0.0 * y2                  # (26) in (32)
        assert np.array_equal(sig(r, 'u_f', j), u_f)
        if not use_fo:      # no observer: its signals keep their initial values
            assert not sig(r, 'Tf_hat', j).any() and not sig(r, 'z_hat', j).any()
            for n in ('sigma0', 'sigma3', 'sigma4', 'a'):
                assert np.all(sig(r, f'{n}_hat', j) == P[f'{n}_hat0'][j]), n
        if not use_do:
            assert not sig(r, 'd_plus_hat', j).any() and not sig(r, 'd_minus_hat', j).any()
        u_rfnn = sig(r, 'u_rfnn', j)
        assert (np.abs(u_rfnn).max() > 1e-3) == use_rfnn
        u = sig(r, 'u_bs', j) + u_rfnn + sig(r, 'u_f', j) + sig(r, 'u_r', j)  # (32)
        assert np.allclose(sig(r, 'u', j), u, rtol=1e-12, atol=1e-9)
        dp, dm = sig(r, 'd_plus_hat', j), sig(r, 'd_minus_hat', j)
        tau_d = [precompensate(a, b, c, P['precomp_smoothing']) for a, b, c in
                 zip(sig(r, 'u', j), dp, dm)] if use_do else sig(r, 'u', j)   # (28)
        assert np.array_equal(sig(r, 'tau_d', j), tau_d)
        assert not use_do or j == 1 or dp.max() > 10.0      # joint 1's d+ = 60.5 Nm learns


def stribeck_n(j, v):
    r = v / P['qdot_s_n'][j]
    return P['Tc_n'][j] + (P['Ts_n'][j] - P['Tc_n'][j]) * math.exp(-r * r)


@pytest.mark.parametrize('controller', ['RFNN_WFO', 'RFNN_WDFO'])
def test_the_friction_estimates_evolve_by_24_and_47_to_50(controller):
    r = run(controller)
    lo, hi = P['estimate_bounds']
    checked = 0
    for j in range(2):
        z, s0, s3, s4, a = (sig(r, n, j) for n in ('z_hat', 'sigma0_hat', 'sigma3_hat',
                                                   'sigma4_hat', 'a_hat'))
        qd, y2, tf = sig(r, 'qd', j), sig(r, 'y2', j), sig(r, 'Tf_hat', j)
        box = {n: (lo * P[f'{n}_hat0'][j], hi * P[f'{n}_hat0'][j])
               for n in ('sigma0', 'sigma3', 'sigma4')}
        for k in range(len(qd) - 1):
            v, e = qd[k], y2[k]
            h = abs(v) / stribeck_n(j, v)
            assert tf[k] == pytest.approx(s0[k] * z[k] - a[k] * s3[k] * h * z[k] + s4[k] * v,
                                          rel=1e-9, abs=1e-12)                     # (26)
            want = {'sigma0': s0[k] - DT * P['eta_sigma0'] * e * z[k],              # (47)
                    'sigma3': s3[k] + DT * P['eta_sigma3'] * e * a[k] * h * z[k],   # (48)
                    'sigma4': s4[k] - DT * P['eta_sigma4'] * e * v}                 # (49)
            for n, series in (('sigma0', s0), ('sigma3', s3), ('sigma4', s4)):
                assert series[k + 1] == pytest.approx(min(box[n][1], max(box[n][0], want[n])),
                                                      rel=1e-12), (n, k)
            a_next = a[k] + DT * P['eta_a'] * e * s3[k] * h * z[k]                  # (50)
            assert a[k + 1] == pytest.approx(min(1.0, max(0.0, a_next)), rel=1e-12, abs=1e-15)
            rho = a[k] * s0[k] * h                                                  # (24)
            z_next = (z[k] * math.exp(-rho * DT) + v * (1.0 - math.exp(-rho * DT)) / rho
                      if rho * DT > 1e-12 else z[k] + DT * v)
            assert z[k + 1] == pytest.approx(z_next, rel=1e-9, abs=1e-15)
            checked += 1
        assert np.ptp(s0) > 0 and np.ptp(s4) > 0 and np.ptp(s3) > 0 and np.ptp(a) > 0
    assert checked > 700


@pytest.mark.parametrize('controller', ['RFNN_WDO', 'RFNN_WDFO'])
def test_the_deadzone_widths_learn_by_46_from_the_previous_commands_sign(controller):
    r = run(controller)
    J = P['J_deadzone']
    branches = set()
    for j in range(2):
        dp, dm, u, y2 = (sig(r, n, j) for n in ('d_plus_hat', 'd_minus_hat', 'u', 'y2'))
        assert dp[0] == P['d_hat0'][j] and dm[0] == P['d_hat0'][j]
        for k in range(1, len(u) - 1):
            plus = u[k - 1] >= 0.0      # the width that shaped the command y2(t_k) answers
            branches.add(plus)
            d_max = P['d_max'][j]
            if plus:
                want = (min(d_max, max(0.0, dp[k] - DT * J * y2[k])), dm[k])
            else:
                want = (dp[k], min(d_max, max(0.0, dm[k] + DT * J * y2[k])))
            assert (dp[k + 1], dm[k + 1]) == pytest.approx(want, rel=1e-12, abs=1e-12), k
        assert dp[1] == dp[0] and dm[1] == dm[0]      # step 0 has no previous command
    assert branches == {True, False}


@pytest.mark.parametrize('where', ['q0', 'q1', 'qd0', 'qd1', 'rq0', 'rq1', 'rqd0', 'rqd1',
                                   'rqdd0', 'rqdd1'])
@pytest.mark.parametrize('bad', [float('nan'), 2e4, -2e4, 1e4, -1e4])
def test_a_bad_state_or_reference_value_is_refused_before_anything_learns(where, bad):
    """Any one of the ten inputs non-finite or not below 1e4 in size: ValueError, no learning."""
    from rfnn_control.core.control.backstepping import BacksteppingController
    from rfnn_control.core.trajectories import ReferenceSample
    ctrl = BacksteppingController(dict(P, controller='RFNN_WDFO'))
    values = {k: 0.1 for k in ('q0', 'q1', 'qd0', 'qd1', 'rq0', 'rq1', 'rqd0', 'rqd1',
                               'rqdd0', 'rqdd1')}
    ok = dict(values, **{where: 9e3})               # large but allowed
    ctrl.update((ok['q0'], ok['q1']), (ok['qd0'], ok['qd1']),
                ReferenceSample((ok['rq0'], ok['rq1']), (ok['rqd0'], ok['rqd1']),
                                (ok['rqdd0'], ok['rqdd1']), (0.0, 0.0)), learn=False)
    before = ctrl.rfnn.parameter_vector().copy(), ctrl.observer.state.copy()
    values[where] = bad
    with pytest.raises(ValueError, match='non-finite or absurd'):
        ctrl.update((values['q0'], values['q1']), (values['qd0'], values['qd1']),
                    ReferenceSample((values['rq0'], values['rq1']),
                                    (values['rqd0'], values['rqd1']),
                                    (values['rqdd0'], values['rqdd1']), (0.0, 0.0)))
    assert np.array_equal(ctrl.rfnn.parameter_vector(), before[0])
    assert np.array_equal(ctrl.observer.state, before[1])


def test_the_network_sees_the_errors_squashed_by_their_scales(monkeypatch):
    """Inputs tanh(y1_1/s1), tanh(ẏ1_1/s2), tanh(y1_2/s3), tanh(ẏ1_2/s4)."""
    from rfnn_control.core import rfnn as rfnn_module
    seen = []
    real = rfnn_module.RFNN.forward

    def spy(self, x):
        seen.append(tuple(x))
        return real(self, x)
    monkeypatch.setattr(rfnn_module.RFNN, 'forward', spy)
    r = simulate('I', 'RFNN', duration=0.05)
    s = P['input_scale']
    for k in (0, 10, 50):
        y1 = (r['y1_1'][k], r['y1_2'][k])
        y1d = (r['qdref_1'][k] - r['qd_1'][k], r['qdref_2'][k] - r['qd_2'][k])
        want = (math.tanh(y1[0] / s[0]), math.tanh(y1d[0] / s[1]),
                math.tanh(y1[1] / s[2]), math.tanh(y1d[1] / s[3]))
        assert seen[k] == pytest.approx(want, rel=1e-12, abs=1e-15)
    assert max(abs(v) for x in seen for v in x) > 0.1     # the scales matter: not all ≈ 0


def test_learn_false_freezes_the_network_and_the_widths_but_not_the_observer():
    """update(learn=False) (command_path.LearningGate): no adaptation, the observer runs."""
    from rfnn_control.core.control.backstepping import BacksteppingController
    from rfnn_control.core.trajectories import ReferenceSample
    ctrl = BacksteppingController(dict(P, controller='RFNN_WDFO'))
    ref = ReferenceSample((0.5, 0.5), (0.1, -0.1), (0.0, 0.0), (0.0, 0.0))
    # errors small enough that (46) moves the widths well inside [0, d_max]
    q, qd = (0.5 - 1e-5, 0.5 + 1e-5), (0.1, -0.1)
    for k in range(3):                                   # learn: the widths move
        ctrl.update(q, qd, ref, effort=(5.0, -5.0))
    frozen = (ctrl.rfnn.parameter_vector().copy(),
              [(d.d_plus_hat, d.d_minus_hat) for d in ctrl.deadzones])
    observer = ctrl.observer.state.copy()
    for k in range(3):
        ctrl.update(q, qd, ref, effort=(5.0, -5.0), learn=False)
    assert np.array_equal(ctrl.rfnn.parameter_vector(), frozen[0])
    assert [(d.d_plus_hat, d.d_minus_hat) for d in ctrl.deadzones] == frozen[1]
    assert not np.array_equal(ctrl.observer.state, observer)
    assert any(w != (0.0, 0.0) for w in frozen[1])       # they had moved while learning
    assert all(0.0 <= w < 0.5 * P['d_max'][0] for ws in frozen[1] for w in ws)


@pytest.mark.parametrize('mode', ['fixed', 'identified'])
def test_the_predictor_forgets_the_commands_in_flight_once_at_a_gap(mode, monkeypatch):
    """learn=False after learning (a transport gap): one reset; learning states: none."""
    from rfnn_control.core.control.backstepping import BacksteppingController
    from rfnn_control.core.trajectories import ReferenceSample
    ctrl = BacksteppingController(dict(P, controller='RFNN', delay_compensation=mode,
                                       command_age=2e-3))
    resets = []
    monkeypatch.setattr(type(ctrl.predictor), 'reset', lambda self: resets.append(k))
    ref = ReferenceSample((0.5, 0.5), (0.1, -0.1), (0.0, 0.0), (0.0, 0.0))
    for k, learn in enumerate([True, True, True, False, False, True, True, False, True]):
        ctrl.update((0.49, 0.52), (0.12, -0.12), ref, learn=learn)
    assert resets == [3, 7]


@pytest.mark.parametrize('controller', list(VARIANTS))
def test_only_the_oracle_friction_laws_need_the_plants_true_friction(controller):
    """A controller node refuses what needs T_f (the oracle laws with an observer), no other."""
    from rfnn_control.core.control.backstepping import BacksteppingController
    from rfnn_control.core.control.base import TRUE_FRICTION
    from rfnn_control.ros.controller_node import refusal
    for adaptation, observer in (('y2', False), ('oracle', VARIANTS[controller][1])):
        cfg = dict(P, controller=controller, friction_adaptation=adaptation)
        ctrl = BacksteppingController(cfg)
        assert (TRUE_FRICTION in ctrl.needs) is observer
        assert (refusal(cfg, ctrl) is not None) is observer


def test_the_network_learns_from_y2_over_its_scale_per_joint(monkeypatch):
    """The RFNN's error signal is y2_i / y2_scale_i (each joint its own scale)."""
    from rfnn_control.core import rfnn as rfnn_module
    seen = []
    real = rfnn_module.RFNN.learn

    def spy(self, e, dt):
        seen.append((tuple(e), dt))
        return real(self, e, dt)
    monkeypatch.setattr(rfnn_module.RFNN, 'learn', spy)
    scale = (1e-3, 4e-3)
    r = simulate('I', 'RFNN', duration=0.05,
                 overrides={'controller_node': dict(GAINS, y2_scale=list(scale))})
    assert len(seen) == len(r['y2_1'])
    for k in (1, 10, 49):
        want = (r['y2_1'][k] / scale[0], r['y2_2'][k] / scale[1])
        assert seen[k] == (pytest.approx(want, rel=1e-12, abs=1e-15), DT)
    assert max(abs(v) for (e, _) in seen for v in e) > 0.1


def _stepped(controller, **params):
    """Return a controller after 3 updates, its commands of opposite signs on the joints."""
    from rfnn_control.core.control.backstepping import BacksteppingController
    from rfnn_control.core.trajectories import ReferenceSample
    ctrl = BacksteppingController(dict(P, controller=controller, **params))
    ref = ReferenceSample((0.5, 0.5), (0.1, -0.1), (0.0, 0.0), (0.0, 0.0))
    for _ in range(3):      # joint 1 behind (u > 0), joint 2 ahead (u < 0)
        ctrl.update((0.49, 0.51), (0.12, -0.12), ref, Tf_true=(1.0, -1.0))
    return ctrl


# every number of the pack its own value, so a name pointing at a neighbour shows
DISTINCT = {'input_scale': [1e-3, 2e-3, 3e-3, 4e-3], 'output_scale': [90.0, 21.0],
            'y2_scale': [1e-3, 2e-3], 'eta': 0.4, 'wf_limit': 0.06, 'oracle_gain': 2e-3,
            'precomp_smoothing': 0.3, 'J_deadzone': 1e5, 'd_max': [150.0, 160.0],
            'd_hat0': [1.0, 2.0]}


@pytest.mark.parametrize('adaptation', ['y2', 'oracle'])
@pytest.mark.parametrize('selector', ['command', 'effort'])
@pytest.mark.parametrize('controller', list(VARIANTS))
def test_the_pack_holds_each_number_at_the_index_its_name_gives(
        controller, selector, adaptation):
    """core/fast.py reads the pack only by these names: each must give the number it names."""
    from rfnn_control.core.control import backstepping as bs
    ctrl = _stepped(controller, deadzone_selector=selector, friction_adaptation=adaptation,
                    **DISTINCT)
    pk = ctrl.pack()
    g, fl, st = pk.gains, pk.flags, pk.state
    pairs = {bs.LAMBDA2: GAINS['Lambda2'], bs.M_BAR: GAINS['M_bar'],
             bs.K_R: [(r * r + 1.0) / (2.0 * r * r) for r in GAINS['r']],        # (45)
             bs.INPUT_SCALE: DISTINCT['input_scale'][:2],
             bs.INPUT_SCALE + 2: DISTINCT['input_scale'][2:],
             bs.OUTPUT_SCALE: DISTINCT['output_scale'], bs.Y2_SCALE: DISTINCT['y2_scale'],
             bs.DZ_J: [DISTINCT['J_deadzone']] * 2, bs.DZ_MAX: DISTINCT['d_max']}
    for i, want in pairs.items():
        assert list(g[i:i + 2]) == pytest.approx(want, rel=1e-15), i
    assert (g[bs.ETA_DT], g[bs.WF_LIMIT], g[bs.ORACLE_GAIN], g[bs.SMOOTHING]) == (
        0.4 * DT, 0.06, 2e-3, 0.3)
    use_rfnn, use_fo, use_do = VARIANTS[controller]
    assert (fl[bs.USE_RFNN], fl[bs.USE_FO], fl[bs.USE_DO], fl[bs.ORACLE],
            fl[bs.EFFORT_SELECTOR]) == (use_rfnn, use_fo, use_do, adaptation == 'oracle',
                                        selector == 'effort')
    d1, d2 = ctrl.deadzones
    assert (tuple(st[bs.D_PLUS:bs.D_PLUS + 2]), tuple(st[bs.D_MINUS:bs.D_MINUS + 2])) == (
        (d1.d_plus_hat, d2.d_plus_hat), (d1.d_minus_hat, d2.d_minus_hat))
    if not use_do:      # no estimator: no selector, NaN as in a fresh pack
        assert np.isnan(st[bs.XI:bs.XI + 2]).all()
        return
    # ξ of the last command per joint: joint 1's u > 0, joint 2's u < 0
    assert tuple(st[bs.XI:bs.XI + 2]) == (1.0, 0.0)
    if selector == 'command':   # the widths moved off their starts: d+ on joint 1, d- on 2
        assert d1.d_plus_hat != 1.0 and d2.d_minus_hat != 2.0
        assert (d1.d_minus_hat, d2.d_plus_hat) == (1.0, 2.0)


def test_a_fresh_pack_has_no_selector_yet():
    """Before any command ξ is NaN in the pack (the compiled loop's "none yet")."""
    from rfnn_control.core.control import backstepping as bs
    ctrl = bs.BacksteppingController(dict(P, controller='RFNN_WDO', **DISTINCT))
    st = ctrl.pack().state
    assert np.isnan(st[bs.XI:bs.XI + 2]).all()
    assert tuple(st[bs.D_PLUS:bs.D_PLUS + 2]) == tuple(st[bs.D_MINUS:bs.D_MINUS + 2]) == (
        1.0, 2.0)


def test_the_measured_effort_selects_the_width_only_with_the_effort_selector():
    """(46)'s selector: the previous command's sign by default, the torque's with 'effort'."""
    from rfnn_control.core.control.backstepping import BacksteppingController
    from rfnn_control.core.trajectories import ReferenceSample
    ref = ReferenceSample((0.5, 0.5), (0.1, -0.1), (0.0, 0.0), (0.0, 0.0))

    def widths(selector, effort):
        ctrl = BacksteppingController(dict(P, controller='RFNN_WDO', d_hat0=[1.0, 1.0],
                                           deadzone_selector=selector))
        for _ in range(3):       # joint 1's command > 0, joint 2's < 0; the torque against
            ctrl.update((0.49, 0.51), (0.12, -0.12), ref, effort=effort)
        return [(d.d_plus_hat, d.d_minus_hat) for d in ctrl.deadzones]
    by_command = widths('command', None)
    assert widths('command', (-5.0, 5.0)) == by_command
    by_effort = widths('effort', (-5.0, 5.0))
    assert by_effort != by_command
    # the torque's sign chose the other width on each joint: d- on joint 1, d+ on joint 2
    assert by_command[0][1] == 1.0 != by_command[0][0]
    assert by_effort[0][0] == 1.0 != by_effort[0][1]
    assert by_effort[1][1] == 1.0 != by_effort[1][0]
