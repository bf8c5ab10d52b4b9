"""Friction-state observer with parameter estimators, and the deadzone-width estimator.

Sign convention (ours, derived in docs/model.md): y2 = q̇ − Λ1 y1 − q̇_d, so
y2 > 0 means the joint runs ahead of the reference and needs less torque. With
V2 = ½ y1ᵀy1 + ½ y2ᵀ M y2 + Σ θ̃²/(2η), the error dynamics M ẏ2 ∋ −T̃_f give
V̇2 ∋ −y2 T̃_f, and (27) splits T̃_f into parameter errors; cancelling each one
yields the laws below. The unmeasurable T̃_f of the printed (47)-(50) is thereby
replaced by y2 (MODEL.md §5 [choose]).
"""
from __future__ import annotations

from .friction import stribeck

SIGMA_MIN = 1e-6   # σ̂ > 0 by projection


class FrictionObserver:
    """One joint's elasto-plastic friction observer (24)-(26) and laws (47)-(50)."""

    def __init__(self, Ts_n, Tc_n, qdot_s_n, sigma0_hat, sigma3_hat, sigma4_hat, a_hat,
                 eta0, eta3, eta4, eta_a):
        self.Ts_n, self.Tc_n, self.qdot_s_n = Ts_n, Tc_n, qdot_s_n
        self.sigma0_hat, self.sigma3_hat, self.sigma4_hat = sigma0_hat, sigma3_hat, sigma4_hat
        self.a_hat = a_hat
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
        """Advance ẑ (24) and the parameter estimates over dt (after estimate())."""
        h, z = self._h, self.z_hat
        s0 = self.sigma0_hat - dt * self.eta0 * y2 * z                       # (47)
        s3 = self.sigma3_hat + dt * self.eta3 * y2 * self.a_hat * h * z      # (48)
        s4 = self.sigma4_hat - dt * self.eta4 * y2 * qd                      # (49)
        a = self.a_hat + dt * self.eta_a * y2 * self.sigma3_hat * h * z      # (50)
        self.z_hat = z + dt * (qd - self.a_hat * self.sigma0_hat * h * z)    # (24)
        self.sigma0_hat = max(SIGMA_MIN, s0)
        self.sigma3_hat = max(SIGMA_MIN, s3)
        self.sigma4_hat = max(SIGMA_MIN, s4)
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
