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
    """
    Return the inertia matrix M(q) of (93).

    Parameters
    ----------
    p : ArmParameters
        Link masses, lengths and gravity (Table 1).
    q2 : float
        Elbow angle q2 (rad); M depends on q only through it.

    Returns
    -------
    tuple of float
        (M11, M12, M22) in kg m^2; M21 = M12.

    """
    c2 = math.cos(q2)
    m2l1l2 = p.m2 * p.L1 * p.L2
    m22 = p.m2 * p.L2 * p.L2
    return ((p.m1 + p.m2) * p.L1 * p.L1 + m22 + 2.0 * m2l1l2 * c2, m22 + m2l1l2 * c2, m22)


def coriolis(p: ArmParameters, q2: float, qd1: float, qd2: float):
    """
    Return the Coriolis and centrifugal torques C(q, q̇) q̇ of (93).

    Parameters
    ----------
    p : ArmParameters
        Arm parameters (Table 1).
    q2 : float
        Elbow angle q2 (rad).
    qd1, qd2 : float
        Joint speeds q̇1, q̇2 (rad/s).

    Returns
    -------
    tuple of float
        C(q, q̇) q̇ per joint (Nm).

    """
    h = p.m2 * p.L1 * p.L2 * math.sin(q2)
    return (-h * (qd2 * qd2 + 2.0 * qd1 * qd2), h * qd1 * qd1)


def gravity(p: ArmParameters, q1: float, q2: float):
    """
    Return the gravity torques G(q) of (93).

    Parameters
    ----------
    p : ArmParameters
        Arm parameters (Table 1).
    q1, q2 : float
        Joint angles (rad).

    Returns
    -------
    tuple of float
        G(q) per joint (Nm).

    """
    g12 = p.m2 * p.g * p.L2 * math.cos(q1 + q2)
    return ((p.m1 + p.m2) * p.g * p.L1 * math.cos(q1) + g12, g12)


def kinetic_energy(p: ArmParameters, q, qd):
    """
    Return the kinetic energy ½ q̇ᵀ M(q) q̇ of (93).

    Parameters
    ----------
    p : ArmParameters
        Arm parameters (Table 1).
    q, qd : sequence of float
        Joint angles q (rad) and speeds q̇ (rad/s).

    Returns
    -------
    float
        Kinetic energy (J).

    """
    m11, m12, m22 = mass_matrix(p, q[1])
    return 0.5 * (m11 * qd[0] ** 2 + 2.0 * m12 * qd[0] * qd[1] + m22 * qd[1] ** 2)


def potential_energy(p: ArmParameters, q):
    """
    Return the potential energy whose gradient is G(q) of (93).

    Parameters
    ----------
    p : ArmParameters
        Arm parameters (Table 1).
    q : sequence of float
        Joint angles (rad).

    Returns
    -------
    float
        Heights of the point masses times their weights (J).

    """
    y1 = p.L1 * math.sin(q[0])
    y2 = y1 + p.L2 * math.sin(q[0] + q[1])
    return p.g * (p.m1 * y1 + p.m2 * y2)


def forward_kinematics(L1: float, L2: float, q1: float, q2: float):
    """
    Return the end-effector position (x, y) of (102), standard convention.

    Parameters
    ----------
    L1, L2 : float
        Link lengths (m).
    q1, q2 : float
        Joint angles (rad).

    Returns
    -------
    tuple of float
        (x, y) = (L1 cos q1 + L2 cos(q1+q2), L1 sin q1 + L2 sin(q1+q2)) in m
        (MODEL.md §1 says why not the printed sin/cos order).

    """
    return (L1 * math.cos(q1) + L2 * math.cos(q1 + q2),
            L1 * math.sin(q1) + L2 * math.sin(q1 + q2))


def jacobian(L1: float, L2: float, q1: float, q2: float):
    """
    Return the Jacobian J(q) = ∂(x, y)/∂q of (102), as used in (105).

    Parameters
    ----------
    L1, L2 : float
        Link lengths (m).
    q1, q2 : float
        Joint angles (rad).

    Returns
    -------
    tuple of tuple of float
        ((J11, J12), (J21, J22)) in m/rad.

    """
    s1, c1 = math.sin(q1), math.cos(q1)
    s12, c12 = math.sin(q1 + q2), math.cos(q1 + q2)
    return ((-L1 * s1 - L2 * s12, -L2 * s12), (L1 * c1 + L2 * c12, L2 * c12))


class UnreachableError(ValueError):
    """A Cartesian point outside the arm's workspace."""


def inverse_kinematics(L1: float, L2: float, x: float, y: float):
    """
    Return the joint angles of (104) for an end-effector point, elbow branch q2 > 0.

    Parameters
    ----------
    L1, L2 : float
        Link lengths (m).
    x, y : float
        End-effector position (m).

    Returns
    -------
    tuple of float
        (q1, q2) in rad.

    Raises
    ------
    UnreachableError
        If (x, y) lies outside the annulus the arm reaches (or is not finite).

    """
    c = (x * x + y * y - L1 * L1 - L2 * L2) / (2.0 * L1 * L2)
    if not -1.0 <= c <= 1.0 or not math.isfinite(c):
        raise UnreachableError(
            f'point ({x!r}, {y!r}) m is out of reach of links L1={L1}, L2={L2} '
            f'(|p| must lie in [{abs(L1 - L2)}, {L1 + L2}] m)')
    q2 = math.atan2(math.sqrt(1.0 - c * c), c)
    q1 = math.atan2(y, x) - math.atan2(L2 * math.sin(q2), L1 + L2 * math.cos(q2))
    return q1, q2
