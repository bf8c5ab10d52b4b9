"""
The report of a study: report.md and report.html with findings, intervals and figures.

The spec's ``report`` list names the sections (``SECTIONS``; docs/studies.md, "Report
sections"); each adds its figure, its table (bootstrap intervals:
:mod:`rfnn_control.analysis.stats`) and findings made from that table's numbers, on a
:class:`rfnn_control.analysis.page.Page` (Markdown and one self-contained HTML file).
"""
from __future__ import annotations

import collections
import math
from pathlib import Path

import numpy as np

from ...analysis import stats, style
from ...analysis.page import Column, Finding, Page, Table

PAIR_FIELDS = ('case', 'variant', 'draw', 'seed')
DOC_STUDY = 'studies.md#report-sections'
DOC_INTERVALS = 'studies.md#intervals'
DECIDED = 0.9          # a paired win rate at or above this (CI low above 0.85) is a finding
UNITS = {'rms': 'rad', 'max_abs': 'rad', 'rms_effort': 'N·m', 'tau_rms': 'N·m',
         'tau_peak': 'N·m', 'tau_rate_rms': 'N·m/s', 'hf_share': '1', 'energy_mech': 'J',
         'energy_sq': 'N²·m²·s', 'saturated_fraction': '1'}


def unit_of(metric: str) -> str:
    """Return a row metric's unit ('rms_after_2' -> 'rad', 'rms_effort_1' -> 'N·m')."""
    base = metric.rstrip('_0123456789').replace('_after', '')
    return UNITS.get(base, '')


def write_report(plan, rows: list, out: Path, meta: dict):
    """
    Write DIR/report.md, DIR/report.html and their figures.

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

    Returns
    -------
    dict
        {'md': path, 'html': path}.

    """
    page = Page(f'Study {plan.name}')
    if plan.spec.get('description'):
        page.text(str(plan.spec['description']).strip())
    page.text(f"{meta['rows']} of {meta['runs']} runs x {plan.duration:g} s "
              f"({'complete' if meta['complete'] else 'INCOMPLETE: rerun to finish'}); "
              f"status {_counts(meta['status_counts'])}; engine {meta['engine']}; "
              f"rfnn_control {meta['versions'].get('rfnn_control')}. Intervals: bootstrap 95 % "
              f'({stats.N_BOOT} resamples, seed {stats.SEED}); a run that diverged or failed '
              'counts as +inf (it lost).')
    body = Page('sections')      # the sections' blocks, placed after the findings
    findings = _summary(plan, rows, body)
    for i, section in enumerate(plan.spec.get('report') or []):
        kind = section.get('kind')
        fn = SECTIONS.get(kind)
        if fn is None:
            body.text(f'(unknown report section kind {kind!r}; known: {sorted(SECTIONS)})')
            continue
        findings += fn(plan, rows, out, section, f'fig{i + 1:02d}', body)
    page.findings(findings)
    page.blocks += body.blocks
    return page.write(out, 'report')


def _counts(c: dict) -> str:
    return ', '.join(f'{v} {k}' for k, v in sorted(c.items())) or 'no runs'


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


def _label(key) -> str:
    return ' '.join(str(c) for c in key if c is not None)


def _metric(r, metric):
    """Return a run's metric, +inf when it diverged or failed (it lost)."""
    return r[metric] if r['status'] == 'ok' and not math.isnan(r[metric]) else math.inf


def _ranked(r, metric):
    """Return :func:`_metric` for ranking: +inf for a chattering run too (never a win)."""
    return math.inf if r.get('chatter') else _metric(r, metric)


