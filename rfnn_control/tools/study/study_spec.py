"""
Study specs: the YAML of ``rfnn study``, checked whole and expanded into runs.

A spec names cases and controllers (swept), a full-factorial ``grid`` over
dotted parameter paths (``controller_node.Lambda1``), named ``variants``
(bundles of paths swept as one axis), ``monte_carlo`` draws shared by every
grid point and controller (paired), and ``seeds`` (``controller_node.seed``).
Every value a run would use is checked against the parameter schema
(core.params) before any run starts, and so is the range a distribution can
reach: a spec that could fail half-way is refused up front, naming the path
and the value. docs/studies.md is the reference.
"""
from __future__ import annotations

from dataclasses import dataclass, field
import hashlib
import itertools
import json
import math
from pathlib import Path

import numpy as np
import yaml

from ...core.params import (check, load_cases, load_config, NODES, ParameterError, SCHEMAS,
                            validate)

TOP_KEYS = ('name', 'description', 'duration', 'cases', 'controllers', 'grid', 'one_at_a_time',
            'variants', 'params_files',
            'monte_carlo', 'seeds', 'set', 'divergence_limit', 'report')
DISTRIBUTIONS = ('uniform', 'normal', 'loguniform', 'integers', 'choice')
REPORT_KINDS = ('ratio_heatmap', 'ecdf', 'win_rate', 'divergence', 'sweep')
DIST_OPTIONS = ('relative', 'add', 'truncate', 'group')
SWEPT_ELSEWHERE = {'controller_node.controller': 'controllers', 'plant_node.case': 'cases',
                   'controller_node.seed': 'seeds', 'plant_node.task': None,
                   'controller_node.task': None}


class SpecError(ValueError):
    """A study spec that cannot run; the message names the key, path and value."""


@dataclass
class Plan:
    """A resolved study: its runs (in table order), the columns and the resolved ranges."""

    name: str
    duration: float
    divergence_limit: float
    spec: dict
    runs: list = field(default_factory=list)
    path_columns: list = field(default_factory=list)
    has_variants: bool = False
    ranges: dict = field(default_factory=dict)


def load_spec(path) -> dict:
    """
    Read a spec file.

    Parameters
    ----------
    path : str or pathlib.Path
        The YAML file.

    Returns
    -------
    dict
        The spec as written.

    Raises
    ------
    SpecError
        If the file is missing, not YAML, or not a mapping.

    """
    p = Path(path)
    if not p.is_file():
        raise SpecError(f'study spec {p}: no such file')
    try:
        spec = yaml.safe_load(p.read_text(encoding='utf-8'))
    except yaml.YAMLError as exc:
        raise SpecError(f'study spec {p}: not valid YAML ({exc})') from None
    if not isinstance(spec, dict):
        raise SpecError(f'study spec {p}: expected a mapping of keys, got {type(spec).__name__}')
    return spec


def split_path(path) -> tuple:
    """
    Split a dotted path ``node.param`` and check that the schema has it.

    Parameters
    ----------
    path : str
        E.g. ``controller_node.Lambda1``.

    Returns
    -------
    tuple of str
        (node, param).

    Raises
    ------
    SpecError
        For an unknown node or parameter, or one the spec sweeps elsewhere.

    """
    if not isinstance(path, str) or path.count('.') != 1:
        raise SpecError(f'parameter path {path!r}: expected node.param, e.g. '
                        'controller_node.Lambda1')
    node, name = path.split('.')
    if node not in NODES:
        raise SpecError(f'parameter path {path!r}: unknown node {node!r}; known: {list(NODES)}')
    if name not in SCHEMAS[node]:
        raise SpecError(f'parameter path {path!r}: {node} has no parameter {name!r}')
    if path in SWEPT_ELSEWHERE:
        where = SWEPT_ELSEWHERE[path]
        raise SpecError(f'parameter path {path!r}: '
                        + (f"swept by the spec's '{where}' key" if where else
                           'a study runs the free task only'))
    return node, name


