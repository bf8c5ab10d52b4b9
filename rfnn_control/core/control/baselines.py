"""
Classical baselines, not in the paper: what the RFNN competes with (docs/model.md).

Same interface as backstepping.BacksteppingController (``base.Controller``:
``update`` → τd, ``signals`` in SIGNAL_NAMES order), same sign convention: y1 = q_d − q,
y2 = q̇ − Λ1 y1 − q̇_d, and the stabilising v = q̈_d + Λ1 ẏ1 − Λ2 y2 + y1 of (19),
i.e. q̈_d + K_d ẏ1 + K_p y1 with K_d = Λ1 + Λ2, K_p = Λ1Λ2 + 1.

- ``CT_LuGre``: computed torque with the nominal model M̂, Ĉ, Ĝ (masses m1_n,
  m2_n, g_n), the LuGre observer-based friction compensation of Canudas de Wit,
  Olsson, Åström and Lischinsky (IEEE TAC 40(3), 1995, Section 4) and the
  deadzone inverse (28) with nominal widths:
  ``dẑ/dt = q̇ − a σ0 |q̇|/g(q̇) ẑ − k y2``, ``F̂ = σ0 ẑ + σ1 dẑ/dt + σ2 q̇``.
- ``PID_FF``: independent-joint PID with gravity and reference-acceleration
  feedforward from the nominal model, clamped integrator (anti-windup), and
  the same deadzone inverse; gains by pole placement (s + ω)³ on the nominal
  joint inertia M̂_ii.
- ``IDEAL``: the law (19) with the plant's true M, C, G, friction torque and
  deadzone widths, in-process only (``needs``): the lower bound.
"""
from __future__ import annotations

import math

from .base import check, errors, packed, PLANT_MODEL, TRUE_FRICTION
from ..deadzone import precompensate
from ..dynamics import ArmParameters, coriolis, gravity, mass_matrix
from ..friction import stribeck
from ..rfnn import empty_pack
from ...interfaces import SIGNAL_NAMES

# _Baseline._pack's gains, by name (core/fast.py reads them so): a pair starts at its index
LAMBDA2, SIGN, DT, D_PLUS, D_MINUS, EXTRA = 2, 4, 5, 6, 8, 10
LUGRE_STRIDE = 9                 # CT_LuGre: joint i's observer constants at EXTRA + 9 i
OMEGA, OMEGA3, I_LIMIT = 10, 12, 14      # PID_FF's extra gains


def _matvec(m, v):
    """Return M v for the symmetric (M11, M12, M22)."""
    return (m[0] * v[0] + m[1] * v[1], m[1] * v[0] + m[2] * v[1])


class _Baseline:
    """Shared bookkeeping: errors y1, y2 of (15), (17), and the signal record."""

    signal_names = SIGNAL_NAMES
    needs = frozenset()
    feedback_sign = 1.0     # −1 flips the feedback: the tests prove a wrong sign fails

    def __init__(self, params: dict):
        p = params
        self.name = p['controller']
        self.dt = p['dt']
        self.Lambda1, self.Lambda2 = p['Lambda1'], p['Lambda2']
        self._signals = (0.0,) * len(SIGNAL_NAMES)

    def _errors(self, q, qd, ref):
        check(q, qd, ref)
        return errors(q, qd, ref, self.Lambda1)

    def _stabilising(self, y1, y1d, y2, qdd_d):
        """Return v = q̈_d + s (Λ1 ẏ1 − Λ2 y2 + y1), s the feedback sign (19)."""
        L1, L2, s = self.Lambda1, self.Lambda2, self.feedback_sign
        return (qdd_d[0] + s * (L1[0] * y1d[0] - L2[0] * y2[0] + y1[0]),
                qdd_d[1] + s * (L1[1] * y1d[1] - L2[1] * y2[1] + y1[1]))

    def _record(self, y1, y2, u_model, u_f, u_extra, u, tau_d, est):
        """Fill the signal table: u_model in u_bs, friction in u_f, the rest in u_r."""
        s0, s3, s4, a, z, tf, dp, dm = est
        self._signals = (*y1, *y2, *u_model, 0.0, 0.0, *u_f, *u_extra, *u, *tau_d,
                         *s0, *s3, *s4, *a, *z, *tf, *dp, *dm)

    def signals(self):
        """
        Return the internal signals of the last update, in SIGNAL_NAMES order.

        ``u_bs`` holds the model-based part (feedback and feedforward), ``u_f``
        the friction compensation, ``u_r`` the PID's integral term; the
        estimate columns hold the nominal values the command used.
        """
        return self._signals

    def _pack(self, kind, nominal=True, extra=(), state=()):
        """
        Return ``base.Packed`` for the compiled loop (core/fast.py) in the baselines' layout.

        gains: Λ1 (0, 1), Λ2 (2, 3), the feedback sign (4), dt (5), the nominal
        deadzone widths d+ (6, 7), d− (8, 9), then ``extra`` from 10 on; model:
        the nominal (m1, m2, L1, L2, g); both 0 without a ``nominal`` model
        (IDEAL); state: what the law advances.
        """
        zero = (0.0, 0.0)
        dp, dm = (self.d_plus, self.d_minus) if nominal else (zero, zero)
        m = self.model if nominal else None
        return packed(kind, (*self.Lambda1, *self.Lambda2, self.feedback_sign, self.dt, *dp,
                             *dm, *extra), empty_pack(), state=state,
                      model=(m.m1, m.m2, m.L1, m.L2, m.g) if nominal else (0.0,) * 5)


