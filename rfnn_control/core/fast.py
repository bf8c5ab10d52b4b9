"""
Metrics-only simulation: the lockstep loop of ``simulation.run`` compiled whole.

The logged path (``simulation.run``) steps the Python objects (``ArmPlant``,
``BacksteppingController``, the references) and keeps every signal of every
step; a study needs only the tracking error and the joint torque. Here the
same objects are built by ``simulation.build`` and their numbers (packed
plant constants, the RFNN's parameter buffer, the observer's state) are then
stepped by one numba loop that calls the core's own kernels (``rk4_steps``,
``rfnn._forward_pass``/``_learn_step``, the observer's ``_estimate``/``_update``, the
friction torque) and compiles ``deadzone``/``precompensate`` from their
source. The rest of ``BacksteppingController.update`` and of the references
is restated below operation for operation, in the same order, so the run is
the logged run to the bit (test/test_study.py checks it for every variant and
case). The baselines (core/baselines.py) and the real-arm conditions
(core/conditions.py) run the same way, from their compiled source where it
is a plain function (test/test_fast.py). The nodes and the logged path never
use this module.

Configurations the loop does not implement (the constrained task, delay
compensation, a parameter outside :data:`KNOWN` away from its
config/paper.yaml default) are reported by :func:`unsupported`; callers then
use the logged path (:func:`metrics_of` on ``simulate``'s result).
"""
from __future__ import annotations

from collections import namedtuple
import math
import random

from numba import njit
import numpy as np

from . import conditions
from . import deadzone as dz
from . import dynamics
from .baselines import (_linear_step, _matvec, BASELINES, CTLuGreController, IdealController,
                        lugre_observer, PIDFFController)
from .controllers import BacksteppingController, VARIANTS
from .estimators import _estimate as _estimate_fo, _update as _update_fo, TF
from .plant import _friction_torques, ArmPlant, rk4_steps
from .rfnn import _forward_pass, _learn_step, _views
from .simulation import build
from .trajectories import CircleReference, LineReference

TRANSIENT_S = 0.5   # s: the "after" metrics leave out the first half second

# Parameters whose effect the compiled loop implements, or which do not act
# on an in-process lockstep run (timeouts, realtime settings, other tasks).
KNOWN = {
    'plant_node': {
        'L1', 'L2', 'dt', 'line_height', 'task', 'case', 'm1', 'm2', 'g', 'q0', 'qdot0',
        'friction_model', 'sigma0', 'sigma1', 'sigma2', 'Ts', 'Tc', 'qdot_s', 'a',
        'z_ba_ratio', 'deadzone_plus', 'deadzone_minus', 'substeps', 's0', 'contact_sigma0',
        'contact_sigma1', 'contact_sigma2', 'contact_Fs', 'contact_Fc', 'contact_vs',
        'contact_a', 'lockstep', 'real_time_factor', 'command_timeout', 'watchdog_timeout',
        'hold_timeout', 'max_catch_up', 'safe_command', 'effort_limit',
        # the real-arm conditions (core/conditions.py)
        'encoder_counts_per_rev', 'velocity_estimate', 'velocity_filter_hz',
        'position_noise_std', 'noise_seed', 'command_delay_steps', 'actuator_lag_s'},
    'controller_node': {
        'L1', 'L2', 'dt', 'line_height', 'task', 'controller', 'seed', 'Lambda1', 'Lambda2',
        'M_bar', 'r', 'eta', 'wf_limit', 'input_scale', 'output_scale', 'y2_scale', 'Ts_n',
        'Tc_n', 'qdot_s_n', 'sigma0_hat0', 'sigma3_hat0', 'sigma4_hat0', 'a_hat0',
        'eta_sigma0', 'eta_sigma3', 'eta_sigma4', 'eta_a', 'estimate_bounds',
        'friction_adaptation', 'oracle_gain', 'J_deadzone', 'd_hat0', 'd_max',
        'deadzone_selector', 'learning_max_gap', 'learning_pause', 'precomp_smoothing',
        # the baselines' (core/baselines.py)
        'm1_n', 'm2_n', 'g_n', 'sigma0_n', 'sigma1_n', 'sigma2_n', 'a_n', 'lugre_k',
        'deadzone_plus_n', 'deadzone_minus_n', 'pid_omega', 'pid_integral_limit'},
    'trajectory_node': {
        'L1', 'L2', 'dt', 'line_height', 'reference', 'circle_center', 'circle_radius',
        'circle_omega', 'line_start', 'line_end', 'line_period', 'line_phase', 'horizon'},
}

