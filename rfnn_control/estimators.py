"""Friction-state observer with parameter estimators, and the deadzone-width estimator.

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

from .friction import stribeck


class FrictionObserver:
    """One joint's elasto-plastic friction observer (24)-(26) and laws (47)-(50)."""

    def __init__(self, Ts_n, Tc_n, qdot_s_n, sigma0_hat, sigma3_hat, sigma4_hat, a_hat,
                 eta0, eta3, eta4, eta_a, bounds=(0.2, 5.0)):
        self.Ts_n, self.Tc_n, self.qdot_s_n = Ts_n, Tc_n, qdot_s_n
        self.sigma0_hat, self.sigma3_hat, self.sigma4_hat = sigma0_hat, sigma3_hat, sigma4_hat
        self.a_hat = a_hat
        # projection box: σ̂ within [lo, hi] × its initial value (physical range,
        # strictly positive); keeps a large transient from winding them up
        lo, hi = bounds
        self._box = [(lo * v, hi * v) for v in (sigma0_hat, sigma3_hat, sigma4_hat)]
        self.eta0, self.eta3, self.eta4, self.eta_a = eta0, eta3, eta4, eta_a
        self.z_hat = 0.0
        self.Tf_hat = 0.0

    def estimate(self, qd: float) -> float:
        """T̂_f = σ̂0 ẑ − â σ̂3 h(q̇) ẑ + σ̂4 q̇ (26), from the current estimates."""
        self._h = abs(qd) / stribeck(self.Ts_n, self.Tc_n, self.qdot_s_n, qd)
        self.Tf_hat = (self.sigma0_hat * self.z_hat
                       - self.a_hat * self.sigma3_hat * self._h * self.z_hat
                       + self.sigma4_hat * qd)
        return self.Tf_hat

    def update(self, qd: float, y2: float, dt: float):
        """Advance ẑ (24) and the parameter estimates over dt (after estimate()).

        ``y2`` is the driving signal: the second backstepping error, or the
        simulation-only oracle −κ T̃_f (module docstring)."""
        h, z = self._h, self.z_hat
        s0 = self.sigma0_hat - dt * self.eta0 * y2 * z                       # (47)
        s3 = self.sigma3_hat + dt * self.eta3 * y2 * self.a_hat * h * z      # (48)
        s4 = self.sigma4_hat - dt * self.eta4 * y2 * qd                      # (49)
        a = self.a_hat + dt * self.eta_a * y2 * self.sigma3_hat * h * z      # (50)
        # (24) is linear in ẑ over the step: integrate it exactly (stable at any
        # speed, unlike Euler once â σ̂0 h dt > 2)
        rho = self.a_hat * self.sigma0_hat * h
        if rho * dt > 1e-12:
            decay = math.exp(-rho * dt)
            self.z_hat = z * decay + qd * (1.0 - decay) / rho
        else:
            self.z_hat = z + dt * qd
        (l0, h0), (l3, h3), (l4, h4) = self._box
        self.sigma0_hat = min(h0, max(l0, s0))
        self.sigma3_hat = min(h3, max(l3, s3))
        self.sigma4_hat = min(h4, max(l4, s4))
        self.a_hat = min(1.0, max(0.0, a))


class DeadzoneEstimator:
    """One joint's deadzone widths (46): d̂+ learns while u ≥ 0, d̂− while u < 0.

    Under-compensating d+ makes the joint lag (y2 < 0) while u > 0, so
    d̂̇+ = −J y2; under-compensating d− makes it lead (y2 > 0) while u < 0, so
    d̂̇− = +J y2. Both are projected onto [0, d_max].
    """

    def __init__(self, J, d_plus_hat=0.0, d_minus_hat=0.0, d_max=200.0):
        self.J, self.d_max = J, d_max
        self.d_plus_hat, self.d_minus_hat = d_plus_hat, d_minus_hat
        self._xi = None   # which width the command of the previous step used

    def update(self, u: float, y2: float, dt: float):
        """Credit y2 to the width that shaped the command which produced it.

        In a sampled loop y2(t_k) is the effect of τd(t_{k-1}); pairing it with
        the selector ξ of u(t_k) instead would correlate the two through the
        feedback itself (u ≈ −K y2) and pump both widths up (docs/model.md).
        """
        xi = self._xi
        if xi is True:
            self.d_plus_hat = min(self.d_max, max(0.0, self.d_plus_hat - dt * self.J * y2))
        elif xi is False:
            self.d_minus_hat = min(self.d_max, max(0.0, self.d_minus_hat + dt * self.J * y2))
        self._xi = u >= 0.0
