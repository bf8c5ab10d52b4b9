"""
``rfnn reproduce``: the paper's cases in-process, with results.json, Table 3 and figures.

Cases I, II, III(i), III(ii) for the four RFNN controllers, and the constrained
task (Section 5.2) for PD, RFNN and RFNN_WDFO. results.json is strict JSON: a
value that is not a finite number (a diverged run) is written as null, as the
analysis writes it.

Beyond the paper (``beyond_paper`` in results.json, beyond_paper.md): Case I
for PD, the four RFNN variants and the baselines CT_LuGre, PID_FF, IDEAL under
the paper's ideal conditions, under config/realistic.yaml (2^20-count encoder,
filtered differenced velocity, one step of command delay) and under that preset
with the gains lowered (config/realistic_retuned.yaml).
"""
from __future__ import annotations

from concurrent.futures import ProcessPoolExecutor
import json
import math
import os
from pathlib import Path
import platform
import sys

import numpy as np

from ...core.params import BASELINES, default_config_dir, load_cases, load_config
from ...core.simulation import rms, run as run_config, simulate, simulate_constrained

CASES = ('I', 'II', 'III_i', 'III_ii')
RFNN_CONTROLLERS = ('RFNN', 'RFNN_WFO', 'RFNN_WDO', 'RFNN_WDFO')
CONSTRAINED_CONTROLLERS = ('PD', 'RFNN', 'RFNN_WDFO')   # Fig. 13
PAPER_TABLE3 = {  # Table 3, Case I: RMS joint tracking error (rad)
    'RFNN': [3.0e-3, 2.62e-4], 'RFNN_WFO': [2.8e-3, 8.97e-6],
    'RFNN_WDO': [3.72e-4, 2.62e-4], 'RFNN_WDFO': [1.73e-4, 2.93e-6],
}
DEFAULT_DURATION = 5.0
BEYOND_CONTROLLERS = ('PD',) + RFNN_CONTROLLERS + BASELINES
BEYOND_CONDITIONS = {   # name: parameter files loaded on top of config/paper.yaml
    'paper': (),
    'realistic': ('realistic.yaml',),
    'realistic_retuned': ('realistic.yaml', 'realistic_retuned.yaml'),
}
BEYOND_TITLES = {'paper': "paper's conditions", 'realistic': 'config/realistic.yaml',
                 'realistic_retuned': 'realistic, gains lowered'}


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
        ``rms_rad``, ``max_abs_rad`` (None where not finite), ``diverged``, ``steps``.

    """
    e = result.error()
    finite = bool(np.all(np.isfinite(e)))
    return {
        'rms_rad': [rms(e[:, i]) if finite else None for i in range(2)],
        'max_abs_rad': [float(np.max(np.abs(e[:, i]))) if finite else None for i in range(2)],
        'diverged': bool(result.diverged),
        'steps': int(len(result.t)),
    }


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
    simulate('I', 'RFNN_WDFO', 0.002)
    if constrained:
        simulate_constrained('RFNN_WDFO', 0.002)
    bar = _progress(len(jobs), progress)
    with ProcessPoolExecutor(max_workers=workers) as pool:
        for case, ctrl, summary, r in pool.map(_run_one, jobs):
            results[case][ctrl] = summary
            if keep is None or (case, ctrl) in keep:
                kept[(case, ctrl)] = r
            bar.update(1)
            bar.set_postfix_str(f'{case} {ctrl}')
    bar.close()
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
    files = [base / 'paper.yaml'] + [base / f for f in BEYOND_CONDITIONS[conditions]]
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
    bar = _progress(len(jobs), progress)
    with ProcessPoolExecutor(max_workers=workers or min(len(jobs), os.cpu_count() or 1)) as pool:
        for conditions, ctrl, summary in pool.map(_run_beyond, jobs):
            out[conditions][ctrl] = summary
            bar.update(1)
    bar.close()
    return out


def _cell(summary: dict, i: int, dt: float) -> str:
    if summary['diverged']:
        steps = summary['steps']
        return f'diverged at {steps * dt:.3f} s' if steps else 'diverged (run raised)'
    return f"{summary['rms_rad'][i]:.3g}"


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
    lines = ['# Beyond the paper (not in Park & Han 2011): Case I RMS tracking error (rad)', '',
             'Baselines CT_LuGre, PID_FF, IDEAL and the real-arm presets are ours '
             '(docs/model.md, "Beyond the paper"). realistic = config/realistic.yaml: '
             '2^20-count encoder, differenced velocity through a 200 Hz low-pass, one step '
             'of command delay; gains lowered = config/realistic_retuned.yaml on top.', '',
             f'| controller | {head} |', '|---' * (1 + 2 * len(sets)) + '|']
    for ctrl in BEYOND_CONTROLLERS:
        cells = [_cell(beyond[c][ctrl], i, dt) for c in sets for i in range(2)
                 if ctrl in beyond[c]]
        lines.append(f'| {ctrl} | ' + ' | '.join(cells) + ' |')
    lines += ['', 'Each row: the same controller and parameters as `rfnn sim` would run; '
              'RMS of q_d minus the true q over the whole run.']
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
        One line per preset (IDEAL, the lower bound, left out of the ranking).

    """
    out = []
    for conditions, rows in beyond.items():
        words = []
        for i in range(2):
            ok = {k: v['rms_rad'][i] for k, v in rows.items()
                  if k != 'IDEAL' and not v['diverged'] and v['rms_rad'][i] is not None}
            if not ok:
                words.append(f'link {i + 1}: every controller diverged')
                continue
            ranked = sorted(ok, key=ok.get)
            best = ranked[0]
            nxt = (f', {ok[ranked[1]] / ok[best]:.3g}x below {ranked[1]}'
                   if len(ranked) > 1 else '')
            words.append(f'link {i + 1}: {best} {ok[best]:.3g} rad{nxt}')
        n_div = sum(v['diverged'] for v in rows.values())
        out.append(f'beyond the paper, {BEYOND_TITLES.get(conditions, conditions)}: '
                   + '; '.join(words) + f' ({n_div} of {len(rows)} diverged)')
    return out


