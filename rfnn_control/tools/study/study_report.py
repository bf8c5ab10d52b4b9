"""
report.md of a study: a summary table and the figure sections its spec asks for.

A spec's ``report`` list names sections (docs/studies.md): ``ratio_heatmap``
(metric of one controller over another's across two swept paths, with the
contour where the ratio passes a threshold), ``ecdf`` (per controller),
``win_rate`` (paired: same case, grid point, draw and seed), ``divergence``
and ``sweep`` (a metric against one swept path, per controller). Figures are
PNGs beside report.md (matplotlib, Agg).
"""
from __future__ import annotations

import collections
import math
from pathlib import Path

import numpy as np

PAIR_FIELDS = ('case', 'variant', 'draw', 'seed')


def write_report(plan, rows: list, out: Path, meta: dict):
    """
    Write DIR/report.md and its figures.

    Parameters
    ----------
    plan : Plan
        The study (its spec's ``report`` list picks the sections).
    rows : list of dict
        The table's rows.
    out : pathlib.Path
        The study directory.
    meta : dict
        study.json's content (counts, versions).

    """
    import matplotlib
    matplotlib.use('Agg')
    lines = [f'# Study {plan.name}', '']
    if plan.spec.get('description'):
        lines += [str(plan.spec['description']).strip(), '']
    lines += [f"{meta['rows']} of {meta['runs']} runs x {plan.duration:g} s "
              f"({'complete' if meta['complete'] else 'INCOMPLETE: rerun to finish'}); "
              f"status {meta['status_counts']}; engine {meta['engine']}; "
              f"rfnn_control {meta['versions'].get('rfnn_control')}.", '']
    lines += _summary(plan, rows)
    for i, section in enumerate(plan.spec.get('report') or []):
        kind = section.get('kind')
        fn = SECTIONS.get(kind)
        if fn is None:
            lines += [f'(unknown report section kind {kind!r}; known: {sorted(SECTIONS)})', '']
            continue
        lines += fn(plan, rows, out, section, f'fig{i + 1:02d}')
    (out / 'report.md').write_text('\n'.join(lines) + '\n', encoding='utf-8')


def _tick(v):
    return f'{v:.3g}' if isinstance(v, float) else str(v)


def _fmt(x):
    return '—' if x is None or (isinstance(x, float) and math.isnan(x)) else f'{x:.3g}'


def _median(xs):
    xs = [x for x in xs if x is not None and not math.isnan(x)]
    return float(np.median(xs)) if xs else math.nan


def _groups(rows, keys):
    g = collections.OrderedDict()
    for r in rows:
        g.setdefault(tuple(r.get(k) for k in keys), []).append(r)
    return g


def _summary(plan, rows):
    keys = ['case', 'controller'] + (['variant'] if plan.has_variants else [])
    out = ['## Summary', '', '| ' + ' | '.join(keys) + ' | runs | diverged | failed | '
           'median RMS y1 link 1 / 2 (rad) | after 0.5 s |', '|' + ' --- |' * (len(keys) + 5)]
    for k, rs in _groups(rows, keys).items():
        div = sum(r['status'] == 'diverged' for r in rs)
        err = sum(r['status'] == 'error' for r in rs)
        ok = [r for r in rs if r['status'] == 'ok']
        out.append('| ' + ' | '.join(map(str, k)) + f' | {len(rs)} | {div} | {err} | '
                   f"{_fmt(_median([r['rms_1'] for r in ok]))} / "
                   f"{_fmt(_median([r['rms_2'] for r in ok]))} | "
                   f"{_fmt(_median([r['rms_after_1'] for r in ok]))} / "
                   f"{_fmt(_median([r['rms_after_2'] for r in ok]))} |")
    errors = collections.Counter(r['error'] for r in rows if r['status'] == 'error')
    if errors:
        out += ['', 'Failed runs (error: count):', '']
        out += [f'- `{e[:200]}`: {n}' for e, n in errors.most_common(5)]
    return out + ['']


