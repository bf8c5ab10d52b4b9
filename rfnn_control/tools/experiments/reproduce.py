"""
``rfnn reproduce``: the paper's cases in-process, with results.json, Table 3 and figures.

Cases I, II, III(i), III(ii) for the four RFNN controllers, and the constrained
task (Section 5.2) for PD, RFNN and RFNN_WDFO. results.json is strict JSON: a
value that is not a finite number (a diverged run) is written as null, as the
analysis writes it. Beyond the paper (``beyond_paper`` in results.json,
beyond_paper.md): Case I for every controller under :data:`BEYOND_CONDITIONS`
(docs/model.md, "Results: the paper's gains"). ``--closest`` adds the four cases
under config/paper_closest.yaml into OUT/paper_closest/ (docs/model.md, "Calibration
against Table 3").
"""
from __future__ import annotations

from concurrent.futures import ProcessPoolExecutor
import json
import math
import os
from pathlib import Path
import platform

import numpy as np

from ..progress import Progress
from ...analysis.metrics import finite_or_none, json_safe, PAPER_TABLE3
from ...core.control.registry import (IDEAL, NAMES, PD, RFNN, RFNN_VARIANTS, RFNN_WDFO,
                                      RFNN_WDO, RFNN_WFO)
from ...core.effort import EFFORT_COLUMNS
from ...core.fast import metrics_of
from ...core.params import CASES, default_config_dir, load_cases, load_config, load_yaml
from ...core.simulation import rms, run as run_config, simulate, simulate_constrained

RFNN_CONTROLLERS = RFNN_VARIANTS
CONSTRAINED_CONTROLLERS = (PD, RFNN, RFNN_WDFO)   # Fig. 13
DEFAULT_DURATION = 5.0
BEYOND_CONTROLLERS = NAMES          # the paper's and the baselines
BEYOND_CONDITIONS = {   # name: parameter files on top of config/paper.yaml ({controller}: its own)
    'paper': (),
    'paper_tuned': ('tuned/paper/{controller}.yaml',),
    'realistic': ('realistic.yaml',),
    'realistic_tuned': ('realistic.yaml', 'tuned/realistic/{controller}.yaml'),
}
BEYOND_TITLES = {'paper': "paper's conditions", 'paper_tuned': 'paper, tuned',
                 'realistic': 'config/realistic.yaml', 'realistic_tuned': 'realistic, tuned'}


def summarize(result) -> dict:
    """
    Summarize one free-arm run: RMS and max |y1| per link, and whether it diverged.

    Parameters
    ----------
    result : core.simulation.SimResult
        The run.

    Returns
    -------
    dict
        ``rms_rad``, ``max_abs_rad`` (None where not finite), ``diverged``,
        ``steps``, and for the free arm ``effort``: the study row's effort
        columns (``core.effort.EFFORT_COLUMNS``: commanded torque, rate,
        high-frequency share, energy, saturation, ``chatter``).

    """
    e = result.error()
    finite = bool(np.all(np.isfinite(e)))
    out = {
        'rms_rad': [rms(e[:, i]) if finite else None for i in range(2)],
        'max_abs_rad': [float(np.max(np.abs(e[:, i]))) if finite else None for i in range(2)],
        'diverged': bool(result.diverged),
        'steps': int(len(result.t)),
    }
    if 'q_true_1' in result.signals and len(result.t) > 1:     # the free arm
        m = metrics_of(result)
        out['effort'] = {k: bool(m[k]) if k == 'chatter' else finite_or_none(m[k])
                         for k in EFFORT_COLUMNS}
    return out


def summarize_constrained(result) -> dict:
    """
    Summarize a constrained run: ``summarize``'s fields plus the free coordinate's, in m.

    Parameters
    ----------
    result : core.simulation.SimResult
        The constrained run.

    Returns
    -------
    dict
        ``summarize``'s fields, ``rms_m``, ``max_abs_m`` and
        ``max_constraint_residual_m`` (None where not finite).

    """
    out = summarize(result)
    y1 = result['y1']
    finite = bool(np.all(np.isfinite(y1)))
    out['rms_m'] = rms(y1) if finite else None
    out['max_abs_m'] = float(np.max(np.abs(y1))) if finite else None
    out['max_constraint_residual_m'] = finite_or_none(
        np.max(np.abs(result['constraint_residual'])))
    return out


