"""
``rfnn analyze`` and ``rfnn compare``: metrics, the paper's figures and a report from bags alone.

``rfnn analyze BAG --out DIR`` writes DIR/metrics.json and DIR/report.md (with
PNG figures: Fig. 7 a-l, the Cartesian path, the errors). ``rfnn compare
BAG... --out DIR`` writes Table 3's form (RMS per link, reduction rate against
the first run) as compare.md / compare.json and the overlaid error plots of
Figs. 8-10. The metric functions take the same ``data`` dicts as
:mod:`rfnn_control.figures`, so :func:`compute_metrics` on :func:`sim_data` of
an in-process run gives the numbers ``rfnn analyze`` gives for its bag.
docs/analysis.md says what each number means.
"""
from __future__ import annotations

import json
from pathlib import Path
import sys

import numpy as np

from . import figures
from .metrics import (_f, _geometry, case_events, compute_metrics, DEFAULT_TRANSIENT,
                      PAPER_TABLE3, recording_data, run_case, run_conditions, run_config,
                      sim_data, timing_metrics, tracking_error, true_parameters,
                      true_state_data)
from ..bag.reader import BagError, JOINT_STATES, json_default, read_bag, TOPICS

# re-exported: callers of the former single module use report.<name>
__all__ = ['analyze_recording', 'case_events', 'compare_recordings', 'compute_metrics',
           'recording_data', 'render_compare', 'render_report', 'run', 'run_conditions',
           'sim_data', 'table3', 'timing_metrics', 'true_parameters']