class CTLuGreController(_Baseline):
    """
    Computed torque + LuGre observer-based friction compensation + deadzone inverse.

    Parameters
    ----------
    params : dict
        A validated ``controller_node`` parameter set: ``Lambda1``, ``Lambda2``,
        the nominal model ``m1_n``, ``m2_n``, ``g_n``, ``L1``, ``L2``, the nominal
        friction ``sigma0_n``, ``sigma1_n``, ``sigma2_n``, ``a_n``, ``Ts_n``,
        ``Tc_n``, ``qdot_s_n``, the observer gain ``lugre_k`` and the nominal
        deadzone widths ``deadzone_plus_n``, ``deadzone_minus_n``.

    """

    def __init__(self, params: dict):
        super().__init__(params)
        p = params
        self.model = ArmParameters(p['m1_n'], p['m2_n'], p['L1'], p['L2'], p['g_n'])
        self.sigma0, self.sigma1, self.sigma2 = p['sigma0_n'], p['sigma1_n'], p['sigma2_n']
        self.a, self.k = p['a_n'], p['lugre_k']
        self.stribeck = list(zip(p['Ts_n'], p['Tc_n'], p['qdot_s_n']))
        self.d_plus, self.d_minus = p['deadzone_plus_n'], p['deadzone_minus_n']
        self.z_hat = [0.0, 0.0]

    def _observer(self, qd, y2):
        """Return (β_i, dẑ_i/dt, F̂_i) per joint: the observer of Canudas de Wit et al. (1995)."""
        return [lugre_observer(qd[i], self.z_hat[i], y2[i], self.a[i], self.sigma0[i],
                               self.sigma1[i], self.sigma2[i], *self.stribeck[i], self.k[i],
                               self.feedback_sign) for i in range(2)]

    def update(self, q, qd, ref, Tf_true=None, effort=None, learn=True):
        """
        Return the command τd = D̂⁻¹(M̂ v + Ĉ q̇ + Ĝ + F̂) for a measured state.

        Parameters
        ----------
        q, qd : sequence of float
            Measured joint angles (rad) and speeds (rad/s) at t_k.
        ref : trajectories.ReferenceSample
            The reference at t_k.
        Tf_true, effort, learn : optional
            Unused (the interface of BacksteppingController).

        Returns
        -------
        tuple of float
            Commanded torques τd (Nm) over [t_k, t_k+1].

        """
        y1, y1d, y2 = self._errors(q, qd, ref)
        v = self._stabilising(y1, y1d, y2, ref.qdd)
        m = mass_matrix(self.model, q[1])
        c = coriolis(self.model, q[1], qd[0], qd[1])
        g = gravity(self.model, q[0], q[1])
        mv = _matvec(m, v)
        u_model = (mv[0] + c[0] + g[0], mv[1] + c[1] + g[1])
        obs = self._observer(qd, y2)
        u_f = (obs[0][2], obs[1][2])
        u = (u_model[0] + u_f[0], u_model[1] + u_f[1])
        tau_d = (precompensate(u[0], self.d_plus[0], self.d_minus[0]),
                 precompensate(u[1], self.d_plus[1], self.d_minus[1]))
        s0, s1 = self.sigma0, self.sigma1
        self._record(y1, y2, u_model, u_f, (0.0, 0.0), u, tau_d,
                     (s0, (s0[0] * s1[0], s0[1] * s1[1]),
                      (s1[0] + self.sigma2[0], s1[1] + self.sigma2[1]), self.a,
                      tuple(self.z_hat), u_f, self.d_plus, self.d_minus))
        for i, (beta, zdot, _) in enumerate(obs):
            self.z_hat[i] = _linear_step(self.z_hat[i], beta, zdot + beta * self.z_hat[i],
                                         self.dt)
        return tau_d

    def pack(self):
        """
        Return the numbers of the compiled loop (core/fast.py), as of now.

        Gains from 10 on, per joint i at 10 + 9 i: a, σ0, σ1, σ2, Ts, Tc, q̇s, k
        and a spare 0; state: ẑ per joint.

        Returns
        -------
        base.Packed
            Copies: stepping them leaves this controller as it is.

        """
        joints = [(self.a[i], self.sigma0[i], self.sigma1[i], self.sigma2[i],
                   *self.stribeck[i], self.k[i], 0.0) for i in range(2)]
        return self._pack('ct_lugre', True, (*joints[0], *joints[1]), self.z_hat)