def _summary(plan, rows, body):
    keys = ['case', 'controller'] + (['variant'] if plan.has_variants else [])
    table = []
    for k, rs in _groups(rows, keys).items():
        div = sum(r['status'] == 'diverged' for r in rs)
        err = sum(r['status'] == 'error' for r in rs)
        table.append([*map(str, k), len(rs), div, err, sum(bool(r.get('chatter')) for r in rs),
                      *(stats.median_ci([_metric(r, m) for r in rs])
                        for m in ('rms_1', 'rms_2', 'rms_after_1', 'rms_after_2')),
                      *(stats.median_ci([_metric(r, m) if m in r else math.nan for r in rs])
                        for m in ('tau_rms_1', 'tau_rms_2', 'saturated_fraction'))])
    body.heading('Summary')
    body.table(Table(
        'Median RMS tracking error per group, with bootstrap 95 % intervals',
        [Column(k) for k in keys] + [Column('runs', fmt='d'), Column('diverged', fmt='d'),
                                     Column('failed', fmt='d'),
                                     Column('chattering', fmt='d'),
                                     Column('median RMS y1, link 1', 'rad'),
                                     Column('link 2', 'rad'),
                                     Column('after 0.5 s, link 1', 'rad'),
                                     Column('after 0.5 s, link 2', 'rad'),
                                     Column('RMS τd, link 1', 'N·m'),
                                     Column('RMS τd, link 2', 'N·m'),
                                     Column('saturated steps', '1')], table,
        'inf: over half the runs of the group diverged or failed. Chattering: runs whose '
        'commanded torque chatters (docs/analysis.md, "Chatter"); they never count as a win '
        'in the rankings, win rates, ratios and lowest medians below.'))
    errors = collections.Counter(r['error'] for r in rows if r['status'] == 'error')
    if errors:
        body.text('Failed runs (error: count):\n\n'
                  + '\n'.join(f'- `{e[:200]}`: {n}' for e, n in errors.most_common(5)))
    return []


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


# -- ratio heat map ------------------------------------------------------------------------
def _ratio_grid(plan, rs, s):
    x, y, num, den = s['x'], s['y'], s['numerator'], s['denominator']
    metric = s.get('metric', 'rms_after_2')
    xo, yo = {**s, 'as_factor': s.get('x_factor')}, {**s, 'as_factor': s.get('y_factor')}
    xs = sorted({axis_value(plan, r, x, xo) for r in rs})
    ys = sorted({axis_value(plan, r, y, yo) for r in rs})
    grid = np.full((len(ys), len(xs)), math.nan)
    cells = collections.defaultdict(lambda: {num: [], den: []})
    for r in rs:
        if r['controller'] in (num, den):
            key = (axis_value(plan, r, x, xo), axis_value(plan, r, y, yo))
            cells[key][r['controller']].append(_ranked(r, metric))
    diverged = np.zeros_like(grid, dtype=bool)
    for (cx, cy), c in cells.items():
        a, b = _median(c[num]), _median(c[den])
        i, j = ys.index(cy), xs.index(cx)
        if c[num] and c[den] and 0 < a < math.inf and 0 < b < math.inf:
            grid[i, j] = a / b
        diverged[i, j] = not (a < math.inf and b < math.inf)
    return xs, ys, grid, diverged


def _ratio_heatmap(plan, rows, out, s, tag, body):
    x, y = s['x'], s['y']
    metric, thr = s.get('metric', 'rms_after_2'), float(s.get('threshold', 10.0))
    title = s.get('title', f"{metric}({s['numerator']}) / {metric}({s['denominator']})")
    body.heading(title)
    if s.get('text'):
        body.text(str(s['text']).strip())
    found = []
    for case, rs in _groups(rows, ['case']).items():
        xs, ys, grid, diverged = _ratio_grid(plan, rs, s)
        name = f'{tag}_{case[0]}_ratio.png'
        drawn = _draw_heatmap(grid, xs, ys, diverged, thr, s, f'case {case[0]}: {title}',
                              out / name)
        passed = int(np.sum(np.nan_to_num(grid) >= thr))
        best = np.nanmax(grid) if np.any(np.isfinite(grid)) else math.nan
        at = _fmt(_at_default(grid, xs, ys, s))
        text = (f'Case {case[0]}: the ratio passes {thr:g} in {passed} of {grid.size} cells; '
                f'largest {_fmt(best)}, at the paper defaults {at}')
        found.append(Finding(text + '.', DOC_STUDY))
        body.figure(out / name if drawn else None,
                    f'**{title}, case {case[0]}**: log10 of the ratio of medians per cell; the '
                    f'red contour is the ratio {thr:g}.',
                    skipped=[] if drawn else ['no cell has a finite ratio'])
        body.table(_grid_table(grid, xs, ys, s.get('x_label', x), s.get('y_label', y),
                               diverged))
    return found