# -- analyze ------------------------------------------------------------------------
def analyze_recording(rec, out_dir, *, transient=DEFAULT_TRANSIENT, case=None, check_sim=False,
                      draw=True) -> dict:
    """
    Write metrics.json, report.md and (``draw``) the figures of one Recording.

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
                        controller=controller)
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
    events = case_events(case_def)
    if n:
        t0, t1 = rec.k[0] * rec.dt, rec.k[-1] * rec.dt
        for t, what in events:
            if not t0 <= t <= t1:
                rec.notes.append(f'case event at t = {t:g} s ({what}) is outside the recording '
                                 f'({t0:g}…{t1:g} s)')
        events = [(t, w) for t, w in events if t0 <= t <= t1]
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
    if n and transient >= rec.k[-1] * rec.dt:
        metrics['notes'].append(f'the run ({rec.k[-1] * rec.dt:g} s) is not longer than the '
                                f'transient ({transient:g} s): no after-transient numbers')
    if check_sim:
        metrics['check_sim'] = check_against_sim(rec, metrics, transient, tp, L1, L2, controller)

    figs = {}
    if n and draw:
        data = true_state_data(data)   # the arm's true motion where it is recorded
        title = f"{controller or 'controller ?'}, Case {case_name or '?'} — {Path(rec.path).name}"
        figs['fig7'] = figures.fig7(data, out_dir / 'fig7.png', L1=L1, L2=L2, true_params=tp,
                                    events=events, title=title).name
        figs['cartesian'] = figures.fig_cartesian(
            data, out_dir / 'cartesian.png', L1=L1, L2=L2,
            title=f'Cartesian path — {title}').name
        err = np.stack([_or_nan(tracking_error(data, j)[0], n) for j in (1, 2)], axis=1)
        figs['errors'] = figures.fig_errors_overlay(
            {controller or 'run': (data['t'], err)}, out_dir / 'errors.png', events=events,
            title=f'Position-tracking errors — {title}').name
    metrics['figures'] = figs
    with open(out_dir / 'metrics.json', 'w', encoding='utf-8') as f:
        json.dump(metrics, f, indent=2, default=json_default, allow_nan=False)
    (out_dir / 'report.md').write_text(render_report(metrics), encoding='utf-8')
    return metrics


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


def _fmt(x, spec='.4g'):
    if x is None:
        return '—'
    if isinstance(x, str):
        return x
    return format(x, spec)


def render_report(m: dict) -> str:
    """
    Return report.md of :func:`analyze_recording`'s metrics.

    Parameters
    ----------
    m : dict
        The metrics (metrics.json).

    Returns
    -------
    str
        Markdown: the run, the problems found, the tables and the figures.

    """
    lines = _report_head(m)
    lines += _report_tracking(m)
    lines += _report_effort(m['effort'])
    lines += _report_estimates(m['estimates'])
    lines += _report_timing(m['timing'])
    lines += _report_check(m.get('check_sim'))
    lines += _report_figures(m.get('figures') or {}, bool(m['run']['events']))
    return '\n'.join(lines)


def _report_head(m):
    run = m['run']
    geo = run['geometry']
    L = [f"# Recording analysis: {Path(m['bag']).name}", '',
         f"- bag: `{m['bag']}` — **{m['status']}**, read with {m['reader']}",
         f"- controller: **{run['controller']}**, case: **{run['case']}** "
         f"({run['case_source']}), mode: {run['mode']}",
         f"- conditions: **{run['conditions']['summary']}** "
         f"({run['conditions']['source'] or 'none in the bag'})",
         f"- steps: {run['steps']} (k = {run['first_step']} … {run['last_step']}), "
         f"duration {_fmt(run['duration_s'])} s, dt = {run['dt_s']:g} s; "
         f"parameters: {run['config_source']}",
         f"- geometry for the Cartesian path: L1 = {geo['L1']:g} m, "
         f"L2 = {geo['L2']:g} m ({geo['source']})"]
    if run['events']:
        L.append('- disturbance instants (marked in the figures): '
                 + '; '.join(f"t = {e['t']:g} s: {e['what']}" for e in run['events']))
    L.append('')
    if m['notes'] or m['missing_topics'] or m['not_computed']:
        L += ['## Problems found', '']
        L += [f'- {n}' for n in m['notes']]
        L += [f'- missing topic `{t}` — {why}' for t, why in m['missing_topics'].items()]
        L += [f'- not computed: {k} ({why})' for k, why in m['not_computed'].items()]
        L.append('')
    L += [f"Computed: {', '.join(m['computed']) or 'nothing'}.", '']
    return L


def _report_tracking(m):
    tr = m['tracking']
    if not tr:
        return []
    L = ['## Tracking error', '',
         f"Source: {tr.get('source')}. After-transient = t ≥ {m['transient_s']:g} s."
         + (f" Note: {tr['note']}." if tr.get('note') else ''), '',
         '| joint | RMS (rad) | max \\|e\\| (rad) | RMS after transient '
         '| max after transient | final |',
         '|---|---|---|---|---|---|']
    for j in ('joint1', 'joint2'):
        if j in tr:
            e = tr[j]
            L.append(f"| {j} | {_fmt(e['rms'])} | {_fmt(e['max_abs'])} "
                     f"| {_fmt(e['rms_after_transient'])} "
                     f"| {_fmt(e['max_abs_after_transient'])} | {_fmt(e['final'])} |")
    for j, e in (tr.get('measured') or {}).items():
        L.append(f"| {j}, measured q (what the controller saw) | {_fmt(e['rms'])} "
                 f"| {_fmt(e['max_abs'])} | | | |")
    if 'cartesian' in tr:
        c = tr['cartesian']
        L.append(f"| end effector ‖(x_d, y_d) − h(q)‖ (m) | {_fmt(c['rms_m'])} "
                 f"| {_fmt(c['max_m'])} | {_fmt(c['rms_after_transient_m'])} "
                 f"| {_fmt(c['max_after_transient_m'])} | |")
    L.append('')
    return L


def _report_effort(effort):
    if not effort:
        return []
    L = ['## Control effort', '',
         '| signal | joint | RMS (Nm) | peak \\|·\\| (Nm) | RMS after transient '
         '| peak after transient |',
         '|---|---|---|---|---|---|']
    for e in effort.values():
        for j in ('joint1', 'joint2'):
            if j in e:
                v = e[j]
                L.append(f"| {e['source']} | {j} | {_fmt(v['rms'])} | {_fmt(v['peak'])} "
                         f"| {_fmt(v['rms_after_transient'])} "
                         f"| {_fmt(v['peak_after_transient'])} |")
    L.append('')
    return L


def _report_estimates(est):
    if not est:
        return []
    L = ['## Estimates', '',
         '| estimate | initial | final | mean | mean after transient | true | note |',
         '|---|---|---|---|---|---|---|']
    for name, e in est.items():
        if 'initial' in e:
            L.append(f"| {name} | {_fmt(e['initial'])} | {_fmt(e['final'])} "
                     f"| {_fmt(e['mean'])} | {_fmt(e['mean_after_transient'])} "
                     f"| {_fmt(e['true'])} | {e.get('note', '')} |")
    states = [(n, e) for n, e in est.items() if 'initial' not in e]
    if states:
        L += ['', '| estimate | final | mean | true final | true mean | RMS error | max error '
                  '| RMS error after transient |',
              '|---|---|---|---|---|---|---|---|']
        for name, e in states:
            if 'rms_error' in e:
                L.append(f"| {name} | {_fmt(e['final'])} | {_fmt(e['mean'])} "
                         f"| {_fmt(e['true_final'])} | {_fmt(e['true_mean'])} "
                         f"| {_fmt(e['rms_error'])} | {_fmt(e['max_abs_error'])} "
                         f"| {_fmt(e['rms_error_after_transient'])} |")
            else:
                L.append(f"| {name} | {_fmt(e['final'])} | {_fmt(e['mean'])} "
                         f"| {e['true']} | | | | |")
    L.append('')
    return L


def _report_timing(tm):
    L = ['## Timing', '']
    js = tm.get('joint_states')
    if js:
        jitter = _fmt((js['stamp_jitter_ns'] or {}).get('std'))
        L.append(f"- `/joint_states`: {js['count']} messages, "
                 f"steps {js['first_step']}…{js['last_step']}, "
                 f"missing steps {js['missing_steps']}, "
                 f"duplicate stamps {js['duplicate_stamps']}, "
                 f"off-grid stamps {js['stamps_off_grid']}; "
                 f"sim rate {_fmt(js['rate_sim_hz'])} Hz, "
                 f'stamp jitter (std of Δstamp − dt) {jitter} ns')
        if 'rate_wall_hz' in js:
            ri = js['publish_interval_us']
            L.append(f"- published at {_fmt(js['rate_wall_hz'])} Hz wall (real-time factor "
                     f"{_fmt(js['real_time_factor'])}); "
                     f"publish interval mean {_fmt(ri['mean'])} µs, "
                     f"std {_fmt(ri['std'])} µs, p99 {_fmt(ri['p99'])} µs, "
                     f"max {_fmt(ri['max'])} µs")
    cm = tm.get('commands')
    if cm:
        L.append(f"- `/effort_controller/commands`: {cm['count']} messages")
        lat = cm.get('turnaround_us')
        if lat:
            L.append('  - controller turnaround (command minus state publish time): '
                     f"mean {_fmt(lat['mean'])} µs, "
                     f"p99 {_fmt(lat['p99'])} µs, max {_fmt(lat['max'])} µs")
    pd_ = tm.get('plant_diagnostics')
    if pd_:
        latency = pd_['command_latency']
        L.append(f"- `/plant/diagnostics`: {pd_['count']} messages; "
                 'plant-measured command latency: '
                 + (json.dumps(latency) if isinstance(latency, dict) else latency))
        for name, values in pd_['last_status'].items():
            L.append(f'  - last status `{name}`: '
                     + ', '.join(f'{k} = {v}' for k, v in values.items()))
    else:
        L.append('- plant-measured command latency: unknown (no /plant/diagnostics)')
    L += _report_outages(tm.get('outages'))
    L += ['', 'Messages per topic:', '', '| topic | messages |', '|---|---|']
    L += [f'| `{t}` | {c} |' for t, c in tm['messages_per_topic'].items()]
    L.append('')
    return L


def _mrad(x):
    if x is None:
        return '—'
    return ' / '.join(_fmt(v, '.2f') for v in x) if isinstance(x, list) else _fmt(x, '.2f')


def _report_outages(og):
    """List every outage: the plant's reports, then the silences of the commands."""
    if not og:
        return []
    d = og['diagnostics']
    L = ['', f"### Outages ({og['count']})", '']
    if not d['rows'] and not og['command_gaps']:
        trips = d['trips'] if d['trips'] is not None else 'not reported'
        return L + [f'None: watchdog_trips {trips}, no silence of the commands over '
                    f"{og['watchdog_timeout_s'] * 1e3:.0f} ms."]
    if d['rows']:
        L += ['Reported by the plant (`last_outage` each time `watchdog_trips` rose):', '',
              '| # | tripped at t (s) / k | length (s) | max excursion (mrad) '
              '| per joint (mrad, bag) | resumed at t (s) / k | reported at (s) |',
              '|---|---|---|---|---|---|---|']
        for i, r in enumerate(d['rows'], 1):
            if 'tripped_at_k' not in r:
                L.append(f"| {i} | unparsed: {r['text']} | | | | | "
                         f"{_fmt(r['reported_at_s'], '.3f')} |")
                continue
            resumed = (f"{_fmt(r['resumed_at_t_s'], '.3f')} / {r['resumed_at_k']}"
                       if 'resumed_at_k' in r else '—')
            L.append(f"| {i} | {_fmt(r['tripped_at_t_s'], '.3f')} / {r['tripped_at_k']} | "
                     f"{_fmt(r['length_s'], '.3f')} | {_mrad(r['max_excursion_mrad'])} | "
                     f"{_mrad(r.get('excursion_per_joint_mrad'))} | {resumed} | "
                     f"{_fmt(r['reported_at_s'], '.3f')} |")
    if d['missed']:
        L += ['', f"{d['missed']} outage(s) counted by `watchdog_trips` are not described: they "
              'ended between two diagnostics messages (only the last one of those is).']
    if og['command_gaps']:
        L += ['', 'Silences of `/effort_controller/commands` over '
              f"{og['watchdog_timeout_s'] * 1e3:.0f} ms (their publish times, wall clock; "
              'excursion from `/joint_states`, joint 1 / joint 2):', '',
              '| # | last command k | length (s) | max excursion (mrad) | resumed at k (t s) |',
              '|---|---|---|---|---|']
        for i, r in enumerate(og['command_gaps'], 1):
            L.append(f"| {i} | {r['last_command_k']} | {_fmt(r['length_s'], '.3f')} | "
                     f"{_mrad(r['max_excursion_mrad'])} | {r['resumed_at_k']} "
                     f"({_fmt(r['resumed_at_s'], '.3f')}) |")
    return L


