"""
Metrics of one run from its ``data`` dict: tracking, estimates, timing, diagnostics.

A ``data`` dict (signal name -> 1-D array, as :mod:`.figures` takes) comes from a bag
(:func:`recording_data`) or an in-process run (:func:`sim_data`), so ``rfnn analyze``'s
numbers for a bag equal :func:`compute_metrics`' on the run that wrote it; the true
estimated parameters come from :func:`true_parameters` alone. docs/analysis.md says what
each number means.
"""
from __future__ import annotations

import math
from pathlib import Path
import re

import numpy as np

from . import figures
from .arm_timing import controller_diagnostics, wall_times
from ..bag.reader import COMMANDS, JOINT_STATES, REF_POINT, SIGNALS, TRUE_SIGNALS
from ..core import effort
from ..core.control.base import rms
from ..core.control.registry import (DEADZONE_ESTIMATOR, FRICTION_OBSERVER, REGISTRY, RFNN,
                                     RFNN_WDFO, RFNN_WDO, RFNN_WFO)
from ..core.effort import CHATTER_HZ

DEFAULT_TRANSIENT = 0.5    # s
PAPER_TABLE3 = {           # MODEL.md, Table 3: RMS tracking error (rad), Case I
    RFNN: (3.0e-3, 2.62e-4), RFNN_WFO: (2.8e-3, 8.97e-6),
    RFNN_WDO: (3.72e-4, 2.62e-4), RFNN_WDFO: (1.73e-4, 2.93e-6),
}
TABLE3_MISS = 9.0          # decades charged for a diverged or missing Table 3 entry


def table3_distance(table: dict, miss: float = TABLE3_MISS) -> dict:
    """
    Return the distance of a Table 3 to the paper's: |log10(ours / paper)| per entry.

    Parameters
    ----------
    table : dict
        ``{controller: (rms link 1, rms link 2)}`` in rad for the controllers of
        :data:`PAPER_TABLE3` (inf or NaN: diverged).
    miss : float, optional
        The distance charged for a non-finite or non-positive entry.

    Returns
    -------
    dict
        ``worst`` (the largest) and ``mean`` over the entries, and ``entries``
        ``{controller: [link 1, link 2]}`` signed (positive: ours above the paper).

    """
    entries = {}
    for name, ours in table.items():
        entries[name] = [math.log10(x / p) if math.isfinite(x) and x > 0 else miss
                         for x, p in zip(ours, PAPER_TABLE3[name])]
    flat = [abs(v) for pair in entries.values() for v in pair]
    return {'worst': max(flat), 'mean': math.fsum(flat) / len(flat), 'entries': entries}


# (signal base, label, how the true value follows from the plant's parameters)
ESTIMATED_PARAMETERS = (
    ('sigma0_hat', 'σ̂0', 'sigma0'),
    ('sigma3_hat', 'σ̂3', 'sigma0 · sigma1'),
    ('sigma4_hat', 'σ̂4', 'sigma1 + sigma2'),
    ('a_hat', 'â', 'a'),
    ('d_plus_hat', 'd̂+', 'deadzone_plus'),
    ('d_minus_hat', 'd̂−', 'deadzone_minus'),
)
ESTIMATED_STATES = (('z_hat', 'z', 'ẑ'), ('Tf_hat', 'Tf', 'T̂f'))


def finite_or_none(x):
    """
    Return ``x`` as a float, or None when it is not a finite number (JSON's null).

    Parameters
    ----------
    x : float or numpy.floating or None
        A number.

    Returns
    -------
    float or None
        ``float(x)`` if finite, else None.

    """
    if x is None:
        return None
    x = float(x)
    return x if math.isfinite(x) else None


_f = finite_or_none     # the short name of this module's tables