# why the loop stopped (0: it did not); the logged path raises instead
ERRORS = {
    1: 'controller: non-finite or absurd state (|value| must stay below 1e4)',
    2: 'controller: non-finite or absurd reference',
    3: 'reference: point out of reach of the arm',
    4: 'reference: point at a kinematic singularity',
}
STATE_LIMIT = 1e4   # controllers.STATE_LIMIT, restated for the compiled loop

_deadzone = njit(cache=True)(dz.deadzone)
_quantize = njit(cache=True)(conditions.quantize)
_precompensate = njit(cache=True)(dz.precompensate)
# the baselines' kernels, compiled from the core's source; the model is a namedtuple
# with ArmParameters' fields, so dynamics.mass_matrix & co. compile unchanged
_Arm = namedtuple('_Arm', ('m1', 'm2', 'L1', 'L2', 'g'))
_mass_matrix = njit(cache=True)(dynamics.mass_matrix)
_coriolis = njit(cache=True)(dynamics.coriolis)
_gravity = njit(cache=True)(dynamics.gravity)
_matvec_nb = njit(cache=True)(_matvec)
_lugre_observer = njit(cache=True)(lugre_observer)
_linear_step_nb = njit(cache=True)(_linear_step)
BASELINE_KINDS = {CTLuGreController: 0, PIDFFController: 1, IdealController: 2}


def unsupported(config: dict, defaults: dict) -> str | None:
    """
    Say why the compiled loop cannot run ``config``, or return None.

    Parameters
    ----------
    config : dict
        A validated ``{node: {param: value}}`` configuration.
    defaults : dict
        The configuration of config/paper.yaml (``load_config()``).

    Returns
    -------
    str or None
        The reason (the logged path must run it), or None.

    """
    if config['plant_node']['task'] != 'free':
        return 'the constrained task'
    if config['controller_node']['controller'] not in (*VARIANTS, *BASELINES):
        return f"controller {config['controller_node']['controller']!r}"
    for node, params in config.items():
        for name, value in params.items():
            if name not in KNOWN.get(node, ()) and value != defaults[node].get(name):
                return f'{node}.{name} = {value!r} (not in the compiled loop)'
    return None


def metrics(e1, e2, tau1, tau2, dt: float, transient: float = TRANSIENT_S) -> dict:
    """
    Return the study metrics of one run from its error and torque histories.

    Parameters
    ----------
    e1, e2 : numpy.ndarray
        Tracking error y1 = q_d − q per step (rad), joints 1 and 2.
    tau1, tau2 : numpy.ndarray
        Joint torque after the deadzone over each step (N m).
    dt : float
        Sample period (s).
    transient : float, optional
        Seconds left out of the ``*_after_*`` metrics.

    Returns
    -------
    dict
        rms_1, rms_2, max_abs_1, max_abs_2 (rad, whole run), rms_after_1,
        rms_after_2, max_abs_after_1, max_abs_after_2 (rad, t ≥ transient; NaN
        if the run ended before), rms_effort_1, rms_effort_2 (N m).

    """
    k0 = int(round(transient / dt))
    out = {}
    for i, e in ((1, e1), (2, e2)):
        out[f'rms_{i}'] = _rms(e)
        out[f'max_abs_{i}'] = float(np.max(np.abs(e)))
    for i, e in ((1, e1), (2, e2)):
        late = e[k0:]
        out[f'rms_after_{i}'] = _rms(late) if len(late) else math.nan
        out[f'max_abs_after_{i}'] = float(np.max(np.abs(late))) if len(late) else math.nan
    out['rms_effort_1'], out['rms_effort_2'] = _rms(tau1), _rms(tau2)
    return out


def _rms(x) -> float:
    return float(math.sqrt(np.mean(np.square(x))))


def metrics_of(result) -> dict:
    """
    Return :func:`metrics` of a logged run (``simulation.simulate``'s result).

    Parameters
    ----------
    result : SimResult
        A run of the free arm.

    Returns
    -------
    dict
        The metrics, plus ``diverged`` (bool) and ``steps`` (rows logged).

    """
    dt = result.settings['config']['plant_node']['dt']
    e = result.error()          # of the true q: the sensor conditions make the measured differ
    out = metrics(e[:, 0], e[:, 1], result['tau_1'], result['tau_2'], dt)
    out['diverged'], out['steps'] = bool(result.diverged), int(len(result.t))
    return out


