"""
``rfnn sim``: the four nodes as separate OS processes, recorded to a bag.

Starts the nodes in their own ROS domain, takes the managed nodes through their
lifecycle, runs the simulated duration, stops them (the recorder last) and prints a
summary computed from the bag; a node that fails or refuses a transition ends the run
with its log tail. The sequence and its reasons: docs/nodes.md (``rfnn sim``).
"""
from __future__ import annotations

from dataclasses import dataclass, field
import math
import os
from pathlib import Path
import signal
import subprocess
import sys
import threading
import time

import yaml

from . import split_hosts
from ..progress import Progress
from ... import interfaces as ifc
from ...core import params as P
from ...core.control.registry import DEFAULT, names

NODES = ('recorder_node', 'controller_node', 'trajectory_node', 'plant_node')
# managed (lifecycle) nodes: configured in this order, activated in ACTIVATE order
MANAGED = ('controller_node', 'plant_node')
ACTIVATE = ('controller_node', 'plant_node')
TRANSITION_TIMEOUT = 60.0    # s (wall): configure compiles and warms the core up
TRANSITION = 'lifecycle_msgs/msg/TransitionEvent'   # a managed node's <node>/transition_event

# what the plant waits for before step 0: subscriptions on each topic besides its own
GRAPH = {
    ifc.JOINT_STATES: 2,       # controller, recorder
    ifc.CLOCK: 2,              # trajectory node, recorder
    ifc.TRUE_SIGNALS: 1,       # recorder
    ifc.DIAGNOSTICS: 1,        # recorder
    ifc.COMMANDS: 1,           # recorder (the plant's own is not counted)
    ifc.SIGNALS: 1,            # recorder
    ifc.TRAJECTORY: 2,         # controller, recorder
    ifc.POINT: 1,              # recorder
}
FOXGLOVE = 'foxglove_node'     # the live view, with --foxglove
# the controller's per-step topics (volatile): the recorder must have matched their
# publisher before step 0, or the bag lacks step 0's command and signals
RECORDED_FROM_STEP_0 = (ifc.COMMANDS, ifc.SIGNALS)


def unmatched_topics(matched_file: Path, topics) -> list:
    """
    Return which of ``topics`` the recorder's ``--matched-file`` shows no publisher on.

    Parameters
    ----------
    matched_file : pathlib.Path
        ``recorder_node --matched-file`` ('TOPIC N' lines); absent = nothing matched.
    topics : iterable of str
        The topics that need a matched publisher.

    Returns
    -------
    list of str
        The topics without one, in the order given.

    """
    try:
        lines = Path(matched_file).read_text(encoding='utf-8').splitlines()
    except OSError:
        lines = []
    counts = {}
    for line in lines:
        topic, _, n = line.rpartition(' ')
        if n.isdigit():
            counts[topic] = int(n)
    return [t for t in topics if counts.get(t, 0) < 1]


def graph_counts(foxglove: bool = False) -> dict:
    """
    Return what the plant waits for: :data:`GRAPH`, one more where foxglove_node listens.

    Parameters
    ----------
    foxglove : bool
        foxglove_node runs with the suite (``--foxglove``).

    Returns
    -------
    dict
        Topic -> subscriptions besides the plant's own.

    """
    if not foxglove:
        return dict(GRAPH)
    from ...ros.foxglove_node import SUBSCRIBED

    # raised, not merely met: else the plant could start before the recorder joined
    return {t: n + (t in SUBSCRIBED) for t, n in GRAPH.items()}


