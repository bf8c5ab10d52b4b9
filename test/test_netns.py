"""
Isolation across hosts (issue 15, point 5), with namespaces as the hosts.

Host A publishes the suite's topic names; host B is joined to A by one veth
pair, host C by another. What must not be seen is checked beside a control
that must be seen over the same link, so a dead link cannot pass the test.
Skipped with the reason where namespaces do not work (not root, no ip).
"""
import os

from netns_support import dds_env, probe_topics, skip_unless_netns, start_probe, wait_ready
import pytest
from rfnn_control import interfaces as ifc
from rfnn_control.tools.sim import netns

SUITE = [t.name for t in ifc.SUITE_TOPICS]
WATCH_S = 6.0       # wall seconds a watcher that must see nothing keeps looking


@pytest.fixture(scope='module')
def graph(domain_pool):
    """Run every publisher and watcher at once; return what each watcher saw."""
    skip_unless_netns()
    local, subnet, other = (domain_pool.take() for _ in range(3))   # ROS domains
    try:
        yield from _graph(local, subnet, other)
    finally:
        for d in (local, subnet, other):
            domain_pool.release(d)


def _graph(local, subnet, other):
    with netns.Network('rfnt') as net:
        a, b, c = (net.add_host(n) for n in 'abc')
        ab, ac = net.connect(a, b), net.connect(a, c)
        pubs = [start_probe(a, 'pub', 300, SUITE, dds_env(local, 'LOCALHOST')),
                start_probe(a, 'pub', 300, SUITE, dds_env(subnet, 'SUBNET'))]
        for p in pubs:       # the watchers look while the publishers are there
            wait_ready(p)
        watch = {
            'a_local': start_probe(a, 'watch', 90, SUITE, dds_env(local, 'LOCALHOST')),
            'b_local': start_probe(b, 'watch', WATCH_S, [], dds_env(local, 'LOCALHOST')),
            'b_subnet': start_probe(b, 'watch', WATCH_S, [], dds_env(local, 'SUBNET')),
            'c_other_domain': start_probe(c, 'watch', WATCH_S, [], dds_env(other, 'SUBNET')),
            'c_same_domain': start_probe(c, 'watch', 90, SUITE, dds_env(subnet, 'SUBNET')),
            'b_static_peer': start_probe(b, 'watch', 90, SUITE,
                                         dds_env(subnet, 'LOCALHOST', ab.addr[0])),
        }
        try:
            seen = {k: probe_topics(p) for k, p in watch.items()}
        finally:
            for p in [*pubs, *watch.values()]:
                p.kill()
                p.wait()
        assert ac.up and ab.up
        yield seen
    assert not any(h.startswith(net.tag) for h in os.listdir(netns.NETNS_DIR))


def test_a_node_on_another_domain_in_a_third_namespace_sees_none_of_the_suite(graph):
    assert graph['c_same_domain'] >= set(SUITE), 'control: same domain over the link sees it'
    assert not graph['c_other_domain'] & set(SUITE)


def test_localhost_discovery_keeps_a_suite_on_host_a_from_host_b(graph):
    assert graph['a_local'] >= set(SUITE), 'control: the suite is seen on its own host'
    assert not graph['b_local'] & set(SUITE)
    assert not graph['b_subnet'] & set(SUITE), 'a LOCALHOST suite is not announced on the link'


def test_static_peers_reach_the_other_host_from_localhost_discovery(graph):
    assert graph['b_static_peer'] >= set(SUITE)


def test_network_cleans_up_and_names_are_unique():
    skip_unless_netns()
    with netns.Network('rfnt') as net:
        a, b = net.add_host('x'), net.add_host('y')
        link = net.connect(a, b)
        assert a != b and str(os.getpid()) in a and len(link.ifname[0]) <= netns.IFNAMSIZ
        assert link.addr[0].startswith('192.0.2.')
        net.set_link(link, False)
        net.set_link(link, True)
    assert a not in os.listdir(netns.NETNS_DIR) and b not in os.listdir(netns.NETNS_DIR)


def test_unavailable_says_why(monkeypatch):
    monkeypatch.setattr(os, 'geteuid', lambda: 1000)
    assert 'need root (running as uid 1000)' in netns.unavailable()
    monkeypatch.setattr(os, 'geteuid', lambda: 0)
    monkeypatch.setattr(netns.shutil, 'which', lambda name: None if name == 'iptables' else '/x')
    assert 'iptables is not installed' in netns.unavailable(need_iptables=True)
    monkeypatch.setattr(netns.shutil, 'which', lambda name: None)
    assert 'ip command (iproute2) is not installed' in netns.unavailable()