def run_metrics(config: dict, duration: float, case: str = 'I',
                divergence_limit: float = 1.0, cases: dict | None = None) -> dict:
    """
    Run ``config`` as ``simulation.run`` does and return only its metrics.

    Parameters
    ----------
    config : dict
        A validated configuration the loop supports (:func:`unsupported` None).
    duration : float
        Simulated seconds.
    case : str, optional
        The case of config/cases.yaml.
    divergence_limit : float, optional
        |q_d − q| (rad) beyond which the run stops as diverged.
    cases : dict, optional
        config/cases.yaml's cases, if already loaded (it is read otherwise).

    Returns
    -------
    dict
        As :func:`metrics_of`.

    Raises
    ------
    ValueError
        Where the logged path raises: an absurd state reaching the controller,
        an unreachable reference point.

    """
    plant, ctrl, ref = build(config, case, cases)
    if type(plant) is not ArmPlant or not (type(ctrl) is BacksteppingController
                                           or type(ctrl) in BASELINE_KINDS):
        raise ValueError('run_metrics: the compiled loop runs only the free arm '
                         'with the backstepping controllers and the baselines')
    dt = config['plant_node']['dt']
    n = int(round(duration / dt))
    hist = np.empty((4, n + 1))
    pa, cond = _plant_args(plant), _condition_args(plant, n)
    if type(ctrl) is BacksteppingController:
        rows, diverged, code = _loop(n, dt, divergence_limit, pa, cond, *_controller_args(ctrl),
                                     _reference_args(ref), hist)
    else:
        rows, diverged, code = _baseline_loop(n, dt, divergence_limit, pa, cond,
                                              *_baseline_args(ctrl), _reference_args(ref),
                                              hist)
    if code:
        raise ValueError(ERRORS[code])
    h = hist[:, :rows]
    out = metrics(h[0], h[1], h[2], h[3], dt)
    out['diverged'] = bool(diverged or not np.all(np.isfinite(h)))
    out['steps'] = int(rows)
    return out


def _plant_args(p: ArmPlant):
    """Pack the plant's numbers: state, arm, packed friction, deadzone, loads and events."""
    s, a = p.state, p.arm
    events = sorted((k, i, act) for k, acts in p._events.items() for i, act in enumerate(acts))
    ev = np.zeros((len(events), 4))
    for r, (k, _, (kind, x, y)) in enumerate(events):
        # load: (k, 0, joint, torque); mass: (k, 1 for m1 / 2 for m2, factor, 0)
        ev[r] = (k, 0, x, y) if kind == 'load' else (k, 1 if x == 'm1' else 2, y, 0.0)
    return (np.array([s.q1, s.q2, s.v1, s.v2, s.z1, s.z2]),
            np.array([a.m1, a.m2, a.L1, a.L2, a.g]), p._c.copy(), p._fp.copy(),
            p._loads_arr.copy(), ev,
            np.array([p.d_plus[0], p.d_plus[1], p.d_minus[0], p.d_minus[1]]),
            p.substeps, p.h, p.effort_limit, np.array(p._step_load, dtype=float))


def _condition_args(p: ArmPlant, n: int):
    """
    Pack the real-arm conditions (core/conditions.py) as the plant holds them after its start.

    (cf, sensor, noise, fifo, head, d, lag, meas): cf = (Δ, noise on, α, dt, velocity
    estimate 0 true / 1 difference / 2 filtered, measured (0: the controller sees the
    true state), lag T, e, w of ActuatorLag.advance); sensor = (has a previous sample,
    its angles, the estimate); noise: the sensor's draws for the measurements after
    step 0, in its order; fifo, head, d: CommandDelay; lag: ActuatorLag.state; meas:
    the measured state now.
    """
    sen, lag = p.sensor, p.lag
    rng = random.Random()
    rng.setstate(sen.rng.getstate())        # the plant has measured step 0 already
    noise = np.zeros((n + 1, 2))
    if sen.noise_std:
        for k in range(1, n + 1):
            noise[k, 0] = rng.gauss(0.0, sen.noise_std)
            noise[k, 1] = rng.gauss(0.0, sen.noise_std)
    e = w = 0.0
    if lag.T:       # ActuatorLag.advance's constants, computed as it computes them
        e = math.exp(-p.h / lag.T)
        w = lag.T / p.h * (1.0 - e)
    cf = np.array([sen.step_rad, 1.0 if sen.noise_std else 0.0, sen.alpha, sen.dt,
                   float(conditions.VELOCITY_ESTIMATES.index(sen.estimate)),
                   0.0 if p._measured is None else 1.0, lag.T, e, w])
    sensor = np.array([0.0 if sen._prev is None else 1.0, *(sen._prev or (0.0, 0.0)),
                       *sen._v])
    fifo = np.array([item[0] for item in p.delay._fifo] or [(0.0, 0.0)],
                    dtype=float).reshape(-1, 2)
    return (cf, sensor, noise, fifo, np.zeros(1, dtype=np.int64), p.delay.steps,
            np.array(lag.state, dtype=float), np.array(p.joint_state(), dtype=float))


