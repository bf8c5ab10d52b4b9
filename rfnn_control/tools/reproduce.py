"""``rfnn reproduce``: the paper's Cases I, II, III(i), III(ii) for the four RFNN
controllers, in-process, with results.json, Table 3 and the paper's figures."""
from __future__ import annotations

from concurrent.futures import ProcessPoolExecutor
import json
import math
import os
from pathlib import Path
import platform
import sys

import numpy as np

from ..core.params import default_config_dir, load_cases, load_config
from ..core.simulation import rms, simulate, simulate_constrained

CASES = ('I', 'II', 'III_i', 'III_ii')
RFNN_CONTROLLERS = ('RFNN', 'RFNN_WFO', 'RFNN_WDO', 'RFNN_WDFO')
CONSTRAINED_CONTROLLERS = ('PD', 'RFNN', 'RFNN_WDFO')   # Fig. 13
PAPER_TABLE3 = {  # Table 3, Case I: RMS joint tracking error (rad)
    'RFNN': [3.0e-3, 2.62e-4], 'RFNN_WFO': [2.8e-3, 8.97e-6],
    'RFNN_WDO': [3.72e-4, 2.62e-4], 'RFNN_WDFO': [1.73e-4, 2.93e-6],
}
DEFAULT_DURATION = 5.0


def summarize(result) -> dict:
    """RMS and max |y1| per link, and whether the run diverged."""
    e = result.error()
    finite = bool(np.all(np.isfinite(e)))
    return {
        'rms_rad': [rms(e[:, i]) if finite else None for i in range(2)],
        'max_abs_rad': [float(np.max(np.abs(e[:, i]))) if finite else None for i in range(2)],
        'diverged': bool(result.diverged),
        'steps': int(len(result.t)),
    }


def summarize_constrained(result) -> dict:
    """The same fields as summarize (joint errors in rad) plus the free coordinate's, in m."""
    out = summarize(result)
    y1 = result['y1']
    finite = bool(np.all(np.isfinite(y1)))
    out['rms_m'] = rms(y1) if finite else None
    out['max_abs_m'] = float(np.max(np.abs(y1))) if finite else None
    out['max_constraint_residual_m'] = float(np.max(np.abs(result['constraint_residual'])))
    return out


def _run_one(job):
    case, controller, duration, overrides = job
    if case == 'constrained':
        r = simulate_constrained(controller, duration, overrides=overrides)
        return case, controller, summarize_constrained(r), r
    r = simulate(case, controller, duration, overrides=overrides)
    return case, controller, summarize(r), r


def run_matrix(cases=CASES, controllers=RFNN_CONTROLLERS, duration=DEFAULT_DURATION,
               overrides=None, workers=None, progress=True, keep=None, constrained=()):
    """Run every (case, controller) pair, and the constrained task for the
    controllers in ``constrained``, on ``workers`` processes.

    Returns ({case: {controller: summary}}, {(case, controller): SimResult} for
    the pairs in ``keep``); the constrained runs are under case "constrained"."""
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
            cells += [f'{ours[i]:.3g}', f'{paper[i]:.3g}',
                      f'{100 * ours[i] / base[i]:.0f} %', f'{100 * paper[i] / pbase[i]:.0f} %']
        lines.append('| ' + ' | '.join(cells) + ' |')
    lines += ['', 'Reduction = RMS / RMS of RFNN. Settings in results.json.']
    return '\n'.join(lines) + '\n'


