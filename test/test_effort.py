"""
Actuator saturation and the effort columns (core/effort.py): physics, counts, the chatter rule.

The drive limit clips the command in force (never beyond it on the joint),
the saturated fraction is the hand count of clipped steps, the compiled loop
gives the logged path's new columns to the bit, bad limits are refused by
name, and the chatter rule flags a chattering command and not a smooth one
(synthetic, and the shipped RFNN preset that limit-cycles against CT_LuGre).
"""
import math

import numpy as np
import pytest

from rfnn_control.core import effort, fast
from rfnn_control.core import params as P
from rfnn_control.core.params import default_config_dir, load_config
from rfnn_control.core.plant import ArmPlant
from rfnn_control.core.simulation import run_metrics, simulate

DT = 1e-3
LIMITS = [70.0, 6.0]    # N m: below the circle's peak command on both joints (~125 / 7.4)


def _limited(controller='PD', **plant):
    return load_config(overrides={'controller_node': {'controller': controller},
                                  'plant_node': {'drive_torque_limit': LIMITS, **plant}})


def _equal(a, b):
    return all(a[k] == b[k] or (a[k] != a[k] and b[k] != b[k]) for k in a)


def test_the_drive_limit_clips_the_applied_torque_and_the_flags_are_the_hand_count():
    r = simulate('I', 'PD', 1.0, config=_limited())
    dzp = load_config()['plant_node']['deadzone_plus']
    for j, lim in zip((1, 2), LIMITS):
        cmd, tau, sat = r[f'cmd_{j}'][:-1], r[f'tau_{j}'][:-1], r[f'sat_{j}'][:-1]
        assert np.all(np.abs(tau) <= lim)           # the joint never gets more than the drive
        clipped = np.abs(cmd) > lim                 # no delay: the command of step k acts at k
        assert clipped.any() and not clipped.all()
        assert np.array_equal(sat != 0.0, clipped)
        # a clipped step delivers the limit through the deadzone (12)-(14)
        up = clipped & (cmd > 0)
        assert np.allclose(tau[up], lim - dzp[j - 1]) if lim > dzp[j - 1] else True
    m = fast.metrics_of(r)
    hand = np.count_nonzero((np.abs(r['cmd_1'][:-1]) > LIMITS[0])
                            | (np.abs(r['cmd_2'][:-1]) > LIMITS[1]))
    assert m['saturated_fraction'] == hand / (len(r.t) - 1)
    assert m['saturated_fraction_1'] == np.count_nonzero(
        np.abs(r['cmd_1'][:-1]) > LIMITS[0]) / (len(r.t) - 1)


def test_a_plant_step_clips_a_late_command_and_the_previous_one():
    p = load_config(overrides={'plant_node': {'drive_torque_limit': [50.0, 0.0]}})['plant_node']
    plant = ArmPlant(p)
    plant.step((30.0, 500.0), (80.0, 0.0), switch_substep=3)
    assert plant.saturated == (True, False)          # joint 2: 0 = no limit
    plant.step((30.0, 500.0))
    assert plant.saturated == (False, False)
    assert plant.applied[0] == 0.0                   # 30 N m is inside the 60.5 N m deadzone


@pytest.mark.parametrize('controller', ['PD', 'RFNN_WDFO', 'CT_LuGre'])
def test_compiled_and_logged_paths_give_the_same_effort_columns_to_the_bit(controller):
    config = _limited(controller, command_delay_steps=1, encoder_counts_per_rev=2 ** 16,
                      velocity_estimate='filtered')
    a = run_metrics(config, 1.0)
    b = fast.metrics_of(simulate('I', controller, 1.0, config=config))
    assert set(effort.EFFORT_COLUMNS) <= set(a)
    assert _equal(a, b), {k: (a[k], b[k]) for k in a if not _equal({k: a[k]}, {k: b[k]})}
    assert a['saturated_fraction'] > 0.0


@pytest.mark.parametrize('bad, shown', [([-1.0, 5.0], r'\[-1\.0, 5\.0\]'),
                                        ([10.0], r'\[10\.0\]'),
                                        ([math.nan, 5.0], r'\[nan, 5\.0\].*not finite')])
def test_bad_drive_limits_are_refused_naming_the_parameter(bad, shown):
    with pytest.raises(P.ParameterError, match=f"'drive_torque_limit' = {shown}"):
        load_config(overrides={'plant_node': {'drive_torque_limit': bad}})


