"""
plant_node: the simulator, a managed (lifecycle) node.

Owns time; publishes /clock, /joint_states and /plant/true_signals once per 1 ms step and
integrates the arm under the commands of /effort_controller/commands (docs/nodes.md).
The node wires topics and timers to the collaborators in ``rfnn_control.ros.plant``:
the start gate, the lockstep or free-running stepper, the loop statistics.

Its lifecycle: docs/nodes.md, "Lifecycle (managed nodes)".
"""
from __future__ import annotations

import struct
import sys

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.lifecycle import TransitionCallbackReturn
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, String

from . import graph, qos, runtime
from .parameters import config_dir
from .plant.gate import StartGate
from .plant.stats import LoopStats
from .plant.stepping import FreeRunningStepper, LockstepStepper, Timing
from .qos import to_profile
from .serialization import CdrTemplate, darray, deserialize
from .. import interfaces as ifc
from ..core import params as P
from ..core.plant import command_fault
from ..core.system import make_plant
from ..core.urdf import urdf_from_config
from ..interfaces import ROBOT_DESCRIPTION, VISUALIZATION_QOS

LIVE = ('real_time_factor', 'command_timeout', 'watchdog_timeout', 'hold_timeout', 'max_catch_up',
        'safe_command')


def add_arguments(parser):
    """Add plant_node's own options (run control, not model parameters)."""
    parser.add_argument('--duration', type=float, default=None,
                        help='simulated seconds to run, then exit (default: until stopped)')
    parser.add_argument('--wait-for', action='append', default=None, metavar='TOPIC=N',
                        help='before step 0 wait until TOPIC has N subscriptions besides '
                             "this node's (repeatable; a relative TOPIC is in the node's "
                             f'namespace); default: {ifc.relative(ifc.JOINT_STATES)}=1 and '
                             f'{ifc.CLOCK}=1 (a controller and a trajectory node; a '
                             'free-running plant also re-sends state 0 until it is answered)')
    parser.add_argument('--settle', type=float, default=0.2,
                        help='wall seconds to wait after the graph is complete (default 0.2)')
    parser.add_argument('--progress', action='store_true',
                        help="print 'PROGRESS k n rate' lines on stdout (for rfnn sim)")


class _Graph:
    """The start gate's view of the graph, through the node's queries."""

    def __init__(self, node):
        self.node = node

    def seen(self, topic):
        return graph.subscriptions_seen(self.node, topic, self.node.pubs)

    def command_publishers(self):
        return self.node.sub_cmd.get_publisher_count()

    def unmatched(self):
        node = self.node
        return [t for t, pub in node.pubs.items()
                if pub.get_subscription_count() < graph.subscriptions_in_graph(
                    node, pub.topic_name)]