def write_results(path: Path, doc: dict) -> Path:
    """
    Write ``doc`` as strict JSON (non-finite numbers as null) to ``path``.

    Parameters
    ----------
    path : pathlib.Path
        The results.json to write.
    doc : dict
        The results document.

    Returns
    -------
    pathlib.Path
        ``path``.

    """
    path.write_text(json.dumps(json_safe(doc), indent=2, allow_nan=False))
    return path


def _run_one(job):
    case, controller, duration, overrides = job
    if case == 'constrained':
        r = simulate_constrained(controller, duration, overrides=overrides)
        return case, controller, summarize_constrained(r), r
    r = simulate(case, controller, duration, overrides=overrides)
    return case, controller, summarize(r), r


def run_matrix(cases=CASES, controllers=RFNN_CONTROLLERS, duration=DEFAULT_DURATION,
               overrides=None, workers=None, progress=True, keep=None, constrained=()):
    """
    Run every (case, controller) pair, and the constrained task, on ``workers`` processes.

    Parameters
    ----------
    cases, controllers : sequence of str
        The free arm's cases and controllers to run, every pair.
    duration : float
        Simulated seconds per run.
    overrides : dict, optional
        {node: {param: value}} on top of the config files.
    workers : int, optional
        Processes (default: one per job, at most the cores).
    progress : bool
        Show a progress bar on stderr.
    keep : collection of (str, str), optional
        The (case, controller) pairs whose SimResult to return (None: all).
    constrained : sequence of str
        Controllers to run on the constrained task (case "constrained").

    Returns
    -------
    tuple
        ({case: {controller: summary}}, {(case, controller): SimResult}).

    """
    jobs = [(c, k, duration, overrides) for c in cases for k in controllers]
    jobs += [('constrained', k, duration, overrides) for k in constrained]
    cases = tuple(cases) + (('constrained',) if constrained else ())
    workers = workers or min(len(jobs), os.cpu_count() or 1)
    results, kept = {c: {} for c in cases}, {}
    # load the compiled kernels once here: forked workers inherit them instead of
    # each loading numba's cache (about a second apiece)
    simulate('I', RFNN_WDFO, 0.002)
    if constrained:
        simulate_constrained(RFNN_WDFO, 0.002)
    with Progress(len(jobs), 'reproduce: paper cases', 'runs', enabled=progress) as bar, \
            ProcessPoolExecutor(max_workers=workers) as pool:
        for case, ctrl, summary, r in pool.map(_run_one, jobs):
            results[case][ctrl] = summary
            if keep is None or (case, ctrl) in keep:
                kept[(case, ctrl)] = r
            bar.update(1, note=f'{case} {ctrl}')
    return results, kept


def beyond_config(conditions: str, controller: str) -> dict:
    """
    Return the validated Case I configuration of one beyond-the-paper run.

    Parameters
    ----------
    conditions : str
        A key of :data:`BEYOND_CONDITIONS`.
    controller : str
        One of :data:`BEYOND_CONTROLLERS`.

    Returns
    -------
    dict
        {node: {param: value}}: config/paper.yaml, the preset's files, the controller.

    """
    base = default_config_dir()
    files = [base / 'paper.yaml'] + [base / f.format(controller=controller)
                                     for f in BEYOND_CONDITIONS[conditions]]
    return load_config(files, overrides={'controller_node': {'controller': controller},
                                         'plant_node': {'case': 'I'}})


def _run_beyond(job):
    conditions, controller, duration = job
    try:
        summary = summarize(run_config(beyond_config(conditions, controller), duration, 'I'))
    except (ValueError, FloatingPointError) as exc:    # a controller that gave up: a row
        summary = {'rms_rad': [None, None], 'max_abs_rad': [None, None], 'diverged': True,
                   'steps': 0, 'error': str(exc)}
    summary['in_paper'] = False
    return conditions, controller, summary


