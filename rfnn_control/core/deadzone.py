"""Asymmetric actuator deadzone (12)-(14) and its pre-compensator (28), MODEL.md §3."""
from __future__ import annotations


def deadzone(tau_d: float, d_plus: float, d_minus: float) -> float:
    """Torque that reaches the joint for a commanded torque tau_d (widths d± ≥ 0)."""
    if tau_d >= d_plus:
        return tau_d - d_plus
    if tau_d <= -d_minus:
        return tau_d + d_minus
    return 0.0


def precompensate(u: float, d_plus_hat: float, d_minus_hat: float,
                  smoothing: float = 0.0) -> float:
    """
    τd = u + d̂+ for u > 0, u − d̂− for u < 0 (28, with d̂− taken ≥ 0).

    The printed switch at u = 0 jumps by d̂+ + d̂−. With ``smoothing`` > 0 the
    offset is blended linearly over |u| < smoothing, which leaves a small
    residual deadzone there instead of a jump (see docs/model.md).
    """
    if smoothing > 0.0 and -smoothing < u < smoothing:
        w = 0.5 * (1.0 + u / smoothing)
        return u + w * d_plus_hat - (1.0 - w) * d_minus_hat
    if u > 0.0:
        return u + d_plus_hat
    if u < 0.0:
        return u - d_minus_hat
    return 0.0