def axis_value(plan, row, path, section):
    """Return a swept path's value as a number: an element, or the factor on the default."""
    v = row.get(path)
    el = int(section.get('element', 0))
    x = v[el] if isinstance(v, list) else v
    if section.get('as_factor'):
        node, name = path.split('.')
        d = _paper_defaults()[node][name]
        d = d[el] if isinstance(d, list) else d
        x = x / d if d else x
    return x


def _paper_defaults(cache={}):   # noqa: B006 (a cache on purpose)
    if not cache:
        from ...core.params import load_config
        cache.update(load_config())
    return cache


def _metric(r, metric):
    """Return a run's metric, +inf when it diverged or failed (it lost)."""
    return r[metric] if r['status'] == 'ok' and not math.isnan(r[metric]) else math.inf


def _ratio_heatmap(plan, rows, out, s, tag):
    import matplotlib.pyplot as plt
    x, y, num, den = s['x'], s['y'], s['numerator'], s['denominator']
    metric, thr = s.get('metric', 'rms_after_2'), float(s.get('threshold', 10.0))
    title = s.get('title', f'{metric}({num}) / {metric}({den})')
    lines = [f'## {title}', '']
    if s.get('text'):
        lines += [str(s['text']).strip(), '']
    for case, rs in _groups(rows, ['case']).items():
        xs = sorted({axis_value(plan, r, x, {**s, 'as_factor': s.get('x_factor')}) for r in rs})
        ys = sorted({axis_value(plan, r, y, {**s, 'as_factor': s.get('y_factor')}) for r in rs})
        grid = np.full((len(ys), len(xs)), math.nan)
        cells = collections.defaultdict(lambda: {num: [], den: []})
        for r in rs:
            if r['controller'] in (num, den):
                key = (axis_value(plan, r, x, {**s, 'as_factor': s.get('x_factor')}),
                       axis_value(plan, r, y, {**s, 'as_factor': s.get('y_factor')}))
                cells[key][r['controller']].append(_metric(r, metric))
        diverged = np.zeros_like(grid, dtype=bool)
        for (cx, cy), c in cells.items():
            a, b = _median(c[num]), _median(c[den])
            i, j = ys.index(cy), xs.index(cx)
            if c[num] and c[den] and 0 < a < math.inf and 0 < b < math.inf:
                grid[i, j] = a / b
            diverged[i, j] = not (a < math.inf and b < math.inf)
        fig, ax = plt.subplots(figsize=(6.4, 4.8))
        finite = np.where(np.isfinite(grid), grid, np.nan)
        im = ax.imshow(np.log10(finite), origin='lower', aspect='auto', cmap='viridis')
        ax.set_xticks(range(len(xs)), [f'{v:.3g}' for v in xs], rotation=45)
        ax.set_yticks(range(len(ys)), [f'{v:.3g}' for v in ys])
        for i in range(len(ys)):
            for j in range(len(xs)):
                ax.text(j, i, 'div' if diverged[i, j] else _fmt(grid[i, j]), ha='center',
                        va='center', fontsize=7,
                        color='w' if not grid[i, j] >= thr else 'k')
        if np.nanmax(finite, initial=-np.inf) >= thr > np.nanmin(finite, initial=np.inf):
            ax.contour(np.log10(finite), levels=[math.log10(thr)], colors='r')
        fig.colorbar(im, ax=ax, label=f'log10 ratio (red: {thr:g})')
        ax.set_xlabel(s.get('x_label', x))
        ax.set_ylabel(s.get('y_label', y))
        ax.set_title(f'case {case[0]}: {title}', fontsize=9)
        name = f'{tag}_{case[0]}_ratio.png'
        fig.tight_layout()
        fig.savefig(out / name, dpi=110)
        plt.close(fig)
        passed = int(np.sum(np.nan_to_num(grid) >= thr))
        best = np.nanmax(grid) if np.any(np.isfinite(grid)) else math.nan
        lines += [f'![{title}, case {case[0]}]({name})', '',
                  f'Case {case[0]}: the ratio passes {thr:g} in {passed} of {grid.size} cells; '
                  f'largest {_fmt(best)}, at the paper defaults '
                  f'{_fmt(_at_default(grid, xs, ys, s))}.', '']
        lines += _grid_table(grid, xs, ys, s.get('x_label', x), s.get('y_label', y), diverged)
        lines += ['(div: the median run of one of the two controllers diverged.)', '']
    return lines