def _controller_args(c: BacksteppingController):
    """Pack the controller's gains (one array), RFNN buffer, observer and deadzone state."""
    d1, d2 = c.deadzones
    g = np.array([*c.Lambda1, *c.Lambda2, *c.M_bar, *c.k_r, *c.input_scale, *c.output_scale,
                  *c.y2_scale, c.rfnn.eta * c.dt, c.rfnn.wf_limit, c.oracle_gain, c.smoothing,
                  d1.J, d2.J, d1.d_max, d2.d_max, d1.d_plus_hat, d2.d_plus_hat,
                  d1.d_minus_hat, d2.d_minus_hat])
    flags = np.array([c.use_rfnn, c.use_fo, c.use_do, c.oracle, c.effort_selector],
                     dtype=np.int64)
    r = c.rfnn
    return (g, flags, r._buf.copy(), np.array(r._offs, dtype=np.int64), r.n_in, r.n_out,
            c.observer.state.copy(), c.observer.params.copy())


def _baseline_args(c):
    """
    Pack a baseline: (kind, gains, nominal model (m1, m2, L1, L2, g)).

    gains: Λ1 (0, 1), Λ2 (2, 3), feedback sign (4), the controller's dt (5), nominal
    widths d+ (6, 7), d− (8, 9); CT_LuGre then per joint i (10 + 9 i ...): a, σ0, σ1,
    σ2, Ts, Tc, q̇s, k, 0; PID_FF: ω (10, 11), ω**3 (12, 13, as Python rounds it),
    integral limit (14, 15).
    """
    kind = BASELINE_KINDS[type(c)]
    g = [*c.Lambda1, *c.Lambda2, c.feedback_sign, c.dt]
    g += [*c.d_plus, *c.d_minus] if kind != 2 else [0.0] * 4
    model = (0.0,) * 5
    if kind != 2:
        m = c.model
        model = (m.m1, m.m2, m.L1, m.L2, m.g)
    if kind == 0:
        for i in range(2):
            g += [c.a[i], c.sigma0[i], c.sigma1[i], c.sigma2[i], *c.stribeck[i], c.k[i], 0.0]
    elif kind == 1:
        g += [*c.omega, c.omega[0] ** 3, c.omega[1] ** 3, *c.i_limit]
    return kind, np.array(g, dtype=float), np.array(model, dtype=float)


def _reference_args(ref):
    """(kind, numbers): 0 = circle (L1, L2, xc, yc, R, ω), 1 = line (L1, L2, p0, p1, T, φ)."""
    if type(ref) is CircleReference:
        return np.array([0.0, ref.L1, ref.L2, *ref.center, ref.radius, ref.omega, 0.0, 0.0])
    if type(ref) is LineReference:
        return np.array([1.0, ref.L1, ref.L2, *ref.start, *ref.end, ref.period, ref.phase])
    raise ValueError(f'run_metrics: reference {type(ref).__name__} is not in the compiled loop')