def run_beyond(duration=DEFAULT_DURATION, workers=None, progress=True) -> dict:
    """
    Run Case I for every beyond-the-paper controller under every condition preset.

    Parameters
    ----------
    duration : float
        Simulated seconds per run.
    workers : int, optional
        Processes (default: all cores).
    progress : bool
        Show a progress bar on stderr.

    Returns
    -------
    dict
        {conditions: {controller: summary}}: ``summarize``'s fields plus
        ``in_paper`` False (and ``error`` for a run that raised).

    """
    jobs = [(c, k, duration) for c in BEYOND_CONDITIONS for k in BEYOND_CONTROLLERS]
    out = {c: {} for c in BEYOND_CONDITIONS}
    workers = workers or min(len(jobs), os.cpu_count() or 1)
    with Progress(len(jobs), 'reproduce: beyond the paper', 'runs', enabled=progress) as bar, \
            ProcessPoolExecutor(max_workers=workers) as pool:
        for conditions, ctrl, summary in pool.map(_run_beyond, jobs):
            out[conditions][ctrl] = summary
            bar.update(1, note=f'{conditions} {ctrl}')
    return out


def _cell(summary: dict, i: int, dt: float) -> str:
    if summary['diverged']:
        steps = summary['steps']
        return f'diverged at {steps * dt:.3f} s' if steps else 'diverged (run raised)'
    eff = summary.get('effort') or {}
    tau = eff.get(f'tau_rms_{i + 1}')
    torque = '' if tau is None else f' ({tau:.3g} N·m)'
    sat = eff.get('saturated_fraction')
    flags = (' **chatter**' if eff.get('chatter') else '') + (
        f' sat {100 * sat:.2g} %' if sat else '')
    return f"{summary['rms_rad'][i]:.3g}{torque}{flags}"


def beyond_markdown(beyond: dict, dt: float = 1e-3) -> str:
    """
    Return the beyond-the-paper table: Case I RMS per link, per controller and preset.

    Parameters
    ----------
    beyond : dict
        ``run_beyond``'s result.
    dt : float
        Sample period (s), to say when a run diverged.

    Returns
    -------
    str
        Markdown, under a heading that says it is not in the paper.

    """
    sets = list(beyond)
    head = ' | '.join(f'{BEYOND_TITLES.get(c, c)} link {i}' for c in sets for i in (1, 2))
    lines = ['# Beyond the paper (not in Park & Han 2011): Case I RMS tracking error (rad) '
             'and RMS commanded torque (N·m)', '',
             'Baselines CT_LuGre, PID_FF, IDEAL and the real-arm presets are ours '
             '(docs/model.md, "Beyond the paper"). realistic = config/realistic.yaml: '
             '2^20-count encoder, differenced velocity through a 200 Hz low-pass, one step '
             "of command delay, drive torque limits; tuned = each controller's own preset "
             'of `rfnn tune fair-comparison` on top (config/tuned/, docs/tuning.md).', '',
             f'| controller | {head} |', '|---' * (1 + 2 * len(sets)) + '|']
    for ctrl in BEYOND_CONTROLLERS:
        cells = [_cell(beyond[c][ctrl], i, dt) for c in sets for i in range(2)
                 if ctrl in beyond[c]]
        lines.append(f'| {ctrl} | ' + ' | '.join(cells) + ' |')
    lines += ['', 'Each row: the same controller and parameters as `rfnn sim` would run; '
              'RMS of q_d minus the true q over the whole run, in brackets the RMS commanded '
              'torque τd of that link. **chatter**: the command chatters (docs/analysis.md, '
              '"Chatter"); sat: the share of steps the drive clipped (drive_torque_limit). '
              'A chattering run is never the best of its preset.']
    return '\n'.join(lines) + '\n'


def beyond_winners(beyond: dict) -> list:
    """
    Say which controller has the lowest RMS on each link under each preset.

    Parameters
    ----------
    beyond : dict
        ``run_beyond``'s result.

    Returns
    -------
    list of str
        One line per preset (IDEAL, the lower bound, and chattering runs left
        out of the ranking).

    """
    out = []
    for conditions, rows in beyond.items():
        words = []
        for i in range(2):
            ok = {k: v['rms_rad'][i] for k, v in rows.items()
                  if k != IDEAL and not v['diverged'] and v['rms_rad'][i] is not None
                  and not (v.get('effort') or {}).get('chatter')}
            if not ok:
                words.append(f'link {i + 1}: every controller diverged or chattered')
                continue
            ranked = sorted(ok, key=ok.get)
            best = ranked[0]
            nxt = (f', {ok[ranked[1]] / ok[best]:.3g}x below {ranked[1]}'
                   if len(ranked) > 1 else '')
            words.append(f'link {i + 1}: {best} {ok[best]:.3g} rad{nxt}')
        n_div = sum(v['diverged'] for v in rows.values())
        chat = [k for k, v in rows.items() if (v.get('effort') or {}).get('chatter')]
        out.append(f'beyond the paper, {BEYOND_TITLES.get(conditions, conditions)}: '
                   + '; '.join(words) + f' ({n_div} of {len(rows)} diverged'
                   + (f"; chattering, not ranked: {', '.join(chat)}" if chat else '') + ')')
    return out