def _progress(total, enabled):
    from tqdm import tqdm
    return tqdm(total=total, desc='reproduce', unit='run', disable=not enabled,
                file=sys.stderr, dynamic_ncols=True)


def table3_markdown(case_i: dict) -> str:
    """Table 3 with our numbers beside the paper's."""
    lines = ['# Table 3: RMS joint-tracking error, unconstrained robot, Case I', '',
             '| controller | link 1 ours (rad) | link 1 paper | reduction ours | reduction paper '
             '| link 2 ours (rad) | link 2 paper | reduction ours | reduction paper |',
             '|---|---|---|---|---|---|---|---|---|']
    base = case_i['RFNN']['rms_rad']
    pbase = PAPER_TABLE3['RFNN']
    for name in RFNN_CONTROLLERS:
        ours, paper = case_i[name]['rms_rad'], PAPER_TABLE3[name]
        cells = [name]
        for i in range(2):
            mine = math.nan if ours[i] is None else ours[i]
            cells += [f'{mine:.3g}', f'{paper[i]:.3g}',
                      f'{100 * _ratio(ours[i], base[i]):.0f} %',
                      f'{100 * paper[i] / pbase[i]:.0f} %']
        lines.append('| ' + ' | '.join(cells) + ' |')
    lines += ['', 'Reduction = RMS / RMS of RFNN. Settings in results.json.']
    return '\n'.join(lines) + '\n'


def _ratio(a, b):
    """Return a / b, or NaN when either is missing (a diverged run) or b is 0."""
    return a / b if a is not None and b else math.nan


