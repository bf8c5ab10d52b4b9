"""
The plant: arm dynamics (1) with friction, deadzone and the case's disturbances.

Advanced in 1 ms steps by fixed-step RK4 substeps. A system in the Drake
sense: input the commanded torque τd over a step, state (q, q̇, z), outputs
the state and the torque that reached the joints. The integrator is
fixed-step and scalar, so a run is reproducible to the last bit.
"""
from __future__ import annotations

import math

from numba import njit
import numpy as np

from . import friction as fr
from .conditions import ActuatorLag, CommandDelay, JointSensor
from .deadzone import deadzone
from .dynamics import ArmParameters
from ..interfaces import TRUE_SIGNAL_NAMES

# pack_conditions' cf, by name (core/fast.py reads it so)
CF_STEP, CF_NOISY, CF_ALPHA, CF_DT, CF_ESTIMATE, CF_MEASURED = 0, 1, 2, 3, 4, 5
CF_LAG_T, CF_LAG_E, CF_LAG_W = 6, 7, 8


class PlantState:
    """(q, q̇, z) per joint plus the step index k (t = k · dt)."""

    __slots__ = ('k', 'q1', 'q2', 'v1', 'v2', 'z1', 'z2')

    def __init__(self, k, q1, q2, v1, v2, z1, z2):
        self.k, self.q1, self.q2, self.v1, self.v2, self.z1, self.z2 = k, q1, q2, v1, v2, z1, z2

    def as_tuple(self):
        """Return (k, q1, q2, q̇1, q̇2, z1, z2)."""
        return (self.k, self.q1, self.q2, self.v1, self.v2, self.z1, self.z2)


def command_fault(values, n: int = 2, limit: float = math.inf):
    """
    Say why a torque command τd cannot be applied, or return None.

    Parameters
    ----------
    values : sequence
        The commanded torques τd (Nm), one per joint.
    n : int, optional
        Expected number of joints.
    limit : float, optional
        The actuator's effort limit (Nm); larger magnitudes are faults.

    Returns
    -------
    str or None
        The first fault found (not numbers, wrong length, a non-finite entry,
        a magnitude over ``limit``), or None for an applicable command.

    """
    try:
        values = [float(v) for v in values]
    except (TypeError, ValueError):
        return f'not a list of numbers: {values!r}'
    if len(values) != n:
        return f'{len(values)} values, expected {n}'
    # a non-finite entry first, wherever it is: it says the sender is broken,
    # which matters more than a magnitude over the limit beside it
    for i, v in enumerate(values):
        if not math.isfinite(v):
            return f'entry {i} is {v}'
    for i, v in enumerate(values):
        if abs(v) > limit:
            return f'entry {i} = {v:g} exceeds the effort limit {limit:g}'
    return None


def check_commands(tau_d, tau_d_prev, limit: float):
    """
    Reject a step's commands that ``command_fault`` would fault, before any state changes.

    Parameters
    ----------
    tau_d : sequence of float
        The step's commanded torques τd (Nm).
    tau_d_prev : sequence of float or None
        The previous command the step also applies, if any.
    limit : float
        The actuator's effort limit (Nm).

    Raises
    ------
    ValueError
        Naming the fault, if either command has not 2 finite entries within ``limit``.

    """
    for cmd in (tau_d,) if tau_d_prev is None else (tau_d, tau_d_prev):
        # fast path first (NaN fails the comparisons); the full check names the fault
        if len(cmd) != 2 or not (-limit <= cmd[0] <= limit and -limit <= cmd[1] <= limit):
            raise ValueError(
                f'plant: torque command rejected ({command_fault(cmd, 2, limit)})')


def drive_limits(values) -> tuple:
    """
    Return the drive torque limits per joint, ``inf`` where a value is 0 (none).

    Parameters
    ----------
    values : sequence of float
        ``drive_torque_limit`` (Nm, 0 = no limit).

    Returns
    -------
    tuple of float
        The limit of each joint (Nm).

    """
    return tuple(float(v) if v > 0.0 else math.inf for v in values)


