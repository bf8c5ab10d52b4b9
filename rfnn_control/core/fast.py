"""
Metrics-only simulation: the lockstep loop of ``simulation.run`` compiled whole.

docs/architecture.md ("The compiled study loop") and docs/studies.md ("Speed") say what
the loop steps, which kernels it calls or restates, and how its bit-equality with the
logged path is tested; no fastmath. :func:`unsupported` says what it does not run (a
controller dt other than the plant's too); ``simulation.run_metrics`` then takes the
logged path.
"""
from __future__ import annotations

from collections import namedtuple
import math

from numba import njit
import numpy as np

from . import conditions
from . import deadzone as dz
from . import dynamics
from . import shaping
from .control import backstepping as bs
from .control import baselines as bl
from .control.base import LAMBDA1, rms, STATE_LIMIT
from .control.baselines import _linear_step, _matvec, lugre_observer
from .control.registry import entry
from .effort import effort_metrics
from .estimators import _estimate as _estimate_fo, _update as _update_fo, TF
from .params import SCHEMAS
from .plant import (_friction_torques, ArmPlant, CF_ALPHA, CF_DT, CF_ESTIMATE, CF_LAG_E,
                    CF_LAG_T, CF_LAG_W, CF_MEASURED, CF_NOISY, CF_STEP, rk4_steps)
from .rfnn import _forward_pass, _learn_step, _views
from .shaping import (APPROACH_COEF, APPROACH_T, APPROACH_T0, EFFORT_LIMIT, HAS_PREVIOUS,
                      LIMITS_OFF, PREVIOUS, RATE_LIMIT, STARTED)
from .system import build
from .trajectories import CIRCLE

TRANSIENT_S = 0.5   # s: the "after" metrics leave out the first half second

# why the loop stopped (0: it did not); the logged path raises instead
ERRORS = {
    1: 'controller: non-finite or absurd state (|value| must stay below 1e4)',
    2: 'controller: non-finite or absurd reference',
    3: 'reference: point out of reach of the arm',
    4: 'reference: point at a kinematic singularity',
}
# the registry's compiled kinds, as the loop branches on them
KINDS = {'backstepping': 0, 'ct_lugre': 1, 'pid_ff': 2, 'ideal': 3}

_deadzone = njit(cache=True)(dz.deadzone)
_quantize = njit(cache=True)(conditions.quantize)
_precompensate = njit(cache=True)(dz.precompensate)
_blend = njit(cache=True)(shaping._blend)
# the baselines' kernels, compiled from the core's source; the model is a namedtuple
# with ArmParameters' fields, so dynamics.mass_matrix & co. compile unchanged
_Arm = namedtuple('_Arm', ('m1', 'm2', 'L1', 'L2', 'g'))
_mass_matrix = njit(cache=True)(dynamics.mass_matrix)
_coriolis = njit(cache=True)(dynamics.coriolis)
_gravity = njit(cache=True)(dynamics.gravity)
_matvec_nb = njit(cache=True)(_matvec)
_lugre_observer = njit(cache=True)(lugre_observer)
_linear_step_nb = njit(cache=True)(_linear_step)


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
    name = config['controller_node']['controller']
    if entry(name).compiled is None:
        return f'controller {name!r} (no compiled kind in the registry)'
    dt = config['plant_node']['dt']
    if config['controller_node']['dt'] != dt:   # the loop steps the law at the plant's dt
        return f"controller_node.dt = {config['controller_node']['dt']!r} (not plant_node.dt)"
    for node, params in config.items():
        schema = SCHEMAS.get(node, {})
        for key, value in params.items():
            spec = schema.get(key)
            if (spec is None or not spec.compiled) and value != defaults[node].get(key):
                return f'{node}.{key} = {value!r} (not in the compiled loop)'
    return None