def targets_report(results: dict) -> list[str]:
    """
    Check the issue's targets and word them (reported, never asserted).

    Parameters
    ----------
    results : dict
        {case: {controller: summary}} of a complete ``run_matrix``.

    Returns
    -------
    list of str
        One line per target; a diverged run's numbers read "nan".

    """
    c1 = results['I']
    out = []
    wdfo = [math.nan if v is None else v for v in c1['RFNN_WDFO']['rms_rad']]
    for i, paper in enumerate(PAPER_TABLE3['RFNN_WDFO']):
        ok = wdfo[i] <= paper
        out.append(f'RFNN_WDFO Case I link {i + 1}: {wdfo[i]:.3g} rad vs paper {paper:.3g} '
                   f"({'met' if ok else 'NOT met'}; ratio {wdfo[i] / paper:.2g})")
    l1 = [math.nan if v is None else v for v in (c1[n]['rms_rad'][0] for n in RFNN_CONTROLLERS)]
    order = all(a > b for a, b in zip(l1, l1[1:]))
    out.append('link 1 ordering RFNN > RFNN_WFO > RFNN_WDO > RFNN_WDFO: '
               + ('holds' if order else 'does NOT hold')
               + ' (' + ', '.join(f'{v:.3g}' for v in l1) + ')')
    for fo, base in (('RFNN_WFO', 'RFNN'), ('RFNN_WDFO', 'RFNN_WDO')):
        ratio = _ratio(c1[base]['rms_rad'][1], c1[fo]['rms_rad'][1])
        out.append(f'link 2 friction observer {base} -> {fo}: error reduced {ratio:.3g}x '
                   f"({'over' if ratio > 10 else 'NOT over'} an order of magnitude)")
    for case in CASES[1:]:
        r = [math.nan if v is None else v for v in results[case]['RFNN_WDFO']['rms_rad']]
        out.append(f'RFNN_WDFO Case {case}: {r[0]:.3g}, {r[1]:.3g} rad '
                   f'({_ratio(r[0], wdfo[0]):.2g}x, {_ratio(r[1], wdfo[1]):.2g}x Case I)')
    c = results.get('constrained')
    if c and all(k in c for k in CONSTRAINED_CONTROLLERS):
        e = {k: math.nan if c[k]['rms_m'] is None else c[k]['rms_m']
             for k in CONSTRAINED_CONTROLLERS}
        ok = e['RFNN_WDFO'] < e['RFNN'] and e['RFNN_WDFO'] < e['PD']
        out.append('constrained: RFNN_WDFO below PD and RFNN (Fig. 13): '
                   + ('holds' if ok else 'does NOT hold') + ' ('
                   + ', '.join(f'{k} {v:.3g} m' for k, v in e.items()) + ')')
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


def write_figures(out: Path, kept: dict, duration: float) -> list[str]:
    """
    Write Fig. 1, 7, 8, 9, 10 as PNG.

    Parameters
    ----------
    out : pathlib.Path
        Output directory.
    kept : dict
        {(case, controller): SimResult} from ``run_matrix``.
    duration : float
        Simulated seconds per run.

    Returns
    -------
    list of str
        The file names written.

    """
    from ...analysis import paper_figures
    return paper_figures.write_all(out, kept, duration)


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
        doc['targets'] = targets_report(results)
        (out / 'table3.md').write_text(table3_markdown(results['I']))
    if not args.no_beyond:
        doc['beyond_paper'] = run_beyond(args.duration, args.workers, not args.no_progress)
        doc['settings']['beyond_paper'] = {'case': 'I', 'conditions': {
            c: [str(default_config_dir() / f) for f in files]
            for c, files in BEYOND_CONDITIONS.items()}}
        (out / 'beyond_paper.md').write_text(
            beyond_markdown(doc['beyond_paper'], doc['settings']['config']['plant_node']['dt']))
    write_results(out / 'results.json', doc)
    figures = [] if args.no_figures else write_figures(out, kept, args.duration)
    print(f"wrote {out / 'results.json'}" + (f", {out / 'table3.md'}" if complete else '')
          + ('' if args.no_beyond else f", {out / 'beyond_paper.md'}"))
    for f in figures:
        print(f'wrote {out / f}')
    for line in doc.get('targets', []):
        print('  ' + line)
    for line in [] if args.no_beyond else beyond_winners(doc['beyond_paper']):
        print('  ' + line)
    return 0
