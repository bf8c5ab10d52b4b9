"""
``rfnn sim --split-hosts``: the suite over two network namespaces (issue 15).

Plant and recorder in host A, controller and trajectory node in host B, one
veth pair between them. Lockstep across the hosts is the in-process run to
the bit, also through a link cut (the plant waits for the cable) and under
packet loss (reliable QoS repairs it). Skipped with the reason where
namespaces (or, for the loss, iptables) do not work here.
"""
from pathlib import Path
import re
import subprocess
import sys

from netns_support import no_namespace_left, skip_unless_netns
import numpy as np
import pytest
from rfnn_control.bag.reader import read_bag
from rfnn_control.core.simulation import simulate
from rfnn_control.tools.sim import netns
import yaml

pytest.importorskip('rclpy')
RFNN = str(Path(sys.executable).parent / 'rfnn')


def sim(out, domain, *extra, timeout=240):
    """Run rfnn sim --split-hosts on ROS domain ``domain``; return the finished process."""
    return subprocess.run([RFNN, 'sim', '--split-hosts', '--out', str(out), '--quiet',
                           '--domain-id', str(domain), '--startup-timeout', '90', *extra],
                          capture_output=True, text=True, timeout=timeout)


def assert_equals_in_process(out, duration):
    rec = read_bag(out)
    ref = simulate('I', 'RFNN_WDFO', duration)
    for name in ('q_1', 'q_2', 'qd_1', 'qd_2'):
        assert np.array_equal(rec.data[name], ref[name]), name
    return rec


def test_options_need_split_hosts_and_a_cut_is_at_colon_length(tmp_path):
    for extra, msg in ((['--cut-link', '1:0.3'], 'need --split-hosts'),
                       (['--split-hosts', '--cut-link', 'soon'],
                        "AT:LENGTH in seconds, got 'soon'"),
                       (['--split-hosts', '--packet-loss', '1.5'], 'in [0, 1), got 1.5')):
        p = subprocess.run([RFNN, 'sim', '--out', str(tmp_path / 'x'), *extra],
                           capture_output=True, text=True, timeout=60)
        assert p.returncode == 2 and msg in p.stderr, p.stderr


def test_lockstep_across_two_hosts_equals_the_in_process_run(tmp_path, ros_domain):
    skip_unless_netns()
    p = sim(tmp_path / 'run', ros_domain, '--duration', '0.4')
    assert p.returncode == 0, p.stderr[-3000:]
    assert 'two hosts: host A' in p.stderr and 'SUBNET multicast' in p.stderr
    assert_equals_in_process(tmp_path / 'run', 0.4)
    assert no_namespace_left()


def test_lockstep_waits_through_a_link_cut_and_the_bag_equals_the_uninterrupted_run(
        tmp_path, ros_domain):
    skip_unless_netns()
    p = sim(tmp_path / 'run', ros_domain, '--duration', '1.5', '--cut-link', '0.3:0.3')
    assert p.returncode == 0, p.stderr[-3000:]
    faults = yaml.safe_load((tmp_path / 'run' / 'logs' / 'link_faults.yaml').read_text())
    cut = faults['link_cuts'][0]
    assert 0 < cut['plant_step_at_cut'] < 1500 and cut['down_wall_s'] >= 0.3
    rec = assert_equals_in_process(tmp_path / 'run', 1.5)
    # the plant waited for the cable: a command took about as long as the cut
    st = next(iter(rec.diagnostics[-1][1].values()))
    assert float(st['latency_run_max_us']) > 0.25e6, st
    assert no_namespace_left()


def test_static_peers_and_packet_loss_into_host_b_still_equal_the_in_process_run(
        tmp_path, ros_domain):
    skip_unless_netns()
    reason = netns.unavailable(need_iptables=True)
    if reason:
        pytest.skip(f'packet loss needs iptables: {reason}')
    # two attempts in fresh directories: the drops are random (iptables' statistic match),
    # and once in a loaded run they took discovery traffic so the first command never came
    for attempt in range(2):
        run = tmp_path / f'run{attempt}'
        p = sim(run, ros_domain, '--duration', '0.5', '--static-peers', '--packet-loss', '0.05')
        if p.returncode == 0:
            break
    assert p.returncode == 0, p.stderr[-3000:]
    assert 'ROS_STATIC_PEERS (unicast)' in p.stderr and '5% packet loss' in p.stderr
    faults = yaml.safe_load((run / 'logs' / 'link_faults.yaml').read_text())
    assert faults['packets_dropped'] > 0
    assert_equals_in_process(run, 0.5)
    assert no_namespace_left()


def test_free_running_rides_out_a_link_cut_in_a_position_hold(tmp_path, ros_domain):
    """
    Pull the cable for 1 s: the watchdog's position hold keeps the arm where it tripped.

    Controller and plant find each other again and the run ends tracking.
    """
    skip_unless_netns()
    p = sim(tmp_path / 'run', ros_domain, '--free-running', '--duration', '5',
            '--cut-link', '1.5:1.0')
    assert p.returncode == 0, p.stderr[-3000:]
    log = (tmp_path / 'run' / 'logs' / 'plant_node.log').read_text()
    trips = [(int(a), int(b)) for a, b in re.findall(
        r'watchdog: no command .*? at k=(\d+); applying a position hold.*?\n'
        r'.*?commands resumed at k=(\d+)', log)]
    a, b = max(trips, key=lambda t: t[1] - t[0])
    assert b - a > 800, trips                    # the cut, not a scheduling hiccup
    rec = read_bag(tmp_path / 'run')
    d = rec.data
    assert np.all(np.isfinite(d['q_1'])) and len(d['q_1']) == 5001   # the clock kept going
    held = np.abs(d['q_1'][a:b + 1] - d['q_1'][a])
    assert np.max(held) < 0.015, 'hold: droop of a few mrad, zero torque falls ~90 mrad'
    # stable at the end, not diverged (~rad): 2e-5 rad on a quiet host, 16 mrad seen
    # with 6 runnable processes on 2 cores, where further controller stalls trip the hold
    last = d['t'] > d['t'][-1] - 1.0
    for j in (1, 2):
        assert np.max(np.abs(d[f'qref_{j}'][last] - d[f'q_{j}'][last])) < 0.05
    assert any('gap from' in n and '/rfnn_controller/signals' in n for n in rec.notes)
    st = next(iter(rec.diagnostics[-1][1].values()))
    assert int(st['watchdog_trips']) >= 1 and 'mrad' in st['last_outage'], st
    assert no_namespace_left()