def add_arguments(name, parser):
    parser.add_argument('--task', default='free', choices=P.TASKS,
                        help='free arm (default) or the constrained arm of Section 5.2 '
                             '(adds config/constrained.yaml: end effector on a line)')
    parser.add_argument('--case', default='I', choices=P.CASES)
    in_process = ', '.join(names(in_nodes=False))
    parser.add_argument('--controller', default=DEFAULT, choices=names(in_nodes=True),
                        help=f"the paper's controllers or the baselines ({in_process} needs the "
                             'true plant: in-process only, rfnn reproduce)')
    parser.add_argument('--reference', default='circle', choices=P.REFERENCES)
    parser.add_argument('--duration', type=float, default=5.0,
                        help='simulated seconds (default 5)')
    parser.add_argument('--out', default=None,
                        help='recording directory (default runs/sim-<case>-<controller>-<time>)')
    mode = parser.add_mutually_exclusive_group()
    mode.add_argument('--lockstep', dest='lockstep', action='store_true', default=True,
                      help="the plant waits for each step's command: deterministic (default)")
    mode.add_argument('--free-running', dest='lockstep', action='store_false',
                      help='the plant applies the freshest command on the wall clock')
    parser.add_argument('--real-time-factor', type=float, default=None,
                        help='1.0 = wall clock, 0 = as fast as possible '
                             '(default: 0 lockstep, 1.0 free-running)')
    parser.add_argument('--domain-id', type=int, default=None,
                        help='ROS_DOMAIN_ID for the nodes (default: $ROS_DOMAIN_ID where set, '
                             'else derived from the pid)')
    parser.add_argument('--no-localhost-only', action='store_true',
                        help='discover over the subnet instead of localhost only')
    parser.add_argument('--params-file', default=None,
                        help='a ros__parameters YAML applied on top of config/paper.yaml '
                             '(and config/realtime.yaml when free-running)')
    parser.add_argument('--startup-timeout', type=float, default=60.0,
                        help='wall seconds for the nodes to find each other (default 60)')
    parser.add_argument('--quiet', action='store_true', help='no progress bar')
    parser.add_argument('--realtime-priority', type=int, default=None, metavar='N',
                        help='SCHED_FIFO priority of the plant and the controller, 1-99, 0 = off '
                             '(default 50; without the permission the nodes warn and run '
                             'normally)')
    split_hosts.add_arguments(parser)
    _add_foxglove_arguments(parser)


def _add_foxglove_arguments(parser):
    from ...ros import foxglove_node as fg

    g = parser.add_argument_group('live view (foxglove_node, docs/visualization.md)')
    g.add_argument('--foxglove', action='store_true',
                   help='serve the run over the Foxglove WebSocket protocol while it happens')
    g.add_argument('--foxglove-host', default=fg.DEFAULT_HOST,
                   help=f'address to listen on (default {fg.DEFAULT_HOST}; a non-loopback '
                        'address needs --foxglove-allow-remote)')
    g.add_argument('--foxglove-port', type=int, default=fg.DEFAULT_PORT,
                   help=f'TCP port (default {fg.DEFAULT_PORT}; 0 = any free port)')
    g.add_argument('--foxglove-allow-remote', action='store_true',
                   help='allow a --foxglove-host that is not a loopback address (unencrypted)')
    g.add_argument('--foxglove-max-rate', type=float, default=fg.DEFAULT_MAX_RATE,
                   help='messages per second per topic to the viewer (default '
                        f'{fg.DEFAULT_MAX_RATE:g}; 0 = all)')
    g.add_argument('--foxglove-wait', action='store_true',
                   help='the plant holds step 0 until a Foxglove client has subscribed '
                        '(bounded by --startup-timeout)')


DEFAULT_RT_PRIORITY = 50     # SCHED_FIFO of plant and controller (ros2_control's default 50)


class SuiteError(RuntimeError):
    """A run cannot go on; the message starts with the node at fault."""


def pace(rtf: float) -> str:
    """
    Say how the plant is paced: the real-time factor it aims at (simulated s per wall-clock s).

    Parameters
    ----------
    rtf : float
        The plant's ``real_time_factor`` parameter (0: unpaced).

    Returns
    -------
    str
        "unpaced (as fast as the loop answers)" or "paced at real-time factor 1".

    """
    if rtf == 0:
        return 'unpaced (as fast as the loop answers)'
    return f'paced at real-time factor {rtf:g}'


def default_domain_id() -> int:
    """$ROS_DOMAIN_ID where the user set one (as every ROS tool does), else 1 + pid % 100."""
    value = os.environ.get('ROS_DOMAIN_ID', '').strip()
    if value.isdigit() and int(value) <= 232:
        return int(value)
    return 1 + os.getpid() % 100   # concurrent runs rarely share a domain


def environment(domain_id: int, localhost_only: bool = True) -> dict:
    env = dict(os.environ)
    env['ROS_DOMAIN_ID'] = str(domain_id)
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST' if localhost_only else 'SUBNET'
    env.pop('ROS_LOCALHOST_ONLY', None)
    env.setdefault('RCUTILS_COLORIZED_OUTPUT', '0')
    env['PYTHONUNBUFFERED'] = '1'
    return env


