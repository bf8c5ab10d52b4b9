"""The plant: arm dynamics (1) with joint friction, actuator deadzone and the
case's disturbances, advanced in 1 ms steps by fixed-step RK4 substeps.

A system in the Drake sense: input the commanded torque τd over a step, state
(q, q̇, z), outputs the state and the torque that reached the joints. The
integrator is fixed-step and scalar, so a run is reproducible to the last bit.
"""
from __future__ import annotations

import math

from . import friction as fr
from .deadzone import deadzone
from .dynamics import ArmParameters


class PlantState:
    """(q, q̇, z) per joint plus the step index k (t = k · dt)."""
    __slots__ = ("k", "q1", "q2", "v1", "v2", "z1", "z2")

    def __init__(self, k, q1, q2, v1, v2, z1, z2):
        self.k, self.q1, self.q2, self.v1, self.v2, self.z1, self.z2 = k, q1, q2, v1, v2, z1, z2

    def as_tuple(self):
        return (self.k, self.q1, self.q2, self.v1, self.v2, self.z1, self.z2)


def apply_case(params: dict, case: dict) -> dict:
    """Plant parameters with the case's ``scale`` entries applied (Case II)."""
    out = dict(params)
    for name, factor in (case.get("scale") or {}).items():
        if name not in out:
            raise ValueError(f"case scale names unknown plant parameter '{name}'")
        factors = factor if isinstance(factor, list) else [factor] * len(out[name])
        out[name] = [v * f for v, f in zip(out[name], factors)]
    out["a"] = [min(a, 1.0) for a in out["a"]]   # α is a fraction by definition
    return out