def lugre_observer(v, z_hat, y2, a, sigma0, sigma1, sigma2, Ts, Tc, qdot_s, k, sign):
    """
    Return one joint's observer terms (β, dẑ/dt, F̂) of Canudas de Wit et al. (1995).

    A plain function so that core/fast.py compiles the same source.

    Parameters
    ----------
    v, z_hat, y2 : float
        Joint speed q̇ (rad/s), observer state ẑ (rad), error y2 of (17) (rad/s).
    a, sigma0, sigma1, sigma2, Ts, Tc, qdot_s : float
        The nominal friction of the joint (Table 2's meanings).
    k : float
        Observer gain ``lugre_k``.
    sign : float
        The feedback sign (1; −1 only in the tests).

    Returns
    -------
    tuple of float
        (β = a σ0 |q̇|/g(q̇), dẑ/dt = q̇ − β ẑ − k y2, F̂ = σ0 ẑ + σ1 dẑ/dt + σ2 q̇).

    """
    beta = a * sigma0 * abs(v) / stribeck(Ts, Tc, qdot_s, v)
    zdot = v - beta * z_hat - sign * k * y2
    return beta, zdot, sigma0 * z_hat + sigma1 * zdot + sigma2 * v


def _linear_step(z, beta, drive, dt):
    """Advance dz/dt = drive − β z exactly over dt with the drive held (β ≥ 0)."""
    if beta * dt < 1e-12:
        return z + drive * dt
    e = math.exp(-beta * dt)
    return z * e + drive * (1.0 - e) / beta


class PIDFFController(_Baseline):
    """
    Independent-joint PID + nominal gravity and inertia feedforward, clamped integrator.

    Gains per joint from the nominal inertia J_i = M̂_ii(q_d) and the bandwidth
    ω_i (``pid_omega``): J s³ + K_d s² + K_p s + K_i = J (s + ω)³, so
    K_p = 3 J ω², K_d = 3 J ω, K_i = J ω³. The integral is clamped so that
    |K_i ∫y1| ≤ ``pid_integral_limit`` (anti-windup).

    Parameters
    ----------
    params : dict
        A validated ``controller_node`` parameter set: ``pid_omega``,
        ``pid_integral_limit``, the nominal model ``m1_n``, ``m2_n``, ``g_n``,
        ``L1``, ``L2`` and the nominal widths ``deadzone_plus_n``, ``deadzone_minus_n``.

    """

    def __init__(self, params: dict):
        super().__init__(params)
        p = params
        self.model = ArmParameters(p['m1_n'], p['m2_n'], p['L1'], p['L2'], p['g_n'])
        self.omega, self.i_limit = p['pid_omega'], p['pid_integral_limit']
        self.d_plus, self.d_minus = p['deadzone_plus_n'], p['deadzone_minus_n']
        self.integral = [0.0, 0.0]

    def update(self, q, qd, ref, Tf_true=None, effort=None, learn=True):
        """
        Return τd = D̂⁻¹(M̂(q_d) q̈_d + Ĝ(q_d) + K_p y1 + K_d ẏ1 + K_i ∫y1).

        Parameters
        ----------
        q, qd : sequence of float
            Measured joint angles (rad) and speeds (rad/s) at t_k.
        ref : trajectories.ReferenceSample
            The reference at t_k.
        Tf_true, effort, learn : optional
            Unused (the interface of BacksteppingController).

        Returns
        -------
        tuple of float
            Commanded torques τd (Nm) over [t_k, t_k+1].

        """
        y1, y1d, y2 = self._errors(q, qd, ref)
        m = mass_matrix(self.model, ref.q[1])
        g = gravity(self.model, ref.q[0], ref.q[1])
        ff = _matvec(m, ref.qdd)
        inertia = (m[0], m[2])
        s = self.feedback_sign
        u_model, u_int, u = [], [], []
        for i in range(2):
            J, w = inertia[i], self.omega[i]
            ki = J * w ** 3
            fb = s * (3.0 * J * w * w * y1[i] + 3.0 * J * w * y1d[i])
            lim = self.i_limit[i]
            u_int.append(s * min(max(ki * self.integral[i], -lim), lim))
            u_model.append(ff[i] + g[i] + fb)
            u.append(u_model[i] + u_int[i])
            bound = self.i_limit[i] / ki
            self.integral[i] = min(max(self.integral[i] + y1[i] * self.dt, -bound), bound)
        tau_d = (precompensate(u[0], self.d_plus[0], self.d_minus[0]),
                 precompensate(u[1], self.d_plus[1], self.d_minus[1]))
        zero = (0.0, 0.0)
        self._record(y1, y2, u_model, zero, u_int, u, tau_d,
                     (zero, zero, zero, zero, zero, zero, self.d_plus, self.d_minus))
        return tau_d

    def pack(self):
        """
        Return the numbers of the compiled loop (core/fast.py), as of now.

        Gains from 10 on: ω (10, 11), ω³ as Python rounds it (12, 13), the
        integral limit (14, 15); state: ∫y1 per joint.

        Returns
        -------
        base.Packed
            Copies: stepping them leaves this controller as it is.

        """
        w = self.omega
        return self._pack('pid_ff', True, (*w, w[0] ** 3, w[1] ** 3, *self.i_limit),
                          self.integral)