def node_command(node: str, ros_params: dict, params_files=(), extra=()) -> list:
    """Return one node's command line: config/paper.yaml's defaults, ``params_files`` on top."""
    # every node but the plant on sim time: their ROS clocks (log stamps, any ROS timer)
    # follow the plant's /clock; the plant, which owns it, reads no ROS time (one /clock
    # reader less: docs/interfaces.md); the loops run on message stamps and wall deadlines
    sim_time = 'false' if node == 'plant_node' else 'true'
    cmd = [sys.executable, '-m', f'rfnn_control.ros.{node}', *extra, '--ros-args',
           '-p', f'use_sim_time:={sim_time}']
    for f in params_files:
        cmd += ['--params-file', str(f)]
    for k, v in ros_params.items():
        # node-qualified: a node's own entries in a params file beat plain -p ones
        cmd += ['-p', f'{node}:{k}:={_ros_value(v)}']
    return cmd


def _ros_value(v) -> str:
    if isinstance(v, bool):
        return 'true' if v else 'false'
    if isinstance(v, float):
        return repr(v)
    return str(v)


def proc_sample(pid: int):
    """
    Return a live process's CPU time and memory, read from /proc (Linux).

    Parameters
    ----------
    pid : int
        The process.

    Returns
    -------
    tuple or None
        (user + system CPU seconds, RSS kB, peak RSS kB); None once the
        process has exited, reaped or not.

    """
    try:
        fields = Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()
        cpu = (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')
        status = Path(f'/proc/{pid}/status').read_text()
    except (OSError, ValueError, IndexError):
        return None
    kb = {ln.split(':')[0]: int(ln.split()[1]) for ln in status.splitlines()
          if ln.startswith(('VmRSS:', 'VmHWM:'))}
    if 'VmRSS' not in kb:               # a zombie: exited, not yet reaped, no memory left
        return None
    return cpu, kb['VmRSS'], kb.get('VmHWM', kb['VmRSS'])


@dataclass
class Watched:
    """
    What :meth:`Suite.watch` saw: how the run ended, and its processes' samples.

    ``failure`` is None when the plant finished on its own; else it starts
    with the node at fault (``node``, with its ``returncode`` if it exited).
    ``at_s``: wall seconds from the start to the end of the watch.
    ``samples``: node -> [(wall s since the start, plant step, CPU s, RSS kB,
    peak RSS kB)], from :func:`proc_sample`.
    """

    failure: str | None = None
    node: str | None = None
    returncode: int | None = None
    at_s: float = 0.0
    samples: dict = field(default_factory=dict)

    def fail(self, node, message, returncode=None):
        """Return this watch, ended by ``node`` with ``message``."""
        self.node, self.failure, self.returncode = node, message, returncode
        return self


class Suite:
    """The four node processes of one run."""

    def __init__(self, out: Path, overrides: dict, duration: float, env: dict,
                 params_files=(), metadata=None, realtime_priority: int = 0,
                 dt: float = ifc.DEFAULT_DT, startup_timeout: float = TRANSITION_TIMEOUT):
        self.out = Path(out)
        self.logs = self.out / 'logs'
        self.matched_file = self.logs / 'recorder_matched'   # recorder_node --matched-file
        self.overrides = overrides
        self.duration = duration
        self.env = env
        self.params_files = list(params_files)
        # SCHED_FIFO for the plant and the controller (the 1 kHz loop)
        self.rt = ['--realtime-priority', str(realtime_priority)] if realtime_priority else []
        # the recorder just below the loop, above ordinary load: a normal-priority recorder
        # starved by busy processes fell over 1000 states behind and lost them (lockstep).
        self.rt_recorder = (['--realtime-priority', str(max(realtime_priority - 1, 1))]
                            if realtime_priority else [])
        # the trajectory node one below the recorder free-running, in lockstep at the lowest
        # priority (1): never starved by ordinary load nor preempting the loop; the evidence
        # for both is in docs/reliability.md
        free = not self.overrides.get('plant_node', {}).get('lockstep', True)
        self.rt_trajectory = (['--realtime-priority', str(max(realtime_priority - 2, 1)
                                                          if free else 1)]
                              if realtime_priority else [])
        self.metadata = metadata or {}
        self.procs = {}
        self.files = {}
        self.dt = dt
        self.progress = (0, int(round(duration / dt)), 0.0)
        self.started_at = None
        self.startup_timeout = startup_timeout
        self.lifecycle = None      # LifecycleDriver of the managed nodes
        self.active = []           # managed nodes activated, in order
        self.hosts = None          # split_hosts.SplitHosts: the nodes on two hosts
        self.foxglove = None       # foxglove_node's options (list), with --foxglove
        self.foxglove_url = None   # ws://host:port once it serves

    def start(self):
        self.logs.mkdir(parents=True, exist_ok=True)
        meta_file = self.logs / 'run_metadata.yaml'
        meta_file.write_text(yaml.safe_dump(self.metadata, sort_keys=False), encoding='utf-8')
        if self.foxglove is not None:
            self._spawn_foxglove()
        ready = self.logs / 'recorder_ready'
        expect = [a for n in MANAGED for a in ('--expect', f'/{n}/transition_event={TRANSITION}')]
        self._spawn('recorder_node', ['-o', str(self.out), '--metadata-file', str(meta_file),
                                      '--ready-file', str(ready), '--matched-file',
                                      str(self.matched_file), *expect, *self.rt_recorder], {})
        self._wait_recorder(ready)
        self._spawn('controller_node', self.rt, self.overrides.get('controller_node', {}))
        self._spawn('trajectory_node', list(self.rt_trajectory),
                    self.overrides.get('trajectory_node', {}))
        wait = [a for t, n in self.wait_spec().items() for a in ('--wait-for', f'{t}={n}')]
        self._spawn('plant_node',
                    ['--duration', repr(self.duration), '--progress', *wait, *self.rt],
                    self.overrides.get('plant_node', {}), stdout=subprocess.PIPE)
        self.started_at = time.monotonic()
        threading.Thread(target=self._read_progress, daemon=True).start()
        if self.hosts is not None:
            self.hosts.start_faults(self)
        self.bring_up()

    def _wait_recorder(self, ready: Path):
        """
        Wait until the recorder has subscribed the topics it expects, before any publisher starts.

        So the messages published at a node's start (parameter declarations,
        lifecycle transitions) find the recorder there.
        """
        end = time.monotonic() + self.startup_timeout
        while not ready.exists():
            rc = self.procs['recorder_node'].poll()
            if rc is not None:
                raise SuiteError(f'recorder_node exited early with code {rc}')
            if time.monotonic() > end:
                raise SuiteError('recorder_node did not subscribe within '
                                 f'{self.startup_timeout:g} s')
            time.sleep(0.02)

    def wait_recorder_matched(self, topics=RECORDED_FROM_STEP_0, poll: float = 0.02):
        """
        Wait until the recorder's subscriptions have matched the controller's publishers.

        The plant's start gate sees the recorder's subscriptions in the graph,
        not whether the controller's publishers have matched them (a bag once
        lacked the signals of step 0): before the plant is activated, the
        recorder's ``--matched-file`` must list a publisher on each of
        ``topics`` (volatile, per step, published by the controller only).

        Raises
        ------
        SuiteError
            After ``startup_timeout``, naming the topics still unmatched.

        """
        end = time.monotonic() + self.startup_timeout
        while True:
            missing = unmatched_topics(self.matched_file, topics)
            if not missing:
                return
            rc = self.procs['recorder_node'].poll() if 'recorder_node' in self.procs else None
            if rc is not None:
                raise SuiteError(f'recorder_node exited early with code {rc}')
            if time.monotonic() > end:
                raise SuiteError(f"recorder_node's subscriptions on {', '.join(missing)} have "
                                 f'matched no publisher within {self.startup_timeout:g} s '
                                 '(is controller_node configured?)')
            time.sleep(poll)

    def wait_spec(self) -> dict:
        """Return the plant's ``--wait-for`` counts (:func:`graph_counts`)."""
        return graph_counts(self.foxglove is not None)

    def _spawn_foxglove(self):
        # the node reads its config (URDF, reference path) from files, not --ros-args
        over = self.logs / 'foxglove_params.yaml'
        over.write_text(yaml.safe_dump({n: {'ros__parameters': p}
                                        for n, p in self.overrides.items()}), encoding='utf-8')
        files = [a for f in (*self.params_files, over) for a in ('--params-file', str(f))]
        log = open(self.logs / f'{FOXGLOVE}.log', 'w', encoding='utf-8')
        self.files[FOXGLOVE] = log
        self.procs[FOXGLOVE] = subprocess.Popen(
            [sys.executable, '-m', f'rfnn_control.ros.{FOXGLOVE}', *self.foxglove, *files,
             '--port-file', str(self.logs / 'foxglove_port')],
            env=self.env, stdout=log, stderr=log, stdin=subprocess.DEVNULL, text=True,
            start_new_session=True)

    def serving(self):
        """Return foxglove_node's ws:// address the first time its port file is seen."""
        port_file = self.logs / 'foxglove_port'
        if self.foxglove_url is None and self.foxglove is not None and port_file.exists():
            host = self.foxglove[self.foxglove.index('--host') + 1]
            host = f'[{host}]' if ':' in host else host
            self.foxglove_url = f"ws://{host}:{port_file.read_text(encoding='utf-8')}"
            return self.foxglove_url
        return None

    def bring_up(self):
        """Configure every managed node, then activate the controller, then the plant."""
        from ...ros.lifecycle_client import LifecycleDriver, LifecycleError

        env = self.env if self.hosts is None else self.hosts.env(split_hosts.DRIVER_HOST,
                                                                 self.env)
        self.lifecycle = LifecycleDriver(int(self.env['ROS_DOMAIN_ID']), env)
        try:
            for node in MANAGED:
                self._transition(node, 'configure')
            for node in (n for n in ACTIVATE if n in MANAGED):
                if node == 'plant_node':
                    self.wait_recorder_matched()
                self._transition(node, 'activate')
                self.active.append(node)
        except LifecycleError as exc:
            bad = self.failed()
            if bad is not None:
                raise SuiteError(f'{bad[0]} exited early with code {bad[1]}') from None
            raise SuiteError(str(exc)) from None

    def _transition(self, node, transition):
        if not self.lifecycle.change_state(node, transition, self.startup_timeout):
            raise SuiteError(f'{node} refused to {transition} (lifecycle transition failed; '
                             'its log says why)')

    def bring_down(self):
        """Deactivate the active managed nodes (plant first) and clean them up."""
        if self.lifecycle is None:
            return
        from ...ros.lifecycle_client import LifecycleError

        try:
            for node in reversed(self.active):
                if self.procs[node].poll() is None:
                    self.lifecycle.change_state(node, 'deactivate', 5.0)
            for node in MANAGED:
                if self.procs[node].poll() is None:
                    self.lifecycle.change_state(node, 'cleanup', 5.0)
        except LifecycleError:
            pass          # a node that died or hangs: SIGINT follows
        finally:
            self.active.clear()
            self.lifecycle.close()
            self.lifecycle = None

    def _spawn(self, node, extra, ros_params, stdout=None):
        log = open(self.logs / f'{node}.log', 'w', encoding='utf-8')
        self.files[node] = log
        if node != 'recorder_node':     # its parameter declarations reach the recorder
            extra = [*extra, '--recorder-wait', repr(float(self.startup_timeout))]
        cmd, env = node_command(node, ros_params, self.params_files, extra), self.env
        if self.hosts is not None:
            cmd = self.hosts.command(node, cmd)
            env = self.hosts.env(split_hosts.HOSTS[node], env)
        self.procs[node] = subprocess.Popen(
            cmd, env=env, stdout=stdout if stdout is not None else log, stderr=log,
            stdin=subprocess.DEVNULL, text=True, start_new_session=True)

    def watcher_priority(self):
        """
        Run the calling thread (Linux: it alone) at SCHED_FIFO 1 when the loop is real-time.

        A lockstep loop is never idle: on the normal scheduler this process's watchers
        (the progress reader, the link cuts) saw the plant's progress after the run.
        At 1 they run when the loop waits, before ordinary load (docs/reliability.md).
        """
        if self.rt:
            try:
                os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(1))
            except (AttributeError, OSError):
                pass          # not permitted: the normal scheduler, as before

    def _read_progress(self):
        self.watcher_priority()
        proc = self.procs['plant_node']
        for line in proc.stdout:
            if line.startswith('PROGRESS '):
                _, k, n, rate = line.split()
                self.progress = (int(k), int(n), float(rate))
            else:
                self.files['plant_node'].write(line)

    def failed(self):
        """(node, returncode) of a node that ended on its own, plant aside."""
        for node, p in self.procs.items():
            rc = p.poll()
            if rc is not None and (node != 'plant_node' or rc != 0):
                return node, rc
        return None

    def watch(self, timeout=None, startup_timeout=None, sample_every=None, on_tick=None,
              tick=0.1) -> Watched:
        """
        Wait for the plant to finish, sampling every node's process meanwhile.

        The one loop that watches a started suite: ``rfnn sim``, the bench
        suite and the soak call it.

        Parameters
        ----------
        timeout : float, optional
            Wall seconds from the start that the whole run may take (None: no limit).
        startup_timeout : float, optional
            Wall seconds from the start until the plant's first step (None: no limit).
        sample_every : float, optional
            Wall seconds between :func:`proc_sample` of every node (None: no samples).
        on_tick : callable, optional
            Called with the suite on every look (a progress display).
        tick : float, optional
            Wall seconds between looks.

        Returns
        -------
        Watched
            How the run ended and the samples.

        """
        seen = Watched()
        next_sample = self.started_at
        while True:
            now = time.monotonic()
            seen.at_s = now - self.started_at
            ended = self._ended(seen, timeout, startup_timeout)
            if ended is not None:
                return ended
            if sample_every is not None and now >= next_sample:
                next_sample = now + sample_every
                for node, proc in self.procs.items():
                    s = proc_sample(proc.pid)
                    if s is not None:
                        seen.samples.setdefault(node, []).append(
                            (seen.at_s, self.progress[0], *s))
            if on_tick is not None:
                on_tick(self)
            time.sleep(tick)

    def _ended(self, seen, timeout, startup_timeout):
        """Return ``seen``, ended, once the run is over or must stop; else None."""
        bad = self.failed()
        if bad is not None:
            return seen.fail(bad[0], f'{bad[0]} exited early with code {bad[1]}', bad[1])
        if self.procs['plant_node'].poll() is not None:
            return seen
        if timeout is not None and seen.at_s > timeout:
            return seen.fail('plant_node', 'plant_node: the run did not finish within '
                             f'{timeout:.0f} s')
        if startup_timeout is not None and self.progress[0] == 0 and \
                seen.at_s > startup_timeout:
            viewer = (' or no Foxglove client subscribed'
                      if '--wait-for-client' in (self.foxglove or ()) else '')
            return seen.fail('plant_node', f'plant_node: the nodes did not find each other'
                             f'{viewer} within {startup_timeout:g} s (plant_node waits for '
                             f'{self.wait_spec()}); see the logs')
        return None

    def stop(self, node, timeout=10.0):
        p = self.procs.get(node)
        if p is None or p.poll() is not None:
            return p.returncode if p is not None else None
        p.send_signal(signal.SIGINT)
        try:
            return p.wait(timeout)
        except subprocess.TimeoutExpired:
            p.kill()
            return p.wait()

    def stop_all(self):
        """Bring the managed nodes down; SIGINT plant, controller, trajectory node, recorder."""
        self.bring_down()
        codes = {}
        for node in ('plant_node', 'controller_node', 'trajectory_node', FOXGLOVE):
            if node in self.procs:
                codes[node] = self.stop(node)
        codes['recorder_node'] = self.stop('recorder_node', timeout=30.0)
        for f in self.files.values():
            f.flush()
        if self.hosts is not None:
            self.hosts.close(self)
        return codes

    def log_tail(self, node, n=15) -> str:
        self.files[node].flush()
        lines = (self.logs / f'{node}.log').read_text(encoding='utf-8', errors='replace')
        return '\n'.join('    ' + ln for ln in lines.splitlines()[-n:])