def _report_check(cs):
    if not cs:
        return []
    L = ['## Check against the in-process simulator', '']
    if cs.get('done'):
        same = 'identical' if cs['identical'] else 'not identical'
        L.append(f"Re-ran the recorded case in-process ({cs['steps_in_process']} steps; bag: "
                 f"{cs['steps_in_bag']}): largest difference of the tracking numbers "
                 f"{_fmt(cs['max_abs_diff'])} rad ({same}).")
    else:
        L.append(f"Not done: {cs['why']}.")
    L.append('')
    return L


def _report_figures(figs, events):
    if not figs:
        return []
    L = ['## Figures', '']
    if 'fig7' in figs:
        L += ['Fig. 7 panels (a)–(l) for the controller that ran: (a, b) joint tracking, '
              '(c) errors, (d) Cartesian path against the reference, (e–h) σ̂0, σ̂3, σ̂4, â '
              'with the true values dashed where known, (i) z vs ẑ, (j) T_f vs T̂_f, '
              '(k) d̂1+, (l) u1 vs τ1.'
              + (' Dotted vertical lines: the disturbance instants.' if events else ''), '',
              f"![Fig. 7]({figs['fig7']})", '']
    if 'cartesian' in figs:
        L += ['Cartesian path of the end effector h(q) against the reference circle:', '',
              f"![Cartesian path]({figs['cartesian']})", '']
    if 'errors' in figs:
        L += ['Tracking errors:', '', f"![errors]({figs['errors']})", '']
    return L