def _draw_heatmap(grid, xs, ys, diverged, thr, s, title, path) -> bool:
    finite = np.where(np.isfinite(grid), grid, np.nan)
    if not np.isfinite(finite).any():
        return False
    fig, axes = style.new_figure(1, 1, width=6.4, row_height=4.6)
    ax = axes[0, 0]
    im = ax.imshow(np.log10(finite), origin='lower', aspect='auto', cmap='viridis')
    ax.set_xticks(range(len(xs)), [f'{v:.3g}' for v in xs], rotation=45)
    ax.set_yticks(range(len(ys)), [f'{v:.3g}' for v in ys])
    for i in range(len(ys)):
        for j in range(len(xs)):
            ax.text(j, i, 'div' if diverged[i, j] else _fmt(grid[i, j]), ha='center',
                    va='center', fontsize=7, color='w' if not grid[i, j] >= thr else 'k')
    if np.nanmax(finite) >= thr > np.nanmin(finite):
        ax.contour(np.log10(finite), levels=[math.log10(thr)], colors='r')
    fig.colorbar(im, ax=ax, label=f'log10 ratio (red: {thr:g})')
    style.finish(ax, title, xlabel=s.get('x_label', s['x']), ylabel=s.get('y_label', s['y']),
                 legend=None)
    style.save(fig, path)
    return True


def _at_default(grid, xs, ys, s):
    dx, dy = s.get('x_default'), s.get('y_default')
    if dx in xs and dy in ys:
        return grid[ys.index(dy), xs.index(dx)]
    return math.nan


def _grid_table(grid, xs, ys, xl, yl, diverged):
    rows = [[f'{yv:.3g}', *('div' if diverged[i, j] else grid[i, j] for j in range(len(xs)))]
            for i, yv in enumerate(ys)]
    return Table(None, [Column(f'{yl} \\ {xl}')] + [Column(f'{v:.3g}') for v in xs], rows,
                 'div: the median run of one of the two controllers diverged; — : no runs.')


# -- ECDF ---------------------------------------------------------------------------------
def _ecdf(plan, rows, out, s, tag, body):
    metric = s.get('metric', 'rms_after_2')
    unit = unit_of(metric)
    body.heading(s.get('title', f'ECDF of {metric}'))
    found = []
    for case, rs in _groups(rows, ['case'] + (['variant'] if plan.has_variants else [])).items():
        label = _label(case)
        name = f"{tag}_{'_'.join(str(c) for c in case if c is not None)}_ecdf.png"
        by = _groups(rs, ['controller'])
        fig, axes = style.new_figure(1, 1, width=7.0, row_height=4.4,
                                     title=f'{label}: ECDF of {metric}')
        ax = axes[0, 0]
        for i, (ctrl, cr) in enumerate(by.items()):
            v = np.sort([_ranked(r, metric) for r in cr])
            ax.step(v, np.arange(1, len(v) + 1) / len(v), where='post', label=ctrl[0],
                    color=style.color(i), linewidth=style.LINE_WIDTH)
        ax.set_xscale('log')
        style.finish(ax, None, xlabel=f'{metric} ({unit})',
                     ylabel='fraction of runs ≤ x (diverged, chattering: never)',
                     legend='best', ncol=2)
        style.save(fig, out / name)
        body.figure(out / name,
                    f'**{label}: ECDF of {metric}**: the share of runs at or below each value; '
                    'a curve to the left is better, one that stops below 1 has runs that '
                    'diverged, failed or chattered.')
        table, best = _percentiles(by, metric, unit)
        body.table(table)
        if best:
            found.append(Finding(f'{label}: lowest median {metric}: {best[0]}, '
                                 f'{best[1].text()} {unit}, against {best[2]} '
                                 f'{best[3].text()} {unit} for the next.', DOC_INTERVALS))
    return found


def _percentiles(by, metric, unit):
    rows, meds = [], []
    for ctrl, cr in by.items():
        v = np.array([_ranked(r, metric) for r in cr])
        p = np.percentile(v, [10, 90]) if len(v) else [math.nan] * 2
        med = stats.median_ci(v)
        meds.append((med.value if med.value is not None else math.inf, ctrl[0], med))
        rows.append([ctrl[0], len(v), float(p[0]), med, float(p[1]),
                     int(np.sum(~np.isfinite(v)))])
    meds.sort(key=lambda m: m[0])
    best = ((meds[0][1], meds[0][2], meds[1][1], meds[1][2])
            if len(meds) > 1 and math.isfinite(meds[0][0]) else None)
    return Table(f'{metric}: percentiles (median with its 95 % interval)', [
        Column('controller'), Column('runs', fmt='d'), Column('p10', unit),
        Column('median', unit), Column('p90', unit),
        Column('diverged, failed or chattering', fmt='d')],
        rows, 'inf: a diverged, failed or chattering run.'), best


