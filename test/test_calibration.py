"""
The calibration against Table 3 (tools/experiments/calibrate.py, config/paper_closest.yaml).

The preset states its Table 3 in its header; simulate() must give those
values, and a lockstep run of the node suite under it must be simulate() to
the bit. The search space is the tune spec config/tunes/paper-calibration.yaml:
test_tune.py checks that its every range end resolves and that a range past
the schema's bounds is refused.
"""
from __future__ import annotations

import os
from pathlib import Path
import re
import subprocess
import sys

import numpy as np
import pytest

from rfnn_control.core.params import default_config_dir, load_config
from rfnn_control.core.simulation import rms, run
from rfnn_control.tools.experiments import calibrate

PRESET = default_config_dir() / calibrate.PRESET
FILES = [default_config_dir() / 'paper.yaml', PRESET]


def stated_table() -> dict:
    """Return the preset header's Table 3: {controller: (link 1, link 2)} in rad."""
    rows = re.findall(r'^# (RFNN\w*): (\S+) / (\S+) rad', PRESET.read_text(), re.M)
    return {name: (float(a), float(b)) for name, a, b in rows}


def test_the_preset_states_all_four_controllers_and_its_distance():
    """The header names the four controllers' entries and the distance to the paper."""
    assert set(stated_table()) == set(calibrate.CONTROLLERS)
    assert re.search(r'worst \|log10\| [0-9.]+', PRESET.read_text())


@pytest.mark.parametrize('controller', calibrate.CONTROLLERS)
def test_simulate_reproduces_the_presets_stated_table3(controller):
    """Under the preset simulate() gives the header's RMS per link to the bit (repr digits)."""
    config = load_config(FILES, overrides={'controller_node': {'controller': controller}})
    e = run(config, calibrate.CALIBRATED_DURATION).error()
    got = (rms(e[:, 0]), rms(e[:, 1]))
    assert got == stated_table()[controller], (controller, got)


def test_the_presets_stated_distance_is_its_table3s():
    """The header's worst |log10| is the distance of its own Table 3 (the tune's objective)."""
    # the tune's own header line, in full precision (the preamble rounds it)
    stated = float(re.findall(r'worst \|log10\| ([0-9.]+)', PRESET.read_text())[-1])
    assert calibrate.distance(stated_table())['worst'] == stated


def test_the_preset_is_far_from_the_paper_defaults_in_the_stated_direction():
    """The preset moves every entry to within 5x of the paper; paper.yaml's RFNN is 100x below."""
    table = stated_table()
    for name, paper in calibrate.PAPER_TABLE3.items():
        for ours, p in zip(table[name], paper):
            assert p / 5 < ours < p * 5, (name, ours, p)
    default = calibrate.table3(duration=1.0)['RFNN'][0]
    assert default < calibrate.PAPER_TABLE3['RFNN'][0] / 100


def test_the_papers_link1_ordering_holds_under_the_preset():
    """Link 1: each estimator lowers the error, the deadzone one by about the paper's 8x."""
    t = stated_table()
    assert t['RFNN_WFO'][0] < t['RFNN'][0] and t['RFNN_WDFO'][0] < t['RFNN_WDO'][0]
    assert 4 < t['RFNN'][0] / t['RFNN_WDO'][0] < 16       # paper: 3.0e-3 / 3.72e-4 = 8.1


def test_distance_is_zero_on_the_papers_table_and_counts_a_divergence():
    """The objective: 0 on the paper's table, MISS for a divergence, decades otherwise."""
    exact = {n: list(v) for n, v in calibrate.PAPER_TABLE3.items()}
    assert calibrate.distance(exact)['worst'] == 0.0
    exact['RFNN'][1] = float('inf')
    d = calibrate.distance(exact)
    assert d['worst'] == calibrate.MISS and d['mean'] == pytest.approx(calibrate.MISS / 8)
    tenfold = {n: [10 * a, b / 10] for n, (a, b) in calibrate.PAPER_TABLE3.items()}
    d = calibrate.distance(tenfold)
    assert d['worst'] == pytest.approx(1.0) and d['entries']['RFNN'] == pytest.approx([1, -1])


def test_a_lockstep_suite_run_under_the_preset_is_simulate_to_the_bit(tmp_path, ros_domain):
    """A lockstep `rfnn sim --params-file config/paper_closest.yaml` equals simulate()."""
    pytest.importorskip('rclpy')
    reader = pytest.importorskip('rosbags.rosbag2')
    from rosbags.typesys import get_typestore, Stores
    steps, out = 300, tmp_path / 'run'
    proc = subprocess.run(
        [str(Path(sys.executable).parent / 'rfnn'), 'sim', '--case', 'I', '--controller',
         'RFNN', '--duration', str(steps / 1000), '--out', str(out), '--quiet',
         '--params-file', str(PRESET), '--domain-id', str(ros_domain),
         '--startup-timeout', '60'],
        capture_output=True, text=True, timeout=180,
        env=dict(os.environ, ROS_DOMAIN_ID=str(ros_domain)))
    assert proc.returncode == 0, proc.stderr[-3000:]
    store = get_typestore(Stores.ROS2_JAZZY)
    with reader.Reader(out) as r:
        conns = [c for c in r.connections if c.topic == '/joint_states']
        q = np.array([store.deserialize_cdr(raw, c.msgtype).position
                      for c, _, raw in r.messages(connections=conns)])
    ref = run(load_config(FILES, overrides={'controller_node': {'controller': 'RFNN'}}),
              steps / 1000)
    assert np.array_equal(q[:, 0], ref['q_1']) and np.array_equal(q[:, 1], ref['q_2'])


def test_rfnn_reproduce_closest_runs_exactly_the_presets_configuration():
    """`rfnn reproduce --closest` passes the preset as overrides: the same config as the file."""
    from rfnn_control.tools.experiments.reproduce import closest_overrides
    assert load_config(overrides=closest_overrides()) == load_config(FILES)
    assert load_config(FILES) != load_config()