# -- compare -----------------------------------------------------------------------
def table3(rows: list) -> list:
    """
    Return the rows with Table 3's reduction rates against the first row.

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


def _compare_row(rec, label, case_name, conditions, tracking) -> dict:
    """One row of Table 3's form: the run and its tracking numbers per link."""
    row = {'label': label, 'bag': rec.path, 'status': rec.status,
           'controller': rec.metadata.get('controller', 'unknown'),
           'case': case_name or 'unknown', 'conditions': conditions}
    for key, field in (('rms', 'rms'), ('max', 'max_abs'),
                       ('rms_after_transient', 'rms_after_transient'),
                       ('max_after_transient', 'max_abs_after_transient')):
        for j in (1, 2):
            row[f'{key}_link{j}'] = (tracking.get(f'joint{j}') or {}).get(field)
    row['notes'] = list(rec.notes) + [f'missing {t}' for t in rec.missing]
    return row


def _compare_curves(data, label, err_runs, utau, ur) -> None:
    """Add one run's errors, u1 and τ1, and u_r to the overlaid figures' inputs."""
    n = len(data['t'])
    if not n:
        return
    e = [tracking_error(data, j)[0] for j in (1, 2)]
    if any(x is not None for x in e):
        err_runs[label] = (data['t'], np.stack([_or_nan(x, n) for x in e], axis=1))
    u1, tau1 = figures._get(data, 'u_1'), figures._get(data, 'tau_1')
    if u1 is not None or tau1 is not None:
        utau[label] = (data['t'], _or_nan(u1, n), _or_nan(tau1, n))
    if figures._get(data, 'u_r_1') is not None:
        ur[label] = (data['t'], np.stack([_or_nan(figures._get(data, f'u_r_{j}'), n)
                                          for j in (1, 2)], axis=1))


