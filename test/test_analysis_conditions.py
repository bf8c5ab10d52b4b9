"""
``rfnn analyze`` on recordings made under the real-arm conditions (issue 11).

The report names the conditions in force from the bag's recorded config, and
the tracking error is of the true state on /plant/true_signals, as
``SimResult.error()`` computes it in-process, not of the measured position.
"""
import functools
import json
import math

from analysis_support import bag
import numpy as np
import pytest
from rfnn_control.analysis import metrics, report
from rfnn_control.bag.reader import read_bag, TOPICS, TRUE_SIGNALS
from rfnn_control.bag.writer import write_bag
from rfnn_control.core.simulation import rms, simulate
from rfnn_control.tools.cli import main

CONDITIONS = {'encoder_counts_per_rev': 65536, 'velocity_estimate': 'filtered',
              'velocity_filter_hz': 150.0, 'position_noise_std': 1e-6, 'noise_seed': 7}


@functools.lru_cache(maxsize=None)
def _run(controller='CT_LuGre'):
    res = simulate('I', controller, 0.4, overrides={'plant_node': dict(CONDITIONS)})
    assert not res.diverged
    return res


def _analyze(bag_dir, out):
    assert main(['analyze', str(bag_dir), '--out', str(out), '--no-figures']) == 0
    return (json.loads((out / 'metrics.json').read_text()),
            (out / 'report.md').read_text(encoding='utf-8'))


def test_report_names_the_conditions_and_the_error_is_of_the_true_state(tmp_path):
    res = _run()
    m, md = _analyze(write_bag(res, tmp_path / 'bag'), tmp_path / 'out')
    cond = m['run']['conditions']
    assert cond['ideal'] is False and cond['ideal_sensor'] is False
    assert cond['in_force'] == CONDITIONS
    assert cond['not_recorded'] == []
    for words in ('encoder 65536 counts/rev', '150 Hz first-order low-pass',
                  'position noise σ = 1e-06 rad (seed 7)'):
        assert words in cond['summary'] and words in md, words
    assert '- controller: **CT_LuGre**' in md and m['run']['controller'] == 'CT_LuGre'
    # the error equals the in-process one (true state), bit for bit ...
    e = res.error()
    tr = m['tracking']
    assert tr['true_state'] is True and 'q_true' in tr['source']
    for j in (1, 2):
        assert tr[f'joint{j}']['rms'] == rms(e[:, j - 1])
        # ... and is not the error of the measured position the controller saw
        measured = rms(res[f'qref_{j}'] - res[f'q_{j}'])
        assert tr['measured'][f'joint{j}']['rms'] == measured != tr[f'joint{j}']['rms']
    assert 'measured q (what the controller saw)' in md


def test_without_true_signals_the_error_falls_back_to_joint_states_with_a_note(tmp_path):
    res = _run()
    topics = [t for t in TOPICS if t != TRUE_SIGNALS]
    m, md = _analyze(write_bag(res, tmp_path / 'bag', topics=topics), tmp_path / 'out')
    tr = m['tracking']
    assert tr['true_state'] is False and 'measured position' in tr['source']
    for j in (1, 2):
        assert tr[f'joint{j}']['rms'] == rms(res[f'qref_{j}'] - res[f'q_{j}'])
    assert any('measured position' in n and 'encoder 65536' in n for n in m['notes'])
    assert 'holds no q_true' in md


def test_ideal_conditions_and_unknown_conditions(tmp_path):
    m, md = _analyze(bag(), tmp_path / 'ideal')
    assert m['run']['conditions']['summary'] == 'ideal sensor, no delay'
    assert m['run']['conditions']['ideal'] is True
    assert '- conditions: **ideal sensor, no delay**' in md
    # no recorded config: the conditions are unknown, and the fallback is flagged
    rec = read_bag(bag(metadata=False))
    out = report.analyze_recording(rec, tmp_path / 'unknown', draw=False)
    assert out['run']['conditions']['ideal'] is None
    assert out['run']['conditions']['summary'].startswith('unknown')
    assert out['tracking']['true_state'] is True    # q_true is on the topic all the same
    md = (tmp_path / 'unknown' / 'report.md').read_text(encoding='utf-8')
    assert '- conditions: **unknown' in md


@pytest.mark.parametrize('plant, words, ideal, ideal_sensor', [
    ({'command_delay_steps': 2}, 'command delay 2 step(s) (2 ms)', False, True),
    ({'actuator_lag_s': 0.005}, 'actuator lag T = 5 ms', False, True),
    ({'velocity_estimate': 'difference'}, 'velocity: backward difference of the measured',
     False, False),
    ({'encoder_counts_per_rev': 0, 'velocity_estimate': 'true'},
     'ideal sensor, no delay (position_noise_std, command_delay_steps, actuator_lag_s, '
     'drive_torque_limit not recorded: taken as off, the default)', True, True),
    ({'drive_torque_limit': [200.0, 0.0]}, 'drive torque limits 200 / none N·m (clipped)',
     False, True),
    ({'drive_torque_limit': [0.0, 0.0]}, 'ideal sensor, no delay', True, True),
])
def test_run_conditions_in_words(plant, words, ideal, ideal_sensor):
    c = metrics.run_conditions({'plant_node': plant}, 'recorded config (bag metadata)')
    assert words in c['summary']
    assert (c['ideal'], c['ideal_sensor']) == (ideal, ideal_sensor)


def test_compare_lists_the_conditions_per_run(tmp_path):
    assert main(['compare', str(bag()), str(write_bag(_run(), tmp_path / 'b')),
                 '--out', str(tmp_path / 'cmp')]) == 0
    res = json.loads((tmp_path / 'cmp' / 'compare.json').read_text())
    assert res['table3'][0]['conditions'] == 'ideal sensor, no delay'
    assert 'encoder 65536' in res['table3'][1]['conditions']
    assert not math.isnan(res['table3'][1]['rms_link1'])
    assert np.isfinite(res['table3'][1]['rms_link2'])
    assert 'Conditions in force per run' in (tmp_path / 'cmp' / 'compare.md').read_text()
