"""
``rfnn sim --split-hosts``: the suite over two hosts joined by one cable.

Host A (a network namespace, tools/sim/netns.py) runs the plant and the recorder, host B
the controller, the trajectory node and ``rfnn sim`` itself; both are created for the run
and removed after it, also when it fails. Discovery, the heartbeat profile and the faults
on the cable (``--static-peers``, ``--cut-link``, ``--packet-loss``, written to
``<out>/logs/link_faults.yaml``): docs/reliability.md, section 8.
"""
from __future__ import annotations

import atexit
import os
import tempfile
import threading
import time

import yaml

from . import netns

HOSTS = {'plant_node': 'a', 'recorder_node': 'a', 'controller_node': 'b',
         'trajectory_node': 'b'}
DRIVER_HOST = 'b'      # where rfnn sim's lifecycle client runs: with the controller
HEARTBEAT_NS = 20_000_000
# Fast DDS's reliable writers announce what they sent every 3 s by default; a
# sample lost on the cable is repaired only then, and a lockstep plant waiting
# for a lost command waits that long. 20 ms repairs it within a few steps.
WRITER_PROFILE = f"""<?xml version="1.0" encoding="UTF-8"?>
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
    <data_writer profile_name="rfnn_split_hosts_writer" is_default_profile="true">
      <times>
        <heartbeatPeriod><sec>0</sec><nanosec>{HEARTBEAT_NS}</nanosec></heartbeatPeriod>
      </times>
    </data_writer>
  </profiles>
</dds>
"""


def add_arguments(parser):
    """
    Add the --split-hosts options to ``rfnn sim``'s parser.

    Parameters
    ----------
    parser : argparse.ArgumentParser
        ``rfnn sim``'s parser.

    """
    g = parser.add_argument_group('two hosts (network namespaces; needs root, ip, iptables)')
    g.add_argument('--split-hosts', action='store_true',
                   help='plant and recorder in one network namespace, controller and '
                        'trajectory node in another, joined by a veth pair')
    g.add_argument('--static-peers', action='store_true',
                   help='with --split-hosts: discover by ROS_STATIC_PEERS (unicast) instead '
                        'of SUBNET multicast')
    g.add_argument('--cut-link', action='append', default=[], metavar='AT:LENGTH',
                   help='with --split-hosts: take the link down at simulated time AT (s) '
                        'for LENGTH wall seconds (repeatable)')
    g.add_argument('--packet-loss', type=float, default=0.0, metavar='P',
                   help='with --split-hosts: drop this fraction (0-1) of the packets into '
                        'host B')


