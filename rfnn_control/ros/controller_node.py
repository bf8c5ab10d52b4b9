"""controller_node: PD or backstepping + RFNN (parameter ``controller``) on
/joint_states and /reference/joint_trajectory; publishes one command on
/effort_controller/commands and one /rfnn_controller/signals per state.

The command for state k is computed only once both the state k and the
reference point for t_k are here, so transport timing never changes a run.
"""
from __future__ import annotations

import math
import sys

from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from trajectory_msgs.msg import JointTrajectory

from . import common as C
from .parameters import declare_parameters
from ..core.command_path import LearningGate
from ..core.simulation import make_task_controller
from ..core.trajectories import ReferenceSample

NO_XY = (math.nan, math.nan)   # the controller does not use the Cartesian point


class ControllerNode(Node):
    def __init__(self, opts=None, **node_kwargs):
        super().__init__('controller_node', **node_kwargs)
        self.throttle = C.Throttle(self.get_logger())
        cfg = declare_parameters(self, 'controller_node')
        self.cfg = cfg
        self.ctrl = make_task_controller(cfg)   # free arm or constrained arm (task)
        if self.ctrl.needs_true_friction:
            raise C.StartupError("friction_adaptation 'oracle' needs the plant's true friction, "
                                 "which only the in-process simulator has; use 'y2'")
        # compile (numba) and load the core now, not at the first state
        make_task_controller(cfg).update((-0.14, 2.35), (0.0, 0.0),
                                    ReferenceSample((-0.14, 2.35), (0.0, 0.0), (0.0, 0.0), NO_XY))
        self.dt_ns = C.step_ns(cfg['dt'])
        self.pub_cmd = self.create_publisher(Float64MultiArray, C.COMMANDS, C.STATE_QOS)
        self.pub_sig = self.create_publisher(JointState, C.SIGNALS, C.STATE_QOS)
        self.sub_js = self.create_subscription(JointState, C.JOINT_STATES, self._on_state,
                                               C.STATE_QOS)
        self.sub_ref = self.create_subscription(JointTrajectory, C.TRAJECTORY, self._on_reference,
                                                C.reference_qos(10))
        self._cmd = Float64MultiArray()
        self._cmd.data = C.darray(2)
        self._sig = JointState()
        self._sig.name = list(self.ctrl.signal_names)
        self._sig.position = C.darray(len(self.ctrl.signal_names))
        # published as patched CDR bytes (common.CdrTemplate)
        self._cmd_cdr = C.CdrTemplate(self._cmd, ('data',), None)
        self._sig_cdr = C.CdrTemplate(self._sig, ('position',))
        self.gate = LearningGate(cfg['learning_max_gap'], cfg['learning_pause'])
        self.refs = {}        # k -> ReferenceSample
        self.pending = []     # states waiting for their reference: (k, q, qd, stamp)
        self.last_k = -1      # last state a command was computed for
        self.n_commands = 0
        self.n_bad_states = 0
        self.n_bad_refs = 0
        self.n_skipped = 0
        self.n_duplicates = 0
        self.loop = C.LeanLoop(self)
        self.loop.add_subscription(self.sub_js)
        self.loop.add_subscription(self.sub_ref)
        # spinning: buffer every message that is ready, then answer once (a
        # direct call answers at once). A controller woken from a stall (host
        # load, SIGSTOP) finds hundreds of queued states; answering each in
        # turn would send the plant a burst of commands for states up to the
        # stall's length old, which the free-running loop cannot survive. It
        # answers the newest only.
        self.loop.on_taken = self._process
        self.loop.every(1.0, self._check_stall)
        self.get_logger().info(f"controller {cfg['controller']}, seed {cfg['seed']}")

    # -- input checks -------------------------------------------------------------
    def _bad_state(self, why):
        self.n_bad_states += 1
        self.throttle('error', 'state', f'{C.JOINT_STATES}: ignored a state: {why}')

    def _on_state(self, msg):
        names = msg.name
        pos, vel = msg.position, msg.velocity
        if len(pos) != 2 or len(vel) != 2:
            return self._bad_state(f'{len(pos)} positions and {len(vel)} velocities (expected 2)')
        if len(names) != 2 or names[0] != 'joint1' or names[1] != 'joint2':
            if sorted(names) != ['joint1', 'joint2']:
                return self._bad_state(f'joint names {list(names)} (expected {list(C.JOINT_NAMES)})')
            i1, i2 = names.index('joint1'), names.index('joint2')
        else:
            i1, i2 = 0, 1
        q, qd = (pos[i1], pos[i2]), (vel[i1], vel[i2])
        if not (C.finite(q) and C.finite(qd)):
            return self._bad_state(f'non-finite values q={list(q)}, qdot={list(qd)}')
        eff = msg.effort
        # the measured joint torques, if the state carries them (optional in
        # JointState; used by deadzone_selector "effort" only)
        effort = (eff[i1], eff[i2]) if len(eff) == 2 and C.finite((eff[0], eff[1])) else None
        k = C.step_of(msg.header.stamp, self.dt_ns)
        last = self.pending[-1][0] if self.pending else self.last_k
        if k == last:
            # the same state again: a lockstep plant republishes the state it
            # waits for when a node joins (a restarted controller or trajectory node)
            self.n_duplicates += 1
            self.throttle('info', 'dup', f'{C.JOINT_STATES}: state k={k} received again '
                          f'(republished by a waiting plant?): ignored')
            return
        if k < last:
            return self._bad_state(f'stamp t={k * self.dt_ns * 1e-9:.3f} s (k={k}) is not after '
                                   f'the last state k={last} (restarted plant? restart the controller)')
        self.pending.append((k, q, qd, msg.header.stamp, effort))
        if not self.loop.taking:
            self._process()

    def _on_reference(self, msg):
        names = list(msg.joint_names)
        if names == ['joint1', 'joint2']:
            order = (0, 1)
        elif sorted(names) == ['joint1', 'joint2']:
            order = (names.index('joint1'), names.index('joint2'))
        else:
            self.n_bad_refs += 1
            self.throttle('error', 'ref', f'{C.TRAJECTORY}: ignored a trajectory for joints '
                          f'{names} (expected {list(C.JOINT_NAMES)})')
            return
        k0 = C.step_of(msg.header.stamp, self.dt_ns)
        samples = {}
        a, b = order
        for i, p in enumerate(msg.points):
            q, qd, qdd = p.positions, p.velocities, p.accelerations
            tfs = p.time_from_start.sec * 1_000_000_000 + p.time_from_start.nanosec
            if len(q) != 2 or len(qd) != 2 or len(qdd) != 2 or tfs != i * self.dt_ns:
                why = (f'point {i}: {len(q)}/{len(qd)}/{len(qdd)} positions/velocities/'
                       f'accelerations (expected 2 each), time_from_start {tfs} ns '
                       f'(expected {i * self.dt_ns})')
                break
            s = ReferenceSample((q[a], q[b]), (qd[a], qd[b]), (qdd[a], qdd[b]), NO_XY)
            if not (C.finite(s.q) and C.finite(s.qd) and C.finite(s.qdd)):
                why = f'point {i} is not finite'
                break
            samples[k0 + i] = s
        else:
            self.refs.update(samples)
            if not self.loop.taking:
                self._process()
            return
        self.n_bad_refs += 1
        self.throttle('error', 'ref', f'{C.TRAJECTORY}: ignored a trajectory stamped k={k0}: {why}')

    # -- the step -------------------------------------------------------------------
    def _process(self):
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
                self.throttle('error', 'update', f'{C.JOINT_STATES}: ignored state k={k}, no command '
                                                 f'sent: {exc}')
                continue
            self.pub_cmd.publish(self._cmd_cdr.set(0, 0, tau))
            self.pub_sig.publish(self._sig_cdr.set(stamp.sec, stamp.nanosec, self.ctrl.signals()))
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

    def _check_stall(self):
        if self.pending and self.refs:
            k = self.pending[0][0]
            first = min(self.refs)
            if first > k:
                self.throttle(
                    'error', 'stall',
                    f'no reference for state k={k} (t={k * self.dt_ns * 1e-9:.3f} s): the '
                    f'buffered references start at k={first}; was {C.TRAJECTORY} lost?')

    def close(self):
        self.pub_cmd.wait_for_all_acked(C.ACK_TIMEOUT)
        self.pub_sig.wait_for_all_acked(C.ACK_TIMEOUT)


def main(argv=None):
    sys.exit(C.run_node(ControllerNode, 'controller_node', argv))


if __name__ == '__main__':
    main()