def check_value(path, value, where):
    """
    Return ``value`` as the schema coerces it, or raise SpecError naming path and value.

    Parameters
    ----------
    path : str
        Dotted parameter path.
    value : object
        The value a run would use.
    where : str
        The spec key it came from (for the message).

    Returns
    -------
    object
        The coerced value (floats for numbers, lists for arrays).

    """
    node, name = split_path(path)
    try:
        return check(node, name, value)
    except ParameterError as exc:
        raise SpecError(f'{where}: {path} = {value!r} is refused: {exc}') from None


def _default(defaults, path):
    node, name = split_path(path)
    return defaults[node][name]


def _scaled(default, factor, mode):
    """Apply a relative (×) or additive (+) factor to a default, elementwise."""
    op = (lambda d, f: d * f) if mode == 'relative' else (lambda d, f: d + f)
    if isinstance(default, list):
        fs = factor if isinstance(factor, (list, tuple)) else [factor] * len(default)
        return [op(d, _number(f)) for d, f in zip(default, fs)]
    return op(default, _number(factor))


def _number(f):
    """Return a factor as a float, an integer as itself (an integer parameter stays one)."""
    return f if isinstance(f, int) and not isinstance(f, bool) else float(f)


def resolve(spec: dict, defaults: dict | None = None) -> Plan:
    """
    Check a spec and expand it into its runs.

    Parameters
    ----------
    spec : dict
        The spec (``load_spec``).
    defaults : dict, optional
        The base configuration (default: config/paper.yaml).

    Returns
    -------
    Plan
        The runs in table order, each a dict with case, controller, the path
        columns, variant, draw, seed, overrides and key.

    Raises
    ------
    SpecError
        For anything a run would refuse; nothing has run yet.

    """
    defaults = load_config() if defaults is None else defaults
    unknown = sorted(set(spec) - set(TOP_KEYS))
    if unknown:
        raise SpecError(f'study spec: unknown key(s) {unknown}; known: {list(TOP_KEYS)}')
    name = spec.get('name')
    if not isinstance(name, str) or not name or any(c in name for c in '/\\ '):
        raise SpecError(f"study spec: 'name' = {name!r} must be a word (no spaces or slashes)")
    duration = _positive(spec.get('duration'), 'duration')
    limit = _positive(spec.get('divergence_limit', 1.0), 'divergence_limit')
    case_defs = load_cases()
    cases = _choices(spec.get('cases', ['I']), 'cases', sorted(case_defs))
    controllers = _choices(spec.get('controllers'), 'controllers',
                           list(SCHEMAS['controller_node']['controller'].choices))
    seeds = [_checked_seed(s) for s in
             _list(spec.get('seeds', [defaults['controller_node']['seed']]), 'seeds')]
    if len(set(seeds)) != len(seeds):
        raise SpecError(f"study spec: 'seeds' = {seeds!r} repeats an entry")
    fixed = {p: check_value(p, v, 'params_files') for p, v in
             file_paths(spec.get('params_files') or [], 'params_files').items()}
    fixed.update({p: check_value(p, v, 'set')
                  for p, v in _mapping(spec.get('set'), 'set').items()})
    grid = {p: _grid_values(p, v, defaults) for p, v in _mapping(spec.get('grid'), 'grid').items()}
    oat = {p: _grid_values(p, v, defaults, 'one_at_a_time')
           for p, v in _mapping(spec.get('one_at_a_time'), 'one_at_a_time').items()}
    variants = _variants(spec.get('variants'), defaults)
    _check_report(spec.get('report'), spec.get('controllers') or ())
    mc = spec.get('monte_carlo')
    draws, mc_ranges = _draws(mc, defaults) if mc is not None else ([{}], {})
    _no_overlap(fixed, {**grid, **oat}, variants, mc_ranges)
    plan = Plan(name, duration, limit, spec, has_variants=bool(variants))
    vpaths = sorted({p for v in variants.values() for p in v})
    plan.path_columns = list(grid) + list(oat) + vpaths + list(mc_ranges)
    plan.ranges = {'cases': cases, 'controllers': controllers, 'seeds': seeds, 'set': fixed,
                   'grid': grid, 'one_at_a_time': oat, 'variants': variants,
                   'monte_carlo': mc_ranges,
                   'draws': len(draws) if mc is not None else 0}
    _expand(plan, defaults, cases, controllers, seeds, fixed, _points(grid, oat, defaults),
            variants, draws, mc, case_defs)
    return plan


