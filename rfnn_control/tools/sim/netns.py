"""
Two hosts on one machine: Linux network namespaces joined by veth pairs.

Everything created here is named ``<prefix><pid>...`` and removed by
:meth:`Network.close`, which an ``atexit`` hook also calls; :func:`remove_stale` removes
what a killed process left; :func:`unavailable` says why it cannot run here (it needs
root, ``ip`` and, for packet loss, ``iptables``). The addresses and what they isolate:
docs/reliability.md, section 8.
"""
from __future__ import annotations

import atexit
import contextlib
import ctypes
from dataclasses import dataclass, field
import os
from pathlib import Path
import re
import shutil
import subprocess

NETNS_DIR = Path('/run/netns')
TEST_NET = '192.0.2.'          # TEST-NET-1: documentation addresses, never routed
MULTICAST = '224.0.0.0/4'      # DDS discovery (SUBNET) needs a multicast route
CLONE_NEWNET = 0x40000000
IFNAMSIZ = 15                  # longest interface name Linux takes
LOSS_COMMENT = 'rfnn-loss'


class NetnsError(RuntimeError):
    """A namespace command failed; the message has the command and its error."""


def _ip(*args, check=True):
    return _run(['ip', *args], check)


def _run(cmd, check=True):
    r = subprocess.run(cmd, capture_output=True, text=True)
    if check and r.returncode != 0:
        raise NetnsError(f"{' '.join(cmd)}: {r.stderr.strip() or r.stdout.strip()} "
                         f'(exit {r.returncode})')
    return r


def unavailable(need_iptables: bool = False) -> str | None:
    """
    Say why namespaces cannot be used here, or return None.

    Parameters
    ----------
    need_iptables : bool, optional
        Also require ``iptables`` with the ``statistic`` match.

    Returns
    -------
    str or None
        The reason (not root, no ``ip``, ``ip netns add`` refused, no
        iptables), or None when everything needed works.

    """
    if os.geteuid() != 0:
        return 'network namespaces need root (running as uid %d)' % os.geteuid()
    if shutil.which('ip') is None:
        return 'the ip command (iproute2) is not installed'
    if need_iptables and shutil.which('iptables') is None:
        return 'iptables is not installed (apt-get install iptables)'
    probe = f'rfnnprobe{os.getpid()}'
    r = _ip('netns', 'add', probe, check=False)
    try:
        if r.returncode != 0:
            return f'ip netns add fails here: {r.stderr.strip()}'
        if need_iptables:
            r = _run(['ip', 'netns', 'exec', probe, 'iptables', '-A', 'INPUT', '-m', 'statistic',
                      '--mode', 'random', '--probability', '0.5', '-j', 'DROP'], check=False)
            if r.returncode != 0:
                return f'iptables statistic match unusable: {r.stderr.strip()}'
    finally:
        _ip('netns', 'del', probe, check=False)
    return None


@dataclass
class Link:
    """A veth pair between two namespaces: interface names and /30 addresses."""

    ns: tuple            # (namespace a, namespace b)
    ifname: tuple        # (interface in a, interface in b)
    addr: tuple          # (address in a, address in b), without the prefix length
    up: bool = True