class PlantNode(runtime.ManagedNode):
    """
    The plant as a managed node; the logic lives in ``rfnn_control.ros.plant``.

    Parameters
    ----------
    opts : argparse.Namespace, optional
        ``duration``, ``wait_for``, ``settle``, ``progress`` (add_arguments).
    **node_kwargs
        Passed to ``rclpy.lifecycle.Node`` (e.g. ``parameter_overrides``).

    """

    def __init__(self, opts=None, **node_kwargs):
        super().__init__('plant_node', LIVE, **node_kwargs)
        self.opts = opts
        self.stepper = self.stats = self.gate = self.timing = None
        self.pubs, self.sub_cmd, self.sub_sig, self.pub_diag = {}, None, None, None
        self._templates = {}
        self._last_progress = 0.0
        self.loop.every(0.02, self._check)
        self.loop.every(1.0, self._diagnostics)
        self.loop.on_wake = self._on_wake

    # -- what tests and tools read ------------------------------------------------
    @property
    def plant(self):
        """Return the core arm (None unless configured)."""
        return None if self.stepper is None else self.stepper.plant

    @property
    def k(self) -> int:
        """Return the last published state (-1 before step 0)."""
        return -1 if self.stepper is None else self.stepper.k

    @property
    def started(self) -> bool:
        """Whether step 0 went out."""
        return self.stepper is not None and self.stepper.started

    @property
    def finished(self) -> bool:
        """Whether the run ended (its duration, or the plant could not step)."""
        return self.stepper is not None and self.stepper.finished

    # -- parameters -----------------------------------------------------------------
    def _on_params(self, cfg):
        self.cfg = cfg
        if self.stepper is not None:
            self.timing = Timing.from_params(cfg)
            self.stepper.retime(self.timing)

    # -- lifecycle --------------------------------------------------------------------
    def on_configure(self, state) -> TransitionCallbackReturn:
        """Validate the parameters, build the core plant, publishers and collaborators."""
        self.transition_error = None
        try:
            cfg = P.validate('plant_node', self.cfg)
            self._build(cfg)
        except (P.ParameterError, ValueError, OSError, KeyError) as exc:
            self._destroy_entities()
            return self._fail('configure', exc)
        runtime.freeze_heap()              # the core lives for the run: out of the collector's way
        return super().on_configure(state)

    def on_activate(self, state) -> TransitionCallbackReturn:
        """Open the start gate (step 0 follows), or resume a deactivated run."""
        ret = super().on_activate(state)     # enables the lifecycle publishers
        self.active = True
        if self.stepper.started and not self.stepper.finished:
            self.stepper.resume()
            self.get_logger().info(f'activated: resuming at k={self.stepper.k}')
        else:
            self.gate.reset()
        return ret

    def on_deactivate(self, state) -> TransitionCallbackReturn:
        """Apply the safe command over one step, publish and report it, stop stepping."""
        self.active = False
        st = self.stepper
        if st.pause():
            self.get_logger().warning(
                f'deactivated: applied safe_command {list(self.timing.safe_command)} over step '
                f'k={st.k - 1} -> {st.k}; stepping stopped (activate to resume)')
        else:
            why = 'the run had ended' if st.finished else 'step 0 had not gone out'
            self.get_logger().info(f'deactivated: {why}; nothing applied')
        self._diagnostics()
        return super().on_deactivate(state)  # disables the lifecycle publishers

    def on_cleanup(self, state) -> TransitionCallbackReturn:
        """Drop the core plant, the publishers and the collaborators."""
        self._destroy_entities()
        runtime.thaw_heap()
        return super().on_cleanup(state)

    def on_shutdown(self, state) -> TransitionCallbackReturn:
        """Finish: the safe command if still active, deliveries acknowledged, loop stopped."""
        if self.active:
            self.on_deactivate(state)
        self.close()
        self.loop.stop(0)
        return TransitionCallbackReturn.SUCCESS

    # -- configure's work ---------------------------------------------------------------
    def _build(self, cfg):
        cases = P.load_cases(config_dir() / 'cases.yaml')
        plant = make_plant(cfg, cases)      # the free arm, or the constrained one (task)
        # compile (numba) and load the core now, not at step 0: a throwaway copy
        warm = make_plant(cfg, cases)
        warm.step(tuple(cfg['safe_command']))
        warm.true_signals()
        self.effort_limit = cfg['effort_limit']
        self.dt, self.dt_ns = cfg['dt'], ifc.step_ns(cfg['dt'])
        lockstep = cfg['lockstep']
        opts = self.opts
        duration = getattr(opts, 'duration', None)
        n_end = None if duration is None else int(round(duration / self.dt))
        wait = graph.parse_wait_spec(getattr(opts, 'wait_for', None))
        if getattr(opts, 'wait_for', None) is None:
            # started by hand: a controller and a trajectory node (its /clock), any order
            wait = {ifc.JOINT_STATES: 1, ifc.CLOCK: 1}
        self.progress = getattr(opts, 'progress', False)
        self._make_entities(cfg, plant)
        self.timing = Timing.from_params(cfg)
        self.stats = LoopStats()
        kind = LockstepStepper if lockstep else FreeRunningStepper
        self.stepper = kind(plant, self.dt, n_end, self.timing, self.stats, self, self.clock)
        self.gate = StartGate(wait, getattr(opts, 'settle', 0.2), lockstep, _Graph(self),
                              self.get_logger().warning)
        if self.timing.rtf > 0:
            runtime.precise_timers()
        elif not lockstep:
            self.get_logger().warning(
                'free-running at real_time_factor 0: the plant steps as fast as it can and '
                'does not wait for commands; a controller cannot keep up (use lockstep)')
        self.get_logger().info(
            f"configured: case {cfg['case']}, {'lockstep' if lockstep else 'free-running'}, "
            f'real_time_factor {self.timing.rtf:g}'
            + (f', {n_end} steps' if n_end is not None else '')
            + (f'; activate waits for {wait}' if wait else ''))

    def _make_entities(self, cfg, plant):
        # lifecycle publishers cost ~0.3 µs more per publish (docs/nodes.md); diagnostics is
        # a plain publisher so an inactive plant still says why it does not step
        lc, rel = self.create_lifecycle_publisher, ifc.relative
        self.pubs = {ifc.CLOCK: lc(Clock, ifc.CLOCK, qos.CLOCK_QOS),
                     ifc.JOINT_STATES: lc(JointState, rel(ifc.JOINT_STATES), qos.STATE_QOS),
                     ifc.TRUE_SIGNALS: lc(JointState, rel(ifc.TRUE_SIGNALS), qos.STATE_QOS)}
        self.pub_diag = self.create_publisher(DiagnosticArray, rel(ifc.DIAGNOSTICS), qos.DIAG_QOS)
        self.pubs[ifc.DIAGNOSTICS] = self.pub_diag
        # the same status on the standard aggregate topic (diagnostic_aggregator reads it)
        self.pub_ros_diag = self.create_publisher(DiagnosticArray, ifc.ROS_DIAGNOSTICS,
                                                  qos.DIAG_QOS)
        # the robot model, latched and sent once, as robot_state_publisher does
        self.pub_robot = self.create_publisher(String, rel(ROBOT_DESCRIPTION),
                                               to_profile(VISUALIZATION_QOS[ROBOT_DESCRIPTION]))
        self.pub_robot.publish(String(data=urdf_from_config({'plant_node': cfg})))
        # taken raw and decoded by the bag's fast decoder (serialization.deserialize)
        self.sub_cmd = self.create_subscription(Float64MultiArray, rel(ifc.COMMANDS),
                                                self._on_command_cdr, qos.STATE_QOS, raw=True)
        # the controller's stamped signals (sent right after each command) pair
        # commands with states; their stamp is read from the raw bytes
        self.sub_sig = self.create_subscription(JointState, rel(ifc.SIGNALS), self._on_signals,
                                                qos.STATE_QOS, raw=True)
        self.loop.add_subscription(self.sub_cmd, with_info=True)
        self.loop.add_subscription(self.sub_sig, with_info=True)
        t = self._templates
        js = JointState(name=list(cfg['joints']), position=darray(2), velocity=darray(2),
                        effort=darray(2))
        names = plant.true_signal_names
        true = JointState(name=list(names), position=darray(len(names)))
        t[ifc.CLOCK] = CdrTemplate(Clock(), (), 'clock')
        t[ifc.JOINT_STATES] = CdrTemplate(js, ('position', 'velocity', 'effort'))
        t[ifc.TRUE_SIGNALS] = CdrTemplate(true, ('position',))
        if cfg['task'] == 'constrained':
            # the free coordinate, readable on its own (docs/nodes.md)
            self.pubs[ifc.FREE_COORDINATE] = lc(JointState, rel(ifc.FREE_COORDINATE),
                                                qos.STATE_QOS)
            free = JointState(name=['line_x'], position=darray(1), velocity=darray(1),
                              effort=darray(1))
            t[ifc.FREE_COORDINATE] = CdrTemplate(free, ('position', 'velocity', 'effort'))

    def _destroy_entities(self):
        for sub in (self.sub_cmd, self.sub_sig):
            if sub is not None:
                self.loop.remove_subscription(sub)
                self.destroy_subscription(sub)
        for topic, pub in self.pubs.items():
            if topic == ifc.DIAGNOSTICS:
                self.destroy_publisher(pub)
            else:
                self.destroy_lifecycle_publisher(pub)
        for pub in (getattr(self, 'pub_robot', None), getattr(self, 'pub_ros_diag', None)):
            if pub is not None:
                self.destroy_publisher(pub)
        self.pub_robot = self.pub_ros_diag = None
        self.pubs, self.sub_cmd, self.sub_sig, self.pub_diag = {}, None, None, None
        self._templates = {}
        self.stepper = self.stats = self.gate = self.timing = None

    # -- the loop's jobs --------------------------------------------------------------
    def start(self):
        """Publish state 0; from here the plant runs."""
        self.stepper.start()

    def _check(self):
        st = self.stepper
        if st is None or not self.active:
            return
        now = self.clock.monotonic()
        if not st.started:
            if self.gate.passes(now):
                self.start()
            return
        if st.finished:
            return
        st.check(now, self._subscriber_counts)
        if self.progress and now - self._last_progress > 0.25:
            self._last_progress = now
            self._print_progress(now)

    def _subscriber_counts(self):
        return (self.pubs[ifc.JOINT_STATES].get_subscription_count(),
                self.pubs[ifc.CLOCK].get_subscription_count())

    def _on_wake(self):
        st = self.stepper
        if st is None or not st.started or st.finished or st.paused:
            return
        st.on_wake(self.clock.monotonic())

    def _print_progress(self, now):
        st = self.stepper
        rate = st.k * self.dt / max(now - st.t_wall0, 1e-9)
        n = st.n_end if st.n_end is not None else -1
        print(f'PROGRESS {st.k} {n} {rate:.3f}',
              flush=True)

    # -- messages -------------------------------------------------------------------------
    def _on_command_cdr(self, cdr, info):
        try:
            msg = deserialize(cdr, Float64MultiArray)
        except ValueError as exc:
            self.stats.bad += 1
            self.throttle('error', 'command', f'{ifc.COMMANDS}: ignored a command: {exc}')
            return None
        return self._on_command(msg, info)

    def _on_command(self, msg, info):
        data = msg.data
        arrival_ns = info.get('received_timestamp') or self.clock.time_ns()
        lim = self.effort_limit
        # fast path (NaN fails the comparisons); command_fault names the fault
        if len(data) != 2 or not (-lim <= data[0] <= lim and -lim <= data[1] <= lim):
            self.stats.bad += 1
            self.throttle('error', 'command', lambda: (
                f'{ifc.COMMANDS}: ignored a command: {command_fault(list(data), 2, lim)} '
                f"(expected [{', '.join(self.cfg['joints'])}] in Nm, |tau| <= effort_limit)"))
            return
        st = self.stepper
        if not st.started or st.finished:
            self.stats.unexpected += 1
            return
        if st.lockstep:
            st.on_command((data[0], data[1]), arrival_ns, info.get('publication_sequence_number'))
        else:
            st.on_command((data[0], data[1]), arrival_ns)

    def _on_signals(self, data, info):
        st = self.stepper
        if not st.started:
            return
        try:
            k = ifc.step_of_ns(0, ifc.cdr_stamp_ns(data), self.dt_ns)
        except (IndexError, ValueError, struct.error):
            return
        if st.lockstep:
            st.on_signals(k, info.get('publication_sequence_number'))
        else:       # a lagging controller skips states: its stamps say which it answered
            self.stats.answered(k, info.get('received_timestamp') or self.clock.time_ns())

    # -- the stepper's port ---------------------------------------------------------------
    def publish_state(self) -> int:
        """Publish the core plant's state k; return the wall ns of its publication."""
        plant = self.plant
        sec, nsec = divmod(plant.k * self.dt_ns, 1_000_000_000)
        q1, q2, v1, v2 = plant.joint_state()
        e1, e2 = plant.applied
        pubs, t = self.pubs, self._templates
        # the state first: the controller works on it while the plant publishes
        # the rest (each publish is ~40 µs of this thread; docs/performance.md)
        now_ns = self.clock.time_ns()
        js = t[ifc.JOINT_STATES].set(sec, nsec, (q1, q2, v1, v2, e1, e2))
        pubs[ifc.JOINT_STATES].publish(js)
        pubs[ifc.CLOCK].publish(t[ifc.CLOCK].set(sec, nsec))
        # the plant's truth only to a reader (a recorder, a viewer): a count is ~4 µs, a
        # publish ~40 µs (docs/interfaces.md)
        true_pub, free_pub = pubs[ifc.TRUE_SIGNALS], pubs.get(ifc.FREE_COORDINATE)
        to_true = true_pub.get_subscription_count() > 0
        to_free = free_pub is not None and free_pub.get_subscription_count() > 0
        if to_true or to_free:
            true = plant.true_signals()
            if to_true:
                true_pub.publish(t[ifc.TRUE_SIGNALS].set(sec, nsec, true))
            if to_free:                     # s, ṡ and the contact friction F_f
                free = (true[0], true[1], true[3])
                free_pub.publish(t[ifc.FREE_COORDINATE].set(sec, nsec, free))
        return now_ns

    def wake_at(self, when):
        """Wake the loop at monotonic ``when`` (None: no deadline)."""
        self.loop.deadline = when

    def stop(self, code: int):
        """Stop the node (exit code ``code``)."""
        self.loop.stop(code)

    def logger(self):
        """Return the node's logger."""
        return self.get_logger()

    def timed_out(self, waited: float):
        """Lockstep: no answer within command_timeout; exit 1 naming what to check."""
        st = self.stepper
        self.get_logger().error(
            f'lockstep: no command on {ifc.COMMANDS} for state k={st.k} '
            f'(t={st.k * self.dt:.3f} s) within '
            f'command_timeout={self.timing.command_timeout:g} s; '
            f'is controller_node running and does it receive {ifc.TRAJECTORY}?')
        self.loop.stop(1)

    def republishing(self, joined, waited: float):
        """Lockstep: say that state k goes out again to a node that joined."""
        topics = ', '.join((ifc.JOINT_STATES, ifc.CLOCK)[i] for i in joined)
        k = self.stepper.k
        self.get_logger().warning(
            f'lockstep: a new subscriber on {topics} while waiting {waited:.1f} s for state '
            f"k={k}'s command on {ifc.COMMANDS}; republishing state k={k} "
            '(a restarted controller or trajectory node?)')

    def finished_run(self):
        """Report the run that reached its duration; exit 0."""
        st = self.stepper
        if self.progress:
            self._print_progress(self.clock.monotonic())
        self._diagnostics()
        wall = self.clock.monotonic() - st.t_wall0
        a = self.stats.latency_all
        self.get_logger().info(
            f'done: {st.k} steps ({st.k * self.dt:g} s simulated) in {wall:.2f} s wall, '
            f'{st.k * self.dt / max(wall, 1e-9):.2f} sim s per wall s; {self.stats.overruns} '
            f'steps over 1 period late; command latency mean '
            f'{self.stats.mean_latency() * 1e6:.0f} us, max {a[2] * 1e6:.0f} us')
        self.loop.stop(0)

    # -- diagnostics ------------------------------------------------------------------------
    def _status(self):
        st = self.stepper
        if st.watchdog_tripped:
            return DiagnosticStatus.WARN, f'watchdog tripped: {st.reaction.describe()}'
        if st.paused:
            if st.safe_steps_taken:
                return (DiagnosticStatus.WARN, f'inactive: safe_command '
                        f'{list(self.timing.safe_command)} applied at k={st.k}, not stepping')
            return DiagnosticStatus.OK, 'inactive'
        if not st.started:
            return DiagnosticStatus.OK, ('waiting for the graph' if self.active
                                         else 'configured, not active')
        return DiagnosticStatus.OK, 'running' if not st.finished else 'done'

    def _diagnostics(self):
        st = self.stepper
        if st is None:
            return
        status = DiagnosticStatus(name='plant_node: loop', hardware_id='rfnn_arm_sim')
        status.level, status.message = self._status()
        vals = {
            'mode': 'lockstep' if st.lockstep else 'free-running',
            'lifecycle': 'active' if self.active else 'inactive',
            'real_time_factor': f'{self.timing.rtf:g}',
            'step': str(st.k),
            'sim_time': f'{max(st.k, 0) * self.dt:.3f}',
            'watchdog': 'tripped' if st.watchdog_tripped else 'ok',
            **self.stats.values(),
        }
        n = getattr(self.plant, 'saturated_steps', None)
        if n is not None:       # the drive limit's clipped steps (drive_torque_limit)
            vals.update(saturated_steps=str(n[0]), saturated_steps_1=str(n[1]),
                        saturated_steps_2=str(n[2]))
        if st.started:
            wall = self.clock.monotonic() - st.t_wall0
            vals['sim_s_per_wall_s'] = f'{max(st.k, 0) * self.dt / max(wall, 1e-9):.3f}'
        status.values = [KeyValue(key=k, value=v) for k, v in vals.items()]
        msg = DiagnosticArray()
        ifc.set_stamp(msg.header.stamp, max(st.k, 0), self.dt_ns)
        msg.status = [status]
        self.pub_diag.publish(msg)
        self.pub_ros_diag.publish(msg)

    def close(self):
        """Wait (bounded) until every subscriber acknowledged what was published."""
        for pub in self.pubs.values():
            pub.wait_for_all_acked(runtime.ACK_TIMEOUT)


def main(argv=None):
    """Run the plant node (``--autostart``: configure and activate at once)."""
    sys.exit(runtime.run_node(PlantNode, 'plant_node', argv, add_arguments, managed=True))


if __name__ == '__main__':
    main()
