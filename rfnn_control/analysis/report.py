"""
``rfnn analyze`` and ``rfnn compare``: metrics, the paper's figures and a report from bags alone.

:func:`analyze_recording` and :func:`compare_recordings` write the files docs/analysis.md
("What is written") lists; the numbers come from :mod:`.metrics`, the pages from
:mod:`.report_pages`, and the command line is :mod:`rfnn_control.tools.report_cli`.
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from . import figures
from .metrics import (_f, _geometry, case_events, compute_metrics, DEFAULT_TRANSIENT,
                      estimate_bounds, json_safe, PAPER_TABLE3, recording_data, run_case,
                      run_conditions, run_config, saturation_from_diagnostics, sim_data,
                      timing_metrics, tracking_error, true_parameters, true_state_data)
from .report_pages import analyze_page, compare_page


# -- analyze ------------------------------------------------------------------------
def analyze_recording(rec, out_dir, *, transient=DEFAULT_TRANSIENT, case=None, check_sim=False,
                      draw=True) -> dict:
    """
    Write metrics.json, report.md, report.html and (``draw``) the figures of one Recording.

    Parameters
    ----------
    rec : rfnn_control.bag.reader.Recording
        The bag as read by :func:`rfnn_control.bag.reader.read_bag`.
    out_dir : str or pathlib.Path
        Output directory (created).
    transient : float, optional
        Seconds excluded from the after-transient numbers.
    case : str, optional
        The case when the bag does not record it.
    check_sim : bool, optional
        Also re-run the recorded case in-process and compare the numbers.
    draw : bool, optional
        Draw the figures.

    Returns
    -------
    dict
        The metrics written to metrics.json (docs/analysis.md).

    """
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    data = recording_data(rec)
    config, config_src = run_config(rec)
    L1, L2, geom_src = _geometry(config)
    case_name, case_def, case_src = run_case(rec, case)
    controller = (rec.metadata.get('controller')
                  or (config.get('controller_node') or {}).get('controller'))
    tp, unknown = true_parameters(config, case_def)
    m = compute_metrics(data, transient=transient, true_params=tp, L1=L1, L2=L2,
                        controller=controller, bounds=estimate_bounds(config))
    saturation_from_diagnostics((m['effort'].get('commanded') or {}).get('columns'),
                                rec.diagnostics)
    for key, why in unknown.items():
        for j in (1, 2):
            if f'{key}_{j}' in m['estimates']:
                m['estimates'][f'{key}_{j}']['true'] = why
    conditions = run_conditions(config, config_src, rec.dt)
    sensor_ideal = conditions['ideal_sensor'] is True
    if m['tracking'] and not m['tracking']['true_state'] and not sensor_ideal:
        rec.notes.append('the tracking error is of the measured position (/joint_states): '
                         '/plant/true_signals holds no q_true, and the sensor conditions are '
                         + ('unknown' if conditions['ideal_sensor'] is None
                            else f"on ({conditions['summary']})"))
    timing = timing_metrics(rec)
    if timing.get('joint_states') or timing.get('commands'):
        m['computed'].append('timing')
    n = len(rec.k)
    events = _events_inside(rec, case_events(case_def))
    _mark_bursts(m['tracking'], data)
    metrics = {
        'bag': rec.path, 'status': rec.status, 'reader': rec.reader,
        'run': {'controller': controller or 'unknown', 'case': case_name or 'unknown',
                'case_source': case_src, 'mode': rec.metadata.get('mode', 'unknown'),
                'config_source': config_src or 'none in the bag',
                'conditions': conditions,
                'steps': n, 'first_step': int(rec.k[0]) if n else None,
                'last_step': int(rec.k[-1]) if n else None,
                'duration_s': _f(rec.k[-1] * rec.dt) if n else None, 'dt_s': rec.dt,
                'geometry': {'L1': L1, 'L2': L2, 'source': geom_src},
                'events': [{'t': t, 'what': w} for t, w in events]},
        'notes': list(rec.notes),
        'missing_topics': {t: f'lost: {why}' for t, why in rec.missing.items()},
        **{k: m[k] for k in ('transient_s', 'tracking', 'effort', 'estimates')},
        'timing': timing,
        'computed': m['computed'], 'not_computed': m['not_computed'],
    }
    approach = (config.get('controller_node') or {}).get('approach_time')
    if isinstance(approach, (int, float)) and approach > transient:
        metrics['notes'].append(
            f'the controller approached the reference over approach_time {approach:g} s '
            f'(recorded), longer than the transient {transient:g} s: the after-transient '
            f'numbers include the approach (--transient {approach:g} or more leaves it out)')
    if n and transient >= rec.k[-1] * rec.dt:
        metrics['notes'].append(f'the run ({rec.k[-1] * rec.dt:g} s) is not longer than the '
                                f'transient ({transient:g} s): no after-transient numbers')
    if check_sim:
        metrics['check_sim'] = check_against_sim(rec, metrics, transient, tp, L1, L2, controller)
    figs, skipped = {}, {}
    if n and draw:
        figs, skipped = _analyze_figures(true_state_data(data), out_dir, metrics, tp, events)
    metrics['figures'], metrics['figures_skipped'] = figs, skipped
    with open(out_dir / 'metrics.json', 'w', encoding='utf-8') as f:
        json.dump(json_safe(metrics), f, indent=2, allow_nan=False)
    analyze_page(metrics, out_dir).write(out_dir, 'report')
    return metrics


def _events_inside(rec, events):
    """Keep the case's events inside the recording; note the others."""
    if not len(rec.k):
        return events
    t0, t1 = rec.k[0] * rec.dt, rec.k[-1] * rec.dt
    for t, what in events:
        if not t0 <= t <= t1:
            rec.notes.append(f'case event at t = {t:g} s ({what}) is outside the recording '
                             f'({t0:g}…{t1:g} s)')
    return [(t, w) for t, w in events if t0 <= t <= t1]