def compare_recordings(recs: list, out_dir, *, labels=None, transient=DEFAULT_TRANSIENT,
                       case=None) -> dict:
    """
    Write compare.md, compare.json and the overlaid figures of several recordings.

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
        What compare.json holds: ``table3`` (rows), ``figures``, ``events``,
        ``transient_s`` and, for Case I runs, ``paper_table3``.

    """
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    labels = _labels(recs, labels)
    rows, err_runs, utau, ur, events = [], {}, {}, {}, []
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
        rows.append(_compare_row(rec, label, case_name, conditions, m['tracking']))
        _compare_curves(data, label, err_runs, utau, ur)
    table = table3(rows)
    if err_runs:
        t_end = max(float(np.nanmax(t)) for t, _ in err_runs.values())
        events = [(t, w) for t, w in events if t <= t_end]
    figs = {}
    if err_runs:
        figs['errors'] = figures.fig_errors_overlay(err_runs, out_dir / 'errors.png',
                                                    events=events).name
    if utau:
        figs['u1_tau1'] = figures.fig_u_vs_tau(
            utau, out_dir / 'u1_tau1.png', joint=1,
            title='$u_1$ and $\\tau_1$ per run (Fig. 8c-d)').name
    if ur:
        figs['u_r'] = figures.fig_overlay(
            ur, out_dir / 'u_r.png', ylabels=('(e) $u_{r1}$', '(f) $u_{r2}$'), unit='Nm',
            title='Robust terms (Fig. 10e-f)', events=events).name
    result = {'transient_s': transient, 'table3': table, 'figures': figs,
              'events': [{'t': t, 'what': w} for t, w in events]}
    if (all(r['case'] in ('I', 'unknown') for r in rows)
            and any(r['controller'] in PAPER_TABLE3 for r in rows)):
        result['paper_table3'] = {c: {'rms_link1': v[0], 'rms_link2': v[1]}
                                  for c, v in PAPER_TABLE3.items()}
    with open(out_dir / 'compare.json', 'w', encoding='utf-8') as f:
        json.dump(result, f, indent=2, default=json_default, allow_nan=False)
    (out_dir / 'compare.md').write_text(render_compare(result), encoding='utf-8')
    return result


