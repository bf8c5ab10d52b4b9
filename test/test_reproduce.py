"""`rfnn reproduce` end to end (short runs): files, structure, and numbers that agree."""
import json
import subprocess
import sys

import numpy as np
import pytest
from rfnn_control.core.simulation import rms, simulate


@pytest.fixture(scope='module')
def reproduced(tmp_path_factory):
    out = tmp_path_factory.mktemp('reproduce')
    proc = subprocess.run([sys.executable, '-m', 'rfnn_control.tools.cli', 'reproduce',
                           '--out', str(out), '--duration', '0.4', '--no-progress'],
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    return out, proc.stdout


def test_results_json_has_every_case_and_controller(reproduced):
    out, _ = reproduced
    doc = json.loads((out / 'results.json').read_text())
    assert set(doc['cases']) == {'I', 'II', 'III_i', 'III_ii', 'constrained'}
    constrained = doc['cases'].pop('constrained')
    assert set(constrained) == {'PD', 'RFNN', 'RFNN_WDFO'}
    for summary in constrained.values():
        assert len(summary['rms_rad']) == 2 and summary['rms_m'] > 0
        assert summary['max_constraint_residual_m'] < 1e-12
    for case in doc['cases'].values():
        assert set(case) == {'RFNN', 'RFNN_WFO', 'RFNN_WDO', 'RFNN_WDFO'}
        for summary in case.values():
            assert len(summary['rms_rad']) == 2 and len(summary['max_abs_rad']) == 2
            assert summary['diverged'] is False
            assert all(0 < v < 1e-3 for v in summary['rms_rad'])
    assert doc['paper_table3']['rms_rad']['RFNN_WDFO'] == [1.73e-4, 2.93e-6]
    assert doc['settings']['seed'] == 1
    assert doc['settings']['config']['controller_node']['Lambda1'] == [500.0, 500.0]
    assert len(doc['targets']) >= 5


def test_results_equal_an_in_process_run(reproduced):
    out, _ = reproduced
    doc = json.loads((out / 'results.json').read_text())
    r = simulate('II', 'RFNN_WFO', 0.4)
    e = r.error()
    assert doc['cases']['II']['RFNN_WFO']['rms_rad'] == [rms(e[:, 0]), rms(e[:, 1])]
    assert doc['cases']['II']['RFNN_WFO']['max_abs_rad'] == [
        float(np.max(np.abs(e[:, i]))) for i in range(2)]


def test_table3_and_figures_are_written(reproduced):
    out, stdout = reproduced
    table = (out / 'table3.md').read_text()
    assert 'RFNN_WDFO' in table and '0.000173' in table and '2.93e-06' in table
    for name in ('fig1_drift.png', 'fig7.png', 'fig7_oracle.png', 'fig8_errors.png',
                 'fig8_u_tau.png', 'fig9.png', 'fig10_iii_i_errors.png', 'fig10_iii_ii_ur.png',
                 'fig12.png', 'fig13.png'):
        data = (out / name).read_bytes()
        assert data[:8] == b'\x89PNG\r\n\x1a\n' and len(data) > 10_000, name
    assert 'RFNN_WDFO Case I link 1' in stdout


def test_help_is_available_for_every_subcommand():
    for sub in ('reproduce', 'bench'):
        proc = subprocess.run([sys.executable, '-m', 'rfnn_control.tools.cli', sub, '--help'],
                              capture_output=True, text=True, timeout=60)
        assert proc.returncode == 0 and 'usage' in proc.stdout


def strict_json(text):
    def refuse(name):
        raise AssertionError(f'{name} is not JSON')
    return json.loads(text, parse_constant=refuse)


def test_a_diverged_run_is_written_as_strict_json_with_null(tmp_path):
    from rfnn_control.tools.experiments import reproduce as R
    diverged = simulate('I', 'RFNN_WDFO', 0.2, divergence_limit=1e-12)   # stops at once
    summary = R.summarize(diverged)
    assert summary['diverged'] is True
    summary['max_abs_rad'][1] = float('nan')         # what a run that blew up leaves
    summary['rms_rad'] = [np.float64('inf'), None]
    doc = {'cases': {'I': {'RFNN_WDFO': summary}},
           'settings': {'hold': float('inf'), 'k': np.int64(3)}}
    back = strict_json(R.write_results(tmp_path / 'results.json', doc).read_text())
    case = back['cases']['I']['RFNN_WDFO']
    assert case['rms_rad'] == [None, None] and case['max_abs_rad'][1] is None
    assert back['settings'] == {'hold': None, 'k': 3}


def test_targets_and_table3_word_a_diverged_run_instead_of_failing():
    from rfnn_control.tools.experiments import reproduce as R
    ok = {'rms_rad': [1e-4, 1e-6]}
    results = {c: {k: dict(ok) for k in R.RFNN_CONTROLLERS} for c in R.CASES}
    results['I']['RFNN_WDFO'] = {'rms_rad': [None, None]}
    lines = [text for text, _ in R.targets(results)]
    assert any('RFNN_WDFO Case I link 1: diverged vs paper' in line for line in lines)
    assert '| RFNN_WDFO | diverged |' in R.table3_markdown(results['I'])