def params_file(name) -> Path:
    """
    Return the path of a ros__parameters file a spec names.

    Parameters
    ----------
    name : str
        A file (absolute, or relative to the working directory), or the bare
        name of one in config/ (``realistic.yaml``).

    Returns
    -------
    pathlib.Path

    """
    from ...core.params import default_config_dir
    p = Path(str(name))
    return p if p.is_absolute() or p.is_file() else default_config_dir() / p


def file_paths(files, where: str) -> dict:
    """
    Return the parameters of ros__parameters files as dotted paths, later files winning.

    Parameters
    ----------
    files : list of str
        Files as :func:`params_file` finds them (e.g. ``[realistic.yaml]``).
    where : str
        The spec key they came from (for the message).

    Returns
    -------
    dict
        ``{'node.param': value}`` for every node parameter the files set, in
        the order a ``--params-file`` list applies them; the controller, case,
        seed and task a file names are left out (a study sweeps them).

    Raises
    ------
    SpecError
        For a missing file, a node or parameter the schema lacks.

    """
    from ...core.params import load_yaml
    if not isinstance(files, list):
        raise SpecError(f"study spec: '{where}' = {files!r} must be a list of files")
    out = {}
    for f in files:
        p = params_file(f)
        if not p.is_file():
            raise SpecError(f'{where}: {f!r}: no such file ({p})')
        for node, body in (load_yaml(p) or {}).items():
            for name, value in ((body or {}).get('ros__parameters') or {}).items():
                path = f'{node}.{name}'
                if path in SWEPT_ELSEWHERE:     # the spec sweeps these itself
                    continue
                try:
                    split_path(path)
                except SpecError as exc:
                    raise SpecError(f'{where}: {f}: {exc}') from None
                out[path] = value
    return out


def _check_report(sections, controllers):
    if sections is None:
        return
    if not isinstance(sections, list):
        raise SpecError(f"study spec: 'report' must be a list of sections, got {sections!r}")
    for s in sections:
        if not isinstance(s, dict) or s.get('kind') not in REPORT_KINDS:
            raise SpecError(f"study spec: report section {s!r} needs 'kind', one of "
                            f'{list(REPORT_KINDS)}')
        for pair in s.get('pairs') or ():
            if (not isinstance(pair, (list, tuple)) or len(pair) != 2
                    or not all(c in controllers for c in pair)):
                raise SpecError(f"study spec: report section {s['kind']!r}: pairs entry "
                                f"{pair!r} must be two of the spec's controllers "
                                f'{list(controllers)}')


def _positive(v, key):
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v <= 0:
        raise SpecError(f"study spec: '{key}' = {v!r} must be a positive number")
    return float(v)


def _checked_seed(s):
    try:
        return check('controller_node', 'seed', s)
    except ParameterError as exc:
        raise SpecError(f'seeds: {s!r} is refused: {exc}') from None


def _list(v, key):
    if not isinstance(v, list) or not v:
        raise SpecError(f"study spec: '{key}' = {v!r} must be a non-empty list")
    return v


def _mapping(v, key):
    if v is None:
        return {}
    if not isinstance(v, dict):
        raise SpecError(f"study spec: '{key}' must be a mapping of parameter paths, got {v!r}")
    return v


def _choices(v, key, known):
    for c in _list(v, key):
        if c not in known:
            raise SpecError(f"study spec: '{key}' has {c!r}; known: {known}")
    if len(set(v)) != len(v):
        raise SpecError(f"study spec: '{key}' = {v!r} repeats an entry")
    return list(v)


def _points(grid, oat, defaults):
    """Return the grid's full factorial, each point with one one-at-a-time path varied."""
    base = {p: _default(defaults, p) for p in oat}
    singles = [base] + [{**base, p: v} for p, vs in oat.items() for v in vs if v != base[p]]
    out, seen = [], set()
    for g in itertools.product(*grid.values()):
        for one in singles:
            point = {**dict(zip(grid, g)), **one}
            tag = json.dumps(point, sort_keys=True)
            if tag not in seen:
                seen.add(tag)
                out.append(point)
    return out


