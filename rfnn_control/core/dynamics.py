"""
Two-link direct-drive arm in the vertical plane, point masses at the link ends.

MODEL.md §1, equations (1), (93); kinematics (102)-(104) in the standard
convention x = L1 cos q1 + L2 cos(q1+q2) that the paper's own q(0) satisfies.
Scalar code on purpose: these run inside the 1 kHz loop on 2-vectors, where
numpy's per-call overhead dominates.
"""
from __future__ import annotations

from dataclasses import dataclass
import math


@dataclass
class ArmParameters:
    """Table 1: link masses (kg), lengths (m), gravity (m/s^2)."""

    m1: float = 3.5
    m2: float = 0.75
    L1: float = 1.0
    L2: float = 0.8
    g: float = 9.806


def mass_matrix(p: ArmParameters, q2: float):
    """M(q) of (93) as (M11, M12, M22); M21 = M12."""
    c2 = math.cos(q2)
    m2l1l2 = p.m2 * p.L1 * p.L2
    m22 = p.m2 * p.L2 * p.L2
    return ((p.m1 + p.m2) * p.L1 * p.L1 + m22 + 2.0 * m2l1l2 * c2, m22 + m2l1l2 * c2, m22)


def coriolis(p: ArmParameters, q2: float, qd1: float, qd2: float):
    """C(q, q̇) q̇ of (93)."""
    h = p.m2 * p.L1 * p.L2 * math.sin(q2)
    return (-h * (qd2 * qd2 + 2.0 * qd1 * qd2), h * qd1 * qd1)


def gravity(p: ArmParameters, q1: float, q2: float):
    """G(q) of (93)."""
    g12 = p.m2 * p.g * p.L2 * math.cos(q1 + q2)
    return ((p.m1 + p.m2) * p.g * p.L1 * math.cos(q1) + g12, g12)


def kinetic_energy(p: ArmParameters, q, qd):
    m11, m12, m22 = mass_matrix(p, q[1])
    return 0.5 * (m11 * qd[0] ** 2 + 2.0 * m12 * qd[0] * qd[1] + m22 * qd[1] ** 2)


def potential_energy(p: ArmParameters, q):
    """Potential whose gradient is G(q): heights of the point masses times weight."""
    y1 = p.L1 * math.sin(q[0])
    y2 = y1 + p.L2 * math.sin(q[0] + q[1])
    return p.g * (p.m1 * y1 + p.m2 * y2)


def forward_kinematics(L1: float, L2: float, q1: float, q2: float):
    """End-effector (x, y) of (102), standard convention (see MODEL.md §1)."""
    return (L1 * math.cos(q1) + L2 * math.cos(q1 + q2),
            L1 * math.sin(q1) + L2 * math.sin(q1 + q2))


def jacobian(L1: float, L2: float, q1: float, q2: float):
    """dx/dq as ((J11, J12), (J21, J22))."""
    s1, c1 = math.sin(q1), math.cos(q1)
    s12, c12 = math.sin(q1 + q2), math.cos(q1 + q2)
    return ((-L1 * s1 - L2 * s12, -L2 * s12), (L1 * c1 + L2 * c12, L2 * c12))


class UnreachableError(ValueError):
    """A Cartesian point outside the arm's workspace."""


def inverse_kinematics(L1: float, L2: float, x: float, y: float):
    """Joint angles (q1, q2) of (104), elbow branch q2 > 0."""
    c = (x * x + y * y - L1 * L1 - L2 * L2) / (2.0 * L1 * L2)
    if not -1.0 <= c <= 1.0 or not math.isfinite(c):
        raise UnreachableError(
            f'point ({x!r}, {y!r}) m is out of reach of links L1={L1}, L2={L2} '
            f'(|p| must lie in [{abs(L1 - L2)}, {L1 + L2}] m)')
    q2 = math.atan2(math.sqrt(1.0 - c * c), c)
    q1 = math.atan2(y, x) - math.atan2(L2 * math.sin(q2), L1 + L2 * math.cos(q2))
    return q1, q2