def _at_default(grid, xs, ys, s):
    dx, dy = s.get('x_default'), s.get('y_default')
    if dx in xs and dy in ys:
        return grid[ys.index(dy), xs.index(dx)]
    return math.nan


def _grid_table(grid, xs, ys, xl, yl, diverged):
    out = [f'| {yl} \\ {xl} | ' + ' | '.join(f'{v:.3g}' for v in xs) + ' |',
           '|' + ' --- |' * (len(xs) + 1)]
    for i, yv in enumerate(ys):
        out.append(f'| {yv:.3g} | ' + ' | '.join('div' if diverged[i, j] else _fmt(grid[i, j])
                                                 for j in range(len(xs))) + ' |')
    return out + ['']


def _ecdf(plan, rows, out, s, tag):
    import matplotlib.pyplot as plt
    metric = s.get('metric', 'rms_after_2')
    lines = [f"## {s.get('title', f'ECDF of {metric}')}", '']
    for case, rs in _groups(rows, ['case'] + (['variant'] if plan.has_variants else [])).items():
        fig, ax = plt.subplots(figsize=(6.4, 4.2))
        for ctrl, cr in _groups(rs, ['controller']).items():
            v = np.sort([_metric(r, metric) for r in cr])
            ax.step(v, np.arange(1, len(v) + 1) / len(v), where='post', label=ctrl[0])
        ax.set_xscale('log')
        ax.set_xlabel(f'{metric} (rad)' if 'effort' not in metric else f'{metric} (N m)')
        ax.set_ylabel('fraction of runs ≤ x (diverged = never)')
        ax.legend(fontsize=7)
        ax.grid(alpha=0.3)
        label = ' '.join(str(c) for c in case if c is not None)
        ax.set_title(f'{label}: ECDF of {metric}', fontsize=9)
        name = f"{tag}_{'_'.join(str(c) for c in case if c is not None)}_ecdf.png"
        fig.tight_layout()
        fig.savefig(out / name, dpi=110)
        plt.close(fig)
        lines += [f'![ECDF {label}]({name})', '']
        qs = ['| controller | runs | p10 | median | p90 | diverged/failed |',
              '| --- |' + ' --- |' * 5]
        for ctrl, cr in _groups(rs, ['controller']).items():
            v = np.array([_metric(r, metric) for r in cr])
            p = np.percentile(v, [10, 50, 90]) if len(v) else [math.nan] * 3
            qs.append(f'| {ctrl[0]} | {len(v)} | ' + ' | '.join(_fmt(float(x)) for x in p)
                      + f' | {int(np.sum(~np.isfinite(v)))} |')
        lines += [f'{label}, {metric} percentiles (inf: diverged or failed):', ''] + qs + ['']
    return lines


def _win_rate(plan, rows, out, s, tag):
    metric = s.get('metric', 'rms_after_2')
    pair = list(PAIR_FIELDS) + plan.path_columns
    pairs = collections.defaultdict(dict)
    for r in rows:
        key = tuple(str(r.get(k)) for k in pair)
        pairs[key][r['controller']] = _metric(r, metric)
    ctrls = list(plan.ranges['controllers'])
    lines = [f"## {s.get('title', f'Paired win rate on {metric}')}", '',
             f'Row beats column: the fraction of paired runs (same case, draw, seed and '
             f'swept values) where the row controller has the lower {metric}; ties and '
             'pairs where both diverged count half.', '',
             '| row beats column | ' + ' | '.join(ctrls) + ' |', '|' + ' --- |' * (len(ctrls) + 1)]
    for a in ctrls:
        cells = []
        for b in ctrls:
            if a == b:
                cells.append('—')
                continue
            both = [(p[a], p[b]) for p in pairs.values() if a in p and b in p]
            wins = sum(1.0 if x < y else 0.5 if x == y else 0.0 for x, y in both)
            cells.append(_fmt(wins / len(both)) if both else '—')
        lines.append(f'| {a} | ' + ' | '.join(cells) + ' |')
    return lines + ['']