def run(name, args) -> int:
    lockstep = args.lockstep
    rtf = (args.real_time_factor if args.real_time_factor is not None
           else (0.0 if lockstep else 1.0))
    if not lockstep and rtf == 0:
        print('rfnn sim: --free-running with --real-time-factor 0 lets the plant step without '
              'waiting for anyone: commands would arrive hundreds of steps late. Use --lockstep '
              'for as-fast-as-possible runs, or a factor > 0.', file=sys.stderr)
        return 2
    overrides = {'plant_node': {'case': args.case, 'lockstep': lockstep,
                                'real_time_factor': float(rtf)},
                 'controller_node': {'controller': args.controller},
                 'trajectory_node': {'reference': args.reference}}
    if args.task == 'constrained':   # the line reference of config/constrained.yaml
        overrides['trajectory_node'].pop('reference')
    try:
        files = P.task_config_files(args.task)
        if not lockstep:     # gains that tolerate the transport's latency
            files.append(P.default_config_dir() / 'realtime.yaml')
        if args.params_file:
            files.append(Path(args.params_file))
        config = P.load_config(files, overrides)
        cases = P.load_cases()
    except (P.ParameterError, OSError, yaml.YAMLError) as exc:
        print(f'rfnn sim: {exc}', file=sys.stderr)
        return 2
    if not args.duration > 0 or not math.isfinite(args.duration):
        print(f'rfnn sim: --duration must be a positive number of seconds, got {args.duration}',
              file=sys.stderr)
        return 2
    out = Path(args.out or time.strftime(
        f'runs/sim-{args.case}-{args.controller}-%Y%m%d-%H%M%S'))
    if (out / 'metadata.yaml').exists() or list(out.glob('*.mcap')):
        print(f'rfnn sim: {out} already holds a recording; choose another --out', file=sys.stderr)
        return 2
    domain = args.domain_id if args.domain_id is not None else default_domain_id()
    env = environment(domain, not args.no_localhost_only)
    mode = 'lockstep' if lockstep else 'free-running'
    metadata = {'task': args.task, 'case': args.case, 'controller': args.controller, 'mode': mode,
                'real_time_factor': f'{rtf:g}', 'reference': args.reference,
                'duration': f'{args.duration:g}', 'config': yaml.safe_dump(config),
                'case_definition': yaml.safe_dump(cases[args.case])}
    print(f'rfnn sim: case {args.case}, {args.controller}, {args.reference}, {args.duration:g} s, '
          f'{mode}, {pace(rtf)}; ROS_DOMAIN_ID={domain}, discovery '
          f"{env['ROS_AUTOMATIC_DISCOVERY_RANGE']}; recording to {out}", file=sys.stderr)

    prio = DEFAULT_RT_PRIORITY if args.realtime_priority is None else args.realtime_priority
    if not 0 <= prio <= 99:
        print(f'rfnn sim: --realtime-priority must be 0..99, got {prio}', file=sys.stderr)
        return 2
    metadata['realtime_priority'] = str(prio)
    try:
        hosts = split_hosts.from_args(args)
        foxglove = foxglove_options(args)
    except (ValueError, OSError) as exc:
        print(f'rfnn sim: {exc}', file=sys.stderr)
        return 2
    suite = Suite(out, overrides, args.duration, env, files[1:], metadata, realtime_priority=prio,
                  dt=config['plant_node']['dt'], startup_timeout=args.startup_timeout)
    suite.foxglove = foxglove
    if hosts is not None:
        print(f'rfnn sim: two hosts: {hosts.describe()}', file=sys.stderr)
        suite.hosts = hosts
        hosts.enter()
    t_wall = time.monotonic()
    error = None
    interrupted = False
    try:
        suite.start()
        error = _monitor(suite, args)
    except SuiteError as exc:
        error = str(exc)
    except KeyboardInterrupt:
        interrupted = True
        error = 'interrupted'
    finally:
        codes = suite.stop_all()
    wall = time.monotonic() - t_wall
    if not interrupted and error is None:
        bad = {n: c for n, c in codes.items() if c not in (0, None)}
        if bad:
            node = next(iter(bad))
            error = f'{node} exited with code {bad[node]}'
    if error and not interrupted:
        node = error.split()[0] if error.split()[0] in suite.procs else None
        print(f'rfnn sim: failed: {error}', file=sys.stderr)
        for n in ([node] if node else suite.procs):
            print(f"  {n} log ({suite.logs / (n + '.log')}):\n{suite.log_tail(n)}",
                  file=sys.stderr)
        return 1
    try:
        print(summary(out, wall, args.duration), flush=True)
    except Exception as exc:   # noqa: BLE001 - the run happened; say why no summary
        print(f'rfnn sim: recorded to {out}, but it cannot be summarised: {exc}', file=sys.stderr)
        return 1
    return 130 if interrupted else 0