def _grid_values(path, v, defaults, key='grid'):
    """Resolve a grid axis: a list of values, or {relative: [...]} / {add: [...]}."""
    where = f'{key} {path}'
    if isinstance(v, dict):
        if len(v) != 1 or next(iter(v)) not in ('relative', 'add'):
            raise SpecError(f'{where}: expected a list of values or {{relative: [factors]}} '
                            f'or {{add: [offsets]}}, got {v!r}')
        mode, factors = next(iter(v.items()))
        values = [_scaled(_default(defaults, path), f, mode) for f in _list(factors, where)]
    else:
        values = _list(v, where)
    out = [check_value(path, x, where) for x in values]
    if len({json.dumps(x) for x in out}) != len(out):
        raise SpecError(f'{where}: {out!r} repeats a value')
    return out


def _variants(v, defaults):
    out = {}
    for name, paths in _mapping(v, 'variants').items():
        paths = _mapping(paths, f'variants {name}')
        out[str(name)] = {p: check_value(p, x, f'variants {name}') for p, x in paths.items()}
    return out


def _no_overlap(fixed, grid, variants, mc):
    seen = {}
    sources = [('set', fixed), ('grid', grid), ('monte_carlo', mc)]
    sources += [(f'variants {n}', p) for n, p in variants.items()]
    for src, paths in sources:
        for p in paths:
            other = seen.get(p)
            if other and not (other.startswith('variants') and src.startswith('variants')):
                raise SpecError(f'study spec: {p} is set by both {other} and {src}')
            seen[p] = src


# -- Monte Carlo ----------------------------------------------------------------

def _draws(mc, defaults):
    """Draw the n paired draws: a list of {path: absolute value} and the resolved ranges."""
    mc = _mapping(mc, 'monte_carlo')
    bad = sorted(set(mc) - {'n', 'seed', 'parameters'})
    if bad:
        raise SpecError(f'monte_carlo: unknown key(s) {bad}; known: n, seed, parameters')
    n = mc.get('n')
    if isinstance(n, bool) or not isinstance(n, int) or n < 1:
        raise SpecError(f"monte_carlo: 'n' = {n!r} must be a positive integer")
    seed = mc.get('seed', 0)
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise SpecError(f"monte_carlo: 'seed' = {seed!r} must be a non-negative integer")
    params = _mapping(mc.get('parameters'), 'monte_carlo parameters')
    if not params:
        raise SpecError("monte_carlo: 'parameters' must name at least one parameter path")
    rng = np.random.Generator(np.random.PCG64(seed))
    groups, columns, ranges = {}, {}, {}
    for path, dist in params.items():
        kind, args, opts = _parse_dist(path, dist)
        default = _default(defaults, path)
        shape = len(default) if isinstance(default, list) else 0
        ranges[path] = _check_range(path, kind, args, opts, default)
        key = opts.get('group')
        if key is not None and key in groups:
            if groups[key][0] != (kind, args, shape):
                raise SpecError(f'monte_carlo {path}: group {key!r} members need the same '
                                'distribution and shape')
            raw = groups[key][1]
        else:
            raw = _sample(rng, kind, args, opts, n, 1 if kind == 'choice' else max(shape, 1))
            if key is not None:
                groups[key] = ((kind, args, shape), raw)
        if kind == 'choice':
            raw = [json.loads(args[int(i)]) for i in raw[:, 0]]
            columns[path] = [_value(path, raw[i], default, opts, -1) for i in range(n)]
        else:
            columns[path] = [_value(path, raw[i], default, opts, shape) for i in range(n)]
    return [{p: columns[p][i] for p in params} for i in range(n)], ranges