def _rms_or_none(summary: dict, i: int):
    v = summary['rms_rad'][i] if summary else None
    return None if v is None else float(v)


def _cell_rms(v) -> str:
    return 'diverged' if v is None else f'{v:.3g}'


def table3_markdown(case_i: dict) -> str:
    """
    Return Table 3 with our numbers beside the paper's.

    The paper's "reduction" column is the RMS as a share of RFNN's (MODEL.md,
    Table 3: RFNN_WFO's 93 % = 2.8e-3 / 3.0e-3); ours is computed the same way.

    Parameters
    ----------
    case_i : dict
        {controller: summary} of Case I.

    Returns
    -------
    str
        Markdown (a diverged run reads "diverged").

    """
    lines = ['# Table 3: RMS joint-tracking error, unconstrained robot, Case I', '',
             "% of RFNN = 100 · RMS / RMS of RFNN: the paper's \"reduction\" column "
             "(its RFNN_WFO 93 % is an error 7 % below RFNN's).", '',
             '| controller | link 1 ours (rad) | link 1 paper (rad) | link 1 % of RFNN, ours '
             '| link 1 % of RFNN, paper | link 2 ours (rad) | link 2 paper (rad) '
             '| link 2 % of RFNN, ours | link 2 % of RFNN, paper |',
             '|---|---|---|---|---|---|---|---|---|']
    for name, row in table3_rows(case_i):
        cells = [name]
        for link in row:
            cells += [_cell_rms(link['ours']), f"{link['paper']:.3g}",
                      _percent(link['ours_percent']), _percent(link['paper_percent'])]
        lines.append('| ' + ' | '.join(cells) + ' |')
    lines += ['', 'Settings in results.json.']
    return '\n'.join(lines) + '\n'


def _percent(p) -> str:
    return '—' if p is None else f'{p:.0f} %'


def table3_rows(case_i: dict) -> list:
    """
    Return Table 3's rows: per controller and link, ours and the paper's RMS and % of RFNN.

    Parameters
    ----------
    case_i : dict
        {controller: summary} of Case I.

    Returns
    -------
    list of tuple
        (controller, [link 1, link 2]) with ``ours``, ``paper`` (rad),
        ``ours_percent``, ``paper_percent`` (None where a run diverged).

    """
    out = []
    for name in RFNN_CONTROLLERS:
        links = []
        for i in range(2):
            ours, base = _rms_or_none(case_i.get(name), i), _rms_or_none(case_i.get(RFNN), i)
            paper, pbase = PAPER_TABLE3[name][i], PAPER_TABLE3[RFNN][i]
            links.append({'ours': ours, 'paper': paper, 'paper_percent': 100 * paper / pbase,
                          'ours_percent': (100 * ours / base if ours is not None and base
                                           else None)})
        out.append((name, links))
    return out


def _ratio(a, b):
    """Return a / b, or NaN when either is missing (a diverged run) or b is 0."""
    return a / b if a is not None and b else math.nan


def _word(v, unit='rad') -> str:
    return 'diverged' if v is None or not math.isfinite(v) else f'{v:.3g} {unit}'


DOC_TABLE3 = 'model.md#results-against-the-paper-table-3-case-i'
DOC_CONSTRAINED = 'model.md#5-constrained-robot-section-4-52-modelmd-7'
DOC_BEYOND = ('model.md#results-every-controller-tuned-on-the-same-budget-'
              'rfnn-tune-fair-comparison')


