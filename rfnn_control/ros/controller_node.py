"""
controller_node: PD or backstepping + RFNN (parameter ``controller``), a managed node.

Answers each state of /joint_states with one command on
/effort_controller/commands and one /rfnn_controller/signals, computed once
both state k and the reference point of /reference/joint_trajectory for t_k
are here, so transport timing never changes a run. Lifecycle
(docs/nodes.md): configure validates the parameters and builds the
controller, activate subscribes and answers, deactivate stops answering,
cleanup drops the controller.
"""
from __future__ import annotations

import math
import sys
import time

import numpy as np
from rclpy.lifecycle import Node as LifecycleNode
from rclpy.lifecycle import TransitionCallbackReturn
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from trajectory_msgs.msg import JointTrajectory

from .executor import NodeLoop
from .graph import publishers_seen
from .parameters import declare_parameters
from .qos import reference_qos, STATE_QOS
from .runtime import ACK_TIMEOUT, freeze_heap, run_node, StartupError, thaw_heap
from .serialization import CdrTemplate, darray, deserialize, finite, TrajectoryCdr
from .throttle import Throttle
from ..core import params as P
from ..core.command_path import LearningGate
from ..core.simulation import make_task_controller
from ..core.trajectories import ReferenceSample
from ..interfaces import (COMMANDS, FREE_COORDINATE, JOINT_NAMES, JOINT_STATES, SIGNALS,
                          step_ns, step_of, step_of_ns, TRAJECTORY)

NO_XY = (math.nan, math.nan)   # the controller does not use the Cartesian point
TASK_GRACE = 1.0     # s (wall) to discover a constrained plant's free coordinate publisher
FRESH_STEPS = 0.5    # a state sent less than this many steps ago is answered at once
IN_PROCESS_ONLY = {'IDEAL': "controller 'IDEAL' uses the plant's true model, friction state and "
                            'deadzone, which only the in-process simulator has (rfnn reproduce); '
                            'choose another controller'}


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
    if cfg.get('controller') in IN_PROCESS_ONLY:
        return IN_PROCESS_ONLY[cfg['controller']]
    if ctrl is not None and ctrl.needs_true_friction:
        return ("friction_adaptation 'oracle' needs the plant's true friction, which only the "
                "in-process simulator has; use 'y2'")
    return None