def _mark_bursts(tracking, data):
    """Add, per joint, when u last changed sign before the after-transient peak (if ≤ 0.1 s)."""
    t = np.asarray(data['t'], dtype=float)
    for j in (1, 2):
        e = tracking.get(f'joint{j}')
        u = figures._get(data, f'u_{j}')
        if not e or u is None or e.get('peak_after_transient_t_s') is None:
            continue
        tp = e['peak_after_transient_t_s']
        flips = np.nonzero(np.diff(np.sign(u)) != 0)[0] + 1
        before = t[flips][(t[flips] <= tp) & (t[flips] >= tp - 0.1)]
        e['u_sign_change_before_peak_s'] = _f(before[-1]) if before.size else None


def _torques(data, n):
    """Return (commanded (N, 2), applied (N, 2)), None where neither joint recorded it."""
    cmd = [figures.commanded(data, j) for j in (1, 2)]
    app = [figures._get(data, f'tau_{j}') for j in (1, 2)]
    stack = lambda xs: (None if all(x is None for x in xs)   # noqa: E731
                        else np.stack([_or_nan(x, n) for x in xs], axis=1))
    return stack(cmd), stack(app)


def _analyze_figures(data, out_dir, metrics, tp, events):
    run = metrics['run']
    controller = run['controller'] if run['controller'] != 'unknown' else None
    L1, L2 = run['geometry']['L1'], run['geometry']['L2']
    title = f"{controller or 'controller ?'}, Case {run['case']} — {Path(metrics['bag']).name}"
    label = controller or 'run'
    n = len(data['t'])
    figs, skipped = {}, {}
    sk = skipped.setdefault('fig7', [])
    figs['fig7'] = figures.fig7(data, out_dir / 'fig7.png', L1=L1, L2=L2, true_params=tp,
                                events=events, title=title, skipped=sk).name
    figs['cartesian'] = figures.fig_cartesian(data, out_dir / 'cartesian.png', L1=L1, L2=L2,
                                              title=f'Cartesian path — {title}').name
    err = np.stack([_or_nan(tracking_error(data, j)[0], n) for j in (1, 2)], axis=1)
    cmd, app = _torques(data, n)
    sk = skipped.setdefault('errors', [])
    figs['errors'] = figures.fig_errors_overlay(
        {label: (data['t'], err)}, out_dir / 'errors.png', events=events,
        torques={label: (data['t'], cmd, app)}, skipped=sk,
        title=f'Tracking errors and torque — {title}').name
    sk = skipped.setdefault('torque_spectrum', [])
    if cmd is None:
        sk.append('the commanded torque is not recorded')
    else:
        p = figures.fig_torque_spectrum({label: (data['t'], cmd)}, out_dir / 'torque_spectrum.png',
                                        dt=run['dt_s'], transient=metrics['transient_s'],
                                        skipped=sk, title=f'Torque spectrum — {title}')
        if p is not None:
            figs['torque_spectrum'] = p.name
    sk = skipped.setdefault('saturation', [])
    limits = run['conditions'].get('in_force', {}).get('drive_torque_limit') or (0.0, 0.0)
    sat = [figures._get(data, f'sat_{j}') for j in (1, 2)]
    if cmd is not None:
        p = figures.fig_saturation(data['t'], cmd, limits, out_dir / 'saturation.png',
                                   saturated=None if any(x is None for x in sat)
                                   else np.stack(sat, axis=1),
                                   skipped=sk, title=f'Drive saturation — {title}')
        if p is not None:
            figs['saturation'] = p.name
    return figs, {k: v for k, v in skipped.items() if v}