def targets(results: dict) -> list:
    """
    Check the issue's targets and word them (reported, never asserted).

    Parameters
    ----------
    results : dict
        {case: {controller: summary}} of a complete ``run_matrix``.

    Returns
    -------
    list of tuple
        (sentence, docs section that explains it); a diverged run reads "diverged".

    """
    c1 = results['I']
    out = []
    wdfo = [_rms_or_none(c1[RFNN_WDFO], i) for i in range(2)]
    for i, paper in enumerate(PAPER_TABLE3[RFNN_WDFO]):
        ok = wdfo[i] is not None and wdfo[i] <= paper
        ratio = f'; ratio {wdfo[i] / paper:.2g}' if wdfo[i] is not None else ''
        out.append((f'RFNN_WDFO Case I link {i + 1}: {_word(wdfo[i])} vs paper {paper:.3g} '
                    f"({'met' if ok else 'NOT met'}{ratio})", DOC_TABLE3))
    l1 = [_rms_or_none(c1[n], 0) for n in RFNN_CONTROLLERS]
    order = None not in l1 and all(a > b for a, b in zip(l1, l1[1:]))
    out.append(('link 1 ordering RFNN > RFNN_WFO > RFNN_WDO > RFNN_WDFO: '
                + ('holds' if order else 'does NOT hold')
                + ' (' + ', '.join(_word(v, '').strip() for v in l1) + ')', DOC_TABLE3))
    for fo, base in ((RFNN_WFO, RFNN), (RFNN_WDFO, RFNN_WDO)):
        ratio = _ratio(_rms_or_none(c1[base], 1), _rms_or_none(c1[fo], 1))
        out.append((f'link 2 friction observer {base} -> {fo}: error reduced {ratio:.3g}x '
                    f"({'over' if ratio > 10 else 'NOT over'} an order of magnitude)",
                    DOC_TABLE3))
    for case in CASES[1:]:
        r = [_rms_or_none(results[case][RFNN_WDFO], i) for i in range(2)]
        rel = ', '.join(f'{_ratio(a, b):.2g}x' for a, b in zip(r, wdfo))
        out.append((f'RFNN_WDFO Case {case}: {_word(r[0], "")}, {_word(r[1])} ({rel} Case I)'
                    .replace(' ,', ','), DOC_TABLE3))
    c = results.get('constrained')
    if c and all(k in c for k in CONSTRAINED_CONTROLLERS):
        e = {k: math.nan if c[k]['rms_m'] is None else c[k]['rms_m']
             for k in CONSTRAINED_CONTROLLERS}
        ok = e[RFNN_WDFO] < e[RFNN] and e[RFNN_WDFO] < e[PD]
        out.append(('constrained: RFNN_WDFO below PD and RFNN (Fig. 13): '
                    + ('holds' if ok else 'does NOT hold') + ' ('
                    + ', '.join(f'{k} {_word(v, "m")}' for k, v in e.items()) + ')',
                    DOC_CONSTRAINED))
    return out


def settings_record(duration, overrides) -> dict:
    """
    Return what a run of the matrix used: the config, the cases, seed and versions.

    Parameters
    ----------
    duration : float
        Simulated seconds per run.
    overrides : dict or None
        {node: {param: value}} on top of config/paper.yaml.

    Returns
    -------
    dict
        The ``settings`` entry of results.json.

    """
    cfg = load_config(overrides=overrides)
    return {'duration_s': duration, 'config': cfg, 'cases': load_cases(),
            'config_file': str(default_config_dir() / 'paper.yaml'),
            'seed': cfg['controller_node']['seed'], 'overrides': overrides or {},
            'python': platform.python_version(), 'numpy': np.__version__}


def write_figures(out: Path, kept: dict, duration: float, progress: bool = True) -> list:
    """
    Write Fig. 1, 7, 8, 9, 10, 12, 13 as PNG.

    Parameters
    ----------
    out : pathlib.Path
        Output directory.
    kept : dict
        {(case, controller): SimResult} from ``run_matrix``.
    duration : float
        Simulated seconds per run.
    progress : bool
        Show which figures are being drawn.

    Returns
    -------
    list of dict
        Per figure: ``file``, the paper's figure number, caption, the paper's value
        and ours (:func:`rfnn_control.analysis.paper_figures.write_all`).

    """
    from ...analysis import paper_figures
    with Progress(len(paper_figures.FIGURE_GROUPS), 'reproduce: figures', 'groups',
                  enabled=progress) as bar:
        return paper_figures.write_all(out, kept, duration,
                                       progress=lambda name: bar.update(1, note=name))