def _parse_dist(path, dist):
    where = f'monte_carlo {path}'
    split_path(path)
    if not isinstance(dist, dict):
        raise SpecError(f'{where}: expected {{uniform: [lo, hi]}} or another distribution, '
                        f'got {dist!r}')
    kinds = [k for k in dist if k in DISTRIBUTIONS]
    extra = sorted(set(dist) - set(DISTRIBUTIONS) - set(DIST_OPTIONS))
    if len(kinds) != 1 or extra:
        raise SpecError(f'{where}: {dist!r} must name exactly one of {list(DISTRIBUTIONS)} '
                        f'(options: {list(DIST_OPTIONS)})')
    kind, args = kinds[0], dist[kinds[0]]
    opts = {k: dist[k] for k in DIST_OPTIONS if k in dist}
    if opts.get('relative') and opts.get('add'):
        raise SpecError(f'{where}: relative and add exclude each other')
    if kind == 'choice':
        if not isinstance(args, list) or not args:
            raise SpecError(f'{where}: choice needs a non-empty list, got {args!r}')
        return kind, tuple(json.dumps(a) for a in args), opts
    if (not isinstance(args, list) or len(args) != 2
            or not all(isinstance(a, (int, float)) and not isinstance(a, bool) for a in args)):
        raise SpecError(f'{where}: {kind} needs two numbers, got {args!r}')
    lo, hi = float(args[0]), float(args[1])
    if kind == 'integers':        # an integer parameter refuses 1.0: keep the ends integers
        if not (lo.is_integer() and hi.is_integer()):
            raise SpecError(f'{where}: integers needs two integers, got {args!r}')
        lo, hi = int(lo), int(hi)
    if kind in ('uniform', 'loguniform', 'integers') and lo > hi:
        raise SpecError(f'{where}: {kind} [{lo:g}, {hi:g}] has low > high')
    if kind == 'loguniform' and lo <= 0:
        raise SpecError(f'{where}: loguniform needs a positive low end, got {lo:g}')
    if kind == 'normal' and hi < 0:
        raise SpecError(f'{where}: normal [mean, std] has a negative std {hi:g}')
    if 'truncate' in opts:
        t = opts['truncate']
        if kind != 'normal' or not isinstance(t, list) or len(t) != 2 or t[0] >= t[1]:
            raise SpecError(f'{where}: truncate applies to normal as [low, high], got {t!r}')
        opts['truncate'] = (float(t[0]), float(t[1]))
    return kind, (lo, hi), opts


def _reach(kind, args, opts):
    """Return the closed interval a distribution's raw draws can reach."""
    if kind == 'normal':
        return opts.get('truncate', (-math.inf, math.inf))
    return args


def _check_range(path, kind, args, opts, default):
    """Refuse a distribution whose draws can leave the schema's range; return the reach."""
    where = f'monte_carlo {path}'
    if kind == 'choice':
        for a in args:
            check_value(path, _value(path, json.loads(a), default, opts, -1), where)
        return {'choice': [json.loads(a) for a in args]}
    lo, hi = _reach(kind, args, opts)
    node, name = split_path(path)
    spec = SCHEMAS[node][name]
    if spec.kind in ('str', 'bool'):
        raise SpecError(f'{where}: {name} is a {spec.kind}; draw it with choice: [...]')
    if spec.kind == 'int' and kind not in ('integers', 'choice'):
        raise SpecError(f'{where}: {name} is an integer; draw it with integers: [lo, hi]')
    mode = 'relative' if opts.get('relative') else ('add' if opts.get('add') else None)
    ends = []
    for d in (default if isinstance(default, list) else [default]):
        e = (lo, hi) if mode is None else (
            (d * lo, d * hi) if mode == 'relative' else (d + lo, d + hi))
        e = tuple(0.0 if (mode == 'relative' and d == 0.0) else x for x in e)
        ends.append((min(e), max(e)))
    for elo, ehi in ends:
        for x in (elo, ehi):
            if not math.isfinite(x):
                raise SpecError(
                    f'{where}: {kind} {list(args)} is unbounded but {path} must be '
                    f'{spec.describe()}; bound it (normal: add truncate: [low, high])')
            try:
                check(node, name, x if spec.kind != 'floats' else [x] * spec.length)
            except ParameterError as exc:
                raise SpecError(f'{where}: {kind} {list(args)} can reach {path} = {x:g}, which '
                                f'is refused: {exc}') from None
    return {'distribution': kind, 'args': list(args), 'mode': mode or 'absolute',
            'reach': [list(e) for e in ends] if isinstance(default, list) else list(ends[0])}