def _or_nan(a, n):
    return np.full(n, np.nan) if a is None else a


def check_against_sim(rec, metrics, transient, tp, L1, L2, controller) -> dict:
    """Re-run the recorded case in-process and compare the numbers (lockstep bags)."""
    from ..core.simulation import simulate
    config, _ = run_config(rec)
    case = rec.metadata.get('case') or (config.get('plant_node') or {}).get('case')
    duration = rec.metadata.get('duration') or (float(rec.k[-1] * rec.dt) if len(rec.k) else None)
    nodes = ('plant_node', 'controller_node', 'trajectory_node')
    if not (all(config.get(node) for node in nodes) and case and controller and duration):
        return {'done': False,
                'why': 'the bag lacks the config, case, controller or duration to re-run it'}
    try:
        from ..core.params import SCHEMAS, validate
        # only the parameters the nodes declare from the schema (a recorder may add use_sim_time …)
        config = {node: validate(node, {k: v for k, v in config[node].items()
                                        if k in SCHEMAS[node]})
                  for node in nodes}
        res = simulate(case, controller, float(duration), config=config)
    except Exception as exc:   # noqa: BLE001
        return {'done': False, 'why': f'in-process run failed: {exc}'}
    sm = compute_metrics(sim_data(res), transient=transient, true_params=tp, L1=L1, L2=L2,
                         controller=controller)
    diffs = {}
    for j in ('joint1', 'joint2'):
        for key in ('rms', 'max_abs', 'rms_after_transient', 'max_abs_after_transient'):
            a = (metrics['tracking'].get(j) or {}).get(key)
            b = (sm['tracking'].get(j) or {}).get(key)
            if a is not None and b is not None:
                diffs[f'{j}.{key}'] = {'bag': a, 'in_process': b, 'abs_diff': abs(a - b)}
    worst = max((d['abs_diff'] for d in diffs.values()), default=None)
    return {'done': True, 'steps_in_process': len(res.t), 'steps_in_bag': len(rec.k),
            'tracking': diffs, 'max_abs_diff': worst, 'identical': worst == 0.0}