def saturate(tau, limits):
    """
    Clip a command to the drive's torque limits: what a current-limited amplifier delivers.

    Parameters
    ----------
    tau : sequence of float
        The command in force (Nm), one per joint.
    limits : sequence of float
        |τ| the drive delivers at most per joint (Nm; inf = none).

    Returns
    -------
    tuple
        (the clipped command, per joint True where it was clipped).

    """
    out = tuple(max(-lim, min(lim, t)) for t, lim in zip(tau, limits))
    return out, tuple(o != t for o, t in zip(out, tau))


def saturate_commands(tau_d, tau_d_prev, switch_substep: int, limits):
    """
    Clip the commands of one step (``ArmPlant.step``'s arguments) to the drive's limits.

    Parameters
    ----------
    tau_d, tau_d_prev : sequence of float or None
        The command, and the previous one (None in lockstep) in force over the
        first ``switch_substep`` substeps (Nm).
    switch_substep : int
        Substep from which ``tau_d`` is in force.
    limits : sequence of float
        The drive limit per joint (Nm; inf = none).

    Returns
    -------
    tuple
        (τd clipped, the previous one clipped or None, per joint True where
        a command in force over the step was clipped).

    """
    tau_d, sat = saturate(tau_d, limits)
    if tau_d_prev is not None:
        tau_d_prev, old = saturate(tau_d_prev, limits)
        if switch_substep > 0:
            sat = (sat[0] or old[0], sat[1] or old[1])
    return tau_d, tau_d_prev, sat


def apply_case(params: dict, case: dict) -> dict:
    """
    Return plant parameters with the case's ``scale`` entries applied (Case II).

    Parameters
    ----------
    params : dict
        Validated ``plant_node`` parameters.
    case : dict
        One entry of config/cases.yaml (``scale``, ``events``, ``loads``).

    Returns
    -------
    dict
        A copy of ``params`` with scaled entries, α clipped to at most 1.

    Raises
    ------
    ValueError
        If ``scale`` names a parameter the plant does not have.

    """
    out = dict(params)
    for name, factor in (case.get('scale') or {}).items():
        if name not in out:
            raise ValueError(f"case scale names unknown plant parameter '{name}'")
        # per joint as a list, a tuple or an array; one number scales every joint
        factors = list(factor) if np.ndim(factor) else [factor] * len(out[name])
        out[name] = [v * f for v, f in zip(out[name], factors)]
    out['a'] = [min(a, 1.0) for a in out['a']]   # α is a fraction by definition
    return out


