"""
The floor of `rfnn bench` (tools/bench/bench_floor.py): it runs, reports, refuses nonsense.

No timing is asserted: the figures are printed by the benchmark.
"""
from __future__ import annotations

import math

import pytest
from rfnn_control.tools.bench import bench_floor as F
from rfnn_control.tools.cli import main


def test_a_brief_floor_reports_every_field():
    res = F.measure_floor(round_trips=20, pace_steps=20, warmup=5, priority=0)
    pp, pa = res['ping_pong'], res['pacer']
    assert pp['round_trips'] == 20 and pp['round_trip_us']['n'] == 20
    assert pp['round_trips_per_s'] > 0
    rt = pp['round_trip_us']
    assert 0 < rt['p50'] <= rt['p99'] <= rt['max']
    assert pa['steps'] == 20 and pa['rate_hz'] > 0
    jit = pa['period_jitter_us']
    assert 0 <= jit['p50'] <= jit['p99'] <= jit['max'] and jit['n'] == 20
    assert res['priority'] == 0
    # the paced publisher answered by an echo: every answer names the state it answers
    pc = res['paced']
    # how many answers come in time is the host's timing (13 of 20 under load 11), not a rule
    assert pc['steps'] == 20 and 1 <= pc['answered_states'] <= 20
    lat = pc['answer_latency_us']
    assert 0 < lat['p50'] <= lat['p99'] <= lat['max'] < 5e6
    assert 0 <= pc['stale_periods'] <= 20 and pc['stale_fraction'] == pc['stale_periods'] / 20


def test_stale_periods_follow_the_plants_rule():
    # the plant counts a step stale when it is the second (or later) in a row
    # without a new command (FreeRunningStepper.step)
    assert F.stale_periods([]) == 0
    assert F.stale_periods([True, False, True, False, True]) == 0
    assert F.stale_periods([True, False, False, True]) == 1
    assert F.stale_periods([False, False, False, False, True, False, False]) == 4


@pytest.mark.parametrize('kw, word', [
    ({'round_trips': -5}, 'round trips'), ({'round_trips': 3}, 'round trips'),
    ({'pace_steps': 0}, 'pace steps'), ({'warmup': -1}, 'warm-up'),
    ({'round_trips': 2.5}, 'round trips'), ({'priority': 100}, 'realtime-priority'),
    ({'priority': -1}, 'realtime-priority'), ({'period': 0.0}, 'period')])
def test_nonsense_is_refused_naming_the_option(kw, word):
    args = {'round_trips': 100, 'pace_steps': 100, 'warmup': 0, 'priority': 0}
    args.update(kw)
    with pytest.raises(F.FloorError, match=word):
        F.measure_floor(**args)


def test_cli_refuses_nonsense_with_exit_2(capsys):
    assert main(['bench', 'floor', '--floor-round-trips', '-3']) == 2
    assert 'round trips must be an integer >= 10, got -3' in capsys.readouterr().err
    assert main(['bench', 'floor', '--realtime-priority', '120']) == 2
    assert 'got 120' in capsys.readouterr().err
    assert main(['bench', 'suite', '--realtime-params', 'no/such.yaml']) == 2
    assert 'no/such.yaml: no such file' in capsys.readouterr().err


def test_distribution_and_ratios():
    d = F.distribution_us([1e-3, 2e-3, 3e-3])
    assert d['p50'] == pytest.approx(2000) and d['max'] == pytest.approx(3000)
    assert F.distribution_us([]) == {}
    floor = {'ping_pong': {'round_trips_per_s': 2000.0, 'round_trip_us': {'p99': 800.0}},
             'pacer': {'period_jitter_us': {'p99': 100.0}},
             'paced': {'stale_fraction': 0.004}}
    # the plant's diagnostics carry strings
    suite = {'realtime': {'plant_latency_us': {'p99': '1200'},
                          'plant_period_jitter_us': {'p99': '150.0'}, 'stale_fraction': 0.006},
             'lockstep': {'sim_s_per_wall_s': 1.6}}
    r = F.suite_ratios(floor, suite)
    assert r['command_latency_p99']['ratio'] == pytest.approx(1.5)
    assert r['period_jitter_p99']['ratio'] == pytest.approx(1.5)
    assert r['lockstep_steps_per_s']['ratio'] == pytest.approx(0.8)
    assert r['stale_command_fraction']['ratio'] == pytest.approx(1.5)
    # a floor without stale periods: the suite's figure stands alone
    floor['paced']['stale_fraction'] = 0.0
    assert F.suite_ratios(floor, suite)['stale_command_fraction']['ratio'] is None
    # a figure the suite did not produce stays None, never a number
    r = F.suite_ratios(floor, {'realtime': {}, 'lockstep': {}})
    assert all(v['ratio'] is None for v in r.values())
    assert not any(isinstance(v['ratio'], float) and math.isnan(v['ratio']) for v in r.values())


def test_child_usage_error_exit_2():
    assert F.main(['--role', 'nonsense', '1', '0', '0', '0.001', '0']) == 2
    assert F.main(['--role', 'ping']) == 2


def test_profile_variants_run_with_a_listener_and_clock_readers():
    res = F.measure_floor(round_trips=20, pace_steps=10, warmup=5, priority=0, listeners=1,
                          clock=True)
    assert res['listeners'] == 1 and res['clock'] and res['ping_pong']['round_trips'] == 20
    with pytest.raises(F.FloorError, match='listeners'):
        F.measure_floor(round_trips=20, pace_steps=10, listeners=-1)
    with pytest.raises(F.FloorError, match='repeat'):
        F.profile_floor(20, 0)