# -- compare -----------------------------------------------------------------------
def table3(rows: list) -> list:
    """
    Return the rows with Table 3's "reduction" against the first row.

    The paper's "reduction" (MODEL.md, Table 3) is the RMS as a share of the
    reference's: RFNN_WFO's 93 % on link 1 is 2.8e-3 / 3.0e-3, an error 7 %
    smaller than RFNN's; over 100 % is an error larger than the reference's.

    Parameters
    ----------
    rows : list of dict
        One per run, with ``rms_link1`` and ``rms_link2`` (rad, None if unknown).

    Returns
    -------
    list of dict
        Copies of the rows plus ``reduction_linkN_percent`` = 100 · RMS_i / RMS_first
        (None where either is unknown or the first is 0).

    """
    base = rows[0] if rows else {}
    out = []
    for r in rows:
        e = dict(r)
        for j in ('link1', 'link2'):
            b, v = base.get(f'rms_{j}'), r.get(f'rms_{j}')
            e[f'reduction_{j}_percent'] = (100.0 * v / b) if (b and v is not None) else None
        out.append(e)
    return out


def _labels(recs, given):
    if given:
        if len(given) != len(recs):
            raise ValueError(f'{len(given)} labels for {len(recs)} bags')
        return list(given)
    ctrl = [r.metadata.get('controller') for r in recs]
    case = [r.metadata.get('case') for r in recs]
    out = []
    for r, c, k in zip(recs, ctrl, case):
        if c and k:
            if len(set(case)) == 1:
                out.append(c)
            elif len(set(ctrl)) == 1:
                out.append(f'Case {k}')
            else:
                out.append(f'{c}, Case {k}')
        else:
            out.append(Path(r.path).name)
    seen = {}
    for i, label in enumerate(out):
        seen[label] = seen.get(label, 0) + 1
        if seen[label] > 1:
            out[i] = f'{label} ({seen[label]})'
    return out


def _compare_row(rec, label, case_name, conditions, m) -> dict:
    """One row of Table 3's form: the run and its tracking and torque numbers per link."""
    tracking = m['tracking']
    row = {'label': label, 'bag': rec.path, 'status': rec.status,
           'controller': rec.metadata.get('controller', 'unknown'),
           'case': case_name or 'unknown', 'conditions': conditions}
    for key, field in (('rms', 'rms'), ('max', 'max_abs'),
                       ('rms_after_transient', 'rms_after_transient'),
                       ('max_after_transient', 'max_abs_after_transient')):
        for j in (1, 2):
            row[f'{key}_link{j}'] = (tracking.get(f'joint{j}') or {}).get(field)
    cmd = (m['effort'] or {}).get('commanded') or {}
    for j in (1, 2):
        v = cmd.get(f'joint{j}') or {}
        row[f'torque_rms_after_transient_link{j}'] = v.get('rms_after_transient')
        row[f'torque_hf_share_link{j}'] = v.get('hf_share_after_transient')
    cols = cmd.get('columns') or {}
    row['chatter'] = cols.get('chatter')
    row['saturated_fraction'] = cols.get('saturated_fraction')
    row['notes'] = list(rec.notes) + [f'missing {t}' for t in rec.missing]
    return row


def _compare_curves(data, label, curves) -> None:
    """Add one run's errors, torques, u1 and τ1, and u_r to the overlaid figures' inputs."""
    n = len(data['t'])
    if not n:
        return
    e = [tracking_error(data, j)[0] for j in (1, 2)]
    if any(x is not None for x in e):
        curves['errors'][label] = (data['t'], np.stack([_or_nan(x, n) for x in e], axis=1))
    cmd, app = _torques(data, n)
    if cmd is not None or app is not None:
        curves['torques'][label] = (data['t'], cmd, app)
    if cmd is not None:
        curves['commanded'][label] = (data['t'], cmd)
    u1, tau1 = figures._get(data, 'u_1'), figures._get(data, 'tau_1')
    if u1 is not None or tau1 is not None:
        curves['u_tau'][label] = (data['t'], _or_nan(u1, n), _or_nan(tau1, n))
    curves['u_r'][label] = (data['t'], np.stack([_or_nan(figures._get(data, f'u_r_{j}'), n)
                                                 for j in (1, 2)], axis=1))