@njit(cache=True)
def _reference(rp, t, out):
    """trajectories.*Reference.sample at t into out = (q, q̇, q̈) per joint; error code."""
    L1, L2 = rp[1], rp[2]
    if rp[0] == 0.0:
        R, w = rp[5], rp[6]
        c, s = math.cos(w * t), math.sin(w * t)
        px, py = rp[3] + R * c, rp[4] + R * s
        pdx, pdy = -R * w * s, R * w * c
        pddx, pddy = -R * w * w * c, -R * w * w * s
    else:
        w = 2.0 * math.pi / rp[7]
        a = w * t + rp[8]
        s, sd, sdd = 0.5 * (1.0 - math.cos(a)), 0.5 * w * math.sin(a), 0.5 * w * w * math.cos(a)
        dx, dy = rp[5] - rp[3], rp[6] - rp[4]
        px, py = rp[3] + dx * s, rp[4] + dy * s
        pdx, pdy, pddx, pddy = dx * sd, dy * sd, dx * sdd, dy * sdd
    # dynamics.inverse_kinematics (104)
    cq = (px * px + py * py - L1 * L1 - L2 * L2) / (2.0 * L1 * L2)
    if not -1.0 <= cq <= 1.0 or not math.isfinite(cq):
        return 3
    q2 = math.atan2(math.sqrt(1.0 - cq * cq), cq)
    q1 = math.atan2(py, px) - math.atan2(L2 * math.sin(q2), L1 + L2 * math.cos(q2))
    # dynamics.jacobian and trajectories._joint_space
    s1, c1 = math.sin(q1), math.cos(q1)
    s12, c12 = math.sin(q1 + q2), math.cos(q1 + q2)
    j11, j12, j21, j22 = -L1 * s1 - L2 * s12, -L2 * s12, L1 * c1 + L2 * c12, L2 * c12
    det = j11 * j22 - j12 * j21
    if abs(det) < 1e-9:
        return 4
    v1 = (j22 * pdx - j12 * pdy) / det
    v2 = (-j21 * pdx + j11 * pdy) / det
    c1, s1 = math.cos(q1), math.sin(q1)
    c12, s12 = math.cos(q1 + q2), math.sin(q1 + q2)
    w12 = v1 + v2
    jdot_qd_x = -L1 * c1 * v1 * v1 - L2 * c12 * w12 * w12
    jdot_qd_y = -L1 * s1 * v1 * v1 - L2 * s12 * w12 * w12
    bx, by = pddx - jdot_qd_x, pddy - jdot_qd_y
    out[0], out[1], out[2], out[3] = q1, q2, v1, v2
    out[4] = (j22 * bx - j12 * by) / det
    out[5] = (-j21 * bx + j11 * by) / det
    return 0


@njit(cache=True)
def _pack_arm(arm, c):
    """ArmPlant._bind: the right-hand side's constants from (m1, m2, L1, L2, g)."""
    m1, m2, L1, L2, g = arm[0], arm[1], arm[2], arm[3], arm[4]
    c[0] = (m1 + m2) * L1 * L1 + m2 * L2 * L2
    c[1] = m2 * L1 * L2
    c[2] = m2 * L2 * L2
    c[3] = (m1 + m2) * g * L1
    c[4] = m2 * g * L2


@njit(cache=True)
def _apply_events(k, ev, arm, c, step_load):
    """ArmPlant._apply_events for step k: load steps and mass factors."""
    for r in range(ev.shape[0]):
        if ev[r, 0] == k:
            if ev[r, 1] == 0.0:
                step_load[int(ev[r, 2])] += ev[r, 3]
            else:
                arm[int(ev[r, 1]) - 1] = arm[int(ev[r, 1]) - 1] * ev[r, 2]
                _pack_arm(arm, c)


@njit(cache=True)
def _deadzone_learn(u, y2, dt, applied, use_applied, J, d_max, widths, xi, i):
    """DeadzoneEstimator.update of joint i; widths = (d̂+1, d̂+2, d̂−1, d̂−2), xi −1 = None."""
    sel = xi[i]
    if use_applied and applied != 0.0:
        sel = 1 if applied > 0.0 else 0
    if sel == 1:
        widths[i] = min(d_max, max(0.0, widths[i] - dt * J * y2))
    elif sel == 0:
        widths[2 + i] = min(d_max, max(0.0, widths[2 + i] + dt * J * y2))
    xi[i] = 1 if u >= 0.0 else 0


@njit(cache=True)
def _sense(k, dt, x, cond, rp, r, L):
    """
    Return the measured (q1, q2, q̇1, q̇2) of step k and a refusal code; ``r`` gets the reference.

    The code is the reference's own, else the controllers' range check:
    1 a state, 2 a reference beyond ±L; 0 when the step can be computed.
    """
    q1, q2, v1, v2 = _joint_state(x, cond)
    code = _reference(rp, k * dt, r)
    if code:
        return q1, q2, v1, v2, code
    if not (-L < q1 < L and -L < q2 < L and -L < v1 < L and -L < v2 < L):
        return q1, q2, v1, v2, 1
    if not (-L < r[0] < L and -L < r[1] < L and -L < r[2] < L and -L < r[3] < L
            and -L < r[4] < L and -L < r[5] < L):
        return q1, q2, v1, v2, 2
    return q1, q2, v1, v2, 0