class ArmPlant:
    """Two-link arm with friction, deadzone and disturbances (MODEL.md §1-3, §6)."""

    def __init__(self, params: dict, case: dict | None = None):
        case = case or {}
        p = apply_case(params, case)
        self.params = p
        self.dt = p['dt']
        self.substeps = int(p['substeps'])
        self.h = self.dt / self.substeps
        self._x = np.zeros(6)
        self.arm = ArmParameters(p['m1'], p['m2'], p['L1'], p['L2'], p['g'])
        self.friction = [fr.JointFriction(p['sigma0'][i], p['sigma1'][i], p['sigma2'][i],
                                          p['Ts'][i], p['Tc'][i], p['qdot_s'][i], p['a'][i],
                                          p['z_ba_ratio'][i], p['friction_model'])
                         for i in range(2)]
        self.d_plus, self.d_minus = list(p['deadzone_plus']), list(p['deadzone_minus'])
        self._events = self._compile_events(case.get('events') or [])
        self._loads = [(int(ld['joint']) - 1, float(ld['amplitude']), float(ld['omega']))
                       for ld in case.get('loads') or []]
        self._step_load = [0.0, 0.0]
        q0, v0 = p['q0'], p['qdot0']
        self.state = PlantState(0, q0[0], q0[1], v0[0], v0[1], 0.0, 0.0)
        self.applied = (0.0, 0.0)     # torque after the deadzone, mean over the last step
        self.effort_limit = p['effort_limit']
        self.drive_limit = drive_limits(p.get('drive_torque_limit', (0.0, 0.0)))
        self.saturated = (False, False)   # the drive clipped the last step's command, per joint
        self.saturated_steps = [0, 0, 0]  # steps clipped: on some joint, on joint 1, on joint 2
        self._events_applied_through = -1
        self._bind()
        self._init_conditions(p)

    def _init_conditions(self, p):
        """Sensor, command delay and actuator lag (core/conditions.py), off by default."""
        safe = tuple(p.get('safe_command', (0.0, 0.0)))
        self.sensor = JointSensor(p.get('encoder_counts_per_rev', 0),
                                  p.get('velocity_estimate', 'true'),
                                  p.get('velocity_filter_hz', 1.0),
                                  p.get('position_noise_std', 0.0), p.get('noise_seed', 1),
                                  self.dt, p['qdot0'])
        self.delay = CommandDelay(p.get('command_delay_steps', 0), (safe, None, 0))
        self.lag = ActuatorLag(p.get('actuator_lag_s', 0.0), safe)
        self._clipping = self.drive_limit != (math.inf, math.inf)
        # else step() skips all three
        self._conditioned = bool(self.delay.steps or self.lag.T or self._clipping)
        # None: the controller sees the true state (the paper's runs, bit for bit)
        self._measured = None
        self._measured = None if self.sensor.ideal else self.sensor.measure(
            *self.joint_state())

    # -- events ---------------------------------------------------------------
    def _compile_events(self, events):
        """Map step index → actions; events are step-aligned by construction."""
        table = {}
        for e in events:
            k0 = int(round(float(e['t']) / self.dt))
            if e['type'] == 'impulse':
                n = max(1, int(round(float(e.get('duration', self.dt)) / self.dt)))
                j = int(e['joint']) - 1
                table.setdefault(k0, []).append(('load', j, float(e['torque'])))
                table.setdefault(k0 + n, []).append(('load', j, -float(e['torque'])))
            elif e['type'] == 'mass_scale':
                table.setdefault(k0, []).append(('mass', e['mass'], float(e['factor'])))
            else:
                raise ValueError(f"unknown case event type {e['type']!r}")
        return table

    def _apply_events(self, k):
        for kind, a, b in self._events.get(k, ()):
            if kind == 'load':
                self._step_load[a] += b
            else:
                setattr(self.arm, a, getattr(self.arm, a) * b)
                self._bind()

    # -- integration ----------------------------------------------------------
    def _bind(self):
        """Pack the constants of the right-hand side (re-run after a mass change)."""
        a = self.arm
        self._c = np.array([(a.m1 + a.m2) * a.L1 * a.L1 + a.m2 * a.L2 * a.L2,  # M11 constant part
                            a.m2 * a.L1 * a.L2,                                  # m2 L1 L2
                            a.m2 * a.L2 * a.L2,                                  # M22
                            (a.m1 + a.m2) * a.g * a.L1,
                            a.m2 * a.g * a.L2])
        self._fp = np.array([f.packed() for f in self.friction])
        self._loads_arr = np.array(self._loads, dtype=float).reshape(-1, 3)

    def step(self, tau_d, tau_d_prev=None, switch_substep: int = 0):
        """
        Advance (1) over one sample period [t_k, t_k+1] under commanded torques.

        Parameters
        ----------
        tau_d : sequence of float
            Commanded torques τd (Nm) before the deadzone (12)-(14).
        tau_d_prev : sequence of float, optional
            The previous command, in force over the first ``switch_substep``
            substeps (a command that arrived late, free-running mode);
            lockstep passes neither.
        switch_substep : int, optional
            Substep from which ``tau_d`` is in force.

        Returns
        -------
        PlantState
            The state at t_k+1.

        Raises
        ------
        ValueError
            If a command fails ``command_fault`` against ``effort_limit``.
        FloatingPointError
            If the state becomes non-finite.

        """
        lim = self.effort_limit
        # the fast path of check_commands inline (this runs every 1 ms step)
        if tau_d_prev is not None or len(tau_d) != 2 or not (
                -lim <= tau_d[0] <= lim and -lim <= tau_d[1] <= lim):
            check_commands(tau_d, tau_d_prev, lim)
        if self._conditioned:
            if self.delay.steps:      # the command from state k acts from step k + d
                tau_d, tau_d_prev, switch_substep = self.delay.step(
                    (tuple(tau_d), None if tau_d_prev is None else tuple(tau_d_prev),
                     switch_substep))
            if self._clipping:        # the drive's current limit, after the transport delay
                tau_d, tau_d_prev, self.saturated = saturate_commands(
                    tau_d, tau_d_prev, switch_substep, self.drive_limit)
                if self.saturated[0] or self.saturated[1]:
                    self._count_saturated()
            if self.lag.T:
                return self._step_lagged(tau_d, tau_d_prev, switch_substep)
        s = self.state
        if self._events_applied_through < s.k:     # once per step, even if a step is retried
            self._apply_events(s.k)
            self._events_applied_through = s.k
        dp, dm, n = self.d_plus, self.d_minus, self.substeps
        t1, t2 = deadzone(tau_d[0], dp[0], dm[0]), deadzone(tau_d[1], dp[1], dm[1])
        n_prev = min(max(int(switch_substep), 0), n) if tau_d_prev is not None else 0
        p1, p2 = ((deadzone(tau_d_prev[0], dp[0], dm[0]), deadzone(tau_d_prev[1], dp[1], dm[1]))
                  if n_prev else (t1, t2))
        x = self._x
        x[:] = (s.q1, s.q2, s.v1, s.v2, s.z1, s.z2)
        rk4_steps(x, n, n_prev, t1, t2, p1, p2, s.k * self.dt, self.h, self._c, self._fp,
                  self._loads_arr, self._step_load[0], self._step_load[1])
        w = n_prev / n
        self.applied = ((t1, t2) if not n_prev
                        else (w * p1 + (1.0 - w) * t1, w * p2 + (1.0 - w) * t2))
        self._advance(s, x)
        return self.state

    def _count_saturated(self):
        n, (s1, s2) = self.saturated_steps, self.saturated
        n[0], n[1], n[2] = n[0] + 1, n[1] + s1, n[2] + s2

    def _events_once(self, s):
        if self._events_applied_through < s.k:     # once per step, even if a step is retried
            self._apply_events(s.k)
            self._events_applied_through = s.k

    def _advance(self, s, x):
        """Take the integrated x as the state at t_k+1 and measure it."""
        q1, q2, v1, v2, z1, z2 = x.tolist()
        if not math.isfinite(q1 + q2 + v1 + v2 + z1 + z2):
            raise FloatingPointError(f'plant state became non-finite at step {s.k}: {x.tolist()}')
        self.state = PlantState(s.k + 1, q1, q2, v1, v2, z1, z2)
        if self._measured is not None:
            self._measured = self.sensor.measure(q1, q2, v1, v2)

    def _step_lagged(self, tau_d, tau_d_prev, switch_substep):
        """Step with the actuator lag: the lag's mean output over each substep, then (12)."""
        s = self.state
        self._events_once(s)
        dp, dm, n, h = self.d_plus, self.d_minus, self.substeps, self.h
        n_prev = min(max(int(switch_substep), 0), n) if tau_d_prev is not None else 0
        x = self._x
        x[:] = (s.q1, s.q2, s.v1, s.v2, s.z1, s.z2)
        a1 = a2 = 0.0
        for j in range(n):
            m = self.lag.advance(tau_d_prev if j < n_prev else tau_d, h)
            t1, t2 = deadzone(m[0], dp[0], dm[0]), deadzone(m[1], dp[1], dm[1])
            rk4_steps(x, 1, 0, t1, t2, t1, t2, s.k * self.dt + j * h, h, self._c, self._fp,
                      self._loads_arr, self._step_load[0], self._step_load[1])
            a1, a2 = a1 + t1 / n, a2 + t2 / n
        self.applied = (a1, a2)
        self._advance(s, x)
        return self.state

    # -- the compiled loop (core/fast.py) ------------------------------------------------
    def pack(self) -> tuple:
        """
        Return the plant's numbers for the compiled loop, as of now.

        Returns
        -------
        tuple
            (x = (q1, q2, q̇1, q̇2, z1, z2), arm (m1, m2, L1, L2, g), the
            right-hand side's constants, the packed friction, the sinusoidal
            loads, the events (one row each, in step order: a load step as
            (k, 0, joint, torque), a mass factor as (k, 1 for m1 / 2 for m2,
            factor, 0)), the widths (d+1, d+2, d−1, d−2), substeps, h,
            effort_limit, the step loads now, the drive limits (inf = none)).
            Copies throughout.

        """
        s, a = self.state, self.arm
        events = sorted((k, i, act) for k, acts in self._events.items()
                        for i, act in enumerate(acts) if k > self._events_applied_through)
        ev = np.zeros((len(events), 4))
        for r, (k, _, (kind, x, y)) in enumerate(events):
            ev[r] = (k, 0, x, y) if kind == 'load' else (k, 1 if x == 'm1' else 2, y, 0.0)
        return (np.array([s.q1, s.q2, s.v1, s.v2, s.z1, s.z2]),
                np.array([a.m1, a.m2, a.L1, a.L2, a.g]), self._c.copy(), self._fp.copy(),
                self._loads_arr.copy(), ev,
                np.array([self.d_plus[0], self.d_plus[1], self.d_minus[0], self.d_minus[1]]),
                self.substeps, self.h, self.effort_limit, np.array(self._step_load, dtype=float),
                np.array(self.drive_limit, dtype=float))

    def pack_conditions(self, n: int) -> tuple:
        """
        Return the real-arm conditions (core/conditions.py) for the compiled loop.

        Parameters
        ----------
        n : int
            The steps the loop runs (one measurement after each).

        Returns
        -------
        tuple
            (cf, sensor, noise, fifo, head, d, lag, meas): cf = (Δ, noise on,
            α, dt, velocity estimate 0 true / 1 difference / 2 filtered,
            measured (0: the controller sees the true state), lag T, e, w of
            ActuatorLag.advance); sensor = (has a previous sample, its angles,
            the estimate); noise: the sensor's draws for the next n
            measurements, in order; fifo, head, d: the commands the delay
            holds, where the next comes out, d; lag: its state; meas: the
            measured state now.

        """
        (step, noisy, alpha, dt, est), prev, v, draws = self.sensor.pack(n)
        T, e, w, lag = self.lag.pack(self.h)
        cf = np.array([step, float(noisy), alpha, dt, float(est),
                       0.0 if self._measured is None else 1.0, T, e, w])
        sensor = np.array([0.0 if prev is None else 1.0, *(prev or (0.0, 0.0)), *v])
        noise = np.array(draws, dtype=float).reshape(-1, 2) if draws else np.zeros((n, 2))
        # lockstep: every command acts over the whole step (the queued (τd, None, 0))
        fifo = np.array([item[0] for item in self.delay.pack()] or [(0.0, 0.0)],
                        dtype=float).reshape(-1, 2)
        return (cf, sensor, noise, fifo, np.zeros(1, dtype=np.int64), self.delay.steps,
                np.array(lag, dtype=float), np.array(self.joint_state(), dtype=float))

    # -- outputs (the interface both plants share) --------------------------------
    true_signal_names = TRUE_SIGNAL_NAMES

    @property
    def k(self) -> int:
        """Return the steps taken; the state is at t = k dt."""
        return self.state.k

    def joint_state(self):
        """Return (q1, q2, q̇1, q̇2) as measured now (the true state without conditions)."""
        if self._measured is not None:
            return self._measured
        s = self.state
        return s.q1, s.q2, s.v1, s.v2

    def true_signals(self):
        """Return what a real arm would not tell: z, T_f, T_L, true q, q̇ (true_signal_names)."""
        s = self.state
        return (s.z1, s.z2, *self.friction_torque(), *self.load_torque(),
                s.q1, s.q2, s.v1, s.v2)

    def friction_torque(self):
        """Return the true T_f (5) per joint at the current state (logging, tests, oracle)."""
        s = self.state
        return _friction_torques(self._fp, s.z1, s.v1, s.z2, s.v2)

    def load_torque(self):
        """Return T_L of (1) per joint now (step-constant part + sinusoids)."""
        if not self._loads:
            return tuple(self._step_load)
        t = self.state.k * self.dt
        tl = list(self._step_load)
        for j, amp, w in self._loads:
            tl[j] += amp * math.sin(w * t)
        return tuple(tl)


