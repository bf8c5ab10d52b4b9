"""
Helpers of the network-namespace tests: skip reasons and a graph probe.

The probe is a small rclpy program run as a process inside a namespace:
``python netns_support.py pub SECONDS TOPIC...`` publishes std_msgs/String on
the topics at 10 Hz; ``watch SECONDS [TOPIC...]`` prints each topic name as it
appears in the ROS graph (one JSON line each), stops early once every named
topic was seen, and ends with ``{"topics": [...]}``. Both print
``{"ready": true}`` first, once their node exists.
"""
import json
import os
from pathlib import Path
import re
import subprocess
import sys
import time

import pytest

from rfnn_control.tools.sim import netns

PROBE = str(Path(__file__).resolve())


def skip_unless_netns(need_iptables=False):
    """Skip the calling test (with the reason) unless namespaces work here."""
    reason = netns.unavailable(need_iptables)
    if reason:
        pytest.skip(f'needs network namespaces: {reason}')


def no_namespace_left():
    """Whether every rfnn<pid>a/b namespace belongs to a process still running."""
    for name in os.listdir(netns.NETNS_DIR):
        m = re.fullmatch(r'rfnn(\d+)[ab]', name)
        if m and not Path(f'/proc/{m.group(1)}').exists():
            return False
    return True


def dds_env(domain, discovery='SUBNET', peers=None):
    """Return the environment of a probe: domain, discovery range, UDP only."""
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE=discovery,
               FASTDDS_BUILTIN_TRANSPORTS='UDPv4', PYTHONUNBUFFERED='1')
    env.pop('ROS_LOCALHOST_ONLY', None)
    env.pop('ROS_STATIC_PEERS', None)
    if peers:
        env['ROS_STATIC_PEERS'] = peers
    return env


def start_probe(ns, mode, seconds, topics, env):
    """Start the probe in namespace ``ns``; return the Popen."""
    cmd = netns.Network.prefix_command(ns, [sys.executable, PROBE, mode, str(seconds), *topics])
    return subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)


def wait_ready(proc, timeout=180.0):
    """Wait until a probe has built its node (its first line); fail with its stderr."""
    import select
    if not select.select([proc.stdout], [], [], timeout)[0] or \
            proc.stdout.readline().strip() != '{"ready": true}':
        proc.kill()
        raise AssertionError(f'probe not ready within {timeout:g} s: {proc.stderr.read()[-800:]}')


def probe_topics(proc, timeout=180.0):
    """Wait for a watch probe; return the set of topic names it saw."""
    out, err = proc.communicate(timeout=timeout)
    for line in reversed(out.splitlines()):
        if line.startswith('{"topics"'):
            return set(json.loads(line)['topics'])
    raise AssertionError(f'probe printed no topic list (exit {proc.returncode}): {err[-800:]}')


def _main():
    import rclpy
    from std_msgs.msg import String

    mode, seconds, topics = sys.argv[1], float(sys.argv[2]), sys.argv[3:]
    rclpy.init()
    node = rclpy.create_node(f'rfnn_probe_{mode}')
    if mode == 'pub':
        pubs = [node.create_publisher(String, t, 10) for t in topics]
        node.create_timer(0.1, lambda: [p.publish(String(data='x')) for p in pubs])
    print(json.dumps({'ready': True}), flush=True)
    t_end = time.monotonic() + seconds
    seen = set()
    while time.monotonic() < t_end:
        rclpy.spin_once(node, timeout_sec=0.1)
        if mode == 'watch':
            for t in {n for n, _ in node.get_topic_names_and_types()} - seen:
                seen.add(t)
                print(json.dumps({'seen': t}), flush=True)
            if topics and all(t in seen for t in topics):
                break
    print(json.dumps({'topics': sorted(seen)}), flush=True)
    node.destroy_node()
    rclpy.shutdown()


if __name__ == '__main__':
    _main()
