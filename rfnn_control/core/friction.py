"""
Joint friction: LuGre (3)-(5) and elasto-plastic (6)-(9), MODEL.md §2.

The bristle state z obeys ż = q̇ − α(z, q̇) σ0 h(q̇) z and the torque is
T_f = σ0 z + σ1 ż + σ2 q̇. LuGre is α ≡ 1; the constant-α variant uses the
table's a; the full elasto-plastic model uses Dupont's adhesion map (7)-(8).

The formulas are numba-compiled scalar functions: the plant's integrator calls
them 8 times per 1 ms step, and tests and figures call the same code.
"""
from __future__ import annotations

from dataclasses import dataclass
import math

from numba import njit

LUGRE = 'lugre'
ELASTO_PLASTIC = 'elasto_plastic'
CONSTANT_ALPHA = 'elasto_plastic_constant_alpha'
NONE = 'none'   # frictionless joint (tests, studies)
MODEL_CODES = {NONE: 0, LUGRE: 1, CONSTANT_ALPHA: 2, ELASTO_PLASTIC: 3}
N_PARAMS = 9    # packed layout of JointFriction.packed()


@dataclass
class JointFriction:
    """One joint's friction parameters (Table 2)."""

    sigma0: float
    sigma1: float
    sigma2: float
    Ts: float
    Tc: float
    qdot_s: float
    a: float = 1.0
    z_ba_ratio: float = 0.5
    model: str = CONSTANT_ALPHA

    @property
    def z_ba(self) -> float:
        """Breakaway displacement, below the smallest |z_ss| = Tc/σ0."""
        return self.z_ba_ratio * self.Tc / self.sigma0

    def packed(self):
        """(σ0, σ1, σ2, Ts, Tc, q̇s, a, z_ba, model code) for the compiled code."""
        return (self.sigma0, self.sigma1, self.sigma2, self.Ts, self.Tc, self.qdot_s,
                self.a, self.z_ba, float(MODEL_CODES[self.model]))


@njit(cache=True)
def stribeck(Ts, Tc, qdot_s, v):
    """
    Return the Stribeck curve g(q̇) = Tc + (Ts − Tc) exp(−(q̇/q̇s)²) of (3).

    Parameters
    ----------
    Ts, Tc : float
        Stiction and Coulomb levels (Nm, Table 2).
    qdot_s : float
        Stribeck speed q̇s (rad/s).
    v : float
        Joint speed q̇ (rad/s).

    Returns
    -------
    float
        g(q̇) in Nm.

    """
    r = v / qdot_s
    return Tc + (Ts - Tc) * math.exp(-r * r)


@njit(cache=True)
def adhesion_map(z, v, z_ss_abs, z_ba):
    """
    Return the elasto-plastic adhesion map α(z, q̇) of (7)-(8).

    Parameters
    ----------
    z : float
        Bristle deflection z (rad).
    v : float
        Joint speed q̇ (rad/s).
    z_ss_abs : float
        Steady-state deflection |z_ss(q̇)| = g(q̇)/σ0 of (9) (rad).
    z_ba : float
        Breakaway displacement, 0 < z_ba < |z_ss| (rad).

    Returns
    -------
    float
        α in [0, 1]: 0 when elastic or unloading, 1 at |z_ss|, smooth between.

    """
    if v == 0.0 or (z > 0.0) != (v > 0.0):
        return 0.0
    x = abs(z)
    if x <= z_ba:
        return 0.0
    if x >= z_ss_abs:
        return 1.0
    return 0.5 * (1.0 + math.sin(math.pi * (x - 0.5 * (z_ss_abs + z_ba)) / (z_ss_abs - z_ba)))


@njit(cache=True)
def zdot_torque_packed(p, z, v):
    """
    Return the bristle rate ż of (4)/(6) and the friction torque T_f of (5).

    Parameters
    ----------
    p : sequence of float
        Packed parameters, the layout of ``JointFriction.packed``.
    z : float
        Bristle deflection z (rad).
    v : float
        Joint speed q̇ (rad/s).

    Returns
    -------
    tuple of float
        (ż in rad/s, T_f in Nm); (0, 0) for the frictionless model.

    """
    model = p[8]
    if model == 0.0:
        return 0.0, 0.0
    sigma0 = p[0]
    g = stribeck(p[3], p[4], p[5], v)
    if model == 2.0:
        al = p[6]
    elif model == 1.0:
        al = 1.0
    else:
        al = adhesion_map(z, v, g / sigma0, p[7])
    zd = v - al * sigma0 * abs(v) / g * z
    return zd, sigma0 * z + p[1] * zd + p[2] * v


def zdot_and_torque(f: JointFriction, z: float, v: float):
    """
    Return ż of (4)/(6) and T_f of (5) for one joint's friction parameters.

    Parameters
    ----------
    f : JointFriction
        The joint's friction parameters and model.
    z : float
        Bristle deflection z (rad).
    v : float
        Joint speed q̇ (rad/s).

    Returns
    -------
    tuple of float
        (ż in rad/s, T_f in Nm).

    """
    return zdot_torque_packed(f.packed(), z, v)


def steady_state_torque(f: JointFriction, v: float) -> float:
    """
    Return the sliding friction at constant speed, sgn(q̇) g(q̇) + σ2 q̇ (ż = 0 in (9)).

    Parameters
    ----------
    f : JointFriction
        The joint's friction parameters.
    v : float
        Constant joint speed q̇ (rad/s).

    Returns
    -------
    float
        Steady-state friction torque (Nm), α = 1 at |z_ss|.

    """
    return math.copysign(stribeck(f.Ts, f.Tc, f.qdot_s, v), v) + f.sigma2 * v


def simulate_block(f: JointFriction, inertia: float, torque, duration: float,
                   dt: float = 1e-4):
    """
    Simulate a single inertia with friction under ``torque(t)``: Fig. 1's drift experiment.

    Fixed-step RK4 of x' = v, I v' = T(t) − T_f, ż of (4)/(6).

    Parameters
    ----------
    f : JointFriction
        Friction parameters and model of the block.
    inertia : float
        Inertia I (kg m^2).
    torque : callable
        Applied torque T(t) (Nm) as a function of time (s).
    duration : float
        Simulated time (s).
    dt : float, optional
        Integration step (s).

    Returns
    -------
    tuple of list
        (t, x, T_applied, T_f), sampled every 10 steps.

    """
    p = f.packed()
    x = v = z = 0.0
    ts, xs, us, fs = [], [], [], []

    def rhs(t, v, z):
        zd, tf = zdot_torque_packed(p, z, v)
        return v, (torque(t) - tf) / inertia, zd

    for k in range(int(round(duration / dt)) + 1):
        t = k * dt
        if k % 10 == 0:
            ts.append(t), xs.append(x), us.append(torque(t))
            fs.append(zdot_torque_packed(p, z, v)[1])
        k1 = rhs(t, v, z)
        k2 = rhs(t + dt / 2, v + dt / 2 * k1[1], z + dt / 2 * k1[2])
        k3 = rhs(t + dt / 2, v + dt / 2 * k2[1], z + dt / 2 * k2[2])
        k4 = rhs(t + dt, v + dt * k3[1], z + dt * k3[2])
        x += dt / 6 * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0])
        v += dt / 6 * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1])
        z += dt / 6 * (k1[2] + 2 * k2[2] + 2 * k3[2] + k4[2])
    return ts, xs, us, fs
