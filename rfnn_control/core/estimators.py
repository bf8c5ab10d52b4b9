"""
Friction-state observer with parameter estimators, and the deadzone-width estimator.

Sign convention (ours, derived in docs/model.md): y2 = q̇ − Λ1 y1 − q̇_d, so
y2 > 0 means the joint runs ahead of the reference and needs less torque. With
V2 = ½ y1ᵀy1 + ½ y2ᵀ M y2 + Σ θ̃²/(2η), the error dynamics M ẏ2 ∋ −T̃_f give
V̇2 ∋ −y2 T̃_f, and (27) splits T̃_f into parameter errors; cancelling each one
yields the laws below. The unmeasurable T̃_f of the printed (47)-(50) is thereby
replaced by y2 (MODEL.md §5 [choose]).

For reproducing the paper's Fig. 7e-h in simulation only, ``update`` also takes
the printed driving signal: pass ``s = −κ T̃_f`` (true friction from the plant)
instead of y2; the laws are then gradient descent on ½ T̃_f², the printed
(47)-(50). No real controller can measure T̃_f, so the ROS controller never
uses it.
"""
from __future__ import annotations

import math

from numba import njit
import numpy as np

from .friction import stribeck


# columns of FrictionObserver.state and .params
Z, S0, S3, S4, A, H, TF = range(7)
TS, TC, QS, ETA0, ETA3, ETA4, ETAA, LO0, HI0, LO3, HI3, LO4, HI4 = range(13)


class FrictionObserver:
    """
    Elasto-plastic friction observers (24)-(26) with the laws (47)-(50), one row per joint.

    ``state[i]`` = (ẑ, σ̂0, σ̂3, σ̂4, â, h(q̇), T̂_f) of joint i; ``params[i]`` = the
    nominal Stribeck curve (Ts, Tc, q̇s), the rates (η0, η3, η4, η_a) and the
    projection box of σ̂0, σ̂3, σ̂4: [lo, hi] × the initial value (physical range,
    strictly positive), which keeps a large transient from winding them up. The
    arithmetic is compiled because it runs at 1 kHz (docs/performance.md).
    """

    def __init__(self, Ts_n, Tc_n, qdot_s_n, sigma0_hat, sigma3_hat, sigma4_hat, a_hat,
                 eta0, eta3, eta4, eta_a, bounds):
        lo, hi = bounds
        n = len(Ts_n)
        self.state = np.array([[0.0, sigma0_hat[i], sigma3_hat[i], sigma4_hat[i], a_hat[i],
                                0.0, 0.0] for i in range(n)])
        self.params = np.array([[Ts_n[i], Tc_n[i], qdot_s_n[i], eta0, eta3, eta4, eta_a,
                                 lo * sigma0_hat[i], hi * sigma0_hat[i], lo * sigma3_hat[i],
                                 hi * sigma3_hat[i], lo * sigma4_hat[i], hi * sigma4_hat[i]]
                                for i in range(n)])
        self._qd = np.zeros(n)
        self._drive = np.zeros(n)

    def estimate(self, qd):
        """
        Return T̂_f = σ̂0 ẑ − â σ̂3 h(q̇) ẑ + σ̂4 q̇ of (26) per joint.

        Parameters
        ----------
        qd : sequence of float
            Measured joint speeds q̇ (rad/s); kept for the next ``update``.

        Returns
        -------
        tuple of float
            The friction estimate T̂_f per joint (Nm), from the current estimates.

        """
        self._qd[:] = qd
        _estimate(self.state, self.params, self._qd)
        return tuple(self.state[:, TF].tolist())

    def update(self, drive, dt: float):
        """
        Advance ẑ of (24) and the estimates (47)-(50) over dt, after ``estimate``.

        Parameters
        ----------
        drive : sequence of float
            Per joint, the second backstepping error y2 (17), or the
            simulation-only oracle −κ T̃_f (module docstring).
        dt : float
            Sample period (s).

        """
        self._drive[:] = drive
        _update(self.state, self.params, self._qd, self._drive, dt)

    def column(self, c):
        """Return column ``c`` of ``state`` (Z, S0, S3, S4, A, H, TF) per joint."""
        return tuple(self.state[:, c].tolist())

    @property
    def z_hat(self):
        """Return the observed bristle states ẑ per joint."""
        return self.column(Z)


