"""The free-running plant's command rule (rfnn_control.transport) and the
closed loop through it, in-process: late commands, stalls and the hold limit."""
from __future__ import annotations

import numpy as np
import pytest

from rfnn_control.params import default_config_dir, load_config, task_config_files
from rfnn_control.simulation import simulate
from rfnn_control.transport import host_latency, run_transport, step_arguments, substep_commands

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
    return load_config(task_config_files("free") + [default_config_dir() / "realtime.yaml"],
                       overrides={"controller_node": {"controller": controller}})


def test_zero_latency_is_the_lockstep_simulation_to_the_bit():
    cfg = load_config(overrides={"controller_node": {"controller": "RFNN_WDFO"}})
    r = run_transport(cfg, 0.5, 0.0)
    ref = simulate("I", "RFNN_WDFO", 0.5)
    assert not r.diverged and r.settings["safe_steps"] == 0
    for name in ("q_1", "q_2", "qd_1", "qd_2"):
        assert np.array_equal(r[name], ref[name]), name


def _stalled_run(hold_timeout):
    n = 6001
    return run_transport(_realtime("RFNN_WDFO"), (n - 1) / 1000, host_latency(n),
                         stalls=[(1.5, 0.03), (2.5, 0.18), (4.0, 0.06), (5.0, 0.4)],
                         hold_timeout=hold_timeout)


def test_hold_limit_keeps_the_learning_loop_through_host_stalls():
    """Stalls of 30-400 ms (seen on this VM) with jittered latency: with the
    default 3 ms hold the arm stops under friction during each stall and the
    loop recovers; holding the stale torque 50 ms (the watchdog alone) drives
    the arm away and RFNN_WDFO diverges."""
    held = _stalled_run(0.003)
    e = np.abs(held.error())
    assert not held.diverged
    assert e.max() < 0.2                                  # rad, during the 400 ms stall
    assert np.sqrt((e[-500:] ** 2).mean(axis=0)).max() < 5e-3   # recovered afterwards
    assert held.settings["safe_steps"] >= 400             # the stalls were bridged by safe commands
    stale = _stalled_run(0.05)
    assert stale.diverged


@pytest.mark.parametrize("late", [0.08, 0.3])
def test_hold_limit_costs_nothing_under_ordinary_jitter(late):
    cfg = _realtime("RFNN_WDFO")
    lat = host_latency(3001, late=late)
    short, long_ = (run_transport(cfg, 3.0, lat, hold_timeout=h) for h in (0.003, 0.05))
    assert not short.diverged and not long_.diverged
    rms_short = np.sqrt((short.error() ** 2).mean(axis=0))
    rms_long = np.sqrt((long_.error() ** 2).mean(axis=0))
    assert np.all(rms_short < 1.5 * rms_long)