class IdealController(_Baseline):
    """
    The law (19) with the plant's true model, friction torque and deadzone.

    In-process only: ``needs`` makes the simulator hand it the plant
    (``bind_plant``) and pass the true T_f each step, and the controller node
    refuse it. T_L, a disturbance, stays unknown.

    Parameters
    ----------
    params : dict
        A validated ``controller_node`` parameter set (``Lambda1``, ``Lambda2``, ``dt``).

    """

    needs = frozenset((PLANT_MODEL, TRUE_FRICTION))

    def __init__(self, params: dict):
        super().__init__(params)
        self.plant = None

    def bind_plant(self, plant):
        """
        Use this plant's true model (masses after any event), friction and deadzone.

        Parameters
        ----------
        plant : plant.ArmPlant
            The plant the controller runs against.

        """
        self.plant = plant

    def update(self, q, qd, ref, Tf_true=None, effort=None, learn=True):
        """
        Return τd = D⁻¹(M v + C q̇ + G + T_f) with the plant's true quantities.

        Parameters
        ----------
        q, qd : sequence of float
            Measured joint angles (rad) and speeds (rad/s) at t_k.
        ref : trajectories.ReferenceSample
            The reference at t_k.
        Tf_true : sequence of float
            The plant's true friction torque at t_k (Nm).
        effort, learn : optional
            Unused.

        Returns
        -------
        tuple of float
            Commanded torques τd (Nm) over [t_k, t_k+1].

        Raises
        ------
        ValueError
            Without a bound plant or the true friction (outside the simulator).

        """
        if self.plant is None or Tf_true is None:
            raise ValueError(f"controller {self.name!r} needs the plant's true model and "
                             'friction (in-process simulation only)')
        y1, y1d, y2 = self._errors(q, qd, ref)
        v = self._stabilising(y1, y1d, y2, ref.qdd)
        arm = self.plant.arm
        m, c = mass_matrix(arm, q[1]), coriolis(arm, q[1], qd[0], qd[1])
        g = gravity(arm, q[0], q[1])
        mv = _matvec(m, v)
        u_model = (mv[0] + c[0] + g[0], mv[1] + c[1] + g[1])
        u_f = (Tf_true[0], Tf_true[1])
        u = (u_model[0] + u_f[0], u_model[1] + u_f[1])
        dp, dm = tuple(self.plant.d_plus), tuple(self.plant.d_minus)
        tau_d = (precompensate(u[0], dp[0], dm[0]), precompensate(u[1], dp[1], dm[1]))
        z = self.plant.state
        zero = (0.0, 0.0)
        self._record(y1, y2, u_model, u_f, zero, u, tau_d,
                     (zero, zero, zero, zero, (z.z1, z.z2), u_f, dp, dm))
        return tau_d

    def pack(self):
        """
        Return the numbers of the compiled loop (core/fast.py): the gains only.

        The loop reads the true model, friction and widths from the plant's own
        numbers (``ArmPlant.pack``), as ``update`` reads them from the plant.

        Returns
        -------
        base.Packed

        """
        return self._pack('ideal', nominal=False)