def json_safe(obj):
    """
    Return ``obj`` with every non-finite float replaced by None, numpy scalars unwrapped.

    Parameters
    ----------
    obj : object
        Nested dicts, lists, tuples, numbers, numpy scalars and arrays, paths.

    Returns
    -------
    object
        The same structure, serializable by ``json.dumps(..., allow_nan=False)``.

    """
    if isinstance(obj, dict):
        return {k: json_safe(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [json_safe(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return json_safe(obj.tolist())
    if isinstance(obj, (bool, np.bool_)):
        return bool(obj)
    if isinstance(obj, (float, np.floating)):
        return finite_or_none(obj)
    if isinstance(obj, np.integer):
        return int(obj)
    if isinstance(obj, Path):
        return str(obj)
    return obj


# -- data from either source -------------------------------------------------------
def sim_data(result) -> dict:
    """
    Return an in-process SimResult as the ``data`` dict a bag gives.

    The only differences from ``result.signals``: ``tau_i`` of the last row is
    set to NaN, because no step was applied after the last state (the bag
    cannot know it either), and the drive's per-step clipping flags ``sat_i``
    are left out (a bag has only the plant's /diagnostics counts).

    Parameters
    ----------
    result : rfnn_control.core.simulation.SimResult
        The run.

    Returns
    -------
    dict
        Signal name -> float array, plus ``t``.

    """
    data = {'t': np.asarray(result.t, dtype=float)}
    data.update({k: np.asarray(v, dtype=float) for k, v in result.signals.items()})
    for j in (1, 2):
        tau = data[f'tau_{j}'].copy()
        if tau.size:
            tau[-1] = np.nan
        data[f'tau_{j}'] = tau
        data.pop(f'sat_{j}', None)      # the drive's flags: a bag has only /diagnostics' counts
    return data


def recording_data(rec) -> dict:
    """Return a Recording's arrays (without the reader's private entries)."""
    return {k: v for k, v in rec.data.items() if not k.startswith('_')}


# -- what the bag says about the run ----------------------------------------------------
def run_config(rec) -> tuple:
    """
    Return the run's parameters as the bag records them, and where they came from.

    Parameters
    ----------
    rec : rfnn_control.bag.reader.Recording
        The bag.

    Returns
    -------
    tuple
        ({node: {param: value}}, source): the recorded config (bag metadata),
        updated by /parameter_events; source '' when the bag holds neither.

    """
    config, sources = {}, []
    for node, params in (rec.metadata.get('config') or {}).items():
        config.setdefault(node, {}).update(params or {})
    if config:
        sources.append('recorded config (bag metadata)')
    if rec.parameters:
        for node, params in rec.parameters.items():
            config.setdefault(node, {}).update(params)
        sources.append('/parameter_events')
    return config, ' + '.join(sources)


def run_case(rec, override=None):
    """Return (case name, case definition, source): the recorded one, else ``--case``."""
    from ..core.params import load_cases
    name = override or rec.metadata.get('case')
    cfg, _ = run_config(rec)
    if not name:
        name = (cfg.get('plant_node') or {}).get('case')
    if not name:
        return None, None, 'unknown (no metadata; pass --case)'
    src = '--case' if override else 'recorded metadata'
    definition = rec.metadata.get('case_definition') if not override else None
    if definition is None:
        try:
            definition = load_cases().get(name)
            src += "; definition from the package's config/cases.yaml"
        except Exception:   # noqa: BLE001
            definition = None
    return name, definition, src


def case_events(definition) -> list:
    """Return [(t, label)] of a case's step-aligned events (Case III(i): impulse, mass change)."""
    out = []
    for e in (definition or {}).get('events') or []:
        if e.get('type') == 'impulse':
            out.append((float(e['t']),
                        f"impulse T_L{e.get('joint', '')} = {e.get('torque', '?')} Nm"))
        elif e.get('type') == 'mass_scale':
            out.append((float(e['t']), f"{e.get('mass', 'm')} × {e.get('factor', '?')}"))
        else:
            out.append((float(e.get('t', 0.0)), str(e.get('type'))))
    return out


def true_parameters(config: dict, case_definition) -> tuple:
    """
    Return the true values of the estimated parameters, from the plant's parameters.

    Parameters
    ----------
    config : dict
        {node: {param: value}} (:func:`run_config`).
    case_definition : dict or None
        The case's entry of config/cases.yaml (Case II scales the friction).

    Returns
    -------
    tuple
        ({signal base: (v1, v2) or None}, {signal base: why it is unknown}).

    """
    plant = (config or {}).get('plant_node') or {}
    need = ('sigma0', 'sigma1', 'sigma2', 'a', 'deadzone_plus', 'deadzone_minus')
    if not all(k in plant for k in need):
        why = ('unknown: the bag holds no plant parameters (no recorded config, '
               'no /parameter_events)')
        return ({b: None for b, _, _ in ESTIMATED_PARAMETERS},
                {b: why for b, _, _ in ESTIMATED_PARAMETERS})
    from ..core.plant import apply_case
    p = dict(plant)
    try:
        p = apply_case(p, case_definition or {})
    except Exception:   # noqa: BLE001 - a partial parameter set: use it unscaled
        pass
    s0, s1, s2 = (np.asarray(p[k], dtype=float) for k in ('sigma0', 'sigma1', 'sigma2'))
    out = {'sigma0_hat': tuple(s0), 'sigma3_hat': tuple(s0 * s1), 'sigma4_hat': tuple(s1 + s2),
           'a_hat': tuple(float(x) for x in p['a']),
           'd_plus_hat': tuple(map(float, p['deadzone_plus'])),
           'd_minus_hat': tuple(map(float, p['deadzone_minus']))}
    unknown = {}
    model = p.get('friction_model', 'elasto_plastic_constant_alpha')
    if model == 'lugre':
        out['a_hat'] = (1.0, 1.0)
    elif model == 'elasto_plastic':
        out['a_hat'] = None
        unknown['a_hat'] = ("unknown: the plant's α follows the adhesion map "
                            '(friction_model elasto_plastic)')
    return out, unknown


# the plant's real-arm conditions (core/conditions.py, docs/model.md) and their "off" value
CONDITIONS_OFF = {'encoder_counts_per_rev': 0, 'velocity_estimate': 'true',
                  'position_noise_std': 0.0, 'command_delay_steps': 0, 'actuator_lag_s': 0.0,
                  'drive_torque_limit': [0.0, 0.0]}
IDEAL_CONDITIONS = 'ideal sensor, no delay'
SENSOR_CONDITIONS = ('encoder_counts_per_rev', 'velocity_estimate', 'position_noise_std')


def _is_off(name, value) -> bool:
    if name == 'velocity_estimate':
        return value is True or str(value).lower() == 'true'
    if isinstance(value, (list, tuple)):        # per joint, 0 = none
        return all(_is_off(name, v) for v in value)
    try:
        return float(value) == 0.0
    except (TypeError, ValueError):
        return False


def _describe_condition(name, p, dt) -> str:
    """One condition in words, e.g. 'encoder 4096 counts/rev (1.53e-03 rad)'."""
    v = p[name]
    try:
        if name == 'encoder_counts_per_rev':
            return f'encoder {int(v)} counts/rev ({2 * math.pi / int(v):.3g} rad resolution)'
        if name == 'velocity_estimate':
            if str(v) == 'filtered':
                hz = float(p.get('velocity_filter_hz', math.nan))
                return f'velocity: backward difference through a {hz:g} Hz first-order low-pass'
            if str(v) == 'difference':
                return 'velocity: backward difference of the measured angles'
        if name == 'position_noise_std':
            return f"position noise σ = {float(v):g} rad (seed {p.get('noise_seed', '?')})"
        if name == 'command_delay_steps':
            return f'command delay {int(v)} step(s) ({int(v) * dt * 1e3:g} ms)'
        if name == 'actuator_lag_s':
            return f'actuator lag T = {float(v) * 1e3:g} ms'
        if name == 'drive_torque_limit':
            limits = ' / '.join(f'{float(x):g}' if x else 'none' for x in v)
            return f'drive torque limits {limits} N·m (clipped)'
    except (TypeError, ValueError, ZeroDivisionError):
        pass
    return f'{name} = {v!r}'


def run_conditions(config: dict, source: str = '', dt: float = 1e-3) -> dict:
    """
    Return the real-arm conditions in force in a run, from its recorded config.

    Parameters
    ----------
    config : dict
        {node: {param: value}} as :func:`run_config` returns it.
    source : str, optional
        Where ``config`` came from ('' when the bag holds none).
    dt : float, optional
        Sample period (s), to state a command delay in ms.

    Returns
    -------
    dict
        ``summary``: one line, "ideal sensor, no delay", the conditions in
        force in words, or "unknown ..." without a recorded plant config;
        ``ideal`` (None when unknown); ``ideal_sensor``: /joint_states carries
        the true position and velocity (None when unknown); ``in_force``
        {param: value} of the conditions that are on, with their qualifiers
        (``velocity_filter_hz``, ``noise_seed``); ``not_recorded``: condition
        parameters the config lacks (taken at their default, off); ``source``.

    """
    plant = (config or {}).get('plant_node') or {}
    if not plant:
        return {'summary': 'unknown (the bag holds no plant config: no recorded config, '
                           'no /parameter_events)',
                'ideal': None, 'ideal_sensor': None, 'in_force': {},
                'not_recorded': list(CONDITIONS_OFF), 'source': source or 'none in the bag'}
    on = [k for k in CONDITIONS_OFF if k in plant and not _is_off(k, plant[k])]
    in_force = {k: plant[k] for k in on}
    if 'velocity_estimate' in on and str(plant['velocity_estimate']) == 'filtered':
        in_force['velocity_filter_hz'] = plant.get('velocity_filter_hz')
    if 'position_noise_std' in on:
        in_force['noise_seed'] = plant.get('noise_seed')
    missing = [k for k in CONDITIONS_OFF if k not in plant]
    summary = '; '.join(_describe_condition(k, plant, dt) for k in on) or IDEAL_CONDITIONS
    if missing:
        summary += f" ({', '.join(missing)} not recorded: taken as off, the default)"
    return {'summary': summary, 'ideal': not on,
            'ideal_sensor': not any(k in on for k in SENSOR_CONDITIONS),
            'in_force': in_force, 'not_recorded': missing, 'source': source}


def _geometry(config):
    for node in ('plant_node', 'trajectory_node', 'controller_node'):
        p = (config or {}).get(node) or {}
        if 'L1' in p and 'L2' in p:
            return float(p['L1']), float(p['L2']), f'config ({node})'
    return 1.0, 0.8, 'assumed (Table 1: L1 = 1 m, L2 = 0.8 m; not in the bag)'


# -- metrics ----------------------------------------------------------------------
TRACKING_SOURCES = {
    'true': 'q_d − q of the true state (reference trajectory and q_true on /plant/true_signals)',
    'measured': 'q_d − q (reference trajectory and the measured position on /joint_states)',
    'y1': "y1 of the controller's signals (no q or no q_d recorded)",
}


def tracking_error(data: dict, joint: int):
    """
    Return the tracking error y1 = q_d − q (eq. 14) of one joint and where q came from.

    With the plant's sensor conditions on, /joint_states carries the measured
    position; the true one is ``q_true_i`` of /plant/true_signals, which
    :meth:`rfnn_control.core.simulation.SimResult.error` uses too.

    Parameters
    ----------
    data : dict
        Signal name -> array (:func:`recording_data` or :func:`sim_data`).
    joint : int
        1 or 2.

    Returns
    -------
    tuple
        (error array or None, one of the keys of ``TRACKING_SOURCES`` or None).

    """
    qr = figures._get(data, f'qref_{joint}')
    for name, kind in ((f'q_true_{joint}', 'true'), (f'q_{joint}', 'measured')):
        q = figures._get(data, name)
        if q is not None and qr is not None:
            return qr - q, kind
    y1 = figures._get(data, f'y1_{joint}')
    return (y1, 'y1') if y1 is not None else (None, None)


def true_state_data(data: dict) -> dict:
    """Return ``data`` with q_i, qd_i replaced by the true state where it is recorded."""
    out = dict(data)
    for j in (1, 2):
        for meas, true in ((f'q_{j}', f'q_true_{j}'), (f'qd_{j}', f'qd_true_{j}')):
            if figures._get(data, true) is not None:
                out[meas] = data[true]
    return out


def _peak_time(data, e, mask):
    """Return the time (s) of the largest |e| within ``mask``, None if there is none."""
    a = np.where(mask & np.isfinite(e), np.abs(e), -1.0)
    if not a.size or a.max() < 0:
        return None
    return _f(np.asarray(data['t'], dtype=float)[int(np.argmax(a))])


def _stats(x, mask):
    x = np.asarray(x, dtype=float)
    v = x[mask & np.isfinite(x)]
    if v.size == 0:
        return None, None
    return rms(v), float(np.max(np.abs(v)))


def compute_metrics(data: dict, *, transient: float = DEFAULT_TRANSIENT,
                    true_params: dict | None = None, L1: float = 1.0, L2: float = 0.8,
                    controller: str | None = None, bounds: dict | None = None) -> dict:
    """
    Return the tracking, effort and estimate metrics of one run from a ``data`` dict.

    RMS and max are over every step where the signal exists (the whole run) and
    over the steps with t ≥ ``transient``.

    Parameters
    ----------
    data : dict
        Signal name -> array (:func:`recording_data` or :func:`sim_data`).
    transient : float, optional
        Seconds excluded from the after-transient numbers.
    true_params : dict, optional
        True values of the estimated parameters (:func:`true_parameters`).
    L1, L2 : float, optional
        Link lengths (m) of the Cartesian error.
    controller : str, optional
        The controller that ran (marks the estimates it does not adapt).
    bounds : dict, optional
        The estimates' projection bounds (:func:`estimate_bounds`): an
        estimate that reaches one is marked as pumped to it.

    Returns
    -------
    dict
        {"transient_s", "tracking", "effort", "estimates", "computed",
        "not_computed"} (docs/analysis.md).

    """
    t = np.asarray(data['t'], dtype=float)
    masks = (np.ones_like(t, dtype=bool), t >= transient - 1e-9)   # whole run, after transient
    computed, not_computed = [], {}
    out = {'transient_s': transient}
    out['tracking'] = _tracking_metrics(data, masks, L1, L2, computed, not_computed)
    out['effort'] = _effort_metrics(data, masks, computed, not_computed)
    out['estimates'] = _estimate_metrics(data, masks, true_params or {}, controller,
                                         computed, not_computed)
    _mark_bounds(data, out['estimates'], bounds or {})
    out['computed'], out['not_computed'] = computed, not_computed
    return out


def _tracking_metrics(data, masks, L1, L2, computed, not_computed) -> dict:
    whole, after = masks
    tracking, kinds, measured = {}, [], {}
    for j in (1, 2):
        e, kind = tracking_error(data, j)
        if e is None:
            continue
        if kind not in kinds:
            kinds.append(kind)
        q, qr = figures._get(data, f'q_{j}'), figures._get(data, f'qref_{j}')
        if kind == 'true' and q is not None:
            # what the controller saw: differs from the true error under sensor conditions
            mr, mm = _stats(qr - q, whole)
            measured[f'joint{j}'] = {'rms': _f(mr), 'max_abs': _f(mm)}
        r, m = _stats(e, whole)
        ra, ma = _stats(e, after)
        n = int(np.isfinite(e).sum())
        tracking[f'joint{j}'] = {'rms': _f(r), 'max_abs': _f(m), 'rms_after_transient': _f(ra),
                                 'max_abs_after_transient': _f(ma), 'samples': n,
                                 'final': _f(e[np.isfinite(e)][-1]) if n else None,
                                 'peak_after_transient_t_s': _peak_time(data, e, after)}
    if not tracking:
        not_computed['tracking error'] = ('needs q (/joint_states) and q_d '
                                          '(/reference/joint_trajectory), '
                                          'or y1 (/rfnn_controller/signals)')
        return tracking
    tracking['source'] = '; '.join(TRACKING_SOURCES[k] for k in kinds)
    tracking['true_state'] = kinds == ['true']
    if measured:
        tracking['measured'] = measured
    if 'measured' in kinds:
        tracking['note'] = ('/plant/true_signals holds no q_true: the error is of the measured '
                            'position on /joint_states, the true one only with an ideal sensor')
    computed.append('tracking error')
    q1, q2, xr, yr = (figures._get(true_state_data(data), n)
                      for n in ('q_1', 'q_2', 'xref', 'yref'))
    if all(a is not None for a in (q1, q2, xr, yr)):
        x, y = figures.forward_kinematics(L1, L2, q1, q2)
        ce = np.hypot(xr - x, yr - y)
        r, m = _stats(ce, whole)
        ra, ma = _stats(ce, after)
        tracking['cartesian'] = {'rms_m': _f(r), 'max_m': _f(m), 'rms_after_transient_m': _f(ra),
                                 'max_after_transient_m': _f(ma), 'L1': L1, 'L2': L2}
        computed.append('Cartesian error')
    else:
        not_computed['Cartesian error'] = ('needs q (/joint_states) and (x_d, y_d) '
                                           '(/reference/point)')
    return tracking


EFFORT_SIGNALS = (   # (kind, signal base, what it is); the first found of a kind is used
    ('commanded', 'cmd', 'τd sent on /effort_controller/commands'),
    ('commanded', 'tau_d', "τd from the controller's signals"),
    ('applied', 'tau', 'τ after the deadzone (/joint_states effort)'),
    ('controller_u', 'u', 'u before the deadzone precompensation (signals)'),
)


def _effort_metrics(data, masks, computed, not_computed) -> dict:
    whole, after = masks
    effort = {}
    for kind, base, what in EFFORT_SIGNALS:
        if kind in effort:
            continue
        entry = {}
        for j in (1, 2):
            v = figures._get(data, f'{base}_{j}')
            if v is None:
                continue
            r, p = _stats(v, whole)
            ra, pa = _stats(v, after)
            entry[f'joint{j}'] = {'rms': _f(r), 'peak': _f(p), 'rms_after_transient': _f(ra),
                                  'peak_after_transient': _f(pa)}
        if entry:
            entry['source'] = what
            effort[kind] = entry
            if kind == 'commanded':
                _chatter(entry, data, after)
                entry['columns'] = study_columns(data, after)
    if effort:
        computed.append('control effort')
    else:
        not_computed['control effort'] = ('needs /effort_controller/commands or /joint_states '
                                          'effort')
    return effort


def study_columns(data: dict, after) -> dict:
    """
    Return the effort columns of a study row (``effort.EFFORT_COLUMNS``) from a ``data`` dict.

    The command is ``cmd_i`` (``tau_d_i`` without it), the applied torque
    ``tau_i``, the angles the true ones where recorded; ``sat_i`` (the
    drive's clipping, an in-process run) is not in a bag: its fractions are
    None there.

    Parameters
    ----------
    data : dict
        Signal name -> array (:func:`recording_data` or :func:`sim_data`).
    after : numpy.ndarray
        The mask of the steps after the transient.

    Returns
    -------
    dict
        Column -> value (None where not computable), as a study row has them.

    """
    t = np.asarray(data['t'], dtype=float)
    dt = float(np.median(np.diff(t))) if len(t) > 1 else math.nan
    td = true_state_data(data)
    cmd = [figures.commanded(data, j) for j in (1, 2)]
    app = [figures._get(data, f'tau_{j}') for j in (1, 2)]
    q = [figures._get(td, f'q_{j}') for j in (1, 2)]
    if any(x is None for x in (*cmd, *app, *q)) or not len(t) > 1:
        return {}
    sat = [figures._get(data, f'sat_{j}') for j in (1, 2)]
    recorded = all(x is not None for x in sat)
    k0 = int(np.argmax(after)) if np.any(after) else len(t)
    cols = effort.effort_metrics(cmd, app, q, sat if recorded else (np.zeros(len(t)),) * 2,
                                 dt, k0)
    if not recorded:
        for k in ('saturated_fraction', 'saturated_fraction_1', 'saturated_fraction_2'):
            cols[k] = None
    return {k: (v if isinstance(v, bool) else _f(v)) for k, v in cols.items()}


def _chatter(entry, data, after):
    """Add the high-frequency share of the commanded torque after the transient."""
    t = np.asarray(data['t'], dtype=float)
    if len(t) < 2:
        return
    dt = float(np.median(np.diff(t)))
    for j in (1, 2):
        v = figures.commanded(data, j)
        if f'joint{j}' in entry and v is not None:
            entry[f'joint{j}']['hf_share_after_transient'] = _f(
                effort.high_frequency_share(v[after], dt))
    entry['hf_split_hz'] = CHATTER_HZ


def _estimate_metrics(data, masks, tp, controller, computed, not_computed) -> dict:
    known = REGISTRY.get(controller) if controller else None
    # which estimates the controller adapts (None: not one of the backstepping law's)
    variant = None if known is None or not known.paper else known.features
    estimates = {}
    for base, _, _ in ESTIMATED_PARAMETERS:
        for j in (1, 2):
            v = figures._get(data, f'{base}_{j}')
            if v is None:
                continue
            e = _parameter_estimate(v, masks[1], (tp.get(base) or (None, None))[j - 1])
            if variant is not None:
                adapted = (DEADZONE_ESTIMATOR if base.startswith('d_')
                           else FRICTION_OBSERVER) in variant
                if not adapted:
                    e['note'] = f'not adapted by {controller} (held at its initial value)'
                    e['adapted'] = False
            estimates[f'{base}_{j}'] = e
    for hat, true, _ in ESTIMATED_STATES:
        for j in (1, 2):
            h = figures._get(data, f'{hat}_{j}')
            if h is not None:
                estimates[f'{hat}_{j}'] = _state_estimate(h, figures._get(data, f'{true}_{j}'),
                                                          masks[1])
    if estimates:
        computed.append('estimates')
    else:
        not_computed['estimates'] = 'needs /rfnn_controller/signals'
    return estimates


def estimate_bounds(config: dict) -> dict:
    """
    Return the projection bounds of the estimates from a run's controller config.

    Parameters
    ----------
    config : dict
        ``{node: {param: value}}`` (a recorded or validated config).

    Returns
    -------
    dict
        ``{'d_plus_hat_1': (0, d_max_1), ...}``: the deadzone widths' [0, d_max]
        of (46), and σ̂0, σ̂3, σ̂4 onto ``estimate_bounds`` × their initial value;
        empty where the config does not say.

    """
    c = (config or {}).get('controller_node') or {}
    out = {}
    for j in (1, 2):
        if c.get('d_max') is not None:
            for side in ('plus', 'minus'):
                out[f'd_{side}_hat_{j}'] = (0.0, float(c['d_max'][j - 1]))
        lo_hi = c.get('estimate_bounds')
        for base in ('sigma0_hat', 'sigma3_hat', 'sigma4_hat'):
            x0 = c.get(f'{base}0')
            if lo_hi is not None and x0 is not None:
                out[f'{base}_{j}'] = (lo_hi[0] * x0[j - 1], lo_hi[1] * x0[j - 1])
    return out


PUMPED = 1e-3   # an estimate within this share of a bound's size is at the bound


def _mark_bounds(data, estimates, bounds):
    """Mark each adapted estimate that reached a projection bound (its law pumped it there)."""
    t = np.asarray(data['t'], dtype=float)
    for name, (lo, hi) in bounds.items():
        e, v = estimates.get(name), figures._get(data, name)
        if e is None or v is None or not e.get('adapted', True) or e['max_excursion'] == 0:
            continue
        tol = PUMPED * max(abs(hi), abs(lo), 1e-12)
        at = np.isfinite(v) & ((v >= hi - tol) | ((v <= lo + tol) & (e['initial'] > lo + tol)))
        if at.any():
            k = int(np.argmax(at))
            e['at_bound'] = {'bound': _f(hi if v[k] >= hi - tol else lo), 't_s': _f(t[k]),
                             'share_of_run': _f(at.mean())}
            e['note'] += (f"; pumped to its bound {e['at_bound']['bound']:.4g} at "
                          f't = {t[k]:.3g} s ({100 * at.mean():.2g} % of the run there)')


def _parameter_estimate(v, after, tv) -> dict:
    """Return initial, final and mean of an estimated parameter; ``tv`` is its true value."""
    fin = v[np.isfinite(v)]
    late = after & np.isfinite(v)
    e = {'initial': _f(fin[0]), 'final': _f(fin[-1]), 'mean': _f(np.mean(fin)),
         'mean_after_transient': _f(np.mean(v[late])) if late.any() else None,
         'max_excursion': _f(np.max(np.abs(fin - fin[0]))),
         'true': _f(tv) if tv is not None else 'unknown'}
    if tv is not None and tv != 0:
        e['final_relative_error'] = _f((fin[-1] - tv) / tv)
    e['note'] = estimate_note(e)
    return e


STILL = 0.02    # an estimate that never leaves ±2 % of its start "stays near its start"


def estimate_note(e: dict) -> str:
    """
    Say in words what an estimated parameter did: stayed near its start, or moved.

    Parameters
    ----------
    e : dict
        ``initial``, ``final``, ``max_excursion`` and ``true`` (a number or why
        not), as :func:`compute_metrics` gives them.

    Returns
    -------
    str
        One clause, e.g. "within 0.3 % of its start throughout; 20 % below the true value".

    """
    x0, x1, moved, tv = e['initial'], e['final'], e['max_excursion'], e['true']
    if moved == 0:
        words = f'never left its start ({x0:.4g})'
    elif x0 and moved <= STILL * abs(x0):
        words = f'within {100 * moved / abs(x0):.2g} % of its start throughout'
    else:
        words = f'moved from {x0:.4g} to {x1:.4g}'
    if isinstance(tv, (int, float)):
        if tv:
            rel = (x1 - tv) / abs(tv)
            words += (f'; ends {100 * abs(rel):.2g} % {"above" if rel > 0 else "below"} the '
                      'true value' if abs(rel) >= 0.005 else '; ends at the true value')
        else:
            words += f'; true value 0, ends at {x1:.3g}'
    return words


def _state_estimate(h, tv, after) -> dict:
    """Return final and mean of an estimated state (ẑ, T̂f), and its error against ``tv``."""
    fin = h[np.isfinite(h)]
    e = {'final': _f(fin[-1]), 'mean': _f(np.mean(fin))}
    if tv is None:
        e['true'] = 'unknown (/plant/true_signals not recorded)'
        return e
    both = np.isfinite(h) & np.isfinite(tv)
    tfin = tv[both]
    d = h - tv
    r, m = _stats(d, both)
    ra, _ = _stats(d, both & after)
    e.update({'true_final': _f(tfin[-1]) if tfin.size else None,
              'true_mean': _f(np.mean(tfin)) if tfin.size else None,
              'rms_error': _f(r), 'max_abs_error': _f(m), 'rms_error_after_transient': _f(ra)})
    return e


def _dist(x):
    x = np.asarray(x, dtype=float)
    if x.size == 0:
        return None
    return {'mean': _f(np.mean(x)), 'std': _f(np.std(x)), 'min': _f(np.min(x)),
            'p50': _f(np.percentile(x, 50)), 'p99': _f(np.percentile(x, 99)), 'max': _f(np.max(x))}


def timing_metrics(rec) -> dict:
    """
    Return the rates, stamp regularity, latencies and message counts of a Recording.

    Parameters
    ----------
    rec : rfnn_control.bag.reader.Recording
        The bag.

    Returns
    -------
    dict
        ``dt_s``, ``messages_per_topic`` and, where recorded, ``joint_states``,
        ``commands``, ``signals``, ``true_signals``, ``reference_point`` and
        ``plant_diagnostics`` (docs/analysis.md).

    """
    dt_ns = rec.dt * 1e9
    out = {'dt_s': rec.dt, 'messages_per_topic': dict(sorted(rec.counts.items()))}
    js = rec.timing.get(JOINT_STATES)
    if js is not None and len(js['k']):
        # wall clock: the publish times (the plant's send times; log times are sim time)
        k, st, lg = js['k'], js['stamp_ns'], wall_times(js)
        uk = np.unique(k)
        span = int(k.max() - k.min() + 1)
        d_stamp = np.diff(np.sort(st))
        d_log = np.diff(lg)
        entry = {
            'count': int(len(k)), 'first_step': int(k.min()), 'last_step': int(k.max()),
            'sim_duration_s': _f((k.max() - k.min()) * rec.dt),
            'missing_steps': int(span - len(uk)), 'duplicate_stamps': int(len(k) - len(uk)),
            'stamps_off_grid': int(np.sum(np.abs(st - np.round(st / dt_ns) * dt_ns) > 0.5)),
            'rate_sim_hz': _f(1e9 / np.mean(d_stamp)) if d_stamp.size else None,
            'stamp_jitter_ns': ({'std': _f(np.std(d_stamp - dt_ns)),
                                 'max_abs': _f(np.max(np.abs(d_stamp - dt_ns)))}
                                if d_stamp.size else None),
        }
        if d_log.size and lg[-1] > lg[0]:
            wall = (lg[-1] - lg[0]) / 1e9
            entry['rate_wall_hz'] = _f((len(lg) - 1) / wall)
            entry['publish_interval_us'] = _dist(d_log / 1e3)
            entry['real_time_factor'] = _f((st.max() - st.min()) / 1e9 / wall)
        out['joint_states'] = entry
    cm = rec.timing.get(COMMANDS)
    if cm is not None:
        entry = {'count': int(len(cm['log_ns']))}
        if js is not None and 'k' in cm:
            state_wall = dict(zip(js['k'].tolist(), wall_times(js).tolist()))
            pairs = [(lt, state_wall[k]) for lt, k in zip(wall_times(cm).tolist(),
                                                          cm['k'].tolist()) if k in state_wall]
            if pairs:
                lat = np.array([a - b for a, b in pairs], dtype=float) / 1e3
                entry['turnaround_us'] = _dist(lat)
                entry['turnaround_note'] = (
                    'publish time of the command for step k minus that of state k (the DDS '
                    'source timestamps: delivery to the controller plus its computation; '
                    "the plant's own measurement is under plant_diagnostics)")
        out['commands'] = entry
    for topic, key in ((SIGNALS, 'signals'), (TRUE_SIGNALS, 'true_signals'),
                       (REF_POINT, 'reference_point')):
        tm = rec.timing.get(topic)
        if tm is not None:
            k = tm['k']
            out[key] = {'count': int(len(k)), 'first_step': int(k.min()),
                        'last_step': int(k.max()),
                        'missing_steps': int(k.max() - k.min() + 1 - len(np.unique(k)))}
    out['plant_diagnostics'] = diagnostics_summary(rec.diagnostics)
    out['controller'] = controller_diagnostics(rec)
    out['outages'] = outages(rec)
    if rec.clock is not None:
        out['clock'] = rec.clock
        if 'joint_states' in out:     # the arm's stamps are on no grid
            out['joint_states']['stamps_off_grid'] = 'not applicable (time_base clock)'
    return out


# the plant's ``last_outage`` text (ros/plant/stepping.py, _outage_end)
_OUTAGE_TEXT = re.compile(r'([0-9.]+) s without commands \(tripped at k=(-?[0-9]+)\), '
                          r'the arm moved at most ([0-9.]+) mrad')
DEFAULT_WATCHDOG_TIMEOUT = 0.05   # s, config/paper.yaml plant_node.watchdog_timeout


def diagnostics_outages(diags, dt: float) -> dict:
    """
    Return every outage the plant's diagnostics reported, in order.

    Each change of ``watchdog_trips`` brings a new ``last_outage`` text; a
    jump by more than one means outages ended between two diagnostics
    messages and only the last of them is described.

    Parameters
    ----------
    diags : list
        ``Recording.diagnostics``: [(log_time_ns, {status: {key: value}})].
    dt : float
        The step (s), to turn the tripped-at step into sim time.

    Returns
    -------
    dict
        ``trips`` (the last count reported, None if never), ``missed`` (outages
        counted but not described) and ``rows``: tripped_at_k, tripped_at_t_s,
        length_s, max_excursion_mrad, reported_at_s (log time since the first
        diagnostics message), text.

    """
    rows, trips, missed, t0 = [], None, 0, diags[0][0] if diags else 0
    for log_ns, status in diags:
        for values in status.values():
            if 'watchdog_trips' not in values:
                continue
            try:
                n = int(values['watchdog_trips'])
            except ValueError:
                continue
            if n > (trips or 0):
                missed += n - (trips or 0) - 1
                rows.append(_outage_row(values.get('last_outage', ''), dt, log_ns - t0))
            trips = n if trips is None else max(trips, n)
    return {'trips': trips, 'missed': missed, 'rows': rows}


def _outage_row(text: str, dt: float, reported_ns: int) -> dict:
    m = _OUTAGE_TEXT.search(text)
    if m is None:
        return {'text': text, 'reported_at_s': _f(reported_ns / 1e9)}
    k0 = int(m.group(2))
    return {'tripped_at_k': k0, 'tripped_at_t_s': _f(k0 * dt), 'length_s': float(m.group(1)),
            'max_excursion_mrad': float(m.group(3)), 'reported_at_s': _f(reported_ns / 1e9),
            'text': text}


def command_gaps(rec, timeout: float) -> list:
    """
    Return the silences of ``/effort_controller/commands`` longer than ``timeout``.

    From the commands' wall-clock (publish) times, with the arm's motion
    over each silence from ``/joint_states`` (on the step grid).

    Parameters
    ----------
    rec : rfnn_control.bag.reader.Recording
        The bag.
    timeout : float
        Wall seconds without a command that count as an outage (the plant's
        ``watchdog_timeout``).

    Returns
    -------
    list of dict
        last_command_k, resumed_at_k (the steps the commands either side of
        the silence answer; None if unknown), start_s / resumed_at_s (wall
        time since the bag's first command), length_s and, where the joint
        states cover it, max_excursion_mrad = [joint 1, joint 2]: the largest
        |q_i(k) − q_i(last_command_k)| up to resumed_at_k.

    """
    cm = rec.timing.get(COMMANDS)
    if cm is None or len(cm['log_ns']) < 2:
        return []
    lg, ks = wall_times(cm), cm['k']
    js = rec.timing.get(JOINT_STATES)
    out = []
    for i in np.flatnonzero(np.diff(lg) > timeout * 1e9):
        k1, k2 = int(ks[i]), int(ks[i + 1])
        if js is not None and len(js['k']):    # a command matched to no step: the states around
            k1 = k1 if k1 >= 0 else _state_k(js, lg[i], 'right', -1)
            k2 = k2 if k2 >= 0 else _state_k(js, lg[i + 1], 'left', 0)
        row = {'last_command_k': k1 if k1 >= 0 else None,
               'resumed_at_k': k2 if k2 >= 0 else None,
               'start_s': _f((lg[i] - lg[0]) / 1e9), 'resumed_at_s': _f((lg[i + 1] - lg[0]) / 1e9),
               'length_s': _f((lg[i + 1] - lg[i]) / 1e9), 'max_excursion_mrad': None}
        if k1 >= 0 and k2 > k1:
            row['max_excursion_mrad'] = _excursion(rec, k1, k2)
        out.append(row)
    return out


def _state_k(js, wall_ns, side: str, offset: int) -> int:
    """Return the step of the state published last before / first after ``wall_ns`` (-1: none)."""
    order = np.argsort(wall_times(js), kind='stable')
    i = int(np.searchsorted(wall_times(js)[order], wall_ns, side=side)) + offset
    return int(js['k'][order][i]) if 0 <= i < len(order) else -1


def _excursion(rec, k1: int, k2: int):
    sel = (rec.k >= k1) & (rec.k <= k2)
    at = np.flatnonzero(rec.k == k1)
    if not at.size or not rec.has('q_1', 'q_2'):
        return None
    res = []
    for name in ('q_1', 'q_2'):
        q = rec.data[name]
        d = np.abs(q[sel] - q[at[0]])
        res.append(_f(np.nanmax(d) * 1e3) if np.isfinite(d).any() else None)
    return res


def outages(rec) -> dict:
    """
    Return every outage of a run: as the plant reported it, and as the bag shows it.

    Parameters
    ----------
    rec : rfnn_control.bag.reader.Recording
        The bag.

    Returns
    -------
    dict
        ``watchdog_timeout_s`` (from the recorded config, else the default),
        ``diagnostics`` (:func:`diagnostics_outages`; a row whose tripped-at
        step lies in a command gap also gets that gap's resumed_at_k,
        resumed_at_t_s and excursion_per_joint_mrad), ``command_gaps``
        (:func:`command_gaps`) and ``count``: the outages found (the larger
        of the two counts).

    """
    plant = (rec.metadata.get('config') or {}).get('plant_node') or {}
    try:
        timeout = float(plant.get('watchdog_timeout', DEFAULT_WATCHDOG_TIMEOUT))
    except (TypeError, ValueError):
        timeout = DEFAULT_WATCHDOG_TIMEOUT
    diag = diagnostics_outages(rec.diagnostics, rec.dt)
    gaps = command_gaps(rec, timeout)
    for row in diag['rows']:     # the plant's report + the bag's view of the same silence
        k0 = row.get('tripped_at_k')
        for g in gaps:
            if k0 is not None and None not in (g['last_command_k'], g['resumed_at_k']) \
                    and g['last_command_k'] <= k0 <= g['resumed_at_k']:
                row['resumed_at_k'] = g['resumed_at_k']
                row['resumed_at_t_s'] = _f(g['resumed_at_k'] * rec.dt)
                row['excursion_per_joint_mrad'] = g['max_excursion_mrad']
                break
    return {'watchdog_timeout_s': timeout, 'diagnostics': diag, 'command_gaps': gaps,
            'count': max(len(diag['rows']) + diag['missed'], len(gaps))}


def diagnostics_summary(diags) -> dict | None:
    """Return the plant's own report: the last status, and every numeric latency key over time."""
    if not diags:
        return None
    last = diags[-1][1]
    series = {}
    for _, d in diags:
        for name, values in d.items():
            for key, value in values.items():
                if 'latency' in key.lower():
                    try:
                        series.setdefault(f'{name}/{key}', []).append(float(value))
                    except ValueError:
                        pass
    latency = {}
    for k, v in series.items():
        ok = [x for x in v if math.isfinite(x)]    # the plant reports NaN before a first value
        latency[k] = {'last': _f(v[-1]), 'max': _f(max(ok)) if ok else None,
                      'mean': _f(float(np.mean(ok))) if ok else None, 'reports': len(ok)}
    return {'count': len(diags), 'last_status': last,
            'command_latency': latency or 'not reported (lockstep, or no latency keys)'}


def saturation_from_diagnostics(columns: dict, diags) -> None:
    """
    Fill a bag's saturated fractions from the plant's last /diagnostics counters, in place.

    A bag has no per-step clipping flags; the plant node reports the steps
    its drive limit clipped (``saturated_steps``, ``_1``, ``_2``) and its
    ``step`` at 1 Hz wall, so the fractions are as of the last report.

    Parameters
    ----------
    columns : dict
        ``effort.commanded.columns`` of :func:`compute_metrics`.
    diags : list
        The recording's diagnostics, (stamp, {name: {key: value}}) in order.

    """
    if not columns or columns.get('saturated_fraction') is not None:
        return
    for _, d in reversed(diags or []):
        for values in d.values():
            if 'saturated_steps' in values and float(values.get('step', 0)) > 0:
                n = float(values['step'])
                for suffix in ('', '_1', '_2'):
                    columns[f'saturated_fraction{suffix}'] = _f(
                        float(values[f'saturated_steps{suffix}']) / n)
                columns['saturated_source'] = f"/diagnostics at step {values['step']}"
                return