def render_compare(res: dict) -> str:
    """
    Return compare.md of :func:`compare_recordings`' result.

    Parameters
    ----------
    res : dict
        The result (compare.json).

    Returns
    -------
    str
        Markdown: Table 3's form, the maxima and after-transient numbers, the
        conditions per run, the problems, the paper's Table 3 and the figures.

    """
    t = res['table3']
    g = _fmt3
    L = ['# Comparison of recordings', '',
         "RMS joint-tracking error over the whole run (Table 3's form); reduction rate = "
         f"100 · RMS / RMS of the first run ({t[0]['label'] if t else '—'}).", '',
         '| run | controller | case | link 1 (rad) | reduction, % | link 2 (rad) '
         '| reduction, % | bag |',
         '|---|---|---|---|---|---|---|---|']
    for r in t:
        L.append(f"| {r['label']} | {r['controller']} | {r['case']} | {g(r['rms_link1'])} "
                 f"| {_fmt(r['reduction_link1_percent'], '.0f')} | {g(r['rms_link2'])} "
                 f"| {_fmt(r['reduction_link2_percent'], '.0f')} "
                 f"| `{r['bag']}` ({r['status']}) |")
    L += ['', 'Maximum |error| over the whole run, and RMS and maximum after the transient '
          f"(t ≥ {res['transient_s']:g} s), in rad:", '',
          '| run | link 1 max | link 2 max | link 1 RMS after | link 2 RMS after '
          '| link 1 max after | link 2 max after |',
          '|---|---|---|---|---|---|---|']
    for r in t:
        L.append(f"| {r['label']} | {g(r['max_link1'])} | {g(r['max_link2'])} "
                 f"| {g(r['rms_after_transient_link1'])} "
                 f"| {g(r['rms_after_transient_link2'])} "
                 f"| {g(r['max_after_transient_link1'])} "
                 f"| {g(r['max_after_transient_link2'])} |")
    L += ['', 'Conditions in force per run (the recorded plant config):', '']
    L += [f"- {r['label']}: {r['conditions']}" for r in t]
    problems = [(r['label'], n) for r in t for n in r['notes']]
    if problems:
        L += ['', 'Problems:', ''] + [f'- {label}: {n}' for label, n in problems]
    if 'paper_table3' in res:
        L += ['', "The paper's Table 3 (Case I), for reference:", '',
              '| controller | link 1 (rad) | reduction, % | link 2 (rad) | reduction, % |',
              '|---|---|---|---|---|']
        b1, b2 = PAPER_TABLE3['RFNN']
        for c, (v1, v2) in PAPER_TABLE3.items():
            L.append(f'| {c} | {v1:.3g} | {100 * v1 / b1:.0f} | {v2:.3g} | {100 * v2 / b2:.0f} |')
    L += _compare_figures(res['figures'], bool(res['events']))
    return '\n'.join(L) + '\n'


def _fmt3(x):
    return _fmt(x, '.3g')


def _compare_figures(figs, events):
    if not figs:
        return []
    L = ['', '## Figures', '']
    if 'errors' in figs:
        L += ['Overlaid position-tracking errors (Fig. 8a-b for the four controllers; '
              'Figs. 9-10 for the cases)'
              + ('; dotted lines: disturbance instants' if events else '') + ':', '',
              f"![errors]({figs['errors']})", '']
    if 'u1_tau1' in figs:
        L += ['u1 and τ1 of each run (Fig. 8c-d):', '',
              f"![u1 and tau1]({figs['u1_tau1']})", '']
    if 'u_r' in figs:
        L += ['Robust terms u_r (Fig. 10e-f):', '', f"![u_r]({figs['u_r']})", '']
    return L