class ArmPlant:
    """Two-link arm with friction, deadzone and disturbances (MODEL.md §1-3, §6)."""

    def __init__(self, params: dict, case: dict | None = None):
        case = case or {}
        p = apply_case(params, case)
        self.params = p
        self.dt = p["dt"]
        self.substeps = int(p["substeps"])
        self.h = self.dt / self.substeps
        self.arm = ArmParameters(p["m1"], p["m2"], p["L1"], p["L2"], p["g"])
        self.friction = [fr.JointFriction(p["sigma0"][i], p["sigma1"][i], p["sigma2"][i],
                                          p["Ts"][i], p["Tc"][i], p["qdot_s"][i], p["a"][i],
                                          p["z_ba_ratio"][i], p["friction_model"])
                         for i in range(2)]
        self.d_plus, self.d_minus = list(p["deadzone_plus"]), list(p["deadzone_minus"])
        self._events = self._compile_events(case.get("events") or [])
        self._loads = [(int(l["joint"]) - 1, float(l["amplitude"]), float(l["omega"]))
                       for l in case.get("loads") or []]
        self._step_load = [0.0, 0.0]
        q0, v0 = p["q0"], p["qdot0"]
        self.state = PlantState(0, q0[0], q0[1], v0[0], v0[1], 0.0, 0.0)
        self.applied = (0.0, 0.0)     # torque after the deadzone, mean over the last step
        self._bind()

    # -- events ---------------------------------------------------------------
    def _compile_events(self, events):
        """Map step index → actions; events are step-aligned by construction."""
        table = {}
        for e in events:
            k0 = int(round(float(e["t"]) / self.dt))
            if e["type"] == "impulse":
                n = max(1, int(round(float(e.get("duration", self.dt)) / self.dt)))
                j = int(e["joint"]) - 1
                table.setdefault(k0, []).append(("load", j, float(e["torque"])))
                table.setdefault(k0 + n, []).append(("load", j, -float(e["torque"])))
            elif e["type"] == "mass_scale":
                table.setdefault(k0, []).append(("mass", e["mass"], float(e["factor"])))
            else:
                raise ValueError(f"unknown case event type {e['type']!r}")
        return table

    def _apply_events(self, k):
        for kind, a, b in self._events.get(k, ()):
            if kind == "load":
                self._step_load[a] += b
            else:
                setattr(self.arm, a, getattr(self.arm, a) * b)
                self._bind()

    # -- integration ----------------------------------------------------------
    def _bind(self):
        """Cache the constants of the right-hand side (re-run after a mass change)."""
        a = self.arm
        self._c = ((a.m1 + a.m2) * a.L1 * a.L1 + a.m2 * a.L2 * a.L2,  # M11 constant part
                   a.m2 * a.L1 * a.L2,                                  # m2 L1 L2
                   a.m2 * a.L2 * a.L2,                                  # M22
                   (a.m1 + a.m2) * a.g * a.L1,
                   a.m2 * a.g * a.L2)

    def _friction_rhs(self, f, z, v):
        """(ż, T_f) of one joint; the same arithmetic as friction.zdot_and_torque."""
        if f.model == fr.NONE:
            return 0.0, 0.0
        r = v / f.qdot_s
        g = f.Tc + (f.Ts - f.Tc) * math.exp(-r * r)
        if f.model == fr.CONSTANT_ALPHA:
            al = f.a
        elif f.model == fr.LUGRE:
            al = 1.0
        else:
            al = fr.adhesion_map(z, v, g / f.sigma0, f.z_ba)
        zd = v - al * f.sigma0 * abs(v) / g * z
        return zd, f.sigma0 * z + f.sigma1 * zd + f.sigma2 * v

    def _rhs(self, t, q1, q2, v1, v2, z1, z2, tau1, tau2):
        """ẋ for x = (q1, q2, v1, v2, z1, z2) under joint torques τ (after the deadzone)."""
        m11c, mll, m22, g1c, g2c = self._c
        c2 = math.cos(q2)
        m11 = m11c + 2.0 * mll * c2
        m12 = m22 + mll * c2
        hs = mll * math.sin(q2)
        g12 = g2c * math.cos(q1 + q2)
        fric = self._friction_rhs
        zd1, tf1 = fric(self.friction[0], z1, v1)
        zd2, tf2 = fric(self.friction[1], z2, v2)
        tl1, tl2 = self._step_load
        if self._loads:
            for j, amp, w in self._loads:
                if j == 0:
                    tl1 += amp * math.sin(w * t)
                else:
                    tl2 += amp * math.sin(w * t)
        b1 = tau1 + hs * (v2 * v2 + 2.0 * v1 * v2) - g1c * math.cos(q1) - g12 - tf1 - tl1
        b2 = tau2 - hs * v1 * v1 - g12 - tf2 - tl2
        det = m11 * m22 - m12 * m12
        return v1, v2, (m22 * b1 - m12 * b2) / det, (m11 * b2 - m12 * b1) / det, zd1, zd2

    def _substep(self, t, x, tau1, tau2):
        """One classical RK4 substep of length h."""
        h, hh, f = self.h, 0.5 * self.h, self._rhs
        q1, q2, v1, v2, z1, z2 = x
        a = f(t, q1, q2, v1, v2, z1, z2, tau1, tau2)
        b = f(t + hh, q1 + hh * a[0], q2 + hh * a[1], v1 + hh * a[2], v2 + hh * a[3],
              z1 + hh * a[4], z2 + hh * a[5], tau1, tau2)
        c = f(t + hh, q1 + hh * b[0], q2 + hh * b[1], v1 + hh * b[2], v2 + hh * b[3],
              z1 + hh * b[4], z2 + hh * b[5], tau1, tau2)
        d = f(t + h, q1 + h * c[0], q2 + h * c[1], v1 + h * c[2], v2 + h * c[3],
              z1 + h * c[4], z2 + h * c[5], tau1, tau2)
        h6 = h / 6.0
        return [xi + h6 * (ai + 2.0 * bi + 2.0 * ci + di)
                for xi, ai, bi, ci, di in zip(x, a, b, c, d)]

    def step(self, tau_d, tau_d_prev=None, switch_substep: int = 0):
        """Advance one sample period under commanded torques ``tau_d``.

        ``tau_d_prev`` applies over the first ``switch_substep`` substeps (a
        command that arrived late, realtime mode); lockstep passes neither.
        Returns the new state.
        """
        s = self.state
        self._apply_events(s.k)
        taus = []
        for j in range(self.substeps):
            cmd = tau_d_prev if (tau_d_prev is not None and j < switch_substep) else tau_d
            taus.append((deadzone(cmd[0], self.d_plus[0], self.d_minus[0]),
                         deadzone(cmd[1], self.d_plus[1], self.d_minus[1])))
        x = [s.q1, s.q2, s.v1, s.v2, s.z1, s.z2]
        t0 = s.k * self.dt
        for j, (t1, t2) in enumerate(taus):
            x = self._substep(t0 + j * self.h, x, t1, t2)
        if not all(math.isfinite(v) for v in x):
            raise FloatingPointError(f"plant state became non-finite at step {s.k}: {x}")
        self.applied = (sum(t[0] for t in taus) / self.substeps,
                        sum(t[1] for t in taus) / self.substeps)
        self.state = PlantState(s.k + 1, *x)
        return self.state

    # -- outputs --------------------------------------------------------------
    def friction_torque(self):
        """True T_f per joint at the current state (for logging and tests)."""
        s = self.state
        return (self._friction_rhs(self.friction[0], s.z1, s.v1)[1],
                self._friction_rhs(self.friction[1], s.z2, s.v2)[1])

    def load_torque(self):
        """T_L per joint at the current time (step-constant part + sinusoids)."""
        t = self.state.k * self.dt
        tl = list(self._step_load)
        for j, amp, w in self._loads:
            tl[j] += amp * math.sin(w * t)
        return tuple(tl)
