"""
Constrained arm (Section 4, 5.2; MODEL.md §7): the end effector slides along a line.

The line is y = line_height, with elasto-plastic contact friction, deadzone on the
joints, no joint friction. The free coordinate s (m), the reduced dynamics (89) and
the contact friction are docs/model.md's section 5, "Free coordinate" and "Model".
"""
from __future__ import annotations

import math

from . import friction as fr
from .control.base import check
from .control.registry import entry
from .deadzone import deadzone, precompensate
from .dynamics import (ArmParameters, coriolis, forward_kinematics, gravity, inverse_kinematics,
                       jacobian, mass_matrix)
from .estimators import DeadzoneEstimator, FrictionObserver
from .plant import check_commands, drive_limits, saturate_commands
from .rfnn import RFNN
from ..interfaces import CONSTRAINED_SIGNAL_NAMES, CONSTRAINED_TRUE_SIGNAL_NAMES

SIGNALS = CONSTRAINED_SIGNAL_NAMES


class LineConstraint:
    """Kinematics of the end effector held on y = height (elbow branch q2 > 0)."""

    def __init__(self, L1: float, L2: float, height: float):
        self.L1, self.L2, self.height = L1, L2, height

    def joints(self, s: float):
        """Return (q1, q2) with the end effector at x = s on the line, (104)."""
        return inverse_kinematics(self.L1, self.L2, s, self.height)

    def residual(self, q1: float, q2: float) -> float:
        """y(q) − height: zero on the constraint (75)."""
        return forward_kinematics(self.L1, self.L2, q1, q2)[1] - self.height

    def J1(self, q1: float, q2: float):
        """dq/ds = J⁻¹ e_x (the paper's (84)/(106) for the coordinate s)."""
        (a, b), (c, d) = jacobian(self.L1, self.L2, q1, q2)
        det = a * d - b * c
        return d / det, -c / det

    def jdot_qdot(self, q1, q2, v1, v2):
        """J̇ q̇ of the forward kinematics."""
        L1, L2 = self.L1, self.L2
        w = v1 + v2
        return (-L1 * math.cos(q1) * v1 * v1 - L2 * math.cos(q1 + q2) * w * w,
                -L1 * math.sin(q1) * v1 * v1 - L2 * math.sin(q1 + q2) * w * w)

    def joint_acceleration_bias(self, q1, q2, v1, v2):
        """Return b with q̈ = J1 s̈ + b: b = −J⁻¹ J̇ q̇ (from J q̈ + J̇ q̇ = (s̈, 0))."""
        (a, bb), (c, d) = jacobian(self.L1, self.L2, q1, q2)
        det = a * d - bb * c
        jx, jy = self.jdot_qdot(q1, q2, v1, v2)
        return -(d * jx - bb * jy) / det, -(-c * jx + a * jy) / det

    def reference(self, ref):
        """Return (s_d, ṡ_d, s̈_d) from a joint-space reference sample on the line."""
        q1, q2 = ref.q
        (a, b), _ = jacobian(self.L1, self.L2, q1, q2)
        jx, _ = self.jdot_qdot(q1, q2, *ref.qd)
        s = forward_kinematics(self.L1, self.L2, q1, q2)[0]
        return s, a * ref.qd[0] + b * ref.qd[1], a * ref.qdd[0] + b * ref.qdd[1] + jx


def contact_friction(p: dict) -> fr.JointFriction:
    """
    Return Table 4's contact friction (N, m, s) as a 1-D elasto-plastic element.

    Parameters
    ----------
    p : dict
        Validated ``plant_node`` parameters of the constrained task.

    Returns
    -------
    friction.JointFriction
        The constant-α element, normal force folded into Fs and Fc (87)-(88).

    """
    return fr.JointFriction(p['contact_sigma0'], p['contact_sigma1'], p['contact_sigma2'],
                            p['contact_Fs'], p['contact_Fc'], p['contact_vs'], p['contact_a'],
                            0.5, fr.CONSTANT_ALPHA)