# -- command line ----------------------------------------------------------------------
def _parse_remap(items):
    out = {}
    for it in items or ():
        if ':=' not in it:
            raise ValueError(f'--remap {it!r}: expected CONTRACT_TOPIC:=BAG_TOPIC')
        a, b = it.split(':=', 1)
        out['/' + a.strip('/')] = '/' + b.strip('/')
    return out


def add_arguments(name: str, parser) -> None:
    """
    Declare the options of ``rfnn analyze`` or ``rfnn compare``.

    Parameters
    ----------
    name : str
        ``analyze`` or ``compare``.
    parser : argparse.ArgumentParser
        The subcommand's parser.

    """
    if name == 'analyze':
        parser.add_argument('bag', help='rosbag2 directory (metadata.yaml + .mcap) or a bare '
                                        '.mcap file')
    else:
        parser.add_argument('bags', nargs='+',
                            help='recordings to compare; the first is the reference')
        parser.add_argument('--labels', nargs='+',
                            help='one label per bag (default: from the recorded metadata)')
    parser.add_argument('--out', required=True, help='output directory')
    parser.add_argument('--transient', type=float, default=DEFAULT_TRANSIENT,
                        help='seconds excluded from the after-transient numbers '
                             f'(default {DEFAULT_TRANSIENT})')
    parser.add_argument('--case', choices=('I', 'II', 'III_i', 'III_ii'),
                        help="the case, when the bag does not record it (marks Case III's "
                             'instants)')
    parser.add_argument('--remap', nargs='+', metavar='TOPIC:=BAG_TOPIC',
                        help='topics recorded under other names, e.g. '
                             '/joint_states:=/arm/joint_states')
    if name == 'analyze':
        parser.add_argument('--check-sim', action='store_true',
                            help='also re-run the recorded case in-process and compare the '
                                 'numbers')
        parser.add_argument('--no-figures', action='store_true',
                            help='metrics and report only (faster)')


def _say(msg):
    print(msg, file=sys.stderr)


def _load(path, remap, cmd):
    bar = _progress_bar(path)
    try:
        return read_bag(path, remap=remap, progress=bar and bar.show)
    except BagError as exc:
        _say(f'rfnn {cmd}: {exc}')
        return None
    finally:
        if bar:
            bar.close()


class _ProgressBar:
    """A tqdm bar on stderr for read_bag's progress calls (a terminal only, never a log)."""

    def __init__(self, path):
        from tqdm import tqdm
        self.bar = tqdm(desc=f'reading {Path(path).name}', unit='msg', unit_scale=True,
                        leave=False, file=sys.stderr)

    def show(self, read, expected):
        if expected and self.bar.total != expected:
            self.bar.total = expected
        self.bar.update(read - self.bar.n)

    def close(self):
        self.bar.close()


def _progress_bar(path):
    return _ProgressBar(path) if sys.stderr.isatty() else None


def _explain(rec, cmd):
    """Tell the user, on stderr, what the bag lacks and what that costs."""
    p = rec.path
    if rec.status != 'complete':
        _say(f'rfnn {cmd}: {p}: {rec.status}')
    for n in rec.notes:
        _say(f'rfnn {cmd}: {p}: {n}')
    present = [t for t in TOPICS if t not in rec.missing]
    if not present:
        other = (', '.join(f'{t} ({ty})' for t, ty in sorted(rec.topic_types.items()))
                 or 'no topics')
        _say(f"rfnn {cmd}: {p}: none of the suite's topics ({', '.join(TOPICS)}) is in this "
             f'bag; it holds {other}. Not a recording of the rfnn_control suite? If its topics '
             'were remapped, pass --remap /joint_states:=/your/joint_states etc.')
        js_like = [t for t, ty in rec.topic_types.items() if ty == TOPICS[JOINT_STATES]]
        if js_like:
            _say(f"rfnn {cmd}: {p}: JointState topics in the bag: {', '.join(js_like)}")
        return
    used = set(TOPICS) | set(rec.remap.values())
    for t, why in rec.missing.items():
        alt = [x for x, ty in sorted(rec.topic_types.items())
               if ty == TOPICS[t] and x not in used]
        hint = (f" (the bag has {TOPICS[t]} on {', '.join(alt)}: remapped? "
                f'try --remap {t}:={alt[0]})') if alt else ''
        _say(f'rfnn {cmd}: {p}: missing topic {t} — lost: {why}{hint}')