def foxglove_options(args):
    """
    Return foxglove_node's command-line options for ``--foxglove``, or None without it.

    Parameters
    ----------
    args : argparse.Namespace
        ``rfnn sim``'s options.

    Returns
    -------
    list of str or None
        ``--host``, ``--port``, ``--max-rate`` (and ``--allow-remote``,
        ``--wait-for-client`` when asked for).

    Raises
    ------
    ValueError
        A bad --foxglove-* value (the message names it), or --split-hosts.

    """
    if not args.foxglove:
        return None
    from ...ros.foxglove_node import check_host, StartupError

    if getattr(args, 'split_hosts', False):
        raise ValueError('--foxglove with --split-hosts: the hosts are network namespaces, '
                         "a viewer on this machine's loopback cannot reach them")
    try:
        check_host(args.foxglove_host, args.foxglove_allow_remote)
    except StartupError as exc:
        raise ValueError(str(exc).replace('--host', '--foxglove-host', 1)
                         .replace('--allow-remote', '--foxglove-allow-remote')) from None
    if not 0 <= args.foxglove_port <= 65535:
        raise ValueError(f'--foxglove-port {args.foxglove_port}: must be in [0, 65535]')
    if not args.foxglove_max_rate >= 0 or not math.isfinite(args.foxglove_max_rate):
        raise ValueError(f'--foxglove-max-rate {args.foxglove_max_rate}: must be >= 0')
    return ['--host', args.foxglove_host, '--port', str(args.foxglove_port), '--max-rate',
            repr(float(args.foxglove_max_rate)),
            *(['--allow-remote'] if args.foxglove_allow_remote else []),
            *(['--wait-for-client'] if args.foxglove_wait else [])]