@njit(cache=True)
def _errors(q1, q2, v1, v2, r, g):
    """Return y1 (15), ẏ1 and y2 (17) of both joints from the reference ``r``."""
    y1a, y1b = r[0] - q1, r[1] - q2
    y1da, y1db = r[2] - v1, r[3] - v2
    y2a, y2b = v1 - g[0] * y1a - r[2], v2 - g[1] * y1b - r[3]
    return y1a, y1b, y1da, y1db, y2a, y2b


@njit(cache=True)
def _loop(n, dt, limit, plant, cond, g, flags, buf, offs, n_in, n_out, ost, opr, rp, hist):
    """simulation.run without the log: returns (rows, diverged, error code)."""
    x0, fp = plant[0], plant[3]
    use_rfnn, use_fo, use_do, oracle, eff_sel = (flags[0] == 1, flags[1] == 1, flags[2] == 1,
                                                 flags[3] == 1, flags[4] == 1)
    x = x0.copy()
    xs = np.empty(6)
    r = np.empty(6)
    qd = np.empty(2)
    drive = np.empty(2)
    widths = g[24:28].copy()
    xi = np.array([-1, -1])
    (w_i, m, s_mf, w_ij, w_ko, w_f, o1p, o2p, xin, o1, net, o2, theta, out,
     e) = _views(buf, offs, n_in, n_out)
    app = np.zeros(2)
    diverged = False
    L = STATE_LIMIT
    for k in range(n + 1):
        # -- BacksteppingController.update ---------------------------------------
        q1, q2, v1, v2, code = _sense(k, dt, x, cond, rp, r, L)
        if code:
            return k, diverged, code
        qt1, qt2 = x[0], x[1]
        y1a, y1b, y1da, y1db, y2a, y2b = _errors(q1, q2, v1, v2, r, g)
        ffa, ffb = (r[4], r[5]) if use_rfnn else (0.0, 0.0)
        ubsa = g[4] * (ffa + g[0] * y1da - g[2] * y2a + y1a)                  # (19)
        ubsb = g[5] * (ffb + g[1] * y1db - g[3] * y2b + y1b)
        una = unb = ufa = ufb = ura = urb = 0.0
        if use_rfnn:
            xin[0], xin[1] = math.tanh(y1a / g[8]), math.tanh(y1da / g[9])
            xin[2], xin[3] = math.tanh(y1b / g[10]), math.tanh(y1db / g[11])
            _forward_pass(xin, w_i, o1p, w_ij, o2p, m, s_mf, w_ko, w_f, o1, net, o2, theta, out)
            una, unb = g[12] * out[0], g[13] * out[1]
            ura, urb = -g[6] * y2a, -g[7] * y2b                               # (45)
        qd[0], qd[1] = v1, v2
        if use_fo:
            _estimate_fo(ost, opr, qd)                                        # (26)
            ufa, ufb = ost[0, TF], ost[1, TF]
        ua = ubsa + una + ufa + ura
        ub = ubsb + unb + ufb + urb
        if use_do:                                                            # (28)
            ta = _precompensate(ua, widths[0], widths[2], g[19])
            tb = _precompensate(ub, widths[1], widths[3], g[19])
        else:
            ta, tb = ua, ub
        # -- BacksteppingController._learn ------------------------------------------
        if use_rfnn:
            e[0], e[1] = y2a / g[14], y2b / g[15]
            _learn_step(e, g[16], g[17], xin, o1, net, o2, theta, w_i, o1p, w_ij, o2p, m, s_mf,
                        w_ko, w_f)
        if use_fo:
            if oracle:
                tfa, tfb = _friction_torques(fp, x[4], x[2], x[5], x[3])   # true state
                drive[0] = -g[18] * (tfa - ost[0, TF])
                drive[1] = -g[18] * (tfb - ost[1, TF])
            else:
                drive[0], drive[1] = y2a, y2b
            _update_fo(ost, opr, qd, drive, dt)
        if use_do:
            _deadzone_learn(ua, y2a, dt, app[0], eff_sel, g[20], g[22], widths, xi, 0)
            _deadzone_learn(ub, y2b, dt, app[1], eff_sel, g[21], g[23], widths, xi, 1)
        # -- ArmPlant.step -----------------------------------------------------------
        if k < n:
            diverged = not _plant_step(k, dt, ta, tb, x, xs, plant, cond, app)
        # the error of the true angles; the run stops on the measured one (simulation.run)
        hist[0, k], hist[1, k], hist[2, k], hist[3, k] = r[0] - qt1, r[1] - qt2, app[0], app[1]
        if diverged or abs(y1a) > limit or abs(y1b) > limit:
            return k + 1, True, 0
    return n + 1, diverged, 0