def run(name: str, args) -> int:
    """
    Run ``rfnn analyze`` or ``rfnn compare``.

    Parameters
    ----------
    name : str
        ``analyze`` or ``compare``.
    args : argparse.Namespace
        The options of :func:`add_arguments`.

    Returns
    -------
    int
        Exit code: 0 when something was computed, 1 when nothing could be, 2 for
        bad options.

    """
    try:
        remap = _parse_remap(args.remap)
    except ValueError as exc:
        _say(f'rfnn {name}: {exc}')
        return 2
    if name == 'analyze':
        return _run_analyze(args, remap)
    return _run_compare(args, remap)


def _run_analyze(args, remap) -> int:
    rec = _load(args.bag, remap, 'analyze')
    if rec is None:
        return 1
    _explain(rec, 'analyze')
    if rec.status == 'empty':
        _say(f'rfnn analyze: {args.bag}: empty: the bag holds no messages; nothing to analyse')
        return 1
    m = analyze_recording(rec, args.out, transient=args.transient, case=args.case,
                          check_sim=args.check_sim, draw=not args.no_figures)
    out = Path(args.out)
    if len(rec.missing) < len(TOPICS):
        for what, why in m['not_computed'].items():
            _say(f'rfnn analyze: not computed: {what}: {why}')
    if not m['computed']:
        _say(f'rfnn analyze: nothing could be computed from {args.bag}; '
             f"message counts are in {out / 'metrics.json'}")
        return 1
    print(f"report: {out / 'report.md'}")
    print(f"metrics: {out / 'metrics.json'}")
    tr = m['tracking']
    for j in ('joint1', 'joint2'):
        if j in tr:
            print(f"  {j}: RMS error {_fmt(tr[j]['rms'])} rad, "
                  f"max {_fmt(tr[j]['max_abs'])} rad")
    og = (m.get('timing') or {}).get('outages')
    if og and og['count']:
        print(f"  outages: {og['count']} (listed in report.md; "
              f"{og['diagnostics']['missed']} not described by the plant)")
    cs = m.get('check_sim')
    if cs:
        print('  in-process check: '
              + (f"max difference {_fmt(cs['max_abs_diff'])}" if cs.get('done') else cs['why']))
    return 0


def _run_compare(args, remap) -> int:
    if args.labels and len(args.labels) != len(args.bags):
        _say(f'rfnn compare: {len(args.labels)} labels for {len(args.bags)} bags')
        return 2
    recs, labels = [], []
    for i, b in enumerate(args.bags):
        rec = _load(b, remap, 'compare')
        if rec is None:
            continue
        _explain(rec, 'compare')
        if rec.status == 'empty':
            _say(f'rfnn compare: {b}: empty: skipped')
            continue
        recs.append(rec)
        if args.labels:
            labels.append(args.labels[i])
    if not recs:
        _say('rfnn compare: no readable recording')
        return 1
    res = compare_recordings(recs, args.out, labels=labels or None, transient=args.transient,
                             case=args.case)
    if all(r['rms_link1'] is None and r['rms_link2'] is None for r in res['table3']):
        _say('rfnn compare: no tracking error could be computed from any bag')
        return 1
    out = Path(args.out)
    print(f"table: {out / 'compare.md'}")
    for r in res['table3']:
        print(f"  {r['label']}: link1 {_fmt3(r['rms_link1'])} rad "
              f"({_fmt(r['reduction_link1_percent'], '.0f')} %), "
              f"link2 {_fmt3(r['rms_link2'])} rad "
              f"({_fmt(r['reduction_link2_percent'], '.0f')} %)")
    return 0
