"""
plant_node: the simulator.

Owns time; publishes /clock, /joint_states and /plant/true_signals once per 1 ms step and
integrates the arm under the commands of /effort_controller/commands (docs/nodes.md).

Lockstep: state k is published, then the plant waits for exactly one command
and integrates [t_k, t_{k+1}] under it, as ``simulation.simulate`` does.
Free-running: steps on the wall clock; the freshest command applies from the
first substep that starts after it arrived.
"""
from __future__ import annotations

from collections import deque
import struct
import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from . import common as C
from .parameters import config_dir, declare_parameters
from ..core import params as P
from ..core.command_path import step_arguments, substep_commands
from ..core.plant import command_fault
from ..core.simulation import make_plant

LAT_BIN_US, LAT_BINS = 10, 5000    # latency histogram: 10 µs bins up to 50 ms (last = more)


def _hist_percentile(hist, q):
    """The q-quantile (upper bin edge, µs) of a latency histogram; nan if empty."""
    total = sum(hist)
    if not total:
        return float('nan')
    need, acc = q * total, 0
    for i, n in enumerate(hist):
        acc += n
        if acc >= need:
            return (i + 1) * LAT_BIN_US
    return LAT_BINS * LAT_BIN_US


MATCH_GRACE = 3.0       # s (wall) the start waits for every discovered reader to match
REPUBLISH_AFTER = 0.2   # s (wall) of waiting before a new subscriber gets state k again
REPUBLISH_REPEAT = 5    # ... and again every 2 * REPUBLISH_AFTER, this many times at most
LIVE = ('real_time_factor', 'command_timeout', 'watchdog_timeout', 'hold_timeout', 'max_catch_up',
        'safe_command')


def add_arguments(parser):
    parser.add_argument('--duration', type=float, default=None,
                        help='simulated seconds to run, then exit (default: until stopped)')
    parser.add_argument('--wait-for', action='append', default=None, metavar='TOPIC=N',
                        help='before step 0 wait until TOPIC has N subscriptions besides '
                             "this node's (repeatable); default in lockstep: "
                             f'{C.JOINT_STATES}=1')
    parser.add_argument('--settle', type=float, default=0.2,
                        help='wall seconds to wait after the graph is complete (default 0.2)')
    parser.add_argument('--progress', action='store_true',
                        help="print 'PROGRESS k n rate' lines on stdout (for rfnn sim)")