class SplitHosts:
    """
    The two hosts of one run: namespaces, the link, each node's host and environment.

    Parameters
    ----------
    static_peers : bool
        Discover through ROS_STATIC_PEERS instead of SUBNET multicast.
    cuts : sequence of (float, float)
        (simulated time, wall seconds) of each link cut.
    packet_loss : float
        Fraction of the packets into host B dropped.

    """

    def __init__(self, static_peers=False, cuts=(), packet_loss=0.0):
        self.static_peers, self.cuts, self.packet_loss = static_peers, sorted(cuts), packet_loss
        self.net = netns.Network('rfnn')
        self.events = []
        self._restore = None
        self._thread = None
        fd, self.profile = tempfile.mkstemp(prefix='rfnn_split_hosts_', suffix='.xml')
        with os.fdopen(fd, 'w', encoding='utf-8') as f:
            f.write(WRITER_PROFILE)
        atexit.register(self._remove_profile)     # also if the run never gets to close()
        try:
            self.ns = {h: self.net.add_host(h) for h in 'ab'}
            self.link = self.net.connect(self.ns['a'], self.ns['b'])
            self.addr = dict(zip('ab', self.link.addr))
            if packet_loss:
                self.net.set_loss(self.ns['b'], self.link.ifname[1], packet_loss)
        except BaseException:
            self.net.close()
            self._remove_profile()
            raise

    def describe(self) -> str:
        """Return one line on the hosts, their addresses and the discovery."""
        how = ('ROS_STATIC_PEERS (unicast)' if self.static_peers
               else 'SUBNET multicast')
        loss = f', {self.packet_loss:.0%} packet loss into host B' if self.packet_loss else ''
        return (f"host A {self.ns['a']} ({self.addr['a']}: plant, recorder), host B "
                f"{self.ns['b']} ({self.addr['b']}: controller, trajectory), discovery by "
                f'{how}{loss}')

    def command(self, node: str, cmd) -> list:
        """
        Return a node's command line run inside its host.

        Parameters
        ----------
        node : str
            One of :data:`HOSTS`.
        cmd : list of str
            The command line.

        Returns
        -------
        list of str
            The command behind ``ip netns exec <host>``.

        """
        return self.net.prefix_command(self.ns[HOSTS[node]], cmd)

    def env(self, host: str, env: dict) -> dict:
        """
        Return the environment of a process in ``host``: discovery across the link.

        Parameters
        ----------
        host : str
            'a' or 'b'.
        env : dict
            The run's environment (domain id etc.).

        Returns
        -------
        dict
            A copy with the discovery range, the static peers and the writer
            profile (heartbeat every 20 ms).

        """
        env = dict(env, FASTRTPS_DEFAULT_PROFILES_FILE=self.profile)
        env.pop('ROS_STATIC_PEERS', None)
        if self.static_peers:
            env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
            env['ROS_STATIC_PEERS'] = self.addr['b' if host == 'a' else 'a']
        else:
            env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'SUBNET'
        return env

    def enter(self):
        """Move this thread into host B (the lifecycle client's host) until :meth:`close`."""
        ctx = netns.entered(self.ns[DRIVER_HOST])
        ctx.__enter__()
        self._restore = ctx

    def start_faults(self, suite):
        """
        Run the link cuts of this run in a thread, following the plant's progress.

        Parameters
        ----------
        suite : Suite
            The run (its ``progress``, ``dt``, ``logs``, ``procs``).

        """
        if self.cuts or self.packet_loss:
            self._thread = threading.Thread(target=self._faults, args=(suite,), daemon=True)
            self._thread.start()

    def _faults(self, suite):
        suite.watcher_priority()
        plant = suite.procs['plant_node']
        for at, length in self.cuts:
            while suite.progress[0] * suite.dt < at:
                if plant.poll() is not None or not self.net.hosts:
                    return
                time.sleep(0.005)
            k = suite.progress[0]
            t0 = time.time()
            self.net.set_link(self.link, False)
            time.sleep(length)
            if not self.net.hosts:
                return
            self.net.set_link(self.link, True)
            self.events.append({'cut_at_sim_s': at, 'plant_step_at_cut': k,
                                'down_wall_s': round(time.time() - t0, 4),
                                'wall_time_down': t0})
            self._write(suite)

    def _write(self, suite):
        faults = {'link_cuts': self.events, 'packet_loss_into_host_b': self.packet_loss}
        if self.packet_loss and self.net.hosts:
            faults['packets_dropped'] = self.net.dropped(self.ns['b'])
        (suite.logs / 'link_faults.yaml').write_text(yaml.safe_dump(faults, sort_keys=False),
                                                     encoding='utf-8')

    def close(self, suite=None):
        """
        Leave host B, write the faults' log and remove both hosts.

        Parameters
        ----------
        suite : Suite, optional
            The run, for ``logs/link_faults.yaml``.

        """
        if self._thread is not None:
            self._thread.join(timeout=max((c[1] for c in self.cuts), default=0.0) + 1.0)
        if suite is not None and (self.cuts or self.packet_loss):
            self._write(suite)
        if self._restore is not None:
            self._restore.__exit__(None, None, None)
            self._restore = None
        self.net.close()
        self._remove_profile()

    def _remove_profile(self):
        if os.path.exists(self.profile):
            os.unlink(self.profile)


def parse_cut(text: str) -> tuple:
    """
    Return (simulated time, wall seconds) of a ``--cut-link AT:LENGTH``.

    Parameters
    ----------
    text : str
        'AT:LENGTH', both in seconds.

    Returns
    -------
    tuple of float
        (AT, LENGTH).

    Raises
    ------
    ValueError
        Naming the option and the bad value.

    """
    try:
        at, length = (float(v) for v in text.split(':'))
    except ValueError:
        raise ValueError(f'--cut-link must be AT:LENGTH in seconds, got {text!r}') from None
    if not (at >= 0 and 0 < length <= 600):
        raise ValueError(f'--cut-link {text!r}: AT must be >= 0 and LENGTH in (0, 600] s')
    return at, length


def from_args(args):
    """
    Return the SplitHosts ``rfnn sim``'s options ask for, or None.

    Parameters
    ----------
    args : argparse.Namespace
        ``rfnn sim``'s options.

    Returns
    -------
    SplitHosts or None
        None without ``--split-hosts``.

    Raises
    ------
    ValueError
        On a bad option or where namespaces cannot be made (the reason).

    """
    if not getattr(args, 'split_hosts', False):
        if args.static_peers or args.cut_link or args.packet_loss:
            raise ValueError('--static-peers, --cut-link and --packet-loss need --split-hosts')
        return None
    cuts = [parse_cut(c) for c in args.cut_link]
    if not 0.0 <= args.packet_loss < 1.0:
        raise ValueError(f'--packet-loss must be in [0, 1), got {args.packet_loss}')
    reason = netns.unavailable(need_iptables=args.packet_loss > 0)
    if reason:
        raise ValueError(f'--split-hosts cannot run here: {reason}')
    netns.remove_stale('rfnn')      # what a killed run (SIGKILL: no atexit) left
    return SplitHosts(args.static_peers, cuts, args.packet_loss)