def compare_recordings(recs: list, out_dir, *, labels=None, transient=DEFAULT_TRANSIENT,
                       case=None) -> dict:
    """
    Write compare.md, compare.html, compare.json and the overlaid figures of several recordings.

    Parameters
    ----------
    recs : list of rfnn_control.bag.reader.Recording
        The runs; the first is the 100 % reference of the reduction rates.
    out_dir : str or pathlib.Path
        Output directory (created).
    labels : list of str, optional
        One per recording (default: from the recorded metadata).
    transient : float, optional
        Seconds excluded from the after-transient numbers.
    case : str, optional
        The case when a bag does not record it.

    Returns
    -------
    dict
        What compare.json holds: ``table3`` (rows), ``figures``, ``figures_skipped``,
        ``events``, ``transient_s`` and, for Case I runs, ``paper_table3``.

    """
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    labels = _labels(recs, labels)
    rows, events = [], []
    curves = {k: {} for k in ('errors', 'torques', 'commanded', 'u_tau', 'u_r')}
    for rec, label in zip(recs, labels):
        data = recording_data(rec)
        config, config_src = run_config(rec)
        L1, L2, _ = _geometry(config)
        case_name, case_def, _ = run_case(rec, case)
        for ev in case_events(case_def):
            if ev not in events:
                events.append(ev)
        m = compute_metrics(data, transient=transient, L1=L1, L2=L2)
        conditions = run_conditions(config, config_src, rec.dt)['summary']
        rows.append(_compare_row(rec, label, case_name, conditions, m))
        _compare_curves(true_state_data(data), label, curves)
    if curves['errors']:
        t_end = max(float(np.nanmax(t)) for t, _ in curves['errors'].values())
        events = [(t, w) for t, w in events if t <= t_end]
    figs, skipped = _compare_figures(curves, out_dir, events, transient, recs[0].dt)
    result = {'transient_s': transient, 'table3': table3(rows), 'figures': figs,
              'figures_skipped': skipped, 'events': [{'t': t, 'what': w} for t, w in events]}
    if (all(r['case'] in ('I', 'unknown') for r in rows)
            and any(r['controller'] in PAPER_TABLE3 for r in rows)):
        result['paper_table3'] = {c: {'rms_link1': v[0], 'rms_link2': v[1]}
                                  for c, v in PAPER_TABLE3.items()}
    with open(out_dir / 'compare.json', 'w', encoding='utf-8') as f:
        json.dump(json_safe(result), f, indent=2, allow_nan=False)
    compare_page(result, out_dir).write(out_dir, 'compare')
    return result


def _compare_figures(curves, out_dir, events, transient, dt):
    figs, skipped = {}, {}
    if curves['errors']:
        sk = skipped.setdefault('errors', [])
        figs['errors'] = figures.fig_errors_overlay(
            curves['errors'], out_dir / 'errors.png', events=events, skipped=sk,
            torques=curves['torques'] or None,
            title='Tracking errors and torque per run (Figs. 8a-b, 9, 10a-d)').name
    if curves['u_tau']:
        figs['u1_tau1'] = figures.fig_u_vs_tau(
            curves['u_tau'], out_dir / 'u1_tau1.png', joint=1,
            title='$u_1$ and $\\tau_1$ per run (Fig. 8c-d)').name
    sk = skipped.setdefault('u_r', [])
    p = figures.fig_overlay(curves['u_r'], out_dir / 'u_r.png', skipped=sk,
                            ylabels=('(e) $u_{r1}$', '(f) $u_{r2}$'), unit='N·m',
                            title='Robust terms (Fig. 10e-f)', events=events)
    if p is not None:
        figs['u_r'] = p.name
    if curves['commanded']:
        sk = skipped.setdefault('torque_spectrum', [])
        p = figures.fig_torque_spectrum(curves['commanded'], out_dir / 'torque_spectrum.png',
                                        dt=dt, transient=transient, skipped=sk,
                                        title='Commanded torque spectrum per run')
        if p is not None:
            figs['torque_spectrum'] = p.name
    return figs, {k: v for k, v in skipped.items() if v}