def targets_report(results: dict) -> list[str]:
    """The issue's targets, checked and worded (reported, never asserted)."""
    c1 = results['I']
    out = []
    wdfo = c1['RFNN_WDFO']['rms_rad']
    for i, paper in enumerate(PAPER_TABLE3['RFNN_WDFO']):
        ok = wdfo[i] <= paper
        out.append(f'RFNN_WDFO Case I link {i + 1}: {wdfo[i]:.3g} rad vs paper {paper:.3g} '
                   f"({'met' if ok else 'NOT met'}; ratio {wdfo[i] / paper:.2g})")
    l1 = [c1[n]['rms_rad'][0] for n in RFNN_CONTROLLERS]
    order = all(a > b for a, b in zip(l1, l1[1:]))
    out.append('link 1 ordering RFNN > RFNN_WFO > RFNN_WDO > RFNN_WDFO: '
               + ('holds' if order else 'does NOT hold') + ' (' + ', '.join(f'{v:.3g}' for v in l1) + ')')
    for fo, base in (('RFNN_WFO', 'RFNN'), ('RFNN_WDFO', 'RFNN_WDO')):
        ratio = c1[base]['rms_rad'][1] / c1[fo]['rms_rad'][1]
        out.append(f'link 2 friction observer {base} -> {fo}: error reduced {ratio:.3g}x '
                   f"({'over' if ratio > 10 else 'NOT over'} an order of magnitude)")
    for case in CASES[1:]:
        r = results[case]['RFNN_WDFO']['rms_rad']
        out.append(f'RFNN_WDFO Case {case}: {r[0]:.3g}, {r[1]:.3g} rad '
                   f'({r[0] / wdfo[0]:.2g}x, {r[1] / wdfo[1]:.2g}x Case I)')
    c = results.get('constrained')
    if c and all(k in c for k in CONSTRAINED_CONTROLLERS):
        e = {k: c[k]['rms_m'] for k in CONSTRAINED_CONTROLLERS}
        ok = e['RFNN_WDFO'] < e['RFNN'] and e['RFNN_WDFO'] < e['PD']
        out.append('constrained: RFNN_WDFO below PD and RFNN (Fig. 13): '
                   + ('holds' if ok else 'does NOT hold') + ' ('
                   + ', '.join(f'{k} {v:.3g} m' for k, v in e.items()) + ')')
    return out


def settings_record(duration, overrides) -> dict:
    cfg = load_config(overrides=overrides)
    return {'duration_s': duration, 'config': cfg, 'cases': load_cases(),
            'config_file': str(default_config_dir() / 'paper.yaml'),
            'seed': cfg['controller_node']['seed'], 'overrides': overrides or {},
            'python': platform.python_version(), 'numpy': np.__version__}


def write_figures(out: Path, kept: dict, duration: float) -> list[str]:
    """Fig. 1, 7, 8, 9, 10 as PNG; returns the file names written."""
    from ..analysis import paper_figures
    return paper_figures.write_all(out, kept, duration)


def add_arguments(name, p):
    p.add_argument('--out', required=True, type=Path, help='output directory')
    p.add_argument('--duration', type=float, default=DEFAULT_DURATION,
                   help=f'simulated seconds per run (default {DEFAULT_DURATION})')
    p.add_argument('--cases', nargs='+', default=list(CASES), choices=CASES)
    p.add_argument('--controllers', nargs='+', default=list(RFNN_CONTROLLERS),
                   choices=RFNN_CONTROLLERS)
    p.add_argument('--no-constrained', action='store_true',
                   help='skip the constrained task (Section 5.2)')
    p.add_argument('--workers', type=int, default=None, help='processes (default: all cores)')
    p.add_argument('--no-figures', action='store_true', help='skip the PNG figures')
    p.add_argument('--no-progress', action='store_true', help='no progress bar')


def run(name, args) -> int:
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
    (out / 'results.json').write_text(json.dumps(doc, indent=2, default=_json_default))
    figures = [] if args.no_figures else write_figures(out, kept, args.duration)
    print(f"wrote {out / 'results.json'}" + (f", {out / 'table3.md'}" if complete else ''))
    for f in figures:
        print(f'wrote {out / f}')
    for line in doc.get('targets', []):
        print('  ' + line)
    return 0


def _json_default(o):
    if isinstance(o, (np.floating, np.integer)):
        return o.item()
    if isinstance(o, Path):
        return str(o)
    raise TypeError(type(o))