def reproduce_page(doc: dict, figs: list, out: Path):
    """
    Return the page of a reproduction: findings, Table 3, each figure beside the paper's.

    Parameters
    ----------
    doc : dict
        results.json's content.
    figs : list of dict
        :func:`write_figures`' records (empty: no figures).
    out : pathlib.Path
        The directory the figures are in.

    Returns
    -------
    rfnn_control.analysis.page.Page
        Written as report.md and report.html.

    """
    from ...analysis.page import Column, Finding, Page, Table
    page = Page('Reproduction of Park & Han (2011): Table 3 and Figs. 1, 7–10, 12, 13')
    st = doc['settings']
    page.text(f"In-process runs of {st['duration_s']:g} s each, parameters "
              f"`{st['config_file']}`, controller seed {st['seed']}; Python {st['python']}, "
              f"numpy {st['numpy']}. Every number below is in results.json.")
    found = [Finding(t, ref) for t, ref in (targets(doc['cases']) if 'targets' in doc else [])]
    if 'beyond_paper' in doc:
        found += [Finding(t, DOC_BEYOND) for t in beyond_winners(doc['beyond_paper'])]
    page.findings(found)
    if 'I' in doc['cases'] and set(RFNN_CONTROLLERS) <= set(doc['cases']['I']):
        page.table(Table("Table 3: RMS joint-tracking error, Case I, ours beside the paper's", [
            Column('controller'), Column('link 1, ours', 'rad'), Column('link 1, paper', 'rad'),
            Column("link 1, % of RFNN's: ours / paper"), Column('link 2, ours', 'rad'),
            Column('link 2, paper', 'rad'), Column("link 2, % of RFNN's: ours / paper")],
            [[name, *[v for link in row for v in (
                _cell_rms(link['ours']), link['paper'],
                f"{_percent(link['ours_percent'])} / {_percent(link['paper_percent'])}")]]
             for name, row in table3_rows(doc['cases']['I'])],
            "% of RFNN's = 100 · RMS / RMS of RFNN: the paper's \"reduction\" column (its "
            "RFNN_WFO 93 % on link 1 is an error 7 % below RFNN's)."))
    page.table(_cases_table(doc['cases']))
    if figs:
        page.heading("Figures, each beside the paper's")
    for f in figs:
        page.figure(out / f['file'] if f['file'] else None, f['caption'],
                    skipped=f.get('skipped', ()),
                    paper={'figure': f"the paper's {f['paper_figure']}", 'paper': f['paper'],
                           'ours': f['ours']})
    if 'beyond_paper' in doc:
        page.heading('Beyond the paper (not in Park & Han 2011)')
        page.text(beyond_markdown(doc['beyond_paper'], st['config']['plant_node']['dt'])
                  .split('\n', 2)[2])
    return page


def _cases_table(cases: dict):
    from ...analysis.page import Column, Table
    rows = []
    for case, runs in cases.items():
        for ctrl, sm in runs.items():
            r = sm['rms_rad']
            rows.append([case, ctrl, _cell_rms(r[0]), _cell_rms(r[1]),
                         _cell_rms(sm.get('rms_m')) if 'rms_m' in sm else '—',
                         'yes' if sm['diverged'] else 'no'])
    return Table('Every run: RMS over the whole run', [
        Column('case'), Column('controller'), Column('link 1', 'rad'), Column('link 2', 'rad'),
        Column('along the line (constrained)', 'm'), Column('diverged')], rows,
        '— : not a constrained run.')


def closest_overrides() -> dict:
    """
    Return config/paper_closest.yaml as ``{node: {param: value}}`` overrides.

    Returns
    -------
    dict
        The preset's entries (loaded on top of config/paper.yaml).

    """
    raw = load_yaml(default_config_dir() / 'paper_closest.yaml')
    return {node: dict(v.get('ros__parameters', {})) for node, v in raw.items()}


