"""
Joint-space references from Cartesian paths, with analytic derivatives.

Circle (103)-(104): x_d = x_c + R cos ωt, y_d = y_c + R sin ωt. Line: the
end-effector goes back and forth between two points, p(t) = p0 + (p1 − p0) s(t)
with s(t) = (1 − cos(2πt/T + φ))/2; with φ = 0 it starts at p0 at rest. Both map to joints
through the inverse kinematics (104); q̇_d = J⁻¹ ṗ and q̈_d = J⁻¹ (p̈ − J̇ q̇_d).
"""
from __future__ import annotations

import math
from typing import NamedTuple

from .dynamics import inverse_kinematics, jacobian, UnreachableError

CIRCLE, LINE = 0.0, 1.0      # the kinds of pack()


class ReferenceSample(NamedTuple):
    """q_d, q̇_d, q̈_d per joint and the Cartesian point (x, y)."""

    q: tuple
    qd: tuple
    qdd: tuple
    xy: tuple


def _joint_space(L1, L2, p, pd, pdd) -> ReferenceSample:
    q1, q2 = inverse_kinematics(L1, L2, p[0], p[1])
    (j11, j12), (j21, j22) = jacobian(L1, L2, q1, q2)
    det = j11 * j22 - j12 * j21
    if abs(det) < 1e-9:
        raise UnreachableError(f'point {p} m is at a kinematic singularity (det J = {det:g})')
    v1 = (j22 * pd[0] - j12 * pd[1]) / det
    v2 = (-j21 * pd[0] + j11 * pd[1]) / det
    # J̇ q̇ from the second derivative of the forward kinematics
    c1, s1 = math.cos(q1), math.sin(q1)
    c12, s12 = math.cos(q1 + q2), math.sin(q1 + q2)
    w12 = v1 + v2
    jdot_qd_x = -L1 * c1 * v1 * v1 - L2 * c12 * w12 * w12
    jdot_qd_y = -L1 * s1 * v1 * v1 - L2 * s12 * w12 * w12
    bx, by = pdd[0] - jdot_qd_x, pdd[1] - jdot_qd_y
    a1 = (j22 * bx - j12 * by) / det
    a2 = (-j21 * bx + j11 * by) / det
    return ReferenceSample((q1, q2), (v1, v2), (a1, a2), (p[0], p[1]))


class CircleReference:
    """The paper's circle (103): centre (x_c, y_c), radius R, angular rate ω."""

    def __init__(self, L1, L2, center=(0.5, 0.5), radius=0.01, omega=1.45):
        self.L1, self.L2 = L1, L2
        self.center, self.radius, self.omega = tuple(center), radius, omega
        for p in ((center[0] + radius, center[1]), (center[0] - radius, center[1]),
                  (center[0], center[1] + radius), (center[0], center[1] - radius)):
            inverse_kinematics(L1, L2, *p)   # raises with the bad point if out of reach

    def sample(self, t: float) -> ReferenceSample:
        """
        Return the reference at time t: (103) mapped to joints by (104).

        Parameters
        ----------
        t : float
            Time (s).

        Returns
        -------
        ReferenceSample
            q_d, q̇_d, q̈_d per joint and the Cartesian point.

        """
        R, w = self.radius, self.omega
        c, s = math.cos(w * t), math.sin(w * t)
        p = (self.center[0] + R * c, self.center[1] + R * s)
        pd = (-R * w * s, R * w * c)
        pdd = (-R * w * w * c, -R * w * w * s)
        return _joint_space(self.L1, self.L2, p, pd, pdd)

    def pack(self) -> tuple:
        """
        Return the circle's numbers for the compiled loop (core/fast.py).

        Returns
        -------
        tuple of float
            (0 = a circle, L1, L2, x_c, y_c, R, ω, 0, 0).

        """
        return (CIRCLE, self.L1, self.L2, *self.center, self.radius, self.omega, 0.0, 0.0)


class LineReference:
    """Back and forth along the segment p0–p1, one round trip per ``period``."""

    def __init__(self, L1, L2, start=(0.51, 0.5), end=(0.51, 0.52), period=4.0, phase=0.0):
        self.L1, self.L2 = L1, L2
        self.start, self.end, self.period, self.phase = tuple(start), tuple(end), period, phase
        for p in (start, end):
            inverse_kinematics(L1, L2, *p)

    def sample(self, t: float) -> ReferenceSample:
        """
        Return the reference at time t, mapped to joints by (104).

        Parameters
        ----------
        t : float
            Time (s).

        Returns
        -------
        ReferenceSample
            q_d, q̇_d, q̈_d per joint and the Cartesian point.

        """
        w = 2.0 * math.pi / self.period
        a = w * t + self.phase
        s, sd, sdd = 0.5 * (1.0 - math.cos(a)), 0.5 * w * math.sin(a), 0.5 * w * w * math.cos(a)
        dx, dy = self.end[0] - self.start[0], self.end[1] - self.start[1]
        p = (self.start[0] + dx * s, self.start[1] + dy * s)
        return _joint_space(self.L1, self.L2, p, (dx * sd, dy * sd), (dx * sdd, dy * sdd))

    def pack(self) -> tuple:
        """
        Return the line's numbers for the compiled loop (core/fast.py).

        Returns
        -------
        tuple of float
            (1 = a line, L1, L2, p0 (x, y), p1 (x, y), T, φ).

        """
        return (LINE, self.L1, self.L2, *self.start, *self.end, self.period, self.phase)


def make_reference(params: dict):
    """
    Build the reference a ``trajectory_node`` parameter set describes.

    Parameters
    ----------
    params : dict
        Validated ``trajectory_node`` parameters (config/paper.yaml): the
        ``reference`` kind, the link lengths and the path's parameters.

    Returns
    -------
    CircleReference or LineReference
        An object whose ``sample(t)`` returns a ``ReferenceSample``.

    """
    if params['reference'] == 'circle':
        return CircleReference(params['L1'], params['L2'], params['circle_center'],
                               params['circle_radius'], params['circle_omega'])
    return LineReference(params['L1'], params['L2'], params['line_start'],
                         params['line_end'], params['line_period'], params['line_phase'])
