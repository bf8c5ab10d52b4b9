"""
The pages of ``rfnn analyze`` and ``rfnn compare``: findings, captioned figures, tables.

A function per kind of finding (tracking, the paper's Table 3, bursts, estimates, torque,
conditions, timing, the in-process check), each linked to the docs section that explains
it; :func:`analyze_page` and :func:`compare_page` return the
:class:`~rfnn_control.analysis.page.Page` (docs/analysis.md, "Reports").
"""
from __future__ import annotations

import math
from pathlib import Path

from .arm_timing import clock_findings
from .metrics import CHATTER_HZ, ESTIMATED_PARAMETERS, ESTIMATED_STATES, PAPER_TABLE3, STILL
from .page import Column, Finding, Page, Table
from ..core.control.registry import RFNN
from ..core.effort import CHATTER_RULE


DOC_METRICS = 'analysis.md#the-metrics-metricsjson'
DOC_PAPER = 'model.md#results-against-the-paper-table-3-case-i'
DOC_ESTIMATORS = 'model.md#3-estimators-signs-from-the-lyapunov-function-choose'
DOC_TORQUE = 'analysis.md#torque-and-chatter'
DOC_SATURATION = 'model.md#drive-torque-limits'
DOC_REALISTIC = 'model.md#settings-for-realistic-sensing'
DOC_RTF = 'analysis.md#real-time-factor'
DOC_CONDITIONS = 'model.md#conditions-rfnn_controlcoreconditionspy-plant-side-parameters'
DOC_OUTAGES = 'reliability.md'
DOC_TABLE3 = 'analysis.md#reproducing-table-3-and-figs-810-from-bags'
DOC_CLOCK = 'analysis.md#recordings-of-an-arm-on-its-own-clock'
BURST = 4.0       # a peak after the transient this many times its RMS is a burst worth a line


def _fmt(x, spec='.4g'):
    if x is None:
        return '—'
    if isinstance(x, str):
        return x
    return format(x, spec)


def _times(a, b):
    """Say how a compares with b: "46× below", "2.1× above", "equal to"."""
    if not (a and b) or not (math.isfinite(a) and math.isfinite(b)):
        return 'not comparable to'
    r = a / b
    if abs(r - 1) < 0.005:
        return 'equal to'
    return f'{factor(1 / r)}× below' if r < 1 else f'{factor(r)}× above'


def factor(x: float) -> str:
    """Write a ratio for a sentence: 1.6, 46, 205, 1.2e+04 (no 2e+02)."""
    return f'{x:.2g}' if x < 100 else f'{x:.0f}' if x < 1e4 else f'{x:.2g}'


# -- the analyze page -------------------------------------------------------------------
def analyze_page(m: dict, out_dir) -> Page:
    """
    Return the page of one recording's analysis (report.md and report.html).

    Parameters
    ----------
    m : dict
        The metrics (metrics.json).
    out_dir : str or pathlib.Path
        Where the page and its figures are.

    Returns
    -------
    page.Page
        Run, findings, problems, figures, tables.

    """
    out_dir = Path(out_dir)
    page = Page(f"Recording analysis: {Path(m['bag']).name}")
    page.text('\n'.join(_run_lines(m)))
    page.findings(analyze_findings(m))
    problems = _problems(m)
    if problems:
        page.heading('Problems found')
        page.text('\n'.join(f'- {p}' for p in problems))
    page.text(f"Computed: {', '.join(m['computed']) or 'nothing'}.")
    _analyze_figure_blocks(page, m, out_dir)
    for table in (_tracking_table(m), _effort_table(m['effort']), _columns_table(m['effort']),
                  *_estimate_tables(m)):
        if table is not None:
            page.table(table)
    page.heading('Timing')
    page.text('\n'.join(_timing_lines(m['timing'], m['run']['mode'])))
    page.table(Table('Messages per topic', [Column('topic'), Column('messages', fmt='d')],
                     [[f'`{t}`', c] for t, c in m['timing']['messages_per_topic'].items()]))
    check = _check_lines(m.get('check_sim'))
    if check:
        page.heading('Check against the in-process simulator')
        page.text('\n'.join(check))
    return page


