"""
controller_node: PD or backstepping + RFNN (parameter ``controller``), a managed node.

Answers the states of joint_states with a command on effort_controller/commands
and the controller's signals on rfnn_controller/signals; the topics, time bases,
lifecycle and faults are in docs/nodes.md, "controller_node". The logic is
rclpy-free in ``rfnn_control.ros.controller`` (the session) and ``rfnn_control.core``
(joints, shaping, supervision); this module translates.
"""
from __future__ import annotations

import math
import sys

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
import numpy as np
from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.lifecycle import TransitionCallbackReturn
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from trajectory_msgs.msg import JointTrajectory

from .controller.references import NO_XY
from .controller.session import ControllerSession
from .graph import publishers_seen
from .qos import DIAG_QOS, LATCHED_QOS, reference_qos, STATE_QOS, state_qos
from .runtime import ACK_TIMEOUT, freeze_heap, ManagedNode, run_node, StartupError, thaw_heap
from .serialization import CdrTemplate, darray, deserialize, TrajectoryCdr
from ..core import params as P
from ..core.control.base import TRUE_FRICTION
from ..core.control.factory import make as make_controller
from ..core.control.registry import entry
from ..core.trajectories import ReferenceSample
from ..interfaces import (COMMANDS, FREE_COORDINATE, JOINT_STATES, REFERENCE_TIME, relative,
                          ROS_DIAGNOSTICS, SIGNALS, step_ns, step_of, step_of_ns, TRAJECTORY)

WATCH_PERIOD = 0.01  # s (wall) between two looks at the fault rules that time alone reveals
TASK_GRACE = 1.0     # s (wall) to discover a constrained plant's free coordinate publisher
FRESH_STEPS = 0.5    # a state sent less than this many steps ago is answered at once


def refusal(cfg: dict, ctrl) -> str | None:
    """
    Return why a node cannot run this configuration (None if it can).

    Parameters
    ----------
    cfg : dict
        The validated controller_node parameters.
    ctrl : controller or None
        The controller built from them (None: not built yet).

    Returns
    -------
    str or None
        The message naming the parameter and value.

    """
    name = cfg.get('controller')
    if not entry(name).in_nodes:
        return (f"controller {name!r} uses the plant's true model, friction state and deadzone, "
                'which only the in-process simulator has (rfnn reproduce); choose another '
                'controller')
    if ctrl is not None and TRUE_FRICTION in ctrl.needs:
        return ("friction_adaptation 'oracle' needs the plant's true friction, which only the "
                "in-process simulator has; use 'y2'")
    return None


