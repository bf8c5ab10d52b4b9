"""
The free-running plant's command rule (rfnn_control.tools.experiments.transport), in-process.

The rule and the closed loop through it: late commands, stalls and the hold
limit.
"""
from __future__ import annotations

import numpy as np
import pytest
from rfnn_control.core.params import default_config_dir, load_config, task_config_files
from rfnn_control.core.simulation import simulate
from rfnn_control.tools.experiments.transport import (host_latency, LearningGate,
                                                      run_transport, step_arguments,
                                                      substep_commands)

SAFE = (0.0, 0.0)
A, B = (1.0, 2.0), (3.0, 4.0)


def test_freshest_command_before_each_substep():
    # B arrives between the two substeps' starts (0 and 5): A on substep 0, B on 1
    cmds, n_safe, prev, arr = substep_commands(0, 5, 2, [(3, B)], A, -1, 10, SAFE)
    assert cmds == [A, B] and n_safe == 0 and (prev, arr) == (B, 3)
    assert step_arguments(cmds) == (B, A, 1)
    # a command that arrives after the last substep began waits for the next step
    cmds, _, prev, _ = substep_commands(0, 5, 2, [(7, B)], A, -1, 10, SAFE)
    assert cmds == [A, A] and prev == B
    assert step_arguments(cmds) == (A, None, 0)


def test_hold_limit_gives_the_safe_command_until_a_command_arrives():
    # A arrived at 0; substep 1 starts at 15 > hold 12: safe
    cmds, n_safe, _, _ = substep_commands(10, 5, 2, [], A, 0, 12, SAFE)
    assert cmds == [A, SAFE] and n_safe == 1
    # no command ever: safe
    cmds, n_safe, _, _ = substep_commands(0, 5, 2, [], A, None, 12, SAFE)
    assert cmds == [SAFE, SAFE] and n_safe == 2
    # a fresh command ends it at the substep after its arrival
    cmds, n_safe, prev, arr = substep_commands(100, 5, 2, [(101, B)], A, 0, 12, SAFE)
    assert cmds == [SAFE, B] and n_safe == 1 and (prev, arr) == (B, 101)


def _realtime(controller):
    return load_config(task_config_files('free') + [default_config_dir() / 'realtime.yaml'],
                       overrides={'controller_node': {'controller': controller}})


def test_zero_latency_is_the_lockstep_simulation_to_the_bit():
    cfg = load_config(overrides={'controller_node': {'controller': 'RFNN_WDFO'}})
    r = run_transport(cfg, 0.5, 0.0)
    ref = simulate('I', 'RFNN_WDFO', 0.5)
    assert not r.diverged and r.settings['safe_steps'] == 0
    for name in ('q_1', 'q_2', 'qd_1', 'qd_2'):
        assert np.array_equal(r[name], ref[name]), name


STALLS = [(1.5, 0.03), (2.5, 0.18), (4.0, 0.06), (5.0, 0.4)]   # s: seen on this VM


def _stalled_run(controller='RFNN_WDFO', **kw):
    n = 6001
    return run_transport(_realtime(controller), (n - 1) / 1000, host_latency(n), stalls=STALLS,
                         **kw)


def _tail(r, name, n=500):
    return r[name][-n:]


def test_realtime_settings_ride_out_host_stalls():
    """
    Ride out stalls of 30-400 ms with jittered latency, config/realtime.yaml as the nodes run it.

    The arm stops under friction during each stall (safe command after
    hold_timeout), learning pauses after it, and the loop recovers without
    chatter and with sane deadzone widths.
    """
    r = _stalled_run()
    e = np.abs(r.error())
    assert not r.diverged
    assert e.max() < 0.2                                          # rad, in the 400 ms stall
    assert np.sqrt((e[-500:] ** 2).mean(axis=0)).max() < 5e-4     # recovered
    assert max(np.std(_tail(r, 'tau_1')), np.std(_tail(r, 'tau_2'))) < 20.0   # Nm, no chatter
    assert r.settings['safe_steps'] >= 400                        # the stalls were bridged
    # widths: d+ of joint 1 near its true 60.5 Nm (gravity keeps u > 0 there, so
    # d− is never excited); joint 2 has no deadzone
    assert 40.0 < r['d_plus_hat_1'][-1] < 80.0
    assert max(r['d_plus_hat_2'][-1], r['d_minus_hat_2'][-1]) < 20.0