@njit(cache=True)
def _friction_torques(fp, z1, v1, z2, v2):
    return fr.zdot_torque_packed(fp[0], z1, v1)[1], fr.zdot_torque_packed(fp[1], z2, v2)[1]


@njit(cache=True)
def _rhs(t, q1, q2, v1, v2, z1, z2, tau1, tau2, c, fp, loads, tl1, tl2, out):
    """ẋ for x = (q1, q2, v1, v2, z1, z2) under joint torques τ (after the deadzone), (1)."""
    c2 = math.cos(q2)
    m11 = c[0] + 2.0 * c[1] * c2
    m12 = c[2] + c[1] * c2
    m22 = c[2]
    hs = c[1] * math.sin(q2)
    g12 = c[4] * math.cos(q1 + q2)
    zd1, tf1 = fr.zdot_torque_packed(fp[0], z1, v1)
    zd2, tf2 = fr.zdot_torque_packed(fp[1], z2, v2)
    for r in range(loads.shape[0]):
        w = loads[r, 1] * math.sin(loads[r, 2] * t)
        if loads[r, 0] == 0.0:
            tl1 += w
        else:
            tl2 += w
    b1 = tau1 + hs * (v2 * v2 + 2.0 * v1 * v2) - c[3] * math.cos(q1) - g12 - tf1 - tl1
    b2 = tau2 - hs * v1 * v1 - g12 - tf2 - tl2
    det = m11 * m22 - m12 * m12
    out[0] = v1
    out[1] = v2
    out[2] = (m22 * b1 - m12 * b2) / det
    out[3] = (m11 * b2 - m12 * b1) / det
    out[4] = zd1
    out[5] = zd2


