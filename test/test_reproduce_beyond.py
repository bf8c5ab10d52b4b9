"""`rfnn reproduce`'s beyond-the-paper table: baselines and realistic presets (short runs)."""
import json
import subprocess
import sys

import pytest
from rfnn_control.core.simulation import rms, run
from rfnn_control.tools.experiments import reproduce as R

DURATION = 0.3


@pytest.fixture(scope='module')
def reproduced(tmp_path_factory):
    out = tmp_path_factory.mktemp('beyond')
    proc = subprocess.run([sys.executable, '-m', 'rfnn_control.tools.cli', 'reproduce', '--out',
                           str(out), '--duration', str(DURATION), '--cases', 'I',
                           '--controllers', 'RFNN_WDFO', '--no-constrained', '--no-figures',
                           '--no-progress', '--workers', '2'],
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    return out, proc.stdout


def test_results_json_has_every_controller_under_every_preset(reproduced):
    out, _ = reproduced
    doc = json.loads((out / 'results.json').read_text())
    beyond = doc['beyond_paper']
    assert set(beyond) == {'paper', 'paper_tuned', 'realistic', 'realistic_tuned'}
    fields = set(doc['cases']['I']['RFNN_WDFO']) | {'in_paper'}
    for rows in beyond.values():
        assert set(rows) == set(R.BEYOND_CONTROLLERS)
        for summary in rows.values():
            assert fields <= set(summary) and summary['in_paper'] is False
    # the paper's conditions reproduce the paper's run of the same controller
    assert beyond['paper']['RFNN_WDFO']['rms_rad'] == doc['cases']['I']['RFNN_WDFO']['rms_rad']
    assert doc['settings']['beyond_paper']['conditions']['realistic'][0].endswith(
        'realistic.yaml')


def test_realistic_rows_equal_an_in_process_run_of_the_preset(reproduced):
    out, _ = reproduced
    doc = json.loads((out / 'results.json').read_text())
    cfg = R.beyond_config('realistic_tuned', 'CT_LuGre')
    assert cfg['plant_node']['encoder_counts_per_rev'] == 2**20
    assert cfg['plant_node']['command_delay_steps'] == 1
    assert cfg['plant_node']['velocity_estimate'] == 'filtered'
    e = run(cfg, DURATION, 'I').error()
    assert doc['beyond_paper']['realistic_tuned']['CT_LuGre']['rms_rad'] == [
        rms(e[:, 0]), rms(e[:, 1])]


def test_each_controller_runs_its_own_tuned_preset():
    import yaml
    from rfnn_control.core.params import default_config_dir
    for cond in ('paper_tuned', 'realistic_tuned'):
        for ctrl in R.BEYOND_CONTROLLERS:
            path = default_config_dir() / 'tuned' / cond.split('_')[0] / f'{ctrl}.yaml'
            tuned = yaml.safe_load(path.read_text())['controller_node']['ros__parameters']
            cfg = R.beyond_config(cond, ctrl)['controller_node']
            assert tuned['controller'] == ctrl == cfg['controller']
            for name, value in tuned.items():
                assert cfg[name] == (list(value) if isinstance(value, list) else value), (
                    path, name)


def test_limit_cycles_at_the_drive_limits_are_rows_that_say_so(reproduced):
    out, stdout = reproduced
    doc = json.loads((out / 'results.json').read_text())
    # one step of delay at the paper's Lambda = 500 (MODEL.md 4): IDEAL cannot hold it; the
    # drive limits of realistic.yaml keep it from diverging, it rattles between them
    ideal = doc['beyond_paper']['realistic']['IDEAL']
    assert ideal['effort']['chatter'] is True and ideal['effort']['saturated_fraction'] > 0.5
    assert doc['beyond_paper']['paper']['IDEAL']['effort']['chatter'] is False
    table = (out / 'beyond_paper.md').read_text()
    assert 'not in Park & Han 2011' in table
    row = next(line for line in table.splitlines() if line.startswith('| IDEAL '))
    assert '**chatter**' in row and 'sat ' in row
    line = next(x for x in stdout.splitlines() if 'beyond the paper, config/realistic.yaml' in x)
    assert 'chattering, not ranked' in line and 'IDEAL' in line


def test_a_run_that_raises_is_a_diverged_row(monkeypatch):
    def boom(*args, **kwargs):
        raise ValueError('controller: non-finite or absurd state')
    monkeypatch.setattr(R, 'run_config', boom)
    _, _, summary = R._run_beyond(('paper', 'PD', 0.01))
    assert summary['diverged'] is True and summary['rms_rad'] == [None, None]
    assert 'absurd' in summary['error'] and summary['in_paper'] is False
    assert 'diverged (run raised)' in R.beyond_markdown({'paper': {'PD': summary}})