# -- paired win rates and ratios ------------------------------------------------------------
def _pairs(plan, rows, metric):
    pair = list(PAIR_FIELDS) + plan.path_columns
    pairs = collections.defaultdict(dict)
    for r in rows:
        pairs[tuple(str(r.get(k)) for k in pair)][r['controller']] = _ranked(r, metric)
    return pairs


def _paired(pairs, a, b):
    both = [(p[a], p[b]) for p in pairs.values() if a in p and b in p]
    return np.array([x for x, _ in both]), np.array([y for _, y in both])


def _win_rate(plan, rows, out, s, tag, body):
    metric = s.get('metric', 'rms_after_2')
    pairs = _pairs(plan, rows, metric)
    ctrls = list(plan.ranges['controllers'])
    title = s.get('title', f'Paired win rate on {metric}')
    body.heading(title)
    body.text(f'Row beats column: the share of paired runs (same case, draw, seed and swept '
              f'values) where the row controller has the lower {metric}; ties and pairs where '
              'both diverged count half. Brackets: bootstrap 95 % interval over the pairs.')
    cell = {}
    for a in ctrls:
        for b in ctrls:
            if a != b:
                x, y = _paired(pairs, a, b)
                cell[a, b] = (stats.win_rate_ci(x, y), stats.paired_ratio_ci(x, y)[0], len(x))
    cols = [Column('row beats column')] + [Column(c) for c in ctrls]
    body.table(Table(f'{title}: win rate', cols,
                     [[a, *(cell[a, b][0] if a != b else '—' for b in ctrls)] for a in ctrls]))
    body.table(Table(f'{title}: median paired ratio row / column', cols,
                     [[a, *(cell[a, b][1] if a != b else '—' for b in ctrls)] for a in ctrls],
                     'Pairs where both diverged are left out; < 1: the row has the lower '
                     'error.'))
    return (_ranking_findings(ctrls, cell, metric, title)
            + [_pair_finding(a, b, *cell[a, b], metric, title)
               for a, b in (tuple(p) for p in s.get('pairs') or ()) if (a, b) in cell])


def _ranking_findings(ctrls, cell, metric, title):
    """Rank by paired wins, and say how firmly each place beats the next."""
    if len(ctrls) < 2:
        return []
    share = {a: float(np.mean([cell[a, b][0].value for b in ctrls
                               if b != a and cell[a, b][0].value is not None] or [math.nan]))
             for a in ctrls}
    order = sorted(ctrls, key=lambda c: -np.nan_to_num(share[c], nan=-1))
    rank = ', '.join(f'{c} ({100 * share[c]:.3g} %)' for c in order)
    steps = []
    for a, b in zip(order, order[1:]):
        w, r, n = cell[a, b]
        firm = w.value is not None and w.value >= DECIDED and (w.lo or 0) > DECIDED - 0.05
        steps.append(f"{a} {'over' if firm else 'against'} {b} {w.text()} (ratio {r.text()})"
                     + ('' if firm else f': under the {100 * DECIDED:g} % bar'))
    return [Finding(f'{title}: ranked by the share of paired wins against all the others: '
                    f'{rank}.', DOC_INTERVALS),
            Finding(f'{title}: each place against the next, win rate and median paired '
                    f'{metric} ratio: ' + '; '.join(steps) + '.', DOC_INTERVALS)]


def _pair_finding(a, b, w, r, n, metric, title):
    """Word a comparison the spec names: how often a beats b, and by what paired ratio."""
    verdict = ('beats' if w.lo is not None and w.lo > 0.5 else
               'loses to' if w.hi is not None and w.hi < 0.5 else
               'is not told apart from')
    return Finding(f'{title}: {a} {verdict} {b} — lower {metric} in {w.text()} of {n} paired '
                   f'runs, median paired ratio {a}/{b} {r.text()}.', DOC_INTERVALS)