@njit(cache=True)
def _estimate(st, pr, qd):
    for i in range(st.shape[0]):
        h = abs(qd[i]) / stribeck(pr[i, TS], pr[i, TC], pr[i, QS], qd[i])
        st[i, H] = h
        st[i, TF] = st[i, S0] * st[i, Z] - st[i, A] * st[i, S3] * h * st[i, Z] + st[i, S4] * qd[i]


@njit(cache=True)
def _update(st, pr, qd, y2, dt):
    for i in range(st.shape[0]):
        h, z, v, e = st[i, H], st[i, Z], qd[i], y2[i]
        s0 = st[i, S0] - dt * pr[i, ETA0] * e * z                       # (47)
        s3 = st[i, S3] + dt * pr[i, ETA3] * e * st[i, A] * h * z        # (48)
        s4 = st[i, S4] - dt * pr[i, ETA4] * e * v                       # (49)
        a = st[i, A] + dt * pr[i, ETAA] * e * st[i, S3] * h * z         # (50)
        # (24) is linear in ẑ over the step: integrate it exactly (stable at any
        # speed, unlike Euler once â σ̂0 h dt > 2)
        rho = st[i, A] * st[i, S0] * h
        if rho * dt > 1e-12:
            decay = math.exp(-rho * dt)
            st[i, Z] = z * decay + v * (1.0 - decay) / rho
        else:
            st[i, Z] = z + dt * v
        st[i, S0] = min(pr[i, HI0], max(pr[i, LO0], s0))
        st[i, S3] = min(pr[i, HI3], max(pr[i, LO3], s3))
        st[i, S4] = min(pr[i, HI4], max(pr[i, LO4], s4))
        st[i, A] = min(1.0, max(0.0, a))


class DeadzoneEstimator:
    """
    One joint's deadzone widths (46): d̂+ learns while u ≥ 0, d̂− while u < 0.

    Under-compensating d+ makes the joint lag (y2 < 0) while u > 0, so
    d̂̇+ = −J y2; under-compensating d− makes it lead (y2 > 0) while u < 0, so
    d̂̇− = +J y2. Both are projected onto [0, d_max].
    """

    def __init__(self, J, d_max, d_plus_hat=0.0, d_minus_hat=0.0):
        self.J, self.d_max = J, d_max
        self.d_plus_hat, self.d_minus_hat = d_plus_hat, d_minus_hat
        self._xi = None   # which width the command of the previous step used

    def update(self, u: float, y2: float, dt: float, applied: float | None = None):
        """
        Credit y2 to the width that shaped the command which produced it (46).

        In a sampled loop y2(t_k) is the effect of τd(t_{k-1}); pairing it with
        the selector ξ of u(t_k) instead would correlate the two through the
        feedback itself (u ≈ −K y2) and pump both widths up (docs/model.md).
        Across a transport the command in force over the last step is not
        known to be τd(t_{k-1}); ``applied``, the measured joint torque over
        that step (JointState effort), has the sign of the command in force
        whenever it is not zero (the deadzone keeps the sign), so it selects
        the width instead; zero (inside the deadzone) falls back to ξ(t_{k-1}).

        Parameters
        ----------
        u : float
            This step's control law output u (Nm); sets ξ for the next step.
        y2 : float
            Second backstepping error y2 (17).
        dt : float
            Sample period (s); 0 freezes the widths.
        applied : float, optional
            Measured joint torque over the last step (Nm), or None.

        """
        xi = self._xi
        if applied is not None and applied != 0.0:
            xi = bool(applied > 0.0)
        if xi is True:
            self.d_plus_hat = min(self.d_max, max(0.0, self.d_plus_hat - dt * self.J * y2))
        elif xi is False:
            self.d_minus_hat = min(self.d_max, max(0.0, self.d_minus_hat + dt * self.J * y2))
        self._xi = bool(u >= 0.0)     # a numpy scalar's np.True_ is not True

    def pack(self) -> tuple:
        """
        Return this estimator's numbers for the compiled loop (core/fast.py).

        Returns
        -------
        tuple
            (J, d_max, d̂+, d̂−, ξ): ξ the selector of the last command
            (True: u ≥ 0, False: u < 0, None: no command yet).

        """
        return self.J, self.d_max, self.d_plus_hat, self.d_minus_hat, self._xi