@njit(cache=True)
def _plant_step(k, dt, ta, tb, x, xs, plant, cond, applied):
    """ArmPlant.step of step k in lockstep; False where it raises (the run diverged)."""
    _, arm, c, fp, loads, ev, dzw, n_sub, h, lim, step_load = plant
    if not (-lim <= ta <= lim and -lim <= tb <= lim):       # plant.check_commands
        return False
    d = cond[5]
    if d:           # CommandDelay.step: the command pushed d steps ago acts
        fifo, head = cond[3], cond[4]
        i = head[0]
        ta, tb, fifo[i, 0], fifo[i, 1] = fifo[i, 0], fifo[i, 1], ta, tb
        head[0] = (i + 1) % d
    _apply_events(k, ev, arm, c, step_load)
    xs[:] = x
    cf = cond[0]
    if cf[6] != 0.0:        # ArmPlant._step_lagged: the lag's mean output over each substep
        lag, e, w = cond[6], cf[7], cf[8]
        t1 = t2 = 0.0
        for j in range(n_sub):
            s0, s1 = lag[0], lag[1]
            lag[0], lag[1] = ta + (s0 - ta) * e, tb + (s1 - tb) * e
            m1, m2 = ta + (s0 - ta) * w, tb + (s1 - tb) * w
            d1, d2 = _deadzone(m1, dzw[0], dzw[2]), _deadzone(m2, dzw[1], dzw[3])
            rk4_steps(xs, 1, 0, d1, d2, d1, d2, k * dt + j * h, h, c, fp, loads,
                      step_load[0], step_load[1])
            t1, t2 = t1 + d1 / n_sub, t2 + d2 / n_sub
    else:
        t1, t2 = _deadzone(ta, dzw[0], dzw[2]), _deadzone(tb, dzw[1], dzw[3])
        rk4_steps(xs, n_sub, 0, t1, t2, t1, t2, k * dt, h, c, fp, loads, step_load[0],
                  step_load[1])
    applied[0], applied[1] = t1, t2     # ArmPlant.step sets applied before the finite check
    if not math.isfinite(xs[0] + xs[1] + xs[2] + xs[3] + xs[4] + xs[5]):
        return False
    x[:] = xs
    if cf[5] == 1.0:
        _measure(cond, k + 1, x)
    return True


@njit(cache=True)
def _joint_state(x, cond):
    """ArmPlant.joint_state: the measured state, or the true one without sensor conditions."""
    if cond[0][5] == 1.0:
        m = cond[7]
        return m[0], m[1], m[2], m[3]
    return x[0], x[1], x[2], x[3]


@njit(cache=True)
def _measure(cond, k, x):
    """JointSensor.measure of the state at step k into the measured state (cond[7])."""
    cf, sensor, noise, meas = cond[0], cond[1], cond[2], cond[7]
    q1, q2 = x[0], x[1]
    if cf[1] == 1.0:
        q1 += noise[k, 0]
        q2 += noise[k, 1]
    m1, m2 = _quantize(q1, cf[0]), _quantize(q2, cf[0])
    if cf[4] == 0.0:
        w1, w2 = x[2], x[3]
    elif sensor[0] == 0.0:
        w1, w2 = sensor[3], sensor[4]
    else:
        d1, d2 = (m1 - sensor[1]) / cf[3], (m2 - sensor[2]) / cf[3]
        if cf[4] == 1.0:
            w1, w2 = d1, d2
        else:
            a, p1, p2 = cf[2], sensor[3], sensor[4]
            w1, w2 = p1 + a * (d1 - p1), p2 + a * (d2 - p2)
    sensor[0], sensor[1], sensor[2], sensor[3], sensor[4] = 1.0, m1, m2, w1, w2
    meas[0], meas[1], meas[2], meas[3] = m1, m2, w1, w2


@njit(cache=True)
def _pymin(a, b):
    """Python's min(a, b), NaN and signed zeros included."""
    return b if b < a else a


@njit(cache=True)
def _pymax(a, b):
    """Python's max(a, b), NaN and signed zeros included."""
    return b if b > a else a


