"""
``rfnn bench suite --split-hosts``: the suite's figures across two hosts (issue 15).

The floor and both runs go once on one host and once over a namespace pair;
the JSON holds the split figures, each ratio to the floor across the pair,
and no namespace outlives the command. No figure is asserted (they are
printed): tiny durations only check that every one is there. Skipped with
the reason where namespaces do not work here.
"""
import json
import os
from pathlib import Path
import subprocess
import sys

from netns_support import no_namespace_left, skip_unless_netns
import pytest

pytest.importorskip('rclpy')
RFNN = str(Path(sys.executable).parent / 'rfnn')
ROOT = Path(__file__).resolve().parents[1]


def test_static_peers_needs_split_hosts(tmp_path):
    p = subprocess.run([RFNN, 'bench', 'suite', '--static-peers', '--out', str(tmp_path / 'b')],
                       capture_output=True, text=True, timeout=60)
    assert p.returncode == 2 and '--static-peers needs --split-hosts' in p.stderr, p.stderr


def test_split_hosts_figures_beside_the_single_host_ones(tmp_path, ros_domain):
    skip_unless_netns()
    # two attempts in fresh directories: bringing up two hosts' discovery is timing on a
    # shared 2-core VM (one of five loaded runs failed to start); the figures are not checked
    for attempt in range(2):
        report, out = tmp_path / f'bench{attempt}.json', tmp_path / f'b{attempt}'
        p = subprocess.run([RFNN, 'bench', 'suite', '--split-hosts', '--out', str(out),
                            '--realtime-duration', '1', '--lockstep-duration', '0.5',
                            '--floor-round-trips', '200', '--floor-steps', '200',
                            '--json', str(report)],
                           capture_output=True, text=True, timeout=900,
                           env=dict(os.environ, ROS_DOMAIN_ID=str(ros_domain)))
        assert no_namespace_left()
        if p.returncode == 0:
            break
    assert p.returncode == 0, p.stderr[-2000:]
    assert no_namespace_left()
    res = json.loads(report.read_text())
    split = res['split_hosts']
    assert 'host A' in split['hosts']
    for where in (res, split):
        assert where['floor']['ping_pong']['round_trips'] == 200
        assert where['floor']['pacer']['steps'] == 200
    for mode in ('realtime', 'lockstep'):
        assert split[mode]['failure'] is None, split[mode]['failure']
        assert split[mode]['steps'] > 0
    # lockstep across the pair is the in-process run to the bit
    assert split['lockstep']['equals_in_process'] is True
    for key, r in split['ratios_to_floor'].items():
        if key == 'stale_command_fraction' and r['floor'] == 0:
            assert r['ratio'] is None        # a floor without stale periods: no ratio
            continue
        assert r['floor'] and r['ratio'] is not None, key
    assert 'split hosts beside one host' in p.stdout
    assert (out / 'split_hosts' / 'realtime').is_dir()


def test_lockstep_under_realtime_params_equals_the_in_process_run(tmp_path, ros_domain):
    # issue 26's command: the lockstep run has the file on top of paper.yaml (delay
    # compensation off), and its bag must equal simulate() of that same configuration
    report = tmp_path / 'bench.json'
    p = subprocess.run([RFNN, 'bench', 'suite', '--out', str(tmp_path / 'b'),
                        '--realtime-params', 'config/realtime_paper.yaml',
                        '--realtime-duration', '0.5', '--lockstep-duration', '0.5',
                        '--floor-round-trips', '200', '--floor-steps', '200',
                        '--json', str(report)],
                       capture_output=True, text=True, timeout=600, cwd=ROOT,
                       env=dict(os.environ, ROS_DOMAIN_ID=str(ros_domain)))
    assert p.returncode == 0, p.stderr[-2000:]
    res = json.loads(report.read_text())
    assert res['suite']['lockstep']['failure'] is None
    assert res['suite']['lockstep']['equals_in_process'] is True
    assert res['suite']['ratios_to_floor']['period_jitter_p99']['target'] == '<= 1.5'