class ConstrainedPlant:
    """The arm on the line: state (s, ṡ, z̄), RK4 substeps, deadzone on the joints."""

    def __init__(self, params: dict):
        p = params
        self.dt, self.substeps = p['dt'], int(p['substeps'])
        self.h = self.dt / self.substeps
        self.arm = ArmParameters(p['m1'], p['m2'], p['L1'], p['L2'], p['g'])
        self.line = LineConstraint(p['L1'], p['L2'], p['line_height'])
        self.contact = contact_friction(p)
        self._fp = self.contact.packed()
        self.d_plus, self.d_minus = list(p['deadzone_plus']), list(p['deadzone_minus'])
        self.k, self.s, self.v, self.z = 0, p['s0'], 0.0, 0.0
        self.line.joints(self.s)   # raises if the start is off the workspace
        self.applied = (0.0, 0.0)
        self.effort_limit = p['effort_limit']
        self.drive_limit = drive_limits(p.get('drive_torque_limit', (0.0, 0.0)))
        self.saturated = (False, False)

    def _rhs(self, s, v, z, tau1, tau2):
        arm, line = self.arm, self.line
        q1, q2 = line.joints(s)
        j1, j2 = line.J1(q1, q2)
        v1, v2 = j1 * v, j2 * v
        m11, m12, m22 = mass_matrix(arm, q2)
        b1, b2 = line.joint_acceleration_bias(q1, q2, v1, v2)
        c1, c2 = coriolis(arm, q2, v1, v2)
        g1, g2 = gravity(arm, q1, q2)
        zd, ff = fr.zdot_torque_packed(self._fp, z, v)
        mred = m11 * j1 * j1 + 2.0 * m12 * j1 * j2 + m22 * j2 * j2
        bias = j1 * (m11 * b1 + m12 * b2 + c1 + g1) + j2 * (m12 * b1 + m22 * b2 + c2 + g2)
        return v, (j1 * tau1 + j2 * tau2 - bias - ff) / mred, zd

    def step(self, tau_d, tau_d_prev=None, switch_substep: int = 0):
        """
        Advance (89) over one sample period; same calling convention as ArmPlant.step.

        Parameters
        ----------
        tau_d : sequence of float
            Commanded joint torques τd (Nm) before the deadzone.
        tau_d_prev : sequence of float, optional
            The previous command, in force over the first ``switch_substep``
            substeps.
        switch_substep : int, optional
            Substep from which ``tau_d`` is in force.

        Raises
        ------
        ValueError
            If a command fails ``plant.command_fault`` against ``effort_limit``
            (the rule ``ArmPlant.step`` applies).
        FloatingPointError
            If the state becomes non-finite.

        """
        check_commands(tau_d, tau_d_prev, self.effort_limit)
        tau_d, tau_d_prev, self.saturated = saturate_commands(tau_d, tau_d_prev, switch_substep,
                                                              self.drive_limit)
        h, hh = self.h, 0.5 * self.h
        dp, dm = self.d_plus, self.d_minus
        new = (deadzone(tau_d[0], dp[0], dm[0]), deadzone(tau_d[1], dp[1], dm[1]))
        old = new if tau_d_prev is None else (deadzone(tau_d_prev[0], dp[0], dm[0]),
                                              deadzone(tau_d_prev[1], dp[1], dm[1]))
        n_prev = 0 if tau_d_prev is None else min(max(int(switch_substep), 0), self.substeps)
        s, v, z = self.s, self.v, self.z
        f = self._rhs
        for j in range(self.substeps):
            t1, t2 = old if j < n_prev else new
            a = f(s, v, z, t1, t2)
            b = f(s + hh * a[0], v + hh * a[1], z + hh * a[2], t1, t2)
            c = f(s + hh * b[0], v + hh * b[1], z + hh * b[2], t1, t2)
            d = f(s + h * c[0], v + h * c[1], z + h * c[2], t1, t2)
            s += h / 6.0 * (a[0] + 2.0 * b[0] + 2.0 * c[0] + d[0])
            v += h / 6.0 * (a[1] + 2.0 * b[1] + 2.0 * c[1] + d[1])
            z += h / 6.0 * (a[2] + 2.0 * b[2] + 2.0 * c[2] + d[2])
        if not math.isfinite(s + v + z):
            raise FloatingPointError(f'constrained plant became non-finite at step {self.k}')
        w = n_prev / self.substeps
        self.applied = (w * old[0] + (1 - w) * new[0], w * old[1] + (1 - w) * new[1])
        self.k, self.s, self.v, self.z = self.k + 1, s, v, z

    true_signal_names = CONSTRAINED_TRUE_SIGNAL_NAMES

    def true_signals(self):
        """Return s, ṡ, contact bristle z̄, friction F_f and the constraint residual."""
        q1, q2 = self.line.joints(self.s)
        return self.s, self.v, self.z, self.contact_force(), self.line.residual(q1, q2)

    def friction_torque(self):
        """Return None: no joint friction; the oracle laws are for the free arm."""
        return None

    def joint_state(self):
        """Return (q1, q2, q̇1, q̇2) of the current free-coordinate state."""
        q1, q2 = self.line.joints(self.s)
        j1, j2 = self.line.J1(q1, q2)
        return q1, q2, j1 * self.v, j2 * self.v

    def contact_force(self) -> float:
        """Return the true tangential friction F_f (N)."""
        return fr.zdot_torque_packed(self._fp, self.z, self.v)[1]