def metrics(e1, e2, tau1, tau2, dt: float, transient: float = TRANSIENT_S,
            effort: tuple | None = None) -> dict:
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
    effort : tuple, optional
        (cmd1, cmd2, q1, q2, sat1, sat2): the command sent, the true angles
        at the start of the step and the drive's saturation flags per step; adds
        ``effort.effort_metrics``'s columns.

    Returns
    -------
    dict
        rms_1, rms_2, max_abs_1, max_abs_2 (rad, whole run), rms_after_1,
        rms_after_2, max_abs_after_1, max_abs_after_2 (rad, t ≥ transient; NaN
        if the run ended before), rms_effort_1, rms_effort_2 (N m, the applied
        torque), and with ``effort`` the columns of ``effort.EFFORT_COLUMNS``.

    """
    k0 = int(round(transient / dt))
    out = {}
    for i, e in ((1, e1), (2, e2)):
        out[f'rms_{i}'] = rms(e)
        out[f'max_abs_{i}'] = float(np.max(np.abs(e)))
    for i, e in ((1, e1), (2, e2)):
        late = e[k0:]
        out[f'rms_after_{i}'] = rms(late) if len(late) else math.nan
        out[f'max_abs_after_{i}'] = float(np.max(np.abs(late))) if len(late) else math.nan
    out['rms_effort_1'], out['rms_effort_2'] = rms(tau1), rms(tau2)
    if effort is not None:
        c1, c2, q1, q2, s1, s2 = effort
        out.update(effort_metrics((c1, c2), (tau1, tau2), (q1, q2), (s1, s2), dt, k0))
    return out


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
    out = metrics(e[:, 0], e[:, 1], result['tau_1'], result['tau_2'], dt,
                  effort=tuple(result[n] for n in ('cmd_1', 'cmd_2', 'q_true_1', 'q_true_2',
                                                   'sat_1', 'sat_2')))
    out['diverged'], out['steps'] = bool(result.diverged), int(len(result.t))
    return out


def run_metrics(config: dict, duration: float, case: str = 'I',
                divergence_limit: float = 1.0, cases: dict | None = None) -> dict:
    """
    Run ``config`` as ``simulation.run`` does, in the compiled loop, and return its metrics.

    Parameters
    ----------
    config : dict
        A validated configuration the loop supports (:func:`unsupported` None);
        ``simulation.run_metrics`` picks this path or the logged one.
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
        an unreachable reference point; and for a system the loop does not run.

    """
    plant, ctrl, ref = build(config, case, cases)
    kind = entry(ctrl.name).compiled
    if type(plant) is not ArmPlant or kind is None:
        raise ValueError('run_metrics: the compiled loop runs only the free arm with a '
                         'controller of a compiled kind (control.registry)')
    dt = config['plant_node']['dt']
    n = int(round(duration / dt))
    hist = np.empty((10, n + 1))
    law = ctrl.pack()
    rows, diverged, code = _LOOPS[KINDS[kind]](
        n, dt, divergence_limit, plant.pack(), plant.pack_conditions(n), law[1:],
        np.array(ref.pack(), dtype=float),
        np.array(shaping.Shaping(config['controller_node']).pack(), dtype=float), hist)
    if code:
        raise ValueError(ERRORS[code])
    h = hist[:, :rows]
    out = metrics(h[0], h[1], h[2], h[3], dt, effort=tuple(h[4:10]))
    out['diverged'] = bool(diverged or not np.all(np.isfinite(h)))
    out['steps'] = int(rows)
    return out


# -- the loop ------------------------------------------------------------------------------
# a function per kind, each its own numba cache index: a factory's closures share one, which two
# processes compiling two kinds on a cold cache can leave naming the other kind's data file
@njit(cache=True)
def _loop_0(n, dt, limit, plant, cond, law, rp, shape, hist):
    return _loop(n, dt, limit, plant, cond, 0, law, rp, shape, hist)


@njit(cache=True)
def _loop_1(n, dt, limit, plant, cond, law, rp, shape, hist):
    return _loop(n, dt, limit, plant, cond, 1, law, rp, shape, hist)


@njit(cache=True)
def _loop_2(n, dt, limit, plant, cond, law, rp, shape, hist):
    return _loop(n, dt, limit, plant, cond, 2, law, rp, shape, hist)


@njit(cache=True)
def _loop_3(n, dt, limit, plant, cond, law, rp, shape, hist):
    return _loop(n, dt, limit, plant, cond, 3, law, rp, shape, hist)


_LOOPS = (_loop_0, _loop_1, _loop_2, _loop_3)


@njit(cache=True, inline='always')
def _loop(n, dt, limit, plant, cond, kind, law, rp, shape, hist):
    """
    ``simulation.run`` without the log: returns (rows, diverged, error code).

    ``law`` is ``base.Packed`` without its kind (gains, flags, state, net,
    offsets, n_in, n_out, observer, observer_params, model), ``kind`` the
    registry's compiled kind as :data:`KINDS` numbers it; ``shape`` is
    ``Shaping.pack``.
    """
    x = plant[0].copy()
    # app: the applied torque, then the drive's saturation flags of the step (plant.saturated)
    xs, r, tau, app = np.empty(6), np.empty(6), np.empty(2), np.zeros(4)
    # unpacked once: a tuple's item taken in the loop costs a reference count per step
    g, fl, st, net, offs, n_in, n_out, ost, opr, nominal = law
    st, ost, shape = st.copy(), ost.copy(), shape.copy()
    views = _views(net.copy(), offs, n_in, n_out)     # the RFNN's blocks
    qd, drive = np.empty(2), np.empty(2)      # the friction observer's q̇ and drive
    on = ((fl[bs.USE_RFNN] == 1, fl[bs.USE_FO] == 1, fl[bs.USE_DO] == 1, fl[bs.ORACLE] == 1,
           fl[bs.EFFORT_SELECTOR] == 1) if kind == 0 else (False, False, False, False, False))
    model = _Arm(nominal[0], nominal[1], nominal[2], nominal[3], nominal[4])
    arm, fp, dzw = plant[1], plant[3], plant[6]
    diverged = False
    for k in range(n + 1):
        m, code = _sense(k, dt, x, cond, rp, shape, r)      # the measured q, q̇; r
        if code:
            return k, diverged, code
        qt1, qt2 = x[0], x[1]
        y = _errors(m, r, g)                                                  # (15), (17)
        if kind == 0:
            _backstepping(g, on, st, views, ost, opr, qd, drive, fp, x, m, r, y, app, dt, tau)
        elif kind == 1:
            _ct_lugre(g, model, st, m, r, y, tau)
        elif kind == 2:
            _pid_ff(g, model, st, r, y, tau)
        else:       # the plant's arm after the events of the steps before this one
            _ideal(g, _Arm(arm[0], arm[1], arm[2], arm[3], arm[4]), fp, dzw, x, m, r, y, tau)
        _limit(shape, tau, dt)
        if k < n:
            diverged = not _plant_step(k, dt, tau[0], tau[1], x, xs, plant, cond, app)
        # the error of the true angles; the run stops on the measured one (simulation.run)
        hist[0, k], hist[1, k], hist[2, k], hist[3, k] = r[0] - qt1, r[1] - qt2, app[0], app[1]
        hist[4, k], hist[5, k], hist[6, k], hist[7, k] = tau[0], tau[1], qt1, qt2
        hist[8, k], hist[9, k] = app[2], app[3]
        if diverged or abs(y[0]) > limit or abs(y[1]) > limit:
            return k + 1, True, 0
    return n + 1, diverged, 0


@njit(cache=True, inline='always')
def _sense(k, dt, x, cond, rp, shape, r):
    """
    Return the measured (q1, q2, q̇1, q̇2) of step k and a refusal code; ``r`` gets the reference.

    The reference is shaped (``Shaping.reference``); the code is the
    reference's own, else the controllers' range check (``base.check``): 1 a
    state, 2 a reference beyond ±STATE_LIMIT; 0 when the step can be computed.
    """
    m = _joint_state(x, cond)
    code = _reference(rp, k * dt, r)
    if code:
        return m, code
    _shape(shape, k * dt, m, r)
    L = STATE_LIMIT
    if not (-L < m[0] < L and -L < m[1] < L and -L < m[2] < L and -L < m[3] < L):
        return m, 1
    if not (-L < r[0] < L and -L < r[1] < L and -L < r[2] < L and -L < r[3] < L
            and -L < r[4] < L and -L < r[5] < L):
        return m, 2
    return m, 0


@njit(cache=True, inline='always')
def _errors(m, r, g):
    """``base.errors``: (y1 (15), ẏ1, y2 (17)) per joint, flat; Λ1 from g (every kind's)."""
    y1a, y1b = r[0] - m[0], r[1] - m[1]
    return (y1a, y1b, r[2] - m[2], r[3] - m[3], m[2] - g[LAMBDA1] * y1a - r[2],
            m[3] - g[LAMBDA1 + 1] * y1b - r[3])


# -- the reference and its shaping (core/trajectories.py, core/shaping.py) -------------------
@njit(cache=True)
def _reference(rp, t, out):
    """trajectories.*Reference.sample at t into out = (q, q̇, q̈) per joint; error code."""
    L1, L2 = rp[1], rp[2]
    if rp[0] == CIRCLE:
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


@njit(cache=True, inline='always')
def _shape(sh, t, m, r):
    """Shaping.reference at t: start the approach at the first call, blend r (Approach.shape)."""
    T = sh[APPROACH_T]
    if sh[STARTED] == 0.0:
        sh[STARTED] = 1.0
        if T > 0:           # Approach.start from the measured state
            sh[APPROACH_T0] = t
            for i in range(2):
                c = APPROACH_COEF + 3 * i
                sh[c] = m[i] - r[i]
                sh[c + 1] = T * (m[2 + i] - r[2 + i])
                sh[c + 2] = -T * T * r[4 + i]
    if not (T > 0 and not math.isnan(sh[APPROACH_T0])):
        return
    x = (t - sh[APPROACH_T0]) / T
    if x >= 1.0:
        sh[APPROACH_T0] = math.nan     # over: from now on the trajectory itself
        return
    h0, h1, h2 = _blend(_pymax(x, 0.0))
    for i in range(2):
        c = APPROACH_COEF + 3 * i
        a0, a1, a2 = sh[c], sh[c + 1], sh[c + 2]
        r[i] += a0 * h0[0] + a1 * h1[0] + a2 * h2[0]
        r[2 + i] += (a0 * h0[1] + a1 * h1[1] + a2 * h2[1]) / T
        r[4 + i] += (a0 * h0[2] + a1 * h1[2] + a2 * h2[2]) / (T * T)


@njit(cache=True, inline='always')
def _limit(sh, tau, elapsed):
    """OutputLimiter.apply on tau in place: the rate limit, then the effort limit."""
    if sh[LIMITS_OFF] == 1.0:
        return
    for i in range(2):
        x = tau[i]
        rate, prev = sh[RATE_LIMIT + i], sh[PREVIOUS + i]
        if rate != 0.0 and sh[HAS_PREVIOUS] == 1.0:
            step = rate * _pymax(elapsed, 0.0)
            if x > prev + step:
                x = prev + step
            elif x < prev - step:
                x = prev - step
        lim = sh[EFFORT_LIMIT + i]
        if lim != 0.0 and not -lim <= x <= lim:
            x = lim if x > 0 else -lim
        tau[i] = x
    sh[HAS_PREVIOUS], sh[PREVIOUS], sh[PREVIOUS + 1] = 1.0, tau[0], tau[1]


# -- the laws, one per compiled kind (control/backstepping.py, control/baselines.py) --------
@njit(cache=True, inline='always')
def _backstepping(g, on, st, views, ost, opr, qd, drive, fp, x, m, r, y, app, dt, tau):
    """BacksteppingController.update and _learn (``pack``'s layout); τd into tau."""
    use_rfnn, use_fo, use_do, oracle, eff = on
    y1a, y1b, y1da, y1db, y2a, y2b = y[0], y[1], y[2], y[3], y[4], y[5]
    ffa, ffb = (r[4], r[5]) if use_rfnn else (0.0, 0.0)
    Mb, L1, L2 = bs.M_BAR, LAMBDA1, bs.LAMBDA2
    ubsa = g[Mb] * (ffa + g[L1] * y1da - g[L2] * y2a + y1a)                 # (19)
    ubsb = g[Mb + 1] * (ffb + g[L1 + 1] * y1db - g[L2 + 1] * y2b + y1b)
    una = unb = ufa = ufb = ura = urb = 0.0
    if use_rfnn:
        una, unb = _network_output(g, views, y)
        ura, urb = -g[bs.K_R] * y2a, -g[bs.K_R + 1] * y2b                 # (45)
    qd[0], qd[1] = m[2], m[3]
    if use_fo:
        _estimate_fo(ost, opr, qd)                                        # (26)
        ufa, ufb = ost[0, TF], ost[1, TF]
    ua = ubsa + una + ufa + ura
    ub = ubsb + unb + ufb + urb
    if use_do:                                                            # (28)
        dp, dm, sm = bs.D_PLUS, bs.D_MINUS, g[bs.SMOOTHING]
        tau[0] = _precompensate(ua, st[dp], st[dm], sm)
        tau[1] = _precompensate(ub, st[dp + 1], st[dm + 1], sm)
    else:
        tau[0], tau[1] = ua, ub
    # -- BacksteppingController._learn ----------------------------------------------
    if use_rfnn:
        _network_learn(g, views, y2a, y2b)
    if use_fo:
        if oracle:              # the true T_f of the true state
            tfa, tfb = _friction_torques(fp, x[4], x[2], x[5], x[3])
            drive[0] = -g[bs.ORACLE_GAIN] * (tfa - ost[0, TF])
            drive[1] = -g[bs.ORACLE_GAIN] * (tfb - ost[1, TF])
        else:
            drive[0], drive[1] = y2a, y2b
        _update_fo(ost, opr, qd, drive, dt)
    if use_do:
        _deadzone_learn(ua, y2a, dt, app[0], eff, g[bs.DZ_J], g[bs.DZ_MAX], st, 0)
        _deadzone_learn(ub, y2b, dt, app[1], eff, g[bs.DZ_J + 1], g[bs.DZ_MAX + 1], st, 1)


@njit(cache=True, inline='always')
def _network_output(g, views, y):
    """Return the RFNN's torque (36) of the squashed inputs (33): u_rfnn per joint."""
    w_i, mf, s_mf, w_ij, w_ko, w_f, o1p, o2p, xin, o1, netv, o2, theta, out, _ = views
    s, o = bs.INPUT_SCALE, bs.OUTPUT_SCALE     # the scales of (y1, ẏ1) of joint 1, then 2
    xin[0], xin[1] = math.tanh(y[0] / g[s]), math.tanh(y[2] / g[s + 1])
    xin[2], xin[3] = math.tanh(y[1] / g[s + 2]), math.tanh(y[3] / g[s + 3])
    _forward_pass(xin, w_i, o1p, w_ij, o2p, mf, s_mf, w_ko, w_f, o1, netv, o2, theta, out)
    return g[o] * out[0], g[o + 1] * out[1]


@njit(cache=True, inline='always')
def _network_learn(g, views, y2a, y2b):
    """RFNN.learn on the normalised y2 (60), about the last output."""
    w_i, mf, s_mf, w_ij, w_ko, w_f, o1p, o2p, xin, o1, netv, o2, theta, _, e = views
    e[0], e[1] = y2a / g[bs.Y2_SCALE], y2b / g[bs.Y2_SCALE + 1]
    _learn_step(e, g[bs.ETA_DT], g[bs.WF_LIMIT], xin, o1, netv, o2, theta, w_i, o1p, w_ij,
                o2p, mf, s_mf, w_ko, w_f)


@njit(cache=True)
def _deadzone_learn(u, y2, dt, applied, use_applied, J, d_max, st, i):
    """DeadzoneEstimator.update of joint i; st: d̂+, d̂−, ξ per joint (ξ NaN = None)."""
    p, n, xi = bs.D_PLUS + i, bs.D_MINUS + i, bs.XI + i
    sel = st[xi]
    if use_applied and applied != 0.0:
        sel = 1.0 if applied > 0.0 else 0.0
    if sel == 1.0:
        st[p] = min(d_max, max(0.0, st[p] - dt * J * y2))
    elif sel == 0.0:
        st[n] = min(d_max, max(0.0, st[n] + dt * J * y2))
    st[xi] = 1.0 if u >= 0.0 else 0.0


@njit(cache=True)
def _stabilising(g, r, y):
    """_Baseline._stabilising: v = q̈_d + s (Λ1 ẏ1 − Λ2 y2 + y1) per joint (19)."""
    s, L1, L2 = g[bl.SIGN], LAMBDA1, bl.LAMBDA2
    return (r[4] + s * (g[L1] * y[2] - g[L2] * y[4] + y[0]),
            r[5] + s * (g[L1 + 1] * y[3] - g[L2 + 1] * y[5] + y[1]))


@njit(cache=True)
def _model_torque(model, q1, q2, v1, v2, v):
    """M(q) v + C(q, q̇) + G(q) per joint of the arm ``model`` (m1, m2, L1, L2, g)."""
    mm = _mass_matrix(model, q2)
    cc = _coriolis(model, q2, v1, v2)
    gr = _gravity(model, q1, q2)
    mv = _matvec_nb(mm, v)
    return mv[0] + cc[0] + gr[0], mv[1] + cc[1] + gr[1]


@njit(cache=True, inline='always')
def _ct_lugre(g, model, z_hat, m, r, y, tau):
    """CTLuGreController.update (``pack``'s layout); τd into tau, ẑ advanced."""
    u_model = _model_torque(model, m[0], m[1], m[2], m[3], _stabilising(g, r, y))
    for i in range(2):
        o = bl.EXTRA + bl.LUGRE_STRIDE * i          # a, σ0, σ1, σ2, Ts, Tc, q̇s, k
        beta, zdot, f = _lugre_observer(m[2 + i], z_hat[i], y[4 + i], g[o], g[o + 1], g[o + 2],
                                        g[o + 3], g[o + 4], g[o + 5], g[o + 6], g[o + 7],
                                        g[bl.SIGN])
        tau[i] = _precompensate(u_model[i] + f, g[bl.D_PLUS + i], g[bl.D_MINUS + i], 0.0)
        z_hat[i] = _linear_step_nb(z_hat[i], beta, zdot + beta * z_hat[i], g[bl.DT])


@njit(cache=True, inline='always')
def _pid_ff(g, model, integral, r, y, tau):
    """PIDFFController.update (``pack``'s layout); τd into tau, the integral advanced."""
    s, dt = g[bl.SIGN], g[bl.DT]
    mm = _mass_matrix(model, r[1])
    gr = _gravity(model, r[0], r[1])
    ff = _matvec_nb(mm, (r[4], r[5]))
    for i in range(2):
        J, w, lim = (mm[0], mm[2])[i], g[bl.OMEGA + i], g[bl.I_LIMIT + i]
        ki = J * g[bl.OMEGA3 + i]
        fb = s * (3.0 * J * w * w * y[i] + 3.0 * J * w * y[2 + i])
        u_int = s * _pymin(_pymax(ki * integral[i], -lim), lim)
        u = ff[i] + gr[i] + fb + u_int
        bound = lim / ki
        integral[i] = _pymin(_pymax(integral[i] + y[i] * dt, -bound), bound)
        tau[i] = _precompensate(u, g[bl.D_PLUS + i], g[bl.D_MINUS + i], 0.0)


@njit(cache=True, inline='always')
def _ideal(g, arm, fp, dzw, x, m, r, y, tau):
    """IdealController.update: the plant's true ``arm``, T_f of the true state x, widths."""
    u_model = _model_torque(arm, m[0], m[1], m[2], m[3], _stabilising(g, r, y))
    tf = _friction_torques(fp, x[4], x[2], x[5], x[3])
    for i in range(2):
        tau[i] = _precompensate(u_model[i] + tf[i], dzw[i], dzw[2 + i], 0.0)


# -- the plant and the conditions (core/plant.py, core/conditions.py) -----------------------
@njit(cache=True)
def _plant_step(k, dt, ta, tb, x, xs, plant, cond, applied):
    """ArmPlant.step of step k in lockstep; False where it raises (the run diverged)."""
    _, arm, c, fp, loads, ev, dzw, n_sub, h, lim, step_load, sat = plant
    if not (-lim <= ta <= lim and -lim <= tb <= lim):       # plant.check_commands
        return False
    cf, _, _, fifo, head, d, lag, _ = cond
    if d:           # CommandDelay.step: the command pushed d steps ago acts
        i = head[0]
        ta, tb, fifo[i, 0], fifo[i, 1] = fifo[i, 0], fifo[i, 1], ta, tb
        head[0] = (i + 1) % d
    if sat[0] != math.inf or sat[1] != math.inf:    # plant.saturate: the drive's limit
        ca, cb = _pymax(-sat[0], _pymin(sat[0], ta)), _pymax(-sat[1], _pymin(sat[1], tb))
        applied[2], applied[3] = 1.0 if ca != ta else 0.0, 1.0 if cb != tb else 0.0
        ta, tb = ca, cb
    _apply_events(k, ev, arm, c, step_load)
    xs[:] = x
    if cf[CF_LAG_T] != 0.0:     # ArmPlant._step_lagged: the lag's mean output over each substep
        e, w = cf[CF_LAG_E], cf[CF_LAG_W]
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
    if cf[CF_MEASURED] == 1.0:
        _measure(cond, k, x)
    return True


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
def _joint_state(x, cond):
    """ArmPlant.joint_state: the measured state, or the true one without sensor conditions."""
    cf, meas = cond[0], cond[7]
    if cf[CF_MEASURED] == 1.0:
        return meas[0], meas[1], meas[2], meas[3]
    return x[0], x[1], x[2], x[3]


@njit(cache=True)
def _measure(cond, k, x):
    """JointSensor.measure of the state after step k into the measured state (cond[7])."""
    cf, sensor, noise, _, _, _, _, meas = cond
    q1, q2 = x[0], x[1]
    if cf[CF_NOISY] == 1.0:
        q1 += noise[k, 0]
        q2 += noise[k, 1]
    m1, m2 = _quantize(q1, cf[CF_STEP]), _quantize(q2, cf[CF_STEP])
    if cf[CF_ESTIMATE] == 0.0:
        w1, w2 = x[2], x[3]
    elif sensor[0] == 0.0:
        w1, w2 = sensor[3], sensor[4]
    else:
        d1, d2 = (m1 - sensor[1]) / cf[CF_DT], (m2 - sensor[2]) / cf[CF_DT]
        if cf[CF_ESTIMATE] == 1.0:
            w1, w2 = d1, d2
        else:
            a, p1, p2 = cf[CF_ALPHA], sensor[3], sensor[4]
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