def _run_lines(m):
    run = m['run']
    geo = run['geometry']
    L = [f"- bag: `{m['bag']}` — **{m['status']}**, read with {m['reader']}",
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
    return L


def _problems(m):
    return ([str(n) for n in m['notes']]
            + [f'missing topic `{t}` — {why}' for t, why in m['missing_topics'].items()]
            + [f'not computed: {k} ({why})' for k, why in m['not_computed'].items()])


# -- findings: each sentence from the numbers it states -----------------------------------
def analyze_findings(m: dict) -> list:
    """
    Return the findings of one recording, each made from the numbers it states.

    Parameters
    ----------
    m : dict
        The metrics (metrics.json).

    Returns
    -------
    list of page.Finding
        Tracking, the paper's Table 3 where it applies, bursts, estimates,
        torque, timing, the in-process check — those the data allow.

    """
    out = []
    for fn in (_find_tracking, _find_paper, _find_bursts, _find_estimates, _find_torque,
               _find_conditions, _find_timing, _find_clock, _find_check):
        out += fn(m)
    return out


def _find_clock(m):
    """Say a clock-mode recording's time base, the arm's timing, the controller's faults."""
    tm = m['timing']
    texts = clock_findings(tm.get('clock'), tm.get('controller'))
    return [Finding(text, DOC_CLOCK) for text in texts]


def _find_tracking(m):
    tr, T = m['tracking'], m['transient_s']
    out = []
    for j in (1, 2):
        e = tr.get(f'joint{j}')
        if not e or e['rms'] is None:
            continue
        text = f"Joint {j}: RMS tracking error {e['rms']:.3g} rad over the run"
        after = e['rms_after_transient']
        if after:
            text += f', {after:.3g} rad after t = {T:g} s'
            if e['rms'] / after >= 3:
                ratio = e['rms'] / after
                text += (f' — the start-up transient makes the whole-run RMS {ratio:.2g}× the '
                         'steady one')
        out.append(Finding(text + '.', DOC_METRICS))
    return out


def _find_paper(m):
    run, tr = m['run'], m['tracking']
    paper = PAPER_TABLE3.get(run['controller'])
    if not paper or run['case'] != 'I' or not all(tr.get(f'joint{j}') for j in (1, 2)):
        return []
    words = [f"{_times(tr[f'joint{j}']['rms'], paper[j - 1])} the paper's {paper[j - 1]:.3g} rad "
             f'on link {j}' for j in (1, 2)]
    ideal = '' if run['conditions']['ideal'] else (' (under real-arm conditions, which the paper'
                                                   ' did not have)')
    return [Finding(f"Against Table 3 of the paper ({run['controller']}, Case I) the whole-run RMS"
                    f' is {words[0]} and {words[1]}{ideal}.', DOC_PAPER)]


def _find_bursts(m):
    out = []
    for j in (1, 2):
        e = m['tracking'].get(f'joint{j}') or {}
        pk, rms_a, tp = (e.get('max_abs_after_transient'), e.get('rms_after_transient'),
                         e.get('peak_after_transient_t_s'))
        if not (pk and rms_a and tp is not None) or pk < BURST * rms_a:
            continue
        text = (f"Joint {j}'s largest error after the transient, {pk:.3g} rad at t = {tp:.3f} s, "
                f'is {pk / rms_a:.2g}× its after-transient RMS')
        flip = e.get('u_sign_change_before_peak_s')
        if flip is not None:
            gap = _deadzone_gap(m['estimates'], j)
            when = (f'{1e3 * (tp - flip):.0f} ms before it' if tp - flip >= 1e-3
                    else 'at the same step')
            text += (f'; u{j} changed sign {when}, where the '
                     'deadzone pre-compensator (28) switches between +d̂+ and −d̂−'
                     + (f' (a jump of {gap:.3g} N·m at the end of the run)' if gap else ''))
            out.append(Finding(text + '.', DOC_ESTIMATORS))
        else:
            out.append(Finding(text + '.', DOC_METRICS))
    return out


def _deadzone_gap(est, j):
    a, b = (est.get(f'd_plus_hat_{j}') or {}), (est.get(f'd_minus_hat_{j}') or {})
    if a.get('final') is None or b.get('final') is None:
        return None
    return a['final'] + b['final']


def _find_estimates(m):
    est = m['estimates']
    params = {k: e for k, e in est.items() if 'initial' in e and e.get('adapted', True)}
    if not params:
        return []
    never = [k for k, e in params.items() if e['max_excursion'] == 0]
    still = [k for k, e in params.items() if k not in never and e['initial']
             and e['max_excursion'] <= STILL * abs(e['initial'])]
    out = []
    if still:
        far = [k for k in still if (params[k].get('final_relative_error') or 0) and
               abs(params[k]['final_relative_error']) > 0.05]
        text = (f'{len(still)} of {len(params)} adapted parameter estimates stay within '
                f"{100 * STILL:g} % of their start ({', '.join(_est_name(k) for k in still)})")
        if far:
            text += (f'; {len(far)} of those end more than 5 % from the true value: little '
                     'excitation reaches the y2-driven laws once the RFNN has learnt')
        out.append(Finding(text + '.', DOC_ESTIMATORS))
    if never:
        names = ', '.join(_est_name(k) for k in never)
        out.append(Finding(f'Never moved from their start: {names} (their law never ran: e.g. '
                           'd̂− needs a negative u).', DOC_ESTIMATORS))
    pumped = [k for k, e in params.items() if e.get('at_bound')]
    if pumped:
        out.append(Finding('Estimates pumped to a projection bound (their law integrates noise '
                           'or a limit cycle, not the parameter): ' + '; '.join(
                               f"{_est_name(k)} at {params[k]['at_bound']['bound']:.4g} from "
                               f"t = {params[k]['at_bound']['t_s']:.3g} s" for k in pumped)
                           + '.', DOC_REALISTIC))
    moved = [k for k in params if k not in still and k not in never]
    if moved:
        parts = []
        for k in moved:
            e = params[k]
            tv = f", true {e['true']:.4g}" if isinstance(e['true'], (int, float)) else ''
            peak = (f" (peak excursion {e['max_excursion']:.3g})"
                    if abs(e['final'] - e['initial']) < 0.5 * e['max_excursion'] else '')
            parts.append(f"{_est_name(k)} {e['initial']:.4g} → {e['final']:.4g}{peak}{tv}")
        out.append(Finding('Estimates that moved: ' + '; '.join(parts) + '.', DOC_ESTIMATORS))
    return out


EST_NAMES = {**{base: label for base, label, _ in ESTIMATED_PARAMETERS},
             **{hat: label for hat, _, label in ESTIMATED_STATES}}


def _est_name(key):
    base, _, j = key.rpartition('_')
    return f'{EST_NAMES.get(base, base)} (j{j})'


def _find_torque(m):
    eff, T = m['effort'], m['transient_s']
    c, a = eff.get('commanded'), eff.get('applied')
    if not c:
        return []
    js = [j for j in (1, 2) if f'joint{j}' in c]
    rms = ' / '.join(_fmt(c[f'joint{j}']['rms_after_transient'], '.3g') for j in js)
    text = (f'Commanded torque τd after t = {T:g} s: RMS {rms} N·m '
            f"(joint{'s' if len(js) > 1 else ''} {' / '.join(map(str, js))})")
    hf = [c[f'joint{j}'].get('hf_share_after_transient') for j in js]
    if any(h is not None for h in hf):
        text += (', ' + ' / '.join('—' if h is None else f'{100 * h:.2g} %' for h in hf)
                 + f' of its power above {CHATTER_HZ:g} Hz')
    if a and all(f'joint{j}' in a for j in js):
        text += ('; applied τ (after the deadzone): RMS '
                 + ' / '.join(_fmt(a[f'joint{j}']['rms_after_transient'], '.3g') for j in js)
                 + ' N·m')
    out = [Finding(text + '.', DOC_TORQUE)]
    cols = c.get('columns') or {}
    if cols.get('chatter'):
        out.append(Finding(f'The command chatters ({CHATTER_RULE}): its angle error is bought '
                           'with a torque a real drive would not deliver.',
                           DOC_TORQUE))
    if cols.get('saturated_fraction'):
        out.append(Finding(f"The drive's torque limit clipped the command in "
                           f"{100 * cols['saturated_fraction']:.3g} % of the steps (joint 1 "
                           f"{100 * cols['saturated_fraction_1']:.3g} %, joint 2 "
                           f"{100 * cols['saturated_fraction_2']:.3g} %).", DOC_SATURATION))
    return out


def _find_conditions(m):
    c = m['run']['conditions']
    if c['ideal'] is not False:
        return []
    where = ('the true state (/plant/true_signals)' if m['tracking'].get('true_state')
             else 'the measured position')
    return [Finding(f"Real-arm conditions were in force ({c['summary']}); the tracking error "
                    f'is of {where}.', DOC_CONDITIONS)]


def _find_timing(m):
    js = m['timing'].get('joint_states')
    out = []
    if js and js.get('real_time_factor') is not None:
        pace = _target_pace(m)
        out.append(Finding(f"The run's achieved real-time factor was {js['real_time_factor']:.3g}"
                           f' (simulated seconds per wall-clock second){pace}; '
                           f"{js['missing_steps']} step(s) missing from /joint_states.", DOC_RTF))
    og = m['timing'].get('outages')
    if og and og['count']:
        out.append(Finding(f"{og['count']} outage(s) of the commands (listed under Timing).",
                           DOC_OUTAGES))
    return out


def _target_pace(m):
    last = ((m['timing'].get('plant_diagnostics') or {}).get('last_status') or {})
    for values in last.values():
        rtf = values.get('real_time_factor')
        if rtf is not None:
            try:
                target = float(rtf)
            except ValueError:
                return ''
            if target == 0:
                return '; the plant was unpaced (target 0: as fast as the loop answers)'
            return f'; the plant was paced at a target of {target:g}'
    return ''


def _find_check(m):
    cs = m.get('check_sim')
    if not cs or not cs.get('done'):
        return []
    same = ('identical to the bit' if cs['identical']
            else f"different by up to {_fmt(cs['max_abs_diff'], '.3g')} rad")
    return [Finding(f'Re-run in-process, the tracking numbers are {same}.', DOC_METRICS)]


# -- figures and tables of the analyze page ------------------------------------------------
def _analyze_figure_blocks(page, m, out_dir):
    figs, skipped = m.get('figures') or {}, m.get('figures_skipped') or {}
    if not figs and not skipped:
        return
    page.heading('Figures')
    ev = ' Dotted vertical lines: the disturbance instants.' if m['run']['events'] else ''
    if 'errors' in figs:
        page.figure(out_dir / figs['errors'],
                    '**Tracking errors and torque.** Top: |q_d − q| per joint on a log axis '
                    '(a linear one would show the start-up transient and zero); look at the '
                    'level after the transient and at any burst. Below: the torque of each '
                    'joint, commanded τd (solid) and applied τ after the deadzone (dashed): '
                    'their gap is the deadzone, a band is chatter.' + ev,
                    skipped=skipped.get('errors', ()))
    if 'fig7' in figs:
        page.figure(out_dir / figs['fig7'],
                    '**Fig. 7 panels** for the controller that ran: (a, b) joint tracking, '
                    '(c) errors, (d) Cartesian path, (e–h) σ̂0, σ̂3, σ̂4, â with the true values '
                    'dashed where known — an estimate that stays flat far from its dashed line '
                    'was not excited — (i) z vs ẑ, (j) T_f vs T̂_f, (k) d̂+, (l) u1, commanded '
                    'τd1 and applied τ1.' + ev, skipped=skipped.get('fig7', ()),
                    paper={'figure': 'the paper’s Fig. 7 (Case I, RFNN_WDFO)'})
    if 'torque_spectrum' in figs:
        page.figure(out_dir / figs['torque_spectrum'],
                    '**Torque spectrum** after the transient: power of the commanded torque '
                    f'against frequency; power right of the dotted {CHATTER_HZ:g} Hz line is '
                    'chatter (its share is in the legend).',
                    skipped=skipped.get('torque_spectrum', ()))
    elif skipped.get('torque_spectrum'):
        page.figure(None, '**Torque spectrum**', skipped=skipped['torque_spectrum'])
    if 'saturation' in figs:
        page.figure(out_dir / figs['saturation'],
                    "**Drive saturation**: each joint's commanded torque τd against its drive "
                    'limit (dashed, `drive_torque_limit`); the marks are the steps the drive '
                    'clipped. A command pinned at the limits is a limit cycle the drive cuts '
                    'short, not tracking.', skipped=skipped.get('saturation', ()))
    if 'cartesian' in figs:
        page.figure(out_dir / figs['cartesian'],
                    '**Cartesian path** of the end effector h(q) against the reference circle '
                    '(1 cm radius): at this scale a good run draws one line.')


def _tracking_table(m):
    tr = m['tracking']
    if not tr:
        return None
    cols = [Column('joint'), Column('RMS', 'rad'), Column('max |e|', 'rad'),
            Column('RMS after transient', 'rad'), Column('max after transient', 'rad'),
            Column('final', 'rad')]
    rows = [[j, *(tr[j][k] for k in ('rms', 'max_abs', 'rms_after_transient',
                                     'max_abs_after_transient', 'final'))]
            for j in ('joint1', 'joint2') if j in tr]
    rows += [[f'{j}, measured q (what the controller saw)', e['rms'], e['max_abs'],
              None, None, None] for j, e in (tr.get('measured') or {}).items()]
    if 'cartesian' in tr:
        c = tr['cartesian']
        rows.append(['end effector ‖(x_d, y_d) − h(q)‖ (m, not rad)', c['rms_m'], c['max_m'],
                     c['rms_after_transient_m'], c['max_after_transient_m'], None])
    note = (f"Source: {tr.get('source')}. After transient = t ≥ {m['transient_s']:g} s; "
            '— : not computed for that row.' + (f" Note: {tr['note']}." if tr.get('note') else ''))
    return Table('Tracking error', cols, rows, note)


def _effort_table(effort):
    if not effort:
        return None
    cols = [Column('signal'), Column('joint'), Column('RMS', 'N·m'), Column('peak |·|', 'N·m'),
            Column('RMS after transient', 'N·m'), Column('peak after transient', 'N·m'),
            Column(f'power above {CHATTER_HZ:g} Hz after transient', '%')]
    rows = []
    for e in effort.values():
        for j in ('joint1', 'joint2'):
            if j in e:
                v = e[j]
                hf = v.get('hf_share_after_transient')
                rows.append([e['source'], j, v['rms'], v['peak'], v['rms_after_transient'],
                             v['peak_after_transient'], None if hf is None else 100 * hf])
    return Table('Control effort', cols, rows,
                 '— in the last column: computed for the commanded torque only.')


COLUMN_LABELS = (   # the study row's effort columns (core/effort.py) as the page shows them
    ('tau_rms_{}', 'RMS τd', 'N·m'), ('tau_peak_{}', 'peak |τd|', 'N·m'),
    ('tau_rate_rms_{}', 'RMS dτd/dt', 'N·m/s'), ('hf_share_{}', 'power above 50 Hz', '1'),
    ('saturated_fraction_{}', 'saturated steps', '1'))


def _columns_table(effort):
    cols = ((effort or {}).get('commanded') or {}).get('columns')
    if not cols:
        return None
    rows = [[label, unit, cols.get(key.format(1)), cols.get(key.format(2))]
            for key, label, unit in COLUMN_LABELS]
    rows += [['∫Σ τ q̇ dt (mechanical work)', 'J', cols.get('energy_mech'), None],
             ['∫Σ τd² dt', 'N²·m²·s', cols.get('energy_sq'), None],
             ['steps with some joint clipped', '1', cols.get('saturated_fraction'), None],
             ['chatter', '', _yes_no(cols.get('chatter')), None]]
    return Table('Effort as a study row has it (the same columns, core/effort.py)', [
        Column('column'), Column('unit'), Column('joint 1 / run'), Column('joint 2')], rows,
        'Whole run except the share above 50 Hz (after the transient); — : not recorded '
        '(a bag has no drive clipping flags).')


def _estimate_tables(m):
    est = m['estimates']
    if not est:
        return []
    params = [(n, e) for n, e in est.items() if 'initial' in e]
    states = [(n, e) for n, e in est.items() if 'initial' not in e]
    out = []
    if params:
        out.append(Table('Estimated parameters', [
            Column('estimate'), Column('initial'), Column('final'), Column('mean'),
            Column('mean after transient'), Column('true'), Column('what it did')],
            [[_est_name(n), e['initial'], e['final'], e['mean'], e['mean_after_transient'],
              e['true'], e.get('note', '')] for n, e in params],
            'Units: σ̂0 N·m/rad, σ̂3 N·m/rad², σ̂4 N·m·s/rad, â none, d̂± N·m.'))
    if states:
        rows = []
        for n, e in states:
            if 'rms_error' in e:
                rows.append([_est_name(n), e['final'], e['mean'], e['true_final'], e['true_mean'],
                             e['rms_error'], e['max_abs_error'], e['rms_error_after_transient']])
            else:
                rows.append([_est_name(n), e['final'], e['mean'], e['true'], None, None, None,
                             None])
        out.append(Table('Estimated states', [
            Column('estimate'), Column('final'), Column('mean'), Column('true final'),
            Column('true mean'), Column('RMS error'), Column('max error'),
            Column('RMS error after transient')], rows,
            'Units: ẑ rad, T̂f N·m. — : the true state is not recorded.'))
    return out


def _timing_lines(tm, mode):
    L = []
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
            L.append(f"- published at {_fmt(js['rate_wall_hz'])} Hz wall: achieved real-time "
                     f"factor {_fmt(js['real_time_factor'])} (simulated s per wall-clock s); "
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
    L += _diagnostics_lines(tm.get('plant_diagnostics'), mode)
    L += _report_outages(tm.get('outages'))
    return L


def _diagnostics_lines(pd_, mode):
    """Write the plant's own report as words and a list (no raw dicts, NaN explained)."""
    if not pd_:
        return ['- plant-measured command latency: unknown (no /plant/diagnostics)']
    latency = pd_['command_latency']
    L = [f"- `/plant/diagnostics`: {pd_['count']} messages"]
    if isinstance(latency, dict):
        L.append('  - plant-measured command latency (µs; last reported value, and mean and max '
                 'over the reports that had one): ' + '; '.join(
                     f"{k.rpartition('/')[2].removesuffix('_us')} last {_fmt(v['last'])}, "
                     f"mean {_fmt(v['mean'])}, max {_fmt(v['max'])}"
                     for k, v in latency.items()))
    else:
        L.append(f'  - plant-measured command latency: {latency}')
    for name, values in pd_['last_status'].items():
        L.append(f'  - last status `{name}`: '
                 + ', '.join(f'{k} = {_status_value(k, v, mode)}' for k, v in values.items()))
    return L


def _status_value(key, value, mode):
    """Return a status value as text; a NaN says why it is not a number."""
    if str(value).strip().lower() != 'nan':
        if key == 'real_time_factor' and str(value).strip() in ('0', '0.0'):
            return '0 (target: unpaced)'
        return str(value)
    if key.startswith('period_jitter') and mode == 'lockstep':
        return 'not measured (lockstep paces no period)'
    return 'not measured yet (the plant reported NaN: no sample in its window)'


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


def _check_lines(cs):
    if not cs:
        return []
    if cs.get('done'):
        same = 'identical' if cs['identical'] else 'not identical'
        return [f"Re-ran the recorded case in-process ({cs['steps_in_process']} steps; bag: "
                f"{cs['steps_in_bag']}): largest difference of the tracking numbers "
                f"{_fmt(cs['max_abs_diff'])} rad ({same})."]
    return [f"Not done: {cs['why']}."]


def percent_of(p) -> str:
    """Write a share of the reference in percent, with the factor when it is over 10×."""
    if p is None:
        return '—'
    return f'{p:.0f} %' + (f' ({p / 100:.3g}×)' if p >= 1000 else '')


def compare_page(res: dict, out_dir) -> Page:
    """
    Return the page of a comparison (compare.md and compare.html).

    Parameters
    ----------
    res : dict
        The result (compare.json).
    out_dir : str or pathlib.Path
        Where the page and its figures are.

    Returns
    -------
    page.Page
        Findings, tables, figures.

    """
    out_dir = Path(out_dir)
    t = res['table3']
    page = Page('Comparison of recordings')
    page.findings(compare_findings(res))
    ref = t[0]['label'] if t else '—'
    page.table(Table(
        "RMS joint-tracking error over the whole run (Table 3's form)",
        [Column('run'), Column('controller'), Column('case'), Column('link 1', 'rad'),
         Column(f"link 1, % of {ref}'s"), Column('link 2', 'rad'), Column(f"link 2, % of {ref}'s"),
         Column('bag')],
        [[r['label'], r['controller'], r['case'], r['rms_link1'],
          percent_of(r['reduction_link1_percent']), r['rms_link2'],
          percent_of(r['reduction_link2_percent']), f"`{r['bag']}` ({r['status']})"] for r in t],
        f"% of {ref}'s = 100 · RMS / RMS of {ref}: what the paper's Table 3 calls "
        "\"reduction\" (its RFNN_WFO 93 % is an error 7 % below RFNN's); over 100 % is an error "
        "larger than the reference's."))
    page.table(Table(
        'Maximum |error| over the whole run, and RMS and maximum after the transient '
        f"(t ≥ {res['transient_s']:g} s)",
        [Column('run'), Column('link 1 max', 'rad'), Column('link 2 max', 'rad'),
         Column('link 1 RMS after', 'rad'), Column('link 2 RMS after', 'rad'),
         Column('link 1 max after', 'rad'), Column('link 2 max after', 'rad')],
        [[r['label'], r['max_link1'], r['max_link2'], r['rms_after_transient_link1'],
          r['rms_after_transient_link2'], r['max_after_transient_link1'],
          r['max_after_transient_link2']] for r in t]))
    page.table(_compare_torque_table(res))
    page.text('Conditions in force per run (the recorded plant config):\n\n'
              + '\n'.join(f"- {r['label']}: {r['conditions']}" for r in t))
    problems = [(r['label'], n) for r in t for n in r['notes']]
    if problems:
        page.text('Problems:\n\n' + '\n'.join(f'- {label}: {n}' for label, n in problems))
    if 'paper_table3' in res:
        b1, b2 = PAPER_TABLE3[RFNN]
        page.table(Table("The paper's Table 3 (Case I), for reference", [
            Column('controller'), Column('link 1', 'rad'), Column("link 1, % of RFNN's"),
            Column('link 2', 'rad'), Column("link 2, % of RFNN's")],
            [[c, v1, percent_of(100 * v1 / b1), v2, percent_of(100 * v2 / b2)]
             for c, (v1, v2) in PAPER_TABLE3.items()]))
    _compare_figure_blocks(page, res, out_dir)
    return page


def _compare_torque_table(res):
    rows = []
    for r in res['table3']:
        hf = [r.get(f'torque_hf_share_link{j}') for j in (1, 2)]
        sat = r.get('saturated_fraction')
        rows.append([r['label'], r.get('torque_rms_after_transient_link1'),
                     r.get('torque_rms_after_transient_link2'),
                     *(None if h is None else 100 * h for h in hf), _yes_no(r.get('chatter')),
                     None if sat is None else 100 * sat])
    return Table(f"Commanded torque τd after the transient (t ≥ {res['transient_s']:g} s)", [
        Column('run'), Column('link 1 RMS', 'N·m'), Column('link 2 RMS', 'N·m'),
        Column(f'link 1 power above {CHATTER_HZ:g} Hz', '%'),
        Column(f'link 2 power above {CHATTER_HZ:g} Hz', '%'), Column('chatter'),
        Column('saturated steps', '%')], rows,
        '— : the bag has no commanded torque, or too few samples after the transient; '
        'saturated steps: only an in-process run logs the drive clipping (sat_i). Chatter: '
        f'{CHATTER_RULE} (docs/analysis.md, "Chatter"); a '
        'chattering run is never named the lowest error.')


def _yes_no(flag):
    return None if flag is None else ('yes' if flag else 'no')


def compare_findings(res: dict) -> list:
    """
    Return the findings of a comparison, each made from the numbers it states.

    Parameters
    ----------
    res : dict
        The result (compare.json).

    Returns
    -------
    list of page.Finding
        The lowest error per link (whole run and after the transient) and by how
        much, the paper's Table 3 where it applies, the torque's high-frequency share.

    """
    t = res['table3']
    out = []
    for key, when in (('rms', 'over the whole run'),
                      ('rms_after_transient', f"after t = {res['transient_s']:g} s")):
        for j in (1, 2):
            ok = [(r[f'{key}_link{j}'], r['label']) for r in t
                  if r[f'{key}_link{j}'] is not None and not r.get('chatter')]
            if len(ok) < 2:
                continue
            ok.sort()
            (best, who), (nxt, who2) = ok[0], ok[1]
            worst, who_w = ok[-1]
            text = (f'Link {j} {when}: {who} has the lowest RMS error, {best:.3g} rad, '
                    f'{_times(best, nxt)} {who2}')
            if len(ok) > 2:
                text += f' and {_times(best, worst)} {who_w} (the largest, {worst:.3g} rad)'
            out.append(Finding(text + '.', DOC_TABLE3))
    out += _compare_paper_findings(res)
    chat = [r['label'] for r in t if r.get('chatter')]
    if chat:
        out.append(Finding(f"Chattering (left out of the lowest-error findings): {', '.join(chat)}"
                           f' — {CHATTER_RULE}.', DOC_TORQUE))
    hf = [(r.get(f'torque_hf_share_link{j}'), r['label'], j) for r in t for j in (1, 2)
          if r.get(f'torque_hf_share_link{j}') is not None]
    if hf:
        h, who, j = max(hf)
        out.append(Finding(f'The most high-frequency torque: {who}, link {j}, {100 * h:.2g} % of '
                           f'its commanded-torque power above {CHATTER_HZ:g} Hz after the '
                           'transient.', DOC_TORQUE))
    return out


def _compare_paper_findings(res):
    if 'paper_table3' not in res:
        return []
    words = []
    for r in res['table3']:
        paper = PAPER_TABLE3.get(r['controller'])
        if paper and r['rms_link1'] is not None and r['rms_link2'] is not None:
            words.append(f"{r['label']} {_times(r['rms_link1'], paper[0])} / "
                         f"{_times(r['rms_link2'], paper[1])}")
    if not words:
        return []
    return [Finding("Against the paper's Table 3 (link 1 / link 2): " + '; '.join(words) + '.',
                    DOC_PAPER)]


def _compare_figure_blocks(page, res, out_dir):
    figs, skipped = res['figures'], res.get('figures_skipped') or {}
    if not figs and not skipped:
        return
    page.heading('Figures')
    ev = '; dotted lines: disturbance instants' if res['events'] else ''
    if 'errors' in figs:
        page.figure(out_dir / figs['errors'],
                    '**Errors and torque of every run**: |q_d − q| on a log axis where the '
                    'errors span decades (the runs separate after the transient, where a '
                    "linear axis shows them all as zero), then each joint's torque, commanded "
                    f"(solid) and applied (dashed), in the run's colour{ev}.",
                    skipped=skipped.get('errors', ()),
                    paper={'figure': "the paper's Figs. 8 (a, b), 9 and 10 (a–d)"})
    if 'u1_tau1' in figs:
        page.figure(out_dir / figs['u1_tau1'],
                    '**u1, commanded τd1 and applied τ1** of each run: the deadzone compensation '
                    'is the gap between u1 and τd1.',
                    paper={'figure': "the paper's Fig. 8 (c, d)"})
    if 'u_r' in figs or skipped.get('u_r'):
        page.figure(out_dir / figs['u_r'] if 'u_r' in figs else None,
                    '**Robust terms u_r** of the runs that have one.',
                    skipped=skipped.get('u_r', ()),
                    paper={'figure': "the paper's Fig. 10 (e, f)"})
    if 'torque_spectrum' in figs:
        page.figure(out_dir / figs['torque_spectrum'],
                    '**Commanded torque spectrum** after the transient: power right of the '
                    f"dotted {CHATTER_HZ:g} Hz line is chatter; each run's share is in the "
                    'legend.', skipped=skipped.get('torque_spectrum', ()))
