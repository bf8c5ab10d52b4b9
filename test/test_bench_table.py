"""
``rfnn bench WHAT`` runs the benchmarks of its table.

Which ones, in which order, and how one that cannot run ends the command.
"""
from __future__ import annotations

import json

import pytest
from rfnn_control.tools.bench import bench as B
from rfnn_control.tools.cli import main


@pytest.fixture
def ran(monkeypatch):
    """Every benchmark of the table replaced by one that records its name and its figures."""
    names = []

    def fake(name):
        def run(args, figures):
            names.append(name)
            figures[name] = {'ran_after': list(names[:-1])}
        return run

    for name, bench in list(B.BENCHES.items()):
        monkeypatch.setitem(B.BENCHES, name, B.Bench(fake(name), bench.what, bench.in_all,
                                                     bench.needs))
    monkeypatch.setattr(B, '_soak', fake('soak'))
    return names


@pytest.mark.parametrize('argv, expected', [
    ([], ['floor', 'suite', 'core', 'batch', 'study']),
    (['all'], ['floor', 'suite', 'core', 'batch', 'study']),
    (['suite'], ['floor', 'suite']),             # the suite's figures are divided by the floor's
    (['floor'], ['floor']),
    (['core'], ['core']),
    (['read'], ['read']),                        # not in all: it writes a 60 s bag first
    (['--soak', '1'], ['soak']),                 # instead of the lot
    (['core', '--soak', '1'], ['soak']),
])
def test_each_what_runs_its_benchmarks_in_the_table_s_order(ran, argv, expected, tmp_path):
    figures = tmp_path / 'figures.json'
    assert main(['bench', *argv, '--json', str(figures)]) == 0
    assert ran == expected
    written = json.loads(figures.read_text())
    assert list(written) == ['machine', *expected]


def test_a_benchmark_that_cannot_run_ends_the_command_with_its_reason(ran, monkeypatch, capsys,
                                                                      tmp_path):
    def refuse(args, figures):
        raise B.BenchError('floor: round_trips must be > 0')

    monkeypatch.setitem(B.BENCHES, 'floor', B.Bench(refuse, 'refuses'))
    assert main(['bench', 'suite', '--json', str(tmp_path / 'f.json')]) == 2
    assert ran == []                                     # the suite never ran
    assert 'rfnn bench: floor: round_trips must be > 0' in capsys.readouterr().err
    assert not (tmp_path / 'f.json').exists()


@pytest.mark.parametrize('argv, message', [
    (['core', '--split-hosts'], '--split-hosts cannot run here: it needs `rfnn bench suite`'),
    (['suite', '--split-hosts', '--soak', '1'], 'it needs `rfnn bench suite`'),
    (['suite', '--static-peers'], '--static-peers needs --split-hosts'),
    (['core', '--duration', 'nan'], '--duration nan: must be a finite number of seconds > 0'),
])
def test_options_that_cannot_go_together_are_refused_before_any_benchmark(ran, capsys, argv,
                                                                          message):
    assert main(['bench', *argv]) == 2
    assert ran == [] and message in capsys.readouterr().err


def test_the_help_names_every_benchmark_and_what_all_runs():
    text = B._what_help()
    assert text.startswith('all (default): floor, suite, core, batch and study; ')
    for name, bench in B.BENCHES.items():
        assert f'{name}: {bench.what}' in text


def test_bench_core_runs_for_real_through_the_table(tmp_path):
    figures = tmp_path / 'core.json'
    assert main(['bench', 'core', '--duration', '0.05', '--repeat', '1',
                 '--json', str(figures)]) == 0
    core = json.loads(figures.read_text())['core']
    assert core['simulated_s'] == 0.05 and core['times_real_time'] > 0
    assert core['us_per_plant_step'] > 0 and core['us_per_controller_step'] > 0