class ConstrainedController:
    """
    PD or an RFNN variant (``registry``) on the free coordinate s, (91)-(100).

    The law on s, its minimum-norm joint torques τ = J1 u / |J1|² and the per-joint
    width laws d̂̇+_i = −J J1_i y2: docs/model.md section 5, "Controller".
    """

    def __init__(self, params: dict):
        p = params
        self.name = p['controller']
        self.use_rfnn, self.use_fo, self.use_do = entry(self.name).switches
        self.line, self.dt = LineConstraint(p['L1'], p['L2'], p['line_height']), p['dt']
        self.Lambda1, self.Lambda2 = p['c_Lambda1'], p['c_Lambda2']
        self.M_bar, self.k_r = p['c_M_bar'], (p['c_r'] ** 2 + 1.0) / (2.0 * p['c_r'] ** 2)
        self.input_scale, self.output_scale = p['c_input_scale'], p['c_output_scale']
        self.y2_scale = p['c_y2_scale']
        self.rfnn = RFNN(p['seed'], p['eta'], p['wf_limit'], n_in=2, n_out=1)
        self.observer = FrictionObserver([p['c_Fs_n']], [p['c_Fc_n']], [p['c_vs_n']],
                                         [p['c_sigma0_hat0']], [p['c_sigma3_hat0']],
                                         [p['c_sigma4_hat0']], [p['c_a_hat0']],
                                         p['c_eta_sigma0'], p['c_eta_sigma3'],
                                         p['c_eta_sigma4'], p['c_eta_a'], p['estimate_bounds'])
        self.deadzones = [DeadzoneEstimator(p['J_deadzone'], p['d_max'][i], p['d_hat0'][i],
                                            p['d_hat0'][i]) for i in range(2)]
        self.smoothing = p['precomp_smoothing']
        self.effort_selector = p['deadzone_selector'] == 'effort'
        self._signals = (0.0,) * len(SIGNALS)

    signal_names = SIGNALS
    needs = frozenset()

    def update(self, q, qd, ref, Tf_true=None, effort=None, learn=True):
        """
        Return the joint commands τd of (91)-(100) for a measured state; learn one step.

        Parameters
        ----------
        q, qd : sequence of float
            Measured joint angles (rad) and speeds (rad/s).
        ref : trajectories.ReferenceSample
            Joint-space reference on the line.
        Tf_true : ignored
            Kept for the interface of ``BacksteppingController.update``.
        effort : sequence of float, optional
            Measured joint torques over the last step, as in
            ``BacksteppingController.update``.
        learn : bool, optional
            False: the RFNN and the deadzone widths do not adapt this step.

        Returns
        -------
        tuple of float
            Commanded joint torques τd (Nm).

        """
        check(q, qd, ref)
        line = self.line
        j1, j2 = line.J1(q[0], q[1])
        s = forward_kinematics(line.L1, line.L2, q[0], q[1])[0]
        (a, b), _ = jacobian(line.L1, line.L2, q[0], q[1])
        sd = a * qd[0] + b * qd[1]
        s_ref, sd_ref, sdd_ref = line.reference(ref)
        y1, y1d = s_ref - s, sd_ref - sd
        y2 = sd - self.Lambda1 * y1 - sd_ref
        ff = sdd_ref if self.use_rfnn else 0.0
        u_bs = self.M_bar * (ff + self.Lambda1 * y1d - self.Lambda2 * y2 + y1)
        u_rfnn = u_f = u_r = 0.0
        if self.use_rfnn:
            sc = self.input_scale
            u_rfnn = self.output_scale * self.rfnn.forward(
                (math.tanh(y1 / sc[0]), math.tanh(y1d / sc[1])))[0]
            u_r = -self.k_r * y2
        if self.use_fo:
            u_f = self.observer.estimate((sd,))[0]
        u = u_bs + u_rfnn + u_f + u_r
        n2 = j1 * j1 + j2 * j2
        tau = (j1 * u / n2, j2 * u / n2)
        if self.use_do:
            d = self.deadzones
            tau_d = (precompensate(tau[0], d[0].d_plus_hat, d[0].d_minus_hat, self.smoothing),
                     precompensate(tau[1], d[1].d_plus_hat, d[1].d_minus_hat, self.smoothing))
        else:
            tau_d = tau
        ob, dz = self.observer, self.deadzones
        z, s0, s3, s4, a_hat, _, ff_hat = ob.state[0].tolist()
        self._signals = (s, sd, s_ref, sd_ref, y1, y2, u_bs, u_rfnn, u_f, u_r, u, *tau, *tau_d,
                         s0, s3, s4, a_hat, z, ff_hat, dz[0].d_plus_hat, dz[0].d_minus_hat,
                         dz[1].d_plus_hat, dz[1].d_minus_hat)
        if self.use_rfnn and learn:
            self.rfnn.learn((y2 / self.y2_scale,), self.dt)
        if self.use_fo:
            ob.update((y2,), self.dt)
        if self.use_do:
            for i, (d, ji) in enumerate(zip(dz, (j1, j2))):
                d.update(tau[i], y2 * ji, self.dt if learn else 0.0,
                         effort[i] if effort is not None and self.effort_selector else None)
        return tau_d

    def signals(self):
        """Return the last update's signals, in ``signal_names`` order."""
        return self._signals