class ControllerNode(ManagedNode):
    """The controller as a managed node; its transitions: docs/nodes.md, "Lifecycle"."""

    def __init__(self, opts=None, **node_kwargs):
        super().__init__('controller_node', **node_kwargs)
        self.dt_ns = step_ns(self.cfg['dt'])
        self.session = None
        self.pub_cmd = self.pub_sig = self.pub_time = self.pub_diag = None
        self.sub_js = self.sub_ref = None
        self._deactivate = False       # a fault asks for the inactive state
        # spinning: take every ready message, then answer the newest state (docs/nodes.md)
        self.loop.on_taken = self._process
        self.loop.every(1.0, self._check)
        self.loop.every(WATCH_PERIOD, self._watch)
        self.task_mismatch = None
        self._first_state_mono = None
        self._clock_started = False
        self._fresh = False       # the state being taken was sent < FRESH_STEPS steps ago

    @property
    def ctrl(self):
        """Return the core controller answering now (None unless configured)."""
        return None if self.session is None else self.session.ctrl

    @property
    def n_commands(self) -> int:
        """Return how many commands were sent since configure."""
        return 0 if self.session is None else self.session.n_commands

    def _now(self) -> int:
        # time_base clock: the ROS clock (use_sim_time or wall); stamps: the plant owns
        # time (a lockstep plant's /clock stops while it waits), so waits are wall time
        if self.cfg['time_base'] == 'clock':
            return self.get_clock().now().nanoseconds
        return self.clock.monotonic_ns()

    # -- lifecycle --------------------------------------------------------------------
    def on_configure(self, state) -> TransitionCallbackReturn:
        """Validate the parameters, build the controller and the publishers."""
        self.transition_error = None
        try:
            cfg = P.validate('controller_node', dict(self.cfg))
            why = refusal(cfg, None)
            ctrl = None if why else make_controller(cfg)   # free or constrained arm (task)
            why = why or refusal(cfg, ctrl)
            if why:
                raise StartupError(why)
            # compile (numba) and load the core now, not at the first state
            make_controller(cfg).update(
                (-0.14, 2.35), (0.0, 0.0),
                ReferenceSample((-0.14, 2.35), (0.0, 0.0), (0.0, 0.0), NO_XY))
            built = [ctrl]
            session = ControllerSession(
                cfg, lambda: built.pop() if built else make_controller(cfg), self,
                self.resolve_topic_name(relative(JOINT_STATES)), steady=self.clock.monotonic_ns)
        except (P.ParameterError, StartupError, ValueError) as exc:
            return self._fail('configure', exc)
        self.cfg, self.session = cfg, session
        self.dt_ns = step_ns(cfg['dt'])
        self.pub_cmd = self.create_lifecycle_publisher(Float64MultiArray, relative(COMMANDS),
                                                       STATE_QOS)
        self.pub_sig = self.create_lifecycle_publisher(JointState, relative(SIGNALS), STATE_QOS)
        self.pub_time = self.create_lifecycle_publisher(Clock, relative(REFERENCE_TIME),
                                                        LATCHED_QOS)
        # a plain publisher: an inactive (faulted) controller still says why
        self.pub_diag = self.create_publisher(DiagnosticArray, ROS_DIAGNOSTICS, DIAG_QOS)
        names = session.signal_names
        sig = JointState(name=list(names), position=darray(len(names)))
        # published as patched CDR bytes (serialization.CdrTemplate)
        self._cmd_cdr = CdrTemplate(Float64MultiArray(data=darray(2)), ('data',), None)
        self._sig_cdr = CdrTemplate(sig, ('position',))
        self._traj_cdr = TrajectoryCdr(cfg['joints'])
        freeze_heap()              # the controller lives for the run: out of the collector's way
        self.get_logger().info(f"configured: controller {cfg['controller']}, task "
                               f"{cfg['task']}, seed {cfg['seed']}, time_base "
                               f"{cfg['time_base']}, joints {cfg['joints']} (commands in "
                               f"the order {cfg['command_joints']})")
        return TransitionCallbackReturn.SUCCESS

    def on_activate(self, state) -> TransitionCallbackReturn:
        """Subscribe to the states and the reference; answer from now on."""
        ret = super().on_activate(state)      # enables the lifecycle publishers
        self._first_state_mono = None
        self.task_mismatch = None
        self._deactivate = False
        self._clock_started = self._start_session()
        # taken raw and decoded by the bag's fast decoder (serialization.deserialize)
        events = SubscriptionEventCallbacks(incompatible_qos=self._incompatible_qos)
        self.sub_js = self.create_subscription(JointState, relative(JOINT_STATES),
                                               self._on_state_cdr,
                                               state_qos(self.cfg['state_qos']), raw=True,
                                               event_callbacks=events)
        # raw too: a chunk of the trajectory node's layout is gathered at computed offsets
        self.sub_ref = self.create_subscription(JointTrajectory, relative(TRAJECTORY),
                                                self._on_reference_cdr, reference_qos(10),
                                                raw=True)
        self.loop.add_subscription(self.sub_js, with_info=True)
        self.loop.add_subscription(self.sub_ref)
        self.active = True
        self.get_logger().info('active: answering states')
        return ret

    def _start_session(self, stamp=None) -> bool:
        """Activate the session now; False if the ROS clock has not started (``clock_started``)."""
        now = self._now()
        if self.cfg['time_base'] == 'clock' and not self.session.clock_started(now, stamp):
            return False
        self.session.activate(now)
        return True

    def _incompatible_qos(self, info):
        self.throttle('error', 'qos', f'{self.session.topic}: a publisher offers a QoS '
                                      f'this subscription cannot match (policy '
                                      f'{info.last_policy_kind.name}; state_qos is '
                                      f"{self.cfg['state_qos']}): nothing is received from "
                                      'it; a best-effort publisher needs state_qos: '
                                      'best_effort')

    def _unsubscribe(self):
        for sub in (self.sub_js, self.sub_ref):
            if sub is not None:
                self.loop.remove_subscription(sub)
                self.destroy_subscription(sub)
        self.sub_js = self.sub_ref = None
        self.active = False
        if self.session is not None:
            self.session.pending = []

    def on_deactivate(self, state) -> TransitionCallbackReturn:
        """Stop answering: unsubscribe, publish nothing more."""
        self._unsubscribe()
        self._deactivate = False
        self.get_logger().info(f'inactive: no more commands ({self.n_commands} sent)')
        self._diagnostics()
        return super().on_deactivate(state)

    def _drop(self):
        self._unsubscribe()
        for pub in (self.pub_cmd, self.pub_sig, self.pub_time):
            if pub is not None:
                self.destroy_lifecycle_publisher(pub)
        if self.pub_diag is not None:
            self.destroy_publisher(self.pub_diag)
        self.pub_cmd = self.pub_sig = self.pub_time = self.pub_diag = None
        self.session = None

    def on_cleanup(self, state) -> TransitionCallbackReturn:
        """Drop the controller and the publishers: back to unconfigured."""
        self._drop()
        thaw_heap()
        self.get_logger().info('unconfigured')
        return TransitionCallbackReturn.SUCCESS

    def on_shutdown(self, state) -> TransitionCallbackReturn:
        """Release everything, from whichever state; the process ends (finalized)."""
        self.close()
        self._drop()
        self.loop.stop(0)
        return TransitionCallbackReturn.SUCCESS

    # -- the session's port -------------------------------------------------------------
    def command(self, tau):
        """Publish the torques ``tau`` (``command_joints`` order) as one command."""
        self.pub_cmd.publish(self._cmd_cdr.set(0, 0, tau))

    def signals(self, stamp, values):
        """Publish the controller's signals stamped like the answered state."""
        self.pub_sig.publish(self._sig_cdr.set(*stamp, values))

    def progress(self, t_ns: int):
        """Publish the reference time (time_base clock) the trajectory node keeps ahead of."""
        msg = Clock()
        msg.clock.sec, msg.clock.nanosec = divmod(t_ns, 1_000_000_000)
        self.pub_time.publish(msg)

    def fault(self, fault):
        """Send the safe command, say why once, and go inactive (ros2_control holds it)."""
        safe = self.session.joints.command(tuple(self.cfg['safe_command']))
        if self.pub_cmd is not None and self.pub_cmd.is_activated:
            self.command(safe)
        self.get_logger().error(
            f'fault ({fault.kind}): {fault.reason}; sent safe_command {list(safe)} '
            f'(joints {list(self.session.joints.command_joints)}) and going inactive: '
            'activate again to restart from the position of the arm')
        self._deactivate = True
        self._diagnostics()

    def log(self, level: str, key: str, text):
        """Log at most once a second per key (``Throttle``)."""
        self.throttle(level, key, text)

    # -- messages -----------------------------------------------------------------------
    def _on_state_cdr(self, cdr, info=None):
        # sent less than half a step ago: no newer state can be queued behind it
        sent = (info or {}).get('source_timestamp') or 0
        self._fresh = 0 <= self.clock.time_ns() - sent < self.dt_ns * FRESH_STEPS
        try:
            msg = deserialize(cdr, JointState)
        except ValueError as exc:
            self.session.n_bad_states += 1
            return self.throttle('error', 'state', f'{self.session.topic}: ignored a state: {exc}')
        return self._on_state(msg)

    def _on_state(self, msg):
        session = self.session
        stamp = msg.header.stamp
        if not self._clock_started and not self._start_session(stamp):
            return self.throttle('warning', 'clock', 'a state, but the ROS clock has not '
                                                     'started (use_sim_time and no /clock '
                                                     'yet): ignored')
        self._clock_started = True
        now = self._now()
        if not session.on_state(now, msg.name, msg.position, msg.velocity, msg.effort,
                                stamp.sec, stamp.nanosec):
            return
        if self._first_state_mono is None:
            self._first_state_mono = self.clock.monotonic()
            self._check_task()
        if self.task_mismatch is not None:
            session.pending = []
            return
        # answered at once if it is fresh and alone, else once the queue is drained (the
        # newest only): the empty take that ends the queue is then off the critical path
        if not self.loop.taking or (self._fresh and len(session.pending) == 1):
            session.process(now)

    def _on_reference_cdr(self, cdr):
        got = self._traj_cdr.read(cdr, self.dt_ns)
        if got is None:     # another layout: deserialise, check point by point
            try:
                msg = deserialize(cdr, JointTrajectory)
            except ValueError as exc:
                return self._bad_reference(None, str(exc))
            return self._on_reference(msg)
        sec, nsec, values = got
        k0 = step_of_ns(sec, nsec, self.dt_ns)
        bad = np.flatnonzero(~np.isfinite(values).all(axis=(1, 2)))
        if bad.size:
            return self._bad_reference(k0, f'point {bad[0]} is not finite')
        return self._add_references({k0 + i: ReferenceSample(tuple(q), tuple(qd), tuple(qdd),
                                                             NO_XY)
                                     for i, (q, qd, qdd) in enumerate(values.tolist())})

    def _on_reference(self, msg):
        names = list(msg.joint_names)
        joints = list(self.cfg['joints'])
        if sorted(names) != sorted(joints):
            return self._bad_reference(None, f'joints {names} (expected {joints})')
        a, b = names.index(joints[0]), names.index(joints[1])
        k0 = step_of(msg.header.stamp, self.dt_ns)
        samples = {}
        for i, p in enumerate(msg.points):
            q, qd, qdd = p.positions, p.velocities, p.accelerations
            tfs = p.time_from_start.sec * 1_000_000_000 + p.time_from_start.nanosec
            if len(q) != 2 or len(qd) != 2 or len(qdd) != 2 or tfs != i * self.dt_ns:
                why = (f'point {i}: {len(q)}/{len(qd)}/{len(qdd)} positions/velocities/'
                       f'accelerations (expected 2 each), time_from_start {tfs} ns '
                       f'(expected {i * self.dt_ns})')
                break
            s = ReferenceSample((q[a], q[b]), (qd[a], qd[b]), (qdd[a], qdd[b]), NO_XY)
            if not all(map(math.isfinite, (*s.q, *s.qd, *s.qdd))):   # per point: not numpy's
                why = f'point {i} is not finite'
                break
            samples[k0 + i] = s
        else:
            return self._add_references(samples)
        return self._bad_reference(k0, why)

    def _add_references(self, samples):
        self.session.on_references(samples)
        if not self.loop.taking:
            self._process()

    def _bad_reference(self, k0, why):
        self.session.n_bad_refs += 1
        at = '' if k0 is None else f' stamped k={k0}'
        self.throttle('error', 'ref', f'{self.resolve_topic_name(relative(TRAJECTORY))}: '
                                      f'ignored a trajectory{at}: {why}')

    def _process(self):
        if self.session is not None and self.task_mismatch is None:
            self.session.process(self._now())

    # -- the plant's task -----------------------------------------------------------------
    def _check_task(self):
        """Compare this controller's ``task`` with the plant's (docs/nodes.md, "Task check")."""
        if self.task_mismatch is not None or self._first_state_mono is None:
            return
        task = self.cfg['task']
        topic = self.resolve_topic_name(relative(FREE_COORDINATE))
        constrained_plant = publishers_seen(self, topic) > 0
        if task == 'free' and constrained_plant:
            plant = 'constrained'
        elif (task == 'constrained' and not constrained_plant
              and self.clock.monotonic() - self._first_state_mono >= TASK_GRACE):
            plant = 'free'
        else:
            return
        self.task_mismatch = (
            f"task mismatch: controller_node has task '{task}' but the plant runs the "
            f'{plant} task ({topic} has '
            f"{'a publisher' if constrained_plant else 'no publisher'}); no commands are sent. "
            f'Start both with the same task (controller_node parameter task:={plant}, or '
            "the plant's), then configure again")
        self.session.pending = []
        self.throttle('error', 'task', self.task_mismatch)

    # -- time -------------------------------------------------------------------------------
    def _watch(self):
        """Every 10 ms: the faults time alone reveals; a fault's deactivation."""
        if self._deactivate:
            self._deactivate = False
            if self.active:
                self.trigger_deactivate()
            return
        if self.active and self.session is not None and self._clock_started:
            self.session.check(self._now(), self.sub_js.get_publisher_count(),
                               self.sub_ref.get_publisher_count())

    def _check(self):
        """Once a second: the plant's task, the diagnostics."""
        if self.active:
            if self.task_mismatch is not None:
                self.throttle('error', 'task', self.task_mismatch)
            else:
                self._check_task()
        self._diagnostics()

    def _diagnostics(self):
        session = self.session
        if session is None or self.pub_diag is None:
            return
        status = DiagnosticStatus(name=f'{self.get_name()}: control',
                                  hardware_id=self.get_fully_qualified_name())
        if session.faulted is not None:
            status.level = DiagnosticStatus.ERROR
            status.message = f'fault ({session.faulted.kind}), inactive: ' \
                             f'{session.faulted.reason}'
        elif not self.active:
            status.level, status.message = DiagnosticStatus.OK, 'inactive'
        elif self.task_mismatch is not None:
            status.level, status.message = DiagnosticStatus.ERROR, self.task_mismatch
        elif session.waiting_since is not None:
            status.level = DiagnosticStatus.WARN
            status.message = 'waiting for the reference: ' + session.refs.describe()
        elif session.shaping.limiter.saturated:
            status.level = DiagnosticStatus.WARN
            status.message = (f'answering; {session.shaping.limiter.saturated} joint commands '
                              'limited so far')
        else:
            status.level, status.message = DiagnosticStatus.OK, 'answering'
        vals = {'lifecycle': 'active' if self.active else 'inactive', **session.values()}
        status.values = [KeyValue(key=k, value=v) for k, v in vals.items()]
        msg = DiagnosticArray()
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.status = [status]
        self.pub_diag.publish(msg)

    def close(self):
        """Wait (bounded) until the subscribers acknowledged every command and signal."""
        for pub in (self.pub_cmd, self.pub_sig):
            if pub is not None:
                pub.wait_for_all_acked(ACK_TIMEOUT)


def main(argv=None):
    """Run the controller node (``--autostart``: configure and activate at once)."""
    sys.exit(run_node(ControllerNode, 'controller_node', argv, managed=True))


if __name__ == '__main__':
    main()