@njit(cache=True)
def _pid_ff(g, model, r, y1a, y1b, y1da, y1db, integral, out):
    """PIDFFController.update's command into out (τd per joint); integral advanced."""
    s, dt = g[4], g[5]
    m = _mass_matrix(model, r[1])
    gr = _gravity(model, r[0], r[1])
    ff = _matvec_nb(m, (r[4], r[5]))
    for i in range(2):
        J, w, lim = (m[0], m[2])[i], g[10 + i], g[14 + i]
        y1, y1d = (y1a, y1b)[i], (y1da, y1db)[i]
        ki = J * g[12 + i]
        fb = s * (3.0 * J * w * w * y1 + 3.0 * J * w * y1d)
        u_int = s * _pymin(_pymax(ki * integral[i], -lim), lim)
        u = ff[i] + gr[i] + fb + u_int
        bound = lim / ki
        integral[i] = _pymin(_pymax(integral[i] + y1 * dt, -bound), bound)
        out[i] = _precompensate(u, g[6 + i], g[8 + i], 0.0)


@njit(cache=True)
def _ct_lugre(g, model, q1, q2, v1, v2, va, vb, y2a, y2b, z_hat, out):
    """CTLuGreController.update's command into out; the observer state z_hat advanced."""
    m = _mass_matrix(model, q2)
    cc = _coriolis(model, q2, v1, v2)
    gr = _gravity(model, q1, q2)
    mv = _matvec_nb(m, (va, vb))
    for i in range(2):
        o = 10 + 9 * i
        v, y2 = (v1, v2)[i], (y2a, y2b)[i]
        beta, zdot, f = _lugre_observer(v, z_hat[i], y2, g[o], g[o + 1], g[o + 2], g[o + 3],
                                        g[o + 4], g[o + 5], g[o + 6], g[o + 7], g[4])
        u = mv[i] + cc[i] + gr[i] + f
        out[i] = _precompensate(u, g[6 + i], g[8 + i], 0.0)
        z_hat[i] = _linear_step_nb(z_hat[i], beta, zdot + beta * z_hat[i], g[5])


@njit(cache=True)
def _ideal(model, fp, x, q1, q2, v1, v2, va, vb, dzw, out):
    """IdealController.update's command into out: the true model, T_f (of x) and widths."""
    m = _mass_matrix(model, q2)
    cc = _coriolis(model, q2, v1, v2)
    gr = _gravity(model, q1, q2)
    mv = _matvec_nb(m, (va, vb))
    tf = _friction_torques(fp, x[4], x[2], x[5], x[3])
    for i in range(2):
        u = mv[i] + cc[i] + gr[i] + tf[i]
        out[i] = _precompensate(u, dzw[i], dzw[2 + i], 0.0)


@njit(cache=True)
def _baseline_loop(n, dt, limit, plant, cond, kind, g, nominal, rp, hist):
    """simulation.run of a baseline without the log: returns (rows, diverged, error code)."""
    x = plant[0].copy()
    arm, fp, dzw = plant[1], plant[3], plant[6]
    xs, r, tau, app = np.empty(6), np.empty(6), np.empty(2), np.zeros(2)
    z_hat, integral = np.zeros(2), np.zeros(2)
    model = _Arm(nominal[0], nominal[1], nominal[2], nominal[3], nominal[4])
    s, L = g[4], STATE_LIMIT
    diverged = False
    for k in range(n + 1):
        # -- baselines._check, _errors (15), (17) and _stabilising (19) ---------------
        q1, q2, v1, v2, code = _sense(k, dt, x, cond, rp, r, L)
        if code:
            return k, diverged, code
        qt1, qt2 = x[0], x[1]
        y1a, y1b, y1da, y1db, y2a, y2b = _errors(q1, q2, v1, v2, r, g)
        va = r[4] + s * (g[0] * y1da - g[2] * y2a + y1a)
        vb = r[5] + s * (g[1] * y1db - g[3] * y2b + y1b)
        if kind == 0:
            _ct_lugre(g, model, q1, q2, v1, v2, va, vb, y2a, y2b, z_hat, tau)
        elif kind == 1:
            _pid_ff(g, model, r, y1a, y1b, y1da, y1db, integral, tau)
        else:       # the plant's arm after the events of the steps before this one
            true = _Arm(arm[0], arm[1], arm[2], arm[3], arm[4])
            _ideal(true, fp, x, q1, q2, v1, v2, va, vb, dzw, tau)
        if k < n:
            diverged = not _plant_step(k, dt, tau[0], tau[1], x, xs, plant, cond, app)
        hist[0, k], hist[1, k], hist[2, k], hist[3, k] = r[0] - qt1, r[1] - qt2, app[0], app[1]
        if diverged or abs(y1a) > limit or abs(y1b) > limit:
            return k + 1, True, 0
    return n + 1, diverged, 0