def _monitor(suite: Suite, args):
    """Wait for the plant to finish, showing the progress; a message if something fails."""
    with Progress(suite.progress[1], 'rfnn sim', 'step', enabled=not args.quiet) as bar:
        def show(suite):
            k, n, rate = suite.progress
            url = suite.serving()
            if url is not None:
                print(f'rfnn sim: live view at {url} (Foxglove: Open connection > Foxglove '
                      'WebSocket)' + ('; the plant waits for a client' if args.foxglove_wait
                                      else ''), file=sys.stderr, flush=True)
            bar.set(k, total=n, note=f'real-time factor {rate:.2f}')

        return suite.watch(startup_timeout=args.startup_timeout, on_tick=show).failure


def summary(out: Path, wall: float, duration: float) -> str:
    """RMS tracking error per joint and messages per topic, from the bag."""
    import numpy as np

    from ...bag.reader import read_bag

    rec = read_bag(out)
    lines = [f'recording: {out} ({rec.status}; read with {rec.reader})']
    d = rec.data
    if rec.has('q_1', 'qref_1', 'q_2', 'qref_2'):
        for j in (1, 2):
            e = d[f'qref_{j}'] - d[f'q_{j}']
            e = e[np.isfinite(e)]
            rms = math.sqrt(float(np.mean(e * e)))
            lines.append(f'  RMS tracking error joint {j}: {rms:.3e} rad'
                         f'  (max |e| {float(np.max(np.abs(e))):.3e} rad)')
    else:
        lines.append('  tracking error: not computable (missing ' + ', '.join(rec.missing) + ')')
    n_js = rec.counts.get(ifc.JOINT_STATES, 0)
    lines.append(f'  {duration:g} s simulated in {wall:.1f} s wall (with start-up and shut-down); '
                 f'{n_js} /joint_states')
    if rec.diagnostics:
        last = rec.diagnostics[-1][1]
        st = next(iter(last.values()), {})
        if 'latency_run_mean_us' in st:
            lines.append(f"  plant: real-time factor {st.get('sim_s_per_wall_s', '?')}, command "
                         f"latency mean {st['latency_run_mean_us']} us, max "
                         f"{st.get('latency_run_max_us', '?')} us")
    lines.append('  messages per topic:')
    for topic in sorted(rec.counts):
        lines.append(f'    {topic:32s} {rec.counts[topic]}')
    for note in rec.notes:
        lines.append(f'  note: {note}')
    return '\n'.join(lines)
