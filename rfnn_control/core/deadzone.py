"""Asymmetric actuator deadzone (12)-(14) and its pre-compensator (28), MODEL.md §3."""
from __future__ import annotations


def deadzone(tau_d: float, d_plus: float, d_minus: float) -> float:
    """
    Return the torque that reaches the joint through the dead band of (12)-(14).

    Parameters
    ----------
    tau_d : float
        Commanded torque τd (Nm).
    d_plus, d_minus : float
        Deadzone widths d+, d− ≥ 0 (Nm, Table 2).

    Returns
    -------
    float
        τ = τd − d+ above d+, τd + d− below −d−, 0 between (Nm).

    """
    if tau_d >= d_plus:
        return tau_d - d_plus
    if tau_d <= -d_minus:
        return tau_d + d_minus
    return 0.0


def precompensate(u: float, d_plus_hat: float, d_minus_hat: float,
                  smoothing: float = 0.0) -> float:
    """
    Return the pre-compensated command τd of (28), with d̂− taken ≥ 0.

    τd = u + d̂+ for u > 0 and u − d̂− for u < 0. The printed switch at u = 0
    jumps by d̂+ + d̂−; with ``smoothing`` > 0 the offset is blended linearly
    over |u| < smoothing, which leaves a small residual deadzone there
    instead of a jump (docs/model.md).

    Parameters
    ----------
    u : float
        Control law output u (Nm), (32).
    d_plus_hat, d_minus_hat : float
        Width estimates d̂+, d̂− ≥ 0 (Nm), (46).
    smoothing : float, optional
        Half-width of the blend around u = 0 (Nm); 0 is the printed switch.

    Returns
    -------
    float
        Commanded torque τd (Nm).

    """
    if smoothing > 0.0 and -smoothing < u < smoothing:
        w = 0.5 * (1.0 + u / smoothing)
        return u + w * d_plus_hat - (1.0 - w) * d_minus_hat
    if u > 0.0:
        return u + d_plus_hat
    if u < 0.0:
        return u - d_minus_hat
    return 0.0