class PlantNode(Node):
    def __init__(self, opts=None, **node_kwargs):
        super().__init__('plant_node', **node_kwargs)
        self.opts = opts
        self.throttle = C.Throttle(self.get_logger())
        cfg = declare_parameters(self, 'plant_node', LIVE, self._on_params)
        self.cfg = cfg
        cases = P.load_cases(config_dir() / 'cases.yaml')
        self.plant = make_plant(cfg, cases)      # the free arm, or the constrained one (task)
        self.effort_limit = cfg['effort_limit']
        # compile (numba) and load the core now, not at step 0: a throwaway copy
        warm = make_plant(cfg, cases)
        warm.step(tuple(cfg['safe_command']))
        warm.true_signals()
        self.dt = cfg['dt']
        self.dt_ns = C.step_ns(self.dt)
        self.lockstep = cfg['lockstep']
        self._on_params(cfg)

        duration = getattr(opts, 'duration', None)
        self.n_end = None if duration is None else int(round(duration / self.dt))
        wait = C.parse_wait_spec(getattr(opts, 'wait_for', None))
        if getattr(opts, 'wait_for', None) is None and self.lockstep:
            wait = {C.JOINT_STATES: 1}
        self.wait_spec = wait
        self.settle = getattr(opts, 'settle', 0.2)
        self.progress = getattr(opts, 'progress', False)

        self.pub_clock = self.create_publisher(Clock, C.CLOCK, C.CLOCK_QOS)
        self.pub_js = self.create_publisher(JointState, C.JOINT_STATES, C.STATE_QOS)
        self.pub_true = self.create_publisher(JointState, C.TRUE_SIGNALS, C.STATE_QOS)
        self.pub_diag = self.create_publisher(DiagnosticArray, C.DIAGNOSTICS, C.DIAG_QOS)
        self.sub_cmd = self.create_subscription(Float64MultiArray, C.COMMANDS, self._on_command,
                                                C.STATE_QOS)
        if not self.lockstep:
            # free-running: a lagging controller answers only its newest state,
            # so the command count no longer pairs commands with states; the
            # stamped /rfnn_controller/signals (sent right after each command)
            # do. Their stamp is read from the raw bytes, nothing is deserialised.
            self.sub_sig = self.create_subscription(JointState, C.SIGNALS, self._on_signals,
                                                    C.STATE_QOS, raw=True)
        self._own = {C.CLOCK: self.pub_clock, C.JOINT_STATES: self.pub_js,
                     C.TRUE_SIGNALS: self.pub_true, C.DIAGNOSTICS: self.pub_diag}

        # messages reused every step; their arrays are filled in place
        self._clock_msg = Clock()
        self._js = JointState()
        self._js.name = list(C.JOINT_NAMES)
        self._js.position, self._js.velocity, self._js.effort = C.darray(2), C.darray(2), C.darray(2)
        self._true = JointState()
        self._true.name = list(self.plant.true_signal_names)
        self._true.position = C.darray(len(self.plant.true_signal_names))
        # constrained task: the free coordinate, readable on its own (docs/nodes.md)
        self.pub_free = None
        if cfg['task'] == 'constrained':
            self.pub_free = self.create_publisher(JointState, C.FREE_COORDINATE, C.STATE_QOS)
            self._own[C.FREE_COORDINATE] = self.pub_free
            self._free = JointState()
            self._free.name = ['line_x']
            self._free.position, self._free.velocity, self._free.effort = (
                C.darray(1), C.darray(1), C.darray(1))
            self._free_cdr = C.CdrTemplate(self._free, ('position', 'velocity', 'effort'))
        # what is published each step: the messages above as patched CDR bytes
        self._clock_cdr = C.CdrTemplate(self._clock_msg, (), 'clock')
        self._js_cdr = C.CdrTemplate(self._js, ('position', 'velocity', 'effort'))
        self._true_cdr = C.CdrTemplate(self._true, ('position',))

        # run state
        self.started = False
        self.finished = False
        self.k = -1                    # last published state
        self.t_start = None            # monotonic time of step 0
        self.pub_time = deque(maxlen=4096)   # (k, wall ns) of published states
        self.n_commands = 0            # valid commands received (the j-th answers state j)
        self.n_bad = 0
        self.n_unexpected = 0
        self.n_overruns = 0
        self.n_stale = 0               # free-running: steps applying a command > 1 step old
        self._steps_without_command = 0
        self.latency_hist = [0] * LAT_BINS   # run-wide, LAT_BIN_US wide bins (percentiles)
        self.jitter_hist = [0] * LAT_BINS    # paced runs: |Δt − period| between state publications
        self._last_pub_ns = None
        self.cmd_for_k = None          # lockstep: the command answering state k
        self.priming = False           # free-running: waiting for the first command
        self.pending_publish = False   # lockstep + pacing: state computed, not yet due
        self.tau = tuple(cfg['safe_command'])   # free-running: command in force
        self.arrivals = []             # free-running: (arrival wall ns, tau) this step
        self.last_cmd_mono = None
        self.watchdog_tripped = False
        self.latencies = []            # wall seconds, since the last diagnostics
        self.latency_all = [0, 0.0, 0.0]   # count, sum, max
        self._gate_since = None
        self._spec_since = None        # when the wait spec was first met
        self._warned_unmatched = False
        self._last_progress = 0.0
        self._subs_k = None            # lockstep: state the subscriber count was sampled for
        self._min_subs = (0, 0)
        self._repeat_until = None
        self.n_republished = 0
        self.n_safe_steps = 0          # free-running: steps the hold limit gave the safe command
        self._prev_arrival_ns = None

        self.loop = C.LeanLoop(self)
        self.loop.add_subscription(self.sub_cmd, with_info=True)
        if not self.lockstep:
            self.loop.add_subscription(self.sub_sig, with_info=True)
        self.loop.every(0.02, self._check)
        self.loop.every(1.0, self._diagnostics)
        self.loop.on_wake = self._on_wake
        if self.rtf > 0:
            C.precise_timers()
        elif not self.lockstep:
            self.get_logger().warning(
                'free-running at real_time_factor 0: the plant steps as fast as it can and '
                'does not wait for commands; a controller cannot keep up (use lockstep)')
        mode = 'lockstep' if self.lockstep else 'free-running'
        self.get_logger().info(
            f"case {cfg['case']}, {mode}, real_time_factor {self.rtf:g}"
            + (f', {self.n_end} steps' if self.n_end is not None else '')
            + (f'; waiting for {self.wait_spec}' if self.wait_spec else ''))

    # -- parameters -----------------------------------------------------------
    def _on_params(self, cfg):
        self.rtf = cfg['real_time_factor']
        self.command_timeout = cfg['command_timeout']
        self.watchdog_timeout = cfg['watchdog_timeout']
        self.hold_timeout = cfg['hold_timeout']
        self.max_catch_up = cfg['max_catch_up']
        self.safe_command = tuple(cfg['safe_command'])
        self.period = self.dt / self.rtf if self.rtf > 0 else 0.0
        if getattr(self, 'started', False) and self.rtf > 0:
            # re-anchor the deadlines at the current step
            self.t_start = time.monotonic() - self.k * self.period

    # -- start gate -----------------------------------------------------------
    def graph_ready(self, now: float) -> bool:
        for topic, n in self.wait_spec.items():
            if C.subscriptions_seen(self, topic, self._own) < n:
                self._spec_since = None
                return False
        if self.lockstep and self.sub_cmd.get_publisher_count() < 1:
            self._spec_since = None
            return False
        if self._spec_since is None:
            self._spec_since = now
        unmatched = [t for t, pub in self._own.items()
                     if pub.get_subscription_count() < C.subscriptions_in_graph(self, t)]
        if unmatched and now - self._spec_since < MATCH_GRACE:
            # every subscription the graph already shows should be matched
            # too: one that matches after state 0 (e.g. the use_sim_time
            # /clock reader of a node already counted) looks like a restarted
            # node and makes a lockstep plant republish state 0. A reader
            # that can never match (incompatible QoS) delays the start by
            # MATCH_GRACE only.
            return False
        if unmatched and not self._warned_unmatched:
            self._warned_unmatched = True
            self.get_logger().warning(
                f"starting with unmatched subscriptions on {', '.join(unmatched)} after "
                f'{MATCH_GRACE:g} s (incompatible QoS?)')
        return True

    def start(self):
        """Publish state 0; from here the plant runs."""
        self.started = True
        self.t_start = time.monotonic()
        self.t_wall0 = self.t_start    # for the wall-time figures (t_start may be re-anchored)
        self.last_cmd_mono = self.t_start
        # free-running: state 0 is held until its command arrives (a drive is
        # enabled once its controller answers), then the wall clock runs
        self.priming = not self.lockstep
        self._publish_state()

    def _deadline(self, k):
        return self.t_start + k * self.period

    def _check(self):
        now = time.monotonic()
        if not self.started:
            if self.graph_ready(now):
                if self._gate_since is None:
                    self._gate_since = now
                if now - self._gate_since >= self.settle:
                    self.start()
            else:
                self._gate_since = None
            return
        if self.finished:
            return
        if self.lockstep and self.cmd_for_k is None and not self.pending_publish:
            waited = now - self._last_pub_mono
            self._maybe_republish(waited)
            waited = now - self._last_pub_mono
            if waited > self.command_timeout:
                self.get_logger().error(
                    f'lockstep: no command on {C.COMMANDS} for state k={self.k} '
                    f'(t={self.k * self.dt:.3f} s) within command_timeout={self.command_timeout:g} s; '
                    f'is controller_node running and does it receive {C.TRAJECTORY}?')
                self.loop.stop(1)
        if not self.lockstep and not self.priming and self.last_cmd_mono is not None:
            silent = now - self.last_cmd_mono
            if silent > self.watchdog_timeout and not self.watchdog_tripped:
                self.watchdog_tripped = True
                self.tau = self.safe_command
                self.get_logger().warning(
                    f'watchdog: no command for {silent * 1e3:.0f} ms (> watchdog_timeout '
                    f'{self.watchdog_timeout * 1e3:.0f} ms) at k={self.k}; applying '
                    f'safe_command {list(self.safe_command)}')
        if self.progress and now - self._last_progress > 0.25:
            self._last_progress = now
            self._print_progress(now)

    def _maybe_republish(self, waited):
        """Lockstep: a node restarted while the plant waits never saw state k
        (/joint_states and /clock are volatile): a restarted controller lacks
        the state to answer, a restarted trajectory node the clock to publish
        the reference for. When a subscriber joins /joint_states or /clock
        while the plant has waited over REPUBLISH_AFTER for state k's
        command, publish state k (and its /clock) again, same stamp; a
        controller that already has it ignores the duplicate. The counts are
        sampled here, every 20 ms, not per step."""
        n = (self.pub_js.get_subscription_count(), self.pub_clock.get_subscription_count())
        if self._subs_k != self.k:
            self._subs_k, self._min_subs, self._repeat_until = self.k, n, None
            return
        joined = [t for t, now_, low in zip((C.JOINT_STATES, C.CLOCK), n, self._min_subs)
                  if now_ > low]
        self._min_subs = tuple(min(a, b) for a, b in zip(n, self._min_subs))
        now = time.monotonic()
        if joined and waited > REPUBLISH_AFTER:
            self.get_logger().warning(
                f"lockstep: a new subscriber on {', '.join(joined)} while waiting {waited:.1f} s "
                f"for state k={self.k}'s command on {C.COMMANDS}; republishing state k={self.k} "
                f'(a restarted controller or trajectory node?)')
            self._min_subs = n
            # the new reader may not have matched this writer yet (discovery is
            # per side): say it again a few times while the command is missing
            self._repeat_until = now + REPUBLISH_REPEAT * REPUBLISH_AFTER * 2
        elif not (self._repeat_until is not None and now < self._repeat_until
                  and waited > REPUBLISH_AFTER * 2):
            return
        self.n_republished += 1
        if self.rtf > 0:
            # paced: resume at the wall clock from here instead of racing
            # through the steps the pause made late
            self.t_start = time.monotonic() - self.k * self.period
        self._publish_state()

    def _print_progress(self, now):
        rate = self.k * self.dt / max(now - self.t_wall0, 1e-9)
        print(f'PROGRESS {self.k} {self.n_end if self.n_end is not None else -1} {rate:.3f}',
              flush=True)

    # -- commands -------------------------------------------------------------
    def _on_command(self, msg, info):
        arrival_ns = info.get('received_timestamp') or time.time_ns()
        data = msg.data
        lim = self.effort_limit
        # fast path (NaN fails the comparisons); command_fault names the fault
        if len(data) != 2 or not (-lim <= data[0] <= lim and -lim <= data[1] <= lim):
            self.n_bad += 1
            self.throttle('error', 'command', lambda: (
                f'{C.COMMANDS}: ignored a command: {command_fault(list(data), 2, lim)} '
                f"(expected [{', '.join(C.JOINT_NAMES)}] in Nm, |tau| <= effort_limit)"))
            return
        tau = (data[0], data[1])
        if not self.started or self.finished:
            self.n_unexpected += 1
            return
        # the contract: one command per state, in order, so the j-th command
        # answers state j (a command carries no stamp; the controller's
        # stamped /rfnn_controller/signals confirm this in a recording)
        j = self.n_commands
        self.n_commands += 1
        if self.lockstep:
            self._latency(j, arrival_ns)
        self.last_cmd_mono = time.monotonic()
        if self.lockstep:
            if self.cmd_for_k is not None or self.pending_publish or j != self.k:
                self.n_unexpected += 1
                self.n_commands -= 1
                self.throttle('warning', 'extra',
                              f'{C.COMMANDS}: unexpected extra command while waiting for state '
                              f"k={self.k}'s; ignored (is a second controller running?)")
                return
            self.cmd_for_k = tau
            self._advance_lockstep()
        elif self.priming:
            self.priming = False
            now = time.monotonic()
            self.t_start = now                 # t_0 on the wall clock: now
            self.t_wall0 = now
            self._step_wall_ns = time.time_ns()
            self.last_cmd_mono = now
            self.tau = tau                     # in force from substep 0 of step 0
            self._prev_arrival_ns = self._step_wall_ns
            self.loop.deadline = self._deadline(1) if self.rtf > 0 else now
        else:
            if self.watchdog_tripped:
                self.watchdog_tripped = False
                self.get_logger().info(f'watchdog: commands resumed at k={self.k}')
            self.arrivals.append((arrival_ns, tau))

    def _on_signals(self, data, info):
        if self.started:
            try:
                k = round(C.cdr_stamp_ns(data) / self.dt_ns)
            except (IndexError, ValueError, struct.error):
                return
            self._latency(k, info.get('received_timestamp') or time.time_ns())

    def _latency(self, j, arrival_ns):
        """Answer to state j arrived at ``arrival_ns`` (wall, ns)."""
        for k, t in reversed(self.pub_time):
            if k == j:
                lat = (arrival_ns - t) * 1e-9
                if not 0.0 <= lat < 10.0:
                    return
                self.latencies.append(lat)
                a = self.latency_all
                a[0] += 1
                a[1] += lat
                a[2] = max(a[2], lat)
                self.latency_hist[min(int(lat * 1e6) // LAT_BIN_US, LAT_BINS - 1)] += 1
                return
            if k < j:
                return

    # -- stepping -------------------------------------------------------------
    def _advance_lockstep(self):
        if self.n_end is not None and self.k >= self.n_end:
            self._finish()
            return
        if not self._step(self.cmd_for_k):
            return
        self.cmd_for_k = None
        if self.rtf > 0:
            now, due = time.monotonic(), self._deadline(self.k + 1)
            if now < due:
                self.pending_publish = True
                self.loop.deadline = due
                return
            if now - due > self.period:
                self.n_overruns += 1
        self._publish_state()

    def _step(self, tau, tau_prev=None, switch=0) -> bool:
        try:
            if tau_prev is None:
                self.plant.step(tau)
            else:
                self.plant.step(tau, tau_prev, switch)
            return True
        except (FloatingPointError, ValueError) as exc:
            self.get_logger().error(f'plant stopped at step k={self.k}: {exc}')
            self.finished = True
            self.loop.stop(1)
            return False

    def _on_wake(self):
        if not self.started or self.finished or self.priming:
            return
        now = time.monotonic()
        if self.lockstep:
            if self.pending_publish and now >= self.loop.deadline:
                self.pending_publish = False
                self.loop.deadline = None
                self._publish_state()
            return
        if self.rtf > 0 and now < self.loop.deadline:
            return
        self._step_free(now)

    def _step_free(self, now):
        """Integrate [t_k, t_{k+1}] under the commands that arrived meanwhile."""
        if self.n_end is not None and self.k >= self.n_end:
            self._finish()
            return
        subs = self.plant.substeps
        prev = self.tau
        # a step with no new command applies the previous one; two in a row
        # means the command in force answers a state more than one step old
        self._steps_without_command = 0 if self.arrivals else self._steps_without_command + 1
        if self._steps_without_command >= 2:
            self.n_stale += 1
        if self.rtf == 0:
            if self.arrivals:
                self.tau = self.arrivals[-1][1]
            ok = self._step(self.tau)
        else:
            # per substep: the freshest command that arrived before it began,
            # or the safe command once that one is older than hold_timeout
            # (transport.substep_commands, the rule run_transport studies)
            cmds, n_safe, self.tau, self._prev_arrival_ns = substep_commands(
                self._step_wall_ns, self.period / subs * 1e9, subs, self.arrivals, prev,
                self._prev_arrival_ns, self.hold_timeout * 1e9, self.safe_command)
            if n_safe:
                self.n_safe_steps += 1
            ok = self._step(*step_arguments(cmds))
        self.arrivals = []
        if not ok:
            return
        if self.watchdog_tripped:
            self.tau = self.safe_command
        if self.rtf > 0 and now - self._deadline(self.k + 1) > self.period:
            self.n_overruns += 1
        self._publish_state()
        if self.rtf > 0:
            # behind the wall clock (the plant was stalled): catch up, but at
            # most max_catch_up x real time; racing through the backlog would
            # hand the controller hundreds of states in a burst and open the
            # loop (a 0.3 s plant stall diverged 1 run in 2 that way)
            self.loop.deadline = max(self._deadline(self.k + 1),
                                     time.monotonic() + self.period / self.max_catch_up)
        else:
            self.loop.deadline = time.monotonic()

    def _publish_state(self):
        plant = self.plant
        k = plant.k
        self.k = k
        sec, nsec = divmod(k * self.dt_ns, 1_000_000_000)
        q1, q2, v1, v2 = plant.joint_state()
        e1, e2 = plant.applied
        true = plant.true_signals()
        if self.pub_free is not None:     # s, ṡ and the contact friction F_f
            self.pub_free.publish(self._free_cdr.set(sec, nsec, (true[0], true[1], true[3])))
        self.pub_clock.publish(self._clock_cdr.set(sec, nsec))
        now_ns = time.time_ns()
        if self.rtf > 0 and not self.lockstep:
            # the period as the plant keeps it, at the source (a subscriber's
            # receive times add its own scheduling to it)
            if self._last_pub_ns is not None and k > 0:
                dev = abs((now_ns - self._last_pub_ns) * 1e-3 - self.period * 1e6)
                self.jitter_hist[min(int(dev) // LAT_BIN_US, LAT_BINS - 1)] += 1
            self._last_pub_ns = now_ns
        # step k's interval starts, for the command path, when state k went
        # out: a command cannot answer it earlier, and a plant that is behind
        # the wall clock (stalled, catching up) measures command ages in real
        # time, so the hold limit still ends a stale command after hold_timeout
        self._step_wall_ns = now_ns
        self.pub_time.append((k, now_ns))
        self.pub_js.publish(self._js_cdr.set(sec, nsec, (q1, q2, v1, v2, e1, e2)))
        self.pub_true.publish(self._true_cdr.set(sec, nsec, true))
        self._last_pub_mono = time.monotonic()

    def _finish(self):
        self.finished = True
        self.loop.deadline = None
        if self.progress:
            self._print_progress(time.monotonic())
        self._diagnostics()
        wall = time.monotonic() - self.t_wall0
        self.get_logger().info(
            f'done: {self.k} steps ({self.k * self.dt:g} s simulated) in {wall:.2f} s wall, '
            f'{self.k * self.dt / max(wall, 1e-9):.2f} sim s per wall s; {self.n_overruns} steps '
            f'over 1 period late; command latency mean '
            f'{self.latency_all[1] / max(self.latency_all[0], 1) * 1e6:.0f} us, max '
            f'{self.latency_all[2] * 1e6:.0f} us')
        self.loop.stop(0)

    # -- diagnostics ----------------------------------------------------------
    def _diagnostics(self):
        lat = self.latencies
        self.latencies = []
        st = DiagnosticStatus()
        st.name = 'plant_node: loop'
        st.hardware_id = 'rfnn_arm_sim'
        if self.watchdog_tripped:
            st.level, st.message = DiagnosticStatus.WARN, 'watchdog tripped: safe command'
        elif not self.started:
            st.level, st.message = DiagnosticStatus.OK, 'waiting for the graph'
        else:
            st.level, st.message = DiagnosticStatus.OK, 'running' if not self.finished else 'done'
        a = self.latency_all
        vals = {
            'mode': 'lockstep' if self.lockstep else 'free-running',
            'real_time_factor': f'{self.rtf:g}',
            'step': str(self.k),
            'sim_time': f'{max(self.k, 0) * self.dt:.3f}',
            'commands': str(self.n_commands),
            'bad_commands': str(self.n_bad),
            'unexpected_commands': str(self.n_unexpected),
            'watchdog': 'tripped' if self.watchdog_tripped else 'ok',
            'overruns': str(self.n_overruns),
            'republished_states': str(self.n_republished),
            'safe_command_steps': str(self.n_safe_steps),
            'stale_steps': str(self.n_stale),
            'period_jitter_p50_us': f'{_hist_percentile(self.jitter_hist, 0.50):.0f}',
            'period_jitter_p99_us': f'{_hist_percentile(self.jitter_hist, 0.99):.0f}',
            'latency_run_p50_us': f'{_hist_percentile(self.latency_hist, 0.50):.0f}',
            'latency_run_p99_us': f'{_hist_percentile(self.latency_hist, 0.99):.0f}',
            'latency_mean_us': f"{(sum(lat) / len(lat) * 1e6) if lat else float('nan'):.1f}",
            'latency_max_us': f"{(max(lat) * 1e6) if lat else float('nan'):.1f}",
            'latency_min_us': f"{(min(lat) * 1e6) if lat else float('nan'):.1f}",
            'latency_run_mean_us': f"{(a[1] / a[0] * 1e6) if a[0] else float('nan'):.1f}",
            'latency_run_max_us': f'{a[2] * 1e6:.1f}',
        }
        if self.started:
            wall = time.monotonic() - self.t_wall0
            vals['sim_s_per_wall_s'] = f'{max(self.k, 0) * self.dt / max(wall, 1e-9):.3f}'
        st.values = [KeyValue(key=k, value=v) for k, v in vals.items()]
        msg = DiagnosticArray()
        C.set_stamp(msg.header.stamp, max(self.k, 0), self.dt_ns)
        msg.status = [st]
        self.pub_diag.publish(msg)

    def close(self):
        for pub in (self.pub_clock, self.pub_js, self.pub_true, self.pub_diag, self.pub_free):
            if pub is None:
                continue
            pub.wait_for_all_acked(C.ACK_TIMEOUT)


def main(argv=None):
    import sys
    sys.exit(C.run_node(PlantNode, 'plant_node', argv, add_arguments))


if __name__ == '__main__':
    main()