def test_learning_from_a_stall_pumps_the_deadzone_widths_and_the_loop_chatters():
    r = _stalled_run(pause_learning=False)
    assert r['d_plus_hat_1'][-1] > 100.0                          # true 60.5
    assert np.std(_tail(r, 'tau_1')) > 30.0                       # Nm; < 20 with the pause


def test_paper_settings_chatter_with_a_transport_delay_and_realtime_settings_do_not():
    """
    Delay the command 0.8-1.2 ms after its state: paper.yaml chatters, realtime.yaml does not.

    paper.yaml's RFNN (at the realtime Λ) chatters at hundreds of Nm with its
    widths pumped to d_max; realtime.yaml's input scale, width selector and
    rate do not.
    """
    lat = np.random.default_rng(0).uniform(0.8e-3, 1.2e-3, 5001)
    paper = load_config(overrides={'controller_node': {
        'controller': 'RFNN_WDFO', 'Lambda1': [100.0, 100.0], 'Lambda2': [100.0, 100.0]}})
    bad, good = run_transport(paper, 5.0, lat), run_transport(_realtime('RFNN_WDFO'), 5.0, lat)
    assert not bad.diverged and not good.diverged
    assert np.std(bad['tau_1'][1000:]) > 100.0 and bad['d_plus_hat_1'][-1] > 150.0
    assert np.std(good['tau_1'][1000:]) < 20.0
    assert np.sqrt((good.error() ** 2).mean(axis=0)).max() < 2e-4


@pytest.mark.parametrize('late', [0.08, 0.3])
def test_hold_limit_costs_little_under_ordinary_jitter(late):
    """
    Make 8 % (30 %) of commands 1-5 ms late.

    Dropping to the safe command after 3 ms costs at most 2x the RMS of
    holding up to 50 ms (measured: 1.0x, and 1.2x on joint 2 at 30 %).
    """
    cfg = _realtime('RFNN_WDFO')
    lat = host_latency(3001, late=late)
    short, long_ = (run_transport(cfg, 3.0, lat, hold_timeout=h) for h in (0.003, 0.05))
    assert not short.diverged and not long_.diverged
    rms_short = np.sqrt((short.error() ** 2).mean(axis=0))
    rms_long = np.sqrt((long_.error() ** 2).mean(axis=0))
    assert np.all(rms_short < 2.0 * rms_long)


def test_learning_gate_pauses_after_a_gap_only():
    gate = LearningGate(max_gap=5, pause_steps=3)
    assert [gate.learn(k) for k in range(4)] == [True] * 4
    assert [gate.learn(k) for k in (10, 11, 12, 13, 14)] == [False, False, False, True, True]
    assert gate.n_paused == 3
    assert gate.learn(19) and not gate.learn(25)       # a gap of 5 is allowed, 6 is not


def test_deadzone_width_is_selected_by_the_measured_torque_sign():
    from rfnn_control.core.estimators import DeadzoneEstimator

    def after(applied):
        est = DeadzoneEstimator(J=1.0, d_max=200.0, d_plus_hat=10.0, d_minus_hat=10.0)
        est.update(5.0, 0.0, 1.0)             # previous command: u > 0 (ξ = +)
        est.update(5.0, 1.0, 1.0, applied)    # y2 = +1 after it
        return est.d_plus_hat, est.d_minus_hat
    assert after(None) == (9.0, 10.0)         # the previous command's width
    assert after(-3.0) == (10.0, 11.0)        # the torque in force was negative: d−
    assert after(0.0) == (9.0, 10.0)          # inside the deadzone: the command decides