class ControllerNode(LifecycleNode):
    """
    The controller as a managed node.

    Parameters are declared in the constructor (read at configure); the
    controller, its publishers and message templates are built in
    ``on_configure``; the subscriptions exist only while active, so an
    inactive controller is not in the graph as a consumer of states and a
    lockstep plant's start gate waits for it.

    """

    def __init__(self, opts=None, **node_kwargs):
        super().__init__('controller_node', **node_kwargs)
        self.throttle = Throttle(self.get_logger())
        self.cfg = declare_parameters(self, 'controller_node', on_change=self._on_params)
        self.dt_ns = step_ns(self.cfg['dt'])
        self.transition_error = None   # why the last transition failed
        self.ctrl = None
        self.pub_cmd = self.pub_sig = None
        self.sub_js = self.sub_ref = None
        self.active = False
        self.clock = time          # monotonic() and time_ns(): a test may set a fake
        self.loop = NodeLoop(self)
        # spinning: buffer every message that is ready, then answer once (a
        # direct call answers at once). A controller woken from a stall finds
        # hundreds of queued states; it answers the newest only (docs/nodes.md)
        self.loop.on_taken = self._process
        self.loop.every(1.0, self._check)
        self._reset()
        self.get_logger().info('unconfigured: configure and activate through ~/change_state '
                               '(rfnn sim does), or start with --autostart')

    def _on_params(self, cfg):
        self.cfg = cfg

    def _reset(self):
        self.refs = {}        # k -> ReferenceSample
        # states waiting for their reference: (k, q, qd, (sec, nanosec), effort)
        self.pending = []
        self.last_k = -1      # last state a command was computed for
        self.n_commands = 0
        self.n_bad_states = 0
        self.n_bad_refs = 0
        self.n_skipped = 0
        self.n_duplicates = 0
        self.task_mismatch = None
        self._first_state_mono = None
        self._fresh = False       # the state being taken was sent < FRESH_STEPS steps ago

    # -- lifecycle --------------------------------------------------------------------
    def _fail(self, transition: str, why) -> TransitionCallbackReturn:
        self.transition_error = str(why)
        self.get_logger().error(f'{transition} failed: {why}')
        return TransitionCallbackReturn.FAILURE

    def on_configure(self, state) -> TransitionCallbackReturn:
        """Validate the parameters, build the controller and the publishers."""
        self.transition_error = None
        try:
            cfg = P.validate('controller_node', dict(self.cfg))
            why = refusal(cfg, None)
            ctrl = None if why else make_task_controller(cfg)   # free or constrained arm (task)
            why = why or refusal(cfg, ctrl)
            if why:
                raise StartupError(why)
            # compile (numba) and load the core now, not at the first state
            make_task_controller(cfg).update(
                (-0.14, 2.35), (0.0, 0.0),
                ReferenceSample((-0.14, 2.35), (0.0, 0.0), (0.0, 0.0), NO_XY))
        except (P.ParameterError, StartupError, ValueError) as exc:
            return self._fail('configure', exc)
        self.cfg, self.ctrl = cfg, ctrl
        self.dt_ns = step_ns(cfg['dt'])
        self.gate = LearningGate(cfg['learning_max_gap'], cfg['learning_pause'])
        self.pub_cmd = self.create_lifecycle_publisher(Float64MultiArray, COMMANDS, STATE_QOS)
        self.pub_sig = self.create_lifecycle_publisher(JointState, SIGNALS, STATE_QOS)
        cmd = Float64MultiArray()
        cmd.data = darray(2)
        sig = JointState()
        sig.name = list(ctrl.signal_names)
        sig.position = darray(len(ctrl.signal_names))
        # published as patched CDR bytes (serialization.CdrTemplate)
        self._cmd_cdr = CdrTemplate(cmd, ('data',), None)
        self._sig_cdr = CdrTemplate(sig, ('position',))
        self._traj_cdr = TrajectoryCdr(JOINT_NAMES)
        self._reset()
        freeze_heap()              # the controller lives for the run: out of the collector's way
        self.get_logger().info(f"configured: controller {cfg['controller']}, task "
                               f"{cfg['task']}, seed {cfg['seed']}")
        return TransitionCallbackReturn.SUCCESS

    def on_activate(self, state) -> TransitionCallbackReturn:
        """Subscribe to the states and the reference; answer from now on."""
        self.pending.clear()
        self._first_state_mono = None
        self.task_mismatch = None
        # taken raw and decoded by the bag's fast decoder (serialization.deserialize)
        self.sub_js = self.create_subscription(JointState, JOINT_STATES, self._on_state_cdr,
                                               STATE_QOS, raw=True)
        # raw too: a chunk of the trajectory node's layout is gathered at computed offsets
        self.sub_ref = self.create_subscription(JointTrajectory, TRAJECTORY,
                                                self._on_reference_cdr, reference_qos(10),
                                                raw=True)
        self.loop.add_subscription(self.sub_js, with_info=True)
        self.loop.add_subscription(self.sub_ref)
        self.active = True
        self.get_logger().info('active: answering states')
        return super().on_activate(state)

    def _unsubscribe(self):
        for sub in (self.sub_js, self.sub_ref):
            if sub is not None:
                self.loop.remove_subscription(sub)
                self.destroy_subscription(sub)
        self.sub_js = self.sub_ref = None
        self.active = False
        self.pending.clear()

    def on_deactivate(self, state) -> TransitionCallbackReturn:
        """Stop answering: unsubscribe, publish nothing more."""
        self._unsubscribe()
        self.get_logger().info(f'inactive: no more commands ({self.n_commands} sent)')
        return super().on_deactivate(state)

    def _drop(self):
        self._unsubscribe()
        for pub in (self.pub_cmd, self.pub_sig):
            if pub is not None:
                self.destroy_lifecycle_publisher(pub)
        self.pub_cmd = self.pub_sig = None
        self.ctrl = None

    def on_cleanup(self, state) -> TransitionCallbackReturn:
        """Drop the controller and the publishers: back to unconfigured."""
        self._drop()
        thaw_heap()
        self.get_logger().info('unconfigured')
        return TransitionCallbackReturn.SUCCESS

    def on_shutdown(self, state) -> TransitionCallbackReturn:
        """Release everything, from whichever state."""
        self.close()
        self._drop()
        return TransitionCallbackReturn.SUCCESS

    # -- input checks -------------------------------------------------------------------
    def _bad_state(self, why):
        self.n_bad_states += 1
        self.throttle('error', 'state', f'{JOINT_STATES}: ignored a state: {why}')

    def _on_state_cdr(self, cdr, info=None):
        # sent less than half a step ago: no newer state can be queued behind it
        sent = (info or {}).get('source_timestamp') or 0
        self._fresh = 0 <= self.clock.time_ns() - sent < self.dt_ns * FRESH_STEPS
        try:
            msg = deserialize(cdr, JointState)
        except ValueError as exc:
            return self._bad_state(str(exc))
        return self._on_state(msg)

    def _on_state(self, msg):
        names = msg.name
        pos, vel = msg.position, msg.velocity
        if len(pos) != 2 or len(vel) != 2:
            return self._bad_state(f'{len(pos)} positions and {len(vel)} velocities (expected 2)')
        if len(names) != 2 or names[0] != JOINT_NAMES[0] or names[1] != JOINT_NAMES[1]:
            if sorted(names) != list(JOINT_NAMES):
                return self._bad_state(f'joint names {list(names)} (expected {list(JOINT_NAMES)})')
            i1, i2 = names.index(JOINT_NAMES[0]), names.index(JOINT_NAMES[1])
        else:
            i1, i2 = 0, 1
        q, qd = (pos[i1], pos[i2]), (vel[i1], vel[i2])
        if not (finite(q) and finite(qd)):
            return self._bad_state(f'non-finite values q={list(q)}, qdot={list(qd)}')
        eff = msg.effort
        # the measured joint torques, if the state carries them (optional in
        # JointState; used by deadzone_selector "effort" only)
        effort = (eff[i1], eff[i2]) if len(eff) == 2 and finite((eff[0], eff[1])) else None
        stamp = msg.header.stamp
        return self._accept_state(step_of(stamp, self.dt_ns), q, qd, (stamp.sec, stamp.nanosec),
                                  effort)

    def _accept_state(self, k, q, qd, stamp, effort):
        last = self.pending[-1][0] if self.pending else self.last_k
        if k == last:
            # the same state again: a lockstep plant republishes the state it
            # waits for when a node joins (a restarted controller or trajectory node)
            self.n_duplicates += 1
            self.throttle('info', 'dup', f'{JOINT_STATES}: state k={k} received again '
                          f'(republished by a waiting plant?): ignored')
            return
        if k < last:
            return self._bad_state(f'stamp t={k * self.dt_ns * 1e-9:.3f} s (k={k}) is not after '
                                   f'the last state k={last} (restarted plant? restart the '
                                   'controller)')
        if self._first_state_mono is None:
            self._first_state_mono = self.clock.monotonic()
            self._check_task()
        self.pending.append((k, q, qd, stamp, effort))
        # answered at once if it is fresh and alone, else once the queue is drained (the
        # newest only): the empty take that ends the queue is then off the critical path
        if not self.loop.taking or (self._fresh and len(self.pending) == 1):
            self._process()

    def _on_reference_cdr(self, cdr):
        got = self._traj_cdr.read(cdr, self.dt_ns)
        if got is None:     # another layout: deserialise, check point by point
            try:
                msg = deserialize(cdr, JointTrajectory)
            except ValueError as exc:
                self.n_bad_refs += 1
                self.throttle('error', 'ref', f'{TRAJECTORY}: ignored a trajectory: {exc}')
                return None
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
        if names == list(JOINT_NAMES):
            a, b = 0, 1
        elif sorted(names) == list(JOINT_NAMES):
            a, b = names.index(JOINT_NAMES[0]), names.index(JOINT_NAMES[1])
        else:
            self.n_bad_refs += 1
            self.throttle('error', 'ref', f'{TRAJECTORY}: ignored a trajectory for joints '
                          f'{names} (expected {list(JOINT_NAMES)})')
            return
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
            if not (finite(s.q) and finite(s.qd) and finite(s.qdd)):
                why = f'point {i} is not finite'
                break
            samples[k0 + i] = s
        else:
            return self._add_references(samples)
        return self._bad_reference(k0, why)

    def _add_references(self, samples):
        self.refs.update(samples)
        if not self.loop.taking:
            self._process()

    def _bad_reference(self, k0, why):
        self.n_bad_refs += 1
        self.throttle('error', 'ref', f'{TRAJECTORY}: ignored a trajectory stamped k={k0}: {why}')

    # -- the plant's task -----------------------------------------------------------------
    def _check_task(self):
        """
        Compare this controller's ``task`` with the plant's.

        Only a constrained plant publishes /plant/free_coordinate: a free
        controller that sees a publisher there, or a constrained one that sees
        none TASK_GRACE s after its first state (discovery), is on the wrong
        plant. It then stops answering and says so.
        """
        if self.task_mismatch is not None or self._first_state_mono is None:
            return
        task = self.cfg['task']
        constrained_plant = publishers_seen(self, FREE_COORDINATE) > 0
        if task == 'free' and constrained_plant:
            plant = 'constrained'
        elif (task == 'constrained' and not constrained_plant
              and self.clock.monotonic() - self._first_state_mono >= TASK_GRACE):
            plant = 'free'
        else:
            return
        self.task_mismatch = (
            f"task mismatch: controller_node has task '{task}' but the plant runs the "
            f'{plant} task ({FREE_COORDINATE} has '
            f"{'a publisher' if constrained_plant else 'no publisher'}); no commands are sent. "
            f'Start both with the same task (controller_node parameter task:={plant}, or '
            "the plant's), then configure again")
        self.pending.clear()
        self.throttle('error', 'task', self.task_mismatch)

    # -- the step ---------------------------------------------------------------------------
    def _process(self):
        if self.task_mismatch is not None:
            self.pending.clear()
            return
        refs = self.refs
        while self.pending:
            if len(self.pending) > 1:
                self._skip_stale()
            k, q, qd, stamp, effort = self.pending[0]
            ref = refs.pop(k, None)
            if ref is None:
                return
            del self.pending[0]
            try:
                tau = self.ctrl.update(q, qd, ref, None, effort, self.gate.learn(k))
            except (ValueError, FloatingPointError) as exc:
                self.n_bad_states += 1
                self.last_k = k
                self.throttle('error', 'update', f'{JOINT_STATES}: ignored state k={k}, no '
                                                 f'command sent: {exc}')
                continue
            self.pub_cmd.publish(self._cmd_cdr.set(0, 0, tau))
            self.pub_sig.publish(self._sig_cdr.set(*stamp, self.ctrl.signals()))
            self.last_k = k
            self.n_commands += 1
            # drop references older than the last state (a restarted stream)
            if refs and len(refs) > 4096:
                for old in [r for r in refs if r <= k]:
                    del refs[old]

    def _skip_stale(self):
        """
        Behind a free-running plant: answer only the newest state whose reference is here.

        Never happens in lockstep, where one state at a time is outstanding.
        """
        pending, refs = self.pending, self.refs
        for i in range(len(pending) - 1, 0, -1):
            if pending[i][0] in refs:
                for k, *_ in pending[:i]:
                    refs.pop(k, None)
                self.n_skipped += i
                del pending[:i]
                self.throttle('warning', 'skip',
                              f'behind the plant: skipped {i} stale state(s), answering '
                              f'k={pending[0][0]} ({self.n_skipped} skipped so far)')
                return

    def _check(self):
        """Once a second: a reference that can never come, the plant's task."""
        if not self.active:
            return
        if self.task_mismatch is not None:
            self.throttle('error', 'task', self.task_mismatch)
        else:
            self._check_task()
        if self.pending and self.refs:
            k = self.pending[0][0]
            first = min(self.refs)
            if first > k:
                self.throttle(
                    'error', 'stall',
                    f'no reference for state k={k} (t={k * self.dt_ns * 1e-9:.3f} s): the '
                    f'buffered references start at k={first}; was {TRAJECTORY} lost?')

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