def test_a_chattering_command_is_flagged_and_a_smooth_one_is_not():
    t = np.arange(0.0, 3.0, DT)
    smooth = 100.0 + 40.0 * np.sin(2 * np.pi * 0.5 * t)          # the circle's torque
    chatter = smooth + 50.0 * np.sign(np.sin(2 * np.pi * 125.0 * t))   # a 125 Hz limit cycle
    q = np.zeros_like(t)
    zero = np.zeros_like(t)
    k0 = 500
    s = effort.effort_metrics((smooth, smooth / 10), (smooth, zero), (q, q), (zero, zero), DT,
                              k0)
    c = effort.effort_metrics((chatter, smooth / 10), (chatter, zero), (q, q), (zero, zero),
                              DT, k0)
    assert s['hf_share_1'] < 1e-3 and not s['chatter']
    assert c['hf_share_1'] > 0.4 and c['chatter']
    assert c['tau_rate_rms_1'] > effort.CHATTER_RATE > s['tau_rate_rms_1']
    assert c['tau_rms_1'] == pytest.approx(np.sqrt(np.mean(chatter ** 2)))
    assert c['energy_sq'] == pytest.approx(np.sum(chatter ** 2 + (smooth / 10) ** 2) * DT)
    assert c['saturated_fraction'] == 0.0


def test_mechanical_work_is_the_torque_times_the_angle_it_moved():
    q = np.array([0.0, 0.1, 0.3, 0.3])
    tau = np.array([10.0, -5.0, 2.0, 2.0])
    zero = np.zeros(4)
    m = effort.effort_metrics((tau, zero), (tau, zero), (q, zero), (zero, zero), DT, 0)
    assert m['energy_mech'] == pytest.approx(10.0 * 0.1 - 5.0 * 0.2 + 0.0)


# the RFNN settings the realistic preset shipped before issue 21 (the paper's)
PAPER_RFNN = {'y2_scale': [1e-3, 1e-3], 'eta': 0.5, 'deadzone_selector': 'command',
              'J_deadzone': 1e5}
# the settings for realistic sensing (docs/model.md) on the lowered gains of that preset
SENSING = {'Lambda1': [250.0, 250.0], 'Lambda2': [250.0, 250.0], 'pid_omega': [150.0, 150.0],
           'y2_scale': [1e-2, 1e-2], 'eta': 0.01, 'deadzone_selector': 'effort',
           'J_deadzone': 100.0}
FILES = [default_config_dir() / f for f in ('paper.yaml', 'realistic.yaml')]


def realistic(controller, **ctrl):
    """Return config/realistic.yaml's configuration with SENSING, then ``ctrl``."""
    return load_config(FILES, overrides={'controller_node': {
        **SENSING, 'controller': controller, **ctrl}})


def _row(controller, **ctrl):
    return run_metrics(realistic(controller, **ctrl), 2.0)


def test_the_limit_cycling_rfnn_preset_chatters_and_ct_lugre_does_not():
    rows = {'RFNN_WDFO': _row('RFNN_WDFO', **PAPER_RFNN), 'CT_LuGre': _row('CT_LuGre')}
    assert rows['RFNN_WDFO']['chatter'] and not rows['CT_LuGre']['chatter']
    assert rows['CT_LuGre']['saturated_fraction'] == 0.0
    assert rows['RFNN_WDFO']['saturated_fraction'] > 0.5


def test_the_realistic_rfnn_settings_neither_chatter_nor_pump_the_widths():
    for name in ('RFNN', 'RFNN_WDFO'):
        row = _row(name)
        assert not row['chatter'] and row['saturated_fraction'] == 0.0, (name, row)
    r = simulate('I', 'RFNN_WDFO', 1.0, config=realistic('RFNN_WDFO'))
    d_max = r.settings['config']['controller_node']['d_max']
    for j in (1, 2):
        for side in ('plus', 'minus'):
            assert np.max(r[f'd_{side}_hat_{j}']) < 0.5 * d_max[j - 1]
    # the paper's gain pumps joint 2's widths (true width 0) to the bound
    p = simulate('I', 'RFNN_WDFO', 0.3, config=realistic('RFNN_WDFO', **PAPER_RFNN))
    assert np.max(p['d_plus_hat_2']) == d_max[1]