def _divergence(plan, rows, out, s, tag):
    import matplotlib.pyplot as plt
    lines = [f"## {s.get('title', 'Divergence and failure rates')}", '',
             '| controller | runs | diverged | failed | rate |', '| --- | --- | --- | --- | --- |']
    names, rates = [], []
    for ctrl, cr in _groups(rows, ['controller']).items():
        d = sum(r['status'] == 'diverged' for r in cr)
        e = sum(r['status'] == 'error' for r in cr)
        names.append(ctrl[0])
        rates.append((d + e) / len(cr))
        lines.append(f'| {ctrl[0]} | {len(cr)} | {d} | {e} | {100 * rates[-1]:.1f} % |')
    fig, ax = plt.subplots(figsize=(6.4, 3.2))
    ax.bar(names, [100 * r for r in rates])
    ax.set_ylabel('diverged or failed (%)')
    ax.tick_params(axis='x', labelsize=7, rotation=30)
    fig.tight_layout()
    name = f'{tag}_divergence.png'
    fig.savefig(out / name, dpi=110)
    plt.close(fig)
    return lines + ['', f'![divergence rates]({name})', '']


def _sweep(plan, rows, out, s, tag):
    import matplotlib.pyplot as plt
    x, metric = s['x'], s.get('metric', 'rms_after_2')
    lines = [f"## {s.get('title', f'{metric} against {x}')}", '']
    if s.get('text'):
        lines += [str(s['text']).strip(), '']
    fixed = s.get('where') or {}
    rs = [r for r in rows if all(r.get(k) == v for k, v in fixed.items())]
    by = ['case'] + (['variant'] if plan.has_variants else [])
    for key, gr in _groups(rs, by).items():
        fig, ax = plt.subplots(figsize=(6.4, 4.0))
        table = {}
        for ctrl, cr in _groups(gr, ['controller']).items():
            pts = collections.defaultdict(list)
            for r in cr:
                pts[axis_value(plan, r, x, s)].append(_metric(r, metric))
            xs = sorted(pts, key=_order)
            med = [_median([v for v in pts[p] if math.isfinite(v)]) for p in xs]
            table[ctrl[0]] = dict(zip(xs, med))
            ax.plot(xs, med, marker='o', label=ctrl[0])
        ax.set_yscale('log')
        ax.set_xlabel(s.get('x_label', x))
        ax.set_ylabel(f'median {metric}')
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
        label = ' '.join(str(c) for c in key if c is not None)
        ax.set_title(f'{label}: {metric} against {s.get("x_label", x)}', fontsize=9)
        name = f"{tag}_{'_'.join(str(c) for c in key if c is not None)}_sweep.png"
        fig.tight_layout()
        fig.savefig(out / name, dpi=110)
        plt.close(fig)
        xs_all = sorted({p for t in table.values() for p in t}, key=_order)
        lines += [f'![{label}]({name})', '', f'{label}: median {metric} (diverged runs left out):',
                  '', '| controller | ' + ' | '.join(_tick(p) for p in xs_all) + ' |',
                  '|' + ' --- |' * (len(xs_all) + 1)]
        for c, t in table.items():
            lines.append(f'| {c} | ' + ' | '.join(_fmt(t.get(p)) for p in xs_all) + ' |')
        lines.append('')
    return lines


def _order(v):
    return (0, v, '') if isinstance(v, (int, float)) else (1, 0, str(v))


SECTIONS = {'ratio_heatmap': _ratio_heatmap, 'ecdf': _ecdf, 'win_rate': _win_rate,
            'divergence': _divergence, 'sweep': _sweep}