def _sample(rng, kind, args, opts, n, k):
    if kind == 'choice':
        return rng.integers(0, len(args), size=(n, k))
    lo, hi = args
    if kind == 'uniform':
        return rng.uniform(lo, hi, size=(n, k))
    if kind == 'loguniform':
        return np.exp(rng.uniform(math.log(lo), math.log(hi), size=(n, k)))
    if kind == 'integers':
        return rng.integers(int(lo), int(hi) + 1, size=(n, k))
    x = rng.normal(lo, hi, size=(n, k))
    if 'truncate' in opts:      # redraw what falls outside, in order: deterministic per seed
        a, b = opts['truncate']
        out = (x < a) | (x > b)
        while out.any():
            x[out] = rng.normal(lo, hi, size=int(out.sum()))
            out = (x < a) | (x > b)
    return x


def _value(path, raw, default, opts, shape):
    """Return one draw's absolute value: raw draws scaled or offset from the default."""
    mode = 'relative' if opts.get('relative') else ('add' if opts.get('add') else None)
    if shape == -1:           # a choice option
        return raw if mode is None else _scaled(default, raw, mode)
    vals = [x.item() if hasattr(x, 'item') else x for x in np.atleast_1d(raw)]
    if mode is None:
        return vals if shape else vals[0]
    return _scaled(default, vals if shape else vals[0], mode)


def _expand(plan, defaults, cases, controllers, seeds, fixed, points, variants, draws, mc,
            case_defs):
    """Expand the cross product, checked run by run through params.validate (cross-field rules)."""
    vnames = list(variants) or [None]
    seen = set()
    for case, point, vname, (d, draw), ctrl, seed in itertools.product(
            cases, points, vnames, enumerate(draws), controllers, seeds):
        vpaths = variants.get(vname, {})
        columns = dict(point)
        for p in plan.path_columns:
            if p not in columns and p not in draw:
                columns[p] = vpaths[p] if p in vpaths else _default(defaults, p)
        columns.update(draw)
        overrides = {}
        for p, v in list(fixed.items()) + list(columns.items()):
            node, name = p.split('.')
            overrides.setdefault(node, {})[name] = v
        overrides.setdefault('controller_node', {}).update(controller=ctrl, seed=seed)
        overrides.setdefault('plant_node', {})['case'] = case
        label = f'run (case {case}, controller {ctrl}, draw {d if mc else "-"}, seed {seed})'
        config = resolve_config(overrides, defaults, label)
        key = run_key(config, case, plan.duration, plan.divergence_limit, case_defs)
        if key in seen:
            raise SpecError(f'study spec: {label} repeats another run exactly')
        seen.add(key)
        plan.runs.append({'index': len(plan.runs), 'case': case, 'controller': ctrl,
                          'columns': columns, 'variant': vname, 'draw': d if mc else -1,
                          'seed': seed, 'overrides': overrides, 'key': key})


def resolve_config(overrides: dict, defaults: dict, label: str = 'run') -> dict:
    """
    Return the validated configuration of one run: ``defaults`` with ``overrides``.

    Parameters
    ----------
    overrides : dict
        ``{node: {param: value}}``, as ``simulate`` takes them.
    defaults : dict
        The validated base configuration (config/paper.yaml).
    label : str, optional
        Names the run in an error message.

    Returns
    -------
    dict
        What ``load_config(overrides=overrides)`` returns, without rereading the file.

    """
    try:
        return {node: validate(node, {**defaults[node], **overrides.get(node, {})})
                for node in NODES}
    except ParameterError as exc:
        raise SpecError(f'{label} is refused: {exc}') from None


def run_key(config: dict, case: str, duration: float, divergence_limit: float,
            cases: dict | None = None) -> str:
    """
    Return the key of a run: a hash of its complete resolved configuration.

    Parameters
    ----------
    config : dict
        The validated configuration (``resolve_config``).
    case : str
        The case.
    duration, divergence_limit : float
        Simulated seconds and the divergence threshold (rad).
    cases : dict, optional
        config/cases.yaml's cases (read when None): the case's definition is hashed too.

    Returns
    -------
    str
        16 hex digits of the SHA-256 of the canonical JSON.

    """
    cases = load_cases() if cases is None else cases
    blob = json.dumps({'config': config, 'case': case, 'case_definition': cases.get(case),
                       'duration': duration, 'divergence_limit': divergence_limit},
                      sort_keys=True)
    return hashlib.sha256(blob.encode()).hexdigest()[:16]