def run_closest(out: Path, args) -> dict:
    """
    Run the four cases under config/paper_closest.yaml; write its Table 3 and figures 7-10.

    Parameters
    ----------
    out : pathlib.Path
        Directory of the preset's table3.md and figures.
    args : argparse.Namespace
        ``rfnn reproduce``'s arguments (duration, workers, figures, progress).

    Returns
    -------
    dict
        ``config_file`` and ``cases`` ({case: {controller: summary}}) for results.json.

    """
    out.mkdir(parents=True, exist_ok=True)
    results, kept = run_matrix(CASES, RFNN_CONTROLLERS, args.duration,
                               overrides=closest_overrides(), workers=args.workers,
                               progress=not args.no_progress)
    (out / 'table3.md').write_text(table3_markdown(results['I']))
    if not args.no_figures:
        write_figures(out, kept, args.duration, not args.no_progress)
    return {'config_file': str(default_config_dir() / 'paper_closest.yaml'), 'cases': results}


def add_arguments(name, p):
    """Add ``rfnn reproduce``'s arguments to parser ``p``."""
    p.add_argument('--out', required=True, type=Path, help='output directory')
    p.add_argument('--duration', type=float, default=DEFAULT_DURATION,
                   help=f'simulated seconds per run (default {DEFAULT_DURATION})')
    p.add_argument('--cases', nargs='+', default=list(CASES), choices=CASES)
    p.add_argument('--controllers', nargs='+', default=list(RFNN_CONTROLLERS),
                   choices=RFNN_CONTROLLERS)
    p.add_argument('--no-constrained', action='store_true',
                   help='skip the constrained task (Section 5.2)')
    p.add_argument('--no-beyond', action='store_true',
                   help='skip the beyond-the-paper table (baselines, realistic conditions)')
    p.add_argument('--workers', type=int, default=None, help='processes (default: all cores)')
    p.add_argument('--no-figures', action='store_true', help='skip the PNG figures')
    p.add_argument('--no-progress', action='store_true', help='no progress bar')
    p.add_argument('--closest', action='store_true',
                   help='also run the four cases under config/paper_closest.yaml (the closest '
                        'configuration to Table 3, docs/model.md) into OUT/paper_closest/')


def run(name, args) -> int:
    """Run ``rfnn reproduce`` with parsed ``args``; return the exit code."""
    out = args.out
    out.mkdir(parents=True, exist_ok=True)
    results, kept = run_matrix(args.cases, args.controllers, args.duration,
                               workers=args.workers, progress=not args.no_progress,
                               constrained=() if args.no_constrained else CONSTRAINED_CONTROLLERS)
    doc = {'cases': results, 'paper_table3': {'case': 'I', 'rms_rad': PAPER_TABLE3},
           'settings': settings_record(args.duration, None)}
    complete = set(args.cases) == set(CASES) and set(args.controllers) == set(RFNN_CONTROLLERS)
    complete = complete and not args.no_constrained
    if complete:
        doc['targets'] = [text for text, _ in targets(results)]
        (out / 'table3.md').write_text(table3_markdown(results['I']))
    if not args.no_beyond:
        doc['beyond_paper'] = run_beyond(args.duration, args.workers, not args.no_progress)
        doc['settings']['beyond_paper'] = {'case': 'I', 'conditions': {
            c: [str(default_config_dir() / f) for f in files]
            for c, files in BEYOND_CONDITIONS.items()}}
        (out / 'beyond_paper.md').write_text(
            beyond_markdown(doc['beyond_paper'], doc['settings']['config']['plant_node']['dt']))
    if args.closest:
        doc['paper_closest'] = run_closest(out / 'paper_closest', args)
    write_results(out / 'results.json', doc)
    figs = ([] if args.no_figures
            else write_figures(out, kept, args.duration, not args.no_progress))
    pages = reproduce_page(doc, figs, out).write(out, 'report')
    print(f"wrote {out / 'results.json'}" + (f", {out / 'table3.md'}" if complete else '')
          + ('' if args.no_beyond else f", {out / 'beyond_paper.md'}"))
    for f in figs:
        if f['file']:
            print(f"wrote {out / f['file']}")
    for line in doc.get('targets', []):
        print('  ' + line)
    for line in [] if args.no_beyond else beyond_winners(doc['beyond_paper']):
        print('  ' + line)
    print(f"report: {pages['md']}")
    print(f"page: {pages['html']}")
    return 0