@njit(cache=True)
def rk4_steps(x, n_sub, n_old, new1, new2, old1, old2, t0, h, c, fp, loads, tl1, tl2):
    """
    Integrate (1) by classical RK4 over ``n_sub`` substeps of length h, x in place.

    Parameters
    ----------
    x : numpy.ndarray
        State (q1, q2, q̇1, q̇2, z1, z2), overwritten with the result.
    n_sub, n_old : int
        Substeps in all, and how many of the first ones use the old torques.
    new1, new2, old1, old2 : float
        Joint torques after the deadzone (Nm): new, and old for the first n_old.
    t0, h : float
        Start time and substep length (s).
    c, fp, loads : numpy.ndarray
        Packed arm constants, friction parameters, sinusoidal loads.
    tl1, tl2 : float
        Step-constant load torques T_L (Nm).

    Returns
    -------
    None
        The result is in ``x``.

    """
    k1 = np.empty(6)
    k2 = np.empty(6)
    k3 = np.empty(6)
    k4 = np.empty(6)
    y = np.empty(6)
    hh = 0.5 * h
    for j in range(n_sub):
        t = t0 + j * h
        a1 = old1 if j < n_old else new1
        a2 = old2 if j < n_old else new2
        _rhs(t, x[0], x[1], x[2], x[3], x[4], x[5], a1, a2, c, fp, loads, tl1, tl2, k1)
        for i in range(6):
            y[i] = x[i] + hh * k1[i]
        _rhs(t + hh, y[0], y[1], y[2], y[3], y[4], y[5], a1, a2, c, fp, loads, tl1, tl2, k2)
        for i in range(6):
            y[i] = x[i] + hh * k2[i]
        _rhs(t + hh, y[0], y[1], y[2], y[3], y[4], y[5], a1, a2, c, fp, loads, tl1, tl2, k3)
        for i in range(6):
            y[i] = x[i] + h * k3[i]
        _rhs(t + h, y[0], y[1], y[2], y[3], y[4], y[5], a1, a2, c, fp, loads, tl1, tl2, k4)
        for i in range(6):
            x[i] = x[i] + h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])