def test_estimates_pumped_to_their_bound_are_marked_and_followed_ones_are_not():
    from rfnn_control.analysis.metrics import compute_metrics, estimate_bounds, sim_data
    for ctrl, pumped in (({**PAPER_RFNN}, True), ({}, False)):
        config = realistic('RFNN_WDO', **ctrl)
        r = simulate('I', 'RFNN_WDO', 0.3, config=config)
        est = compute_metrics(sim_data(r), controller='RFNN_WDO',
                              bounds=estimate_bounds(config))['estimates']
        mark = est['d_plus_hat_2'].get('at_bound')
        assert (mark is not None) is pumped
        if pumped:
            assert mark['bound'] == 200.0 and mark['t_s'] < 0.3
            assert 'pumped to its bound 200' in est['d_plus_hat_2']['note']


def _sine(f_hz, n=1000, amp=2.0):
    return amp * np.sin(2 * np.pi * f_hz * DT * np.arange(n))


def test_the_spectrum_holds_the_signals_power():
    # Parseval: a sine of amplitude A carries A^2 / 2, whatever the window's scaling
    f, p = effort.power_spectrum(_sine(37.0), DT)
    assert float(np.sum(p) * (f[1] - f[0])) == pytest.approx(2.0, rel=0.02)


def test_the_share_above_50_hz_is_of_power_strictly_above_it():
    # 1000 samples at 1 kHz: 1 Hz bins, so each sine sits on a bin (docs/analysis.md)
    share = lambda x: effort.high_frequency_share(x, DT)  # noqa: E731
    assert share(_sine(10.0)) < 0.01 and share(_sine(200.0)) > 0.99
    assert share(_sine(10.0) + _sine(200.0)) == pytest.approx(0.5, abs=0.01)
    # the total is every bin but the mean's: a 2 Hz sine's lower neighbour (1 Hz) counts
    assert share(_sine(2.0) + _sine(200.0)) == pytest.approx(0.5, abs=0.01)
    # a sine on a bin spreads over it and its neighbours as 1/4 : 1 : 1/4 (the Hann window):
    # at 50 Hz only the upper neighbour is above 50 Hz, at 51 Hz the bin and its upper one
    assert share(_sine(50.0)) == pytest.approx(1 / 6, abs=0.01)
    assert share(_sine(51.0)) == pytest.approx(5 / 6, abs=0.01)
    assert math.isnan(share(np.full(1000, 3.0)))
    # 64 samples are enough for a share, 63 are not
    assert not math.isnan(share(_sine(200.0, n=64))) and math.isnan(share(_sine(200.0, n=63)))


def test_the_chatter_rule_is_a_torque_rate_above_3e4():
    assert not effort.chatters((3e4, 0.0)) and effort.chatters((0.0, 30000.5))
    assert not effort.chatters((float('nan'), 1e3))


def test_each_joint_counts_its_own_peak_work_and_clipping():
    zero = np.zeros(5)
    cmd = (np.array([1.0, -4.0, 2.0, 0.0, 0.0]), np.array([0.5, 0.5, -3.0, 1.0, 0.0]))
    applied = (np.array([1.0, 2.0, 0.0, 0.0, 0.0]), np.array([3.0, -1.0, 2.0, 0.0, 0.0]))
    q = (np.array([0.0, 0.1, 0.2, 0.2, 0.2]), np.array([0.0, 0.5, 0.3, 0.3, 0.3]))
    sat = (np.array([0, 1, 0, 0, 1]), np.array([1, 1, 1, 0, 1]))
    m = effort.effort_metrics(cmd, applied, q, sat, DT, 0)
    assert (m['tau_peak_1'], m['tau_peak_2']) == (4.0, 3.0)
    assert m['energy_mech'] == pytest.approx(1.0 * 0.1 + 2.0 * 0.1 + 3.0 * 0.5 - 1.0 * -0.2)
    # the last row took no step: 4 steps, joint 1 clipped in 1, joint 2 in 3, some joint in 3
    assert (m['saturated_fraction_1'], m['saturated_fraction_2'],
            m['saturated_fraction']) == (0.25, 0.75, 0.75)
    assert m['energy_sq'] == pytest.approx(float(np.sum(cmd[0] ** 2 + cmd[1] ** 2)) * DT)
    assert np.isnan(effort.effort_metrics((zero[:0], zero[:0]), (zero[:0],) * 2, (zero[:0],) * 2,
                                          (zero[:0],) * 2, DT, 0)['tau_peak_1'])