# -- divergence ---------------------------------------------------------------------------
def _divergence(plan, rows, out, s, tag, body):
    body.heading(s.get('title', 'Divergence and failure rates'))
    names, rates, table = [], [], []
    for ctrl, cr in _groups(rows, ['controller']).items():
        d = sum(r['status'] == 'diverged' for r in cr)
        e = sum(r['status'] == 'error' for r in cr)
        names.append(ctrl[0])
        rates.append((d + e) / len(cr))
        table.append([ctrl[0], len(cr), d, e,
                      stats.share_ci([r['status'] != 'ok' for r in cr])])
    body.table(Table('Diverged or failed runs per controller', [
        Column('controller'), Column('runs', fmt='d'), Column('diverged', fmt='d'),
        Column('failed', fmt='d'), Column('rate')], table,
        'Rate with its bootstrap 95 % interval.'))
    total = len(rows)
    bad = sum(r['status'] != 'ok' for r in rows)
    if not bad:
        body.figure(None, '**Divergence rates**',
                    skipped=[f'the chart: no run diverged or failed (0 of {total})'])
        return [Finding(f'No run diverged or failed (0 of {total}).', DOC_STUDY)]
    fig, axes = style.new_figure(1, 1, width=7.0, row_height=3.4)
    ax = axes[0, 0]
    ax.bar(names, [100 * r for r in rates], color=[style.color(i) for i in range(len(names))])
    ax.tick_params(axis='x', labelsize=7, rotation=30)
    style.finish(ax, None, xlabel=None, ylabel='diverged or failed (%)', legend=None)
    name = f'{tag}_divergence.png'
    style.save(fig, out / name)
    body.figure(out / name, '**Divergence rates** per controller.')
    worst = max(zip(rates, names))
    return [Finding(f'{bad} of {total} runs diverged or failed; the most: {worst[1]} '
                    f'({100 * worst[0]:.3g} %).', DOC_STUDY)]


# -- sweep --------------------------------------------------------------------------------
def _sweep(plan, rows, out, s, tag, body):
    x, metric = s['x'], s.get('metric', 'rms_after_2')
    unit = unit_of(metric)
    title = s.get('title', f'{metric} against {x}')
    body.heading(title)
    if s.get('text'):
        body.text(str(s['text']).strip())
    fixed = s.get('where') or {}
    rs = [r for r in rows if all(r.get(k) == v for k, v in fixed.items())]
    by = ['case'] + (['variant'] if plan.has_variants else [])
    for key, gr in _groups(rs, by).items():
        label = _label(key)
        table = {}
        fig, axes = style.new_figure(1, 1, width=7.0, row_height=4.2,
                                     title=f'{label}: {metric} against {s.get("x_label", x)}')
        ax = axes[0, 0]
        for i, (ctrl, cr) in enumerate(_groups(gr, ['controller']).items()):
            pts = collections.defaultdict(list)
            for r in cr:
                pts[axis_value(plan, r, x, s)].append(_ranked(r, metric))
            xs = sorted(pts, key=_order)
            table[ctrl[0]] = {p: stats.median_ci([v for v in pts[p] if math.isfinite(v)])
                              for p in xs}
            ax.plot(xs, [table[ctrl[0]][p].value for p in xs], marker='o', label=ctrl[0],
                    color=style.color(i), linewidth=style.LINE_WIDTH)
        ax.set_yscale('log')
        style.finish(ax, None, xlabel=s.get('x_label', x), ylabel=f'median {metric} ({unit})',
                     legend='best', ncol=2)
        name = f"{tag}_{'_'.join(str(c) for c in key if c is not None)}_sweep.png"
        style.save(fig, out / name)
        body.figure(out / name, f'**{label}**: median {metric} against '
                                f'{s.get("x_label", x)} (diverged runs left out).')
        xs_all = sorted({p for t in table.values() for p in t}, key=_order)
        body.table(Table(f'{label}: median {metric} ({unit}) with 95 % intervals',
                         [Column('controller')] + [Column(_tick(p)) for p in xs_all],
                         [[c, *(t.get(p) for p in xs_all)] for c, t in table.items()],
                         'Diverged runs left out.'))
    return []


def _order(v):
    return (0, v, '') if isinstance(v, (int, float)) else (1, 0, str(v))


SECTIONS = {'ratio_heatmap': _ratio_heatmap, 'ecdf': _ecdf, 'win_rate': _win_rate,
            'divergence': _divergence, 'sweep': _sweep}