@dataclass
class Network:
    """Namespaces (hosts) and the links between them, removed on :meth:`close`."""

    prefix: str = 'rfnn'
    hosts: list = field(default_factory=list)
    links: list = field(default_factory=list)

    def __post_init__(self):
        self.tag = f'{self.prefix}{os.getpid()}'
        _OPEN.append(self)

    # -- building -------------------------------------------------------------
    def add_host(self, name: str) -> str:
        """
        Create a namespace (a host) with its loopback up.

        Parameters
        ----------
        name : str
            Short name, e.g. 'a'; the namespace is ``<prefix><pid><name>``.

        Returns
        -------
        str
            The namespace's name.

        """
        ns = f'{self.tag}{name}'
        _ip('netns', 'add', ns)
        self.hosts.append(ns)
        _ip('-n', ns, 'link', 'set', 'lo', 'up')
        return ns

    def connect(self, ns_a: str, ns_b: str) -> Link:
        """
        Join two hosts by a veth pair with addresses from 192.0.2.0/24.

        Parameters
        ----------
        ns_a, ns_b : str
            Namespaces made by :meth:`add_host`.

        Returns
        -------
        Link
            Interface names and addresses (link n: 192.0.2.4n+1 and +2).

        """
        n = len(self.links)
        if n >= 63:
            raise NetnsError('at most 63 links (one /30 each in 192.0.2.0/24)')
        base = f'{self.prefix[:2]}{os.getpid()}l{n}'
        names = (base + 'a', base + 'b')
        if len(names[0]) > IFNAMSIZ:
            raise NetnsError(f'interface name {names[0]!r} is longer than {IFNAMSIZ}')
        _ip('link', 'add', names[0], 'type', 'veth', 'peer', 'name', names[1])
        link = Link((ns_a, ns_b), names, (f'{TEST_NET}{4 * n + 1}', f'{TEST_NET}{4 * n + 2}'))
        self.links.append(link)
        for ns, ifname, addr in zip(link.ns, link.ifname, link.addr):
            _ip('link', 'set', ifname, 'netns', ns)
            _ip('-n', ns, 'addr', 'add', f'{addr}/30', 'dev', ifname)
        self.set_link(link, True)
        return link

    # -- using ----------------------------------------------------------------
    @staticmethod
    def prefix_command(ns: str, cmd) -> list:
        """
        Return ``cmd`` prefixed to run inside namespace ``ns``.

        Parameters
        ----------
        ns : str
            The namespace.
        cmd : list of str
            The command line.

        Returns
        -------
        list of str
            ``['ip', 'netns', 'exec', ns, *cmd]``.

        """
        return ['ip', 'netns', 'exec', ns, *cmd]

    def set_link(self, link: Link, up: bool):
        """
        Take a link down (the cable pulled) or bring it back up.

        Parameters
        ----------
        link : Link
            One of :attr:`links`.
        up : bool
            True to bring it up (routes restored), False to take it down.

        """
        for ns, ifname in zip(link.ns, link.ifname):
            _ip('-n', ns, 'link', 'set', ifname, 'up' if up else 'down')
        if up:
            # a link going down takes its routes with it; the /30 comes back
            # with the address, the multicast route must be set again
            for ns, ifname in zip(link.ns, link.ifname):
                _ip('-n', ns, 'route', 'replace', MULTICAST, 'dev', ifname)
        link.up = up

    def set_loss(self, ns: str, ifname: str, fraction: float):
        """
        Drop a random ``fraction`` of the packets arriving at ``ifname`` in ``ns``.

        Parameters
        ----------
        ns : str
            The receiving host.
        ifname : str
            Its interface (the veth end in ``ns``).
        fraction : float
            0..1; 0 removes the rule.

        Raises
        ------
        ValueError
            If ``fraction`` is outside [0, 1].

        """
        if not 0.0 <= fraction <= 1.0:
            raise ValueError(f'packet loss fraction must be in [0, 1], got {fraction}')
        self.clear_loss(ns)
        if fraction > 0.0:
            _run(self.prefix_command(ns, [
                'iptables', '-A', 'INPUT', '-i', ifname, '-m', 'statistic', '--mode', 'random',
                '--probability', repr(fraction), '-m', 'comment', '--comment', LOSS_COMMENT,
                '-j', 'DROP']))

    def clear_loss(self, ns: str):
        """
        Remove the loss rules :meth:`set_loss` added in ``ns``.

        Parameters
        ----------
        ns : str
            The host.

        """
        rules = _run(self.prefix_command(ns, ['iptables', '-S', 'INPUT']), check=False)
        for line in rules.stdout.splitlines():
            if LOSS_COMMENT in line and line.startswith('-A '):
                _run(self.prefix_command(ns, ['iptables', '-D', *line.split()[1:]]),
                     check=False)

    def dropped(self, ns: str) -> int:
        """
        Return how many packets the loss rules in ``ns`` have dropped.

        Parameters
        ----------
        ns : str
            The host.

        Returns
        -------
        int
            Sum of the rules' packet counters.

        """
        out = _run(self.prefix_command(ns, ['iptables', '-L', 'INPUT', '-n', '-v', '-x']),
                   check=False).stdout
        return sum(int(ln.split()[0]) for ln in out.splitlines() if LOSS_COMMENT in ln)

    def close(self):
        """Remove every namespace made here (their veth ends go with them)."""
        for ns in reversed(self.hosts):
            _ip('netns', 'del', ns, check=False)
        self.hosts.clear()
        self.links.clear()
        if self in _OPEN:
            _OPEN.remove(self)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


_OPEN: list = []
atexit.register(lambda: [net.close() for net in list(_OPEN)])


def remove_stale(prefix: str = 'rfnn') -> list:
    """
    Remove namespaces ``<prefix><pid>...`` whose process no longer runs.

    Parameters
    ----------
    prefix : str, optional
        The prefix the namespaces were made with.

    Returns
    -------
    list of str
        The namespaces removed.

    """
    gone = []
    for path in NETNS_DIR.glob(f'{prefix}[0-9]*') if NETNS_DIR.is_dir() else ():
        m = re.match(r'\d+', path.name[len(prefix):])     # the pid right after the prefix
        pid = int(m.group()) if m else 0
        if pid and not Path(f'/proc/{pid}').exists():
            _ip('netns', 'del', path.name, check=False)
            gone.append(path.name)
    return gone


@contextlib.contextmanager
def entered(ns: str):
    """
    Run the calling thread inside namespace ``ns`` for the ``with`` block.

    Sockets (and threads) created in the block belong to ``ns``; on exit the
    thread goes back to the namespace it was in.

    Parameters
    ----------
    ns : str
        A namespace under /run/netns.

    Yields
    ------
    None
        Inside the block the thread is in ``ns``.

    """
    libc = ctypes.CDLL(None, use_errno=True)
    own = os.open('/proc/thread-self/ns/net', os.O_RDONLY)
    target = os.open(NETNS_DIR / ns, os.O_RDONLY)
    try:
        if libc.setns(target, CLONE_NEWNET) != 0:
            err = ctypes.get_errno()
            raise NetnsError(f'setns into {ns}: {os.strerror(err)}')
        try:
            yield
        finally:
            libc.setns(own, CLONE_NEWNET)
    finally:
        os.close(target)
        os.close(own)
