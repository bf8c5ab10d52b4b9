"""
Tune specs: a study spec with a ``tune:`` section, checked whole before any run.

The study keys say what every trial runs; ``tune`` (trials, sampler, seed, parallel,
conditions, objective, train, heldout, and ``space`` or ``shared``) says how the
controllers are tuned and judged. docs/tuning.md ("The spec", "Shared tunes") is the
reference.
"""
from __future__ import annotations

from dataclasses import dataclass, field
import hashlib
import json
import math
from pathlib import Path

from ..study.study import METRICS, spec_file as study_spec_file
from ..study.study_spec import (file_paths, load_spec, Plan, resolve, SpecError, split_path,
                                TOP_KEYS as STUDY_KEYS)
from ...analysis.metrics import PAPER_TABLE3, TABLE3_MISS
from ...core.control.registry import entry, FREE
from ...core.params import check, load_config, ParameterError, SCHEMAS

STUDY_PART = ('name', 'description', 'duration', 'cases', 'controllers', 'set', 'params_files',
              'divergence_limit')
TUNE_KEYS = ('trials', 'sampler', 'seed', 'parallel', 'conditions', 'objective', 'train',
             'heldout', 'space', 'shared')
SAMPLERS = ('tpe', 'cmaes')
AGGREGATES = ('mean', 'worst', 'quantile')
DELAY = 'plant_node.command_delay_steps'
CHATTER = 'chatter'           # the row column chatter_penalty reads (issue 21 item 2)
SHARED = 'shared'             # the study (and best file) of a shared tune's configuration
TABLE3 = 'table3'             # objective.target: the distance to the paper's Table 3
TABLE3_CASE = 'I'             # Table 3 is Case I, nominal plant
ITEM_KEYS = ('low', 'high', 'log', 'per_joint', 'choices', 'factor', 'why')


@dataclass(frozen=True)
class Param:
    """One searched number: its Optuna name, the schema parameter and element it sets."""

    name: str          # 'Lambda1[0]', or 'eta' (a scalar or a shared array value)
    param: str         # the controller_node parameter
    index: int | None  # the element (per joint), None: the scalar / every element
    low: float
    high: float
    log: bool


@dataclass(frozen=True)
class Item:
    """
    One searched number or choice of a shared space and the parameters it sets.

    ``targets`` holds (path, element or None, base or None): the value goes to
    the element (None: the scalar, or every element of an array), times the
    base when the item is a factor (the base then has the parameter's shape).
    """

    name: str          # the Optuna name: 'controller_node.M_bar[0]', 'observer_gain'
    targets: tuple
    low: float | None = None
    high: float | None = None
    log: bool = True
    choices: tuple | None = None
    why: str = ''


@dataclass
class TunePlan:
    """A resolved tune: what every trial runs, the search spaces and the objective."""

    name: str
    spec: dict
    study: dict                  # the study part shared by every trial and the held-out
    trials: int
    sampler: str
    seed: int
    parallel: int
    conditions: dict             # name -> {path: value}
    objective: dict
    train: dict
    heldout: dict
    space: dict                  # controller -> [Param]
    runs_per_trial: int = 0
    fingerprint: str = ''
    notes: list = field(default_factory=list)
    shared: bool = False         # one configuration for every controller (tune.shared)

    @property
    def controllers(self) -> list:
        """Return the controllers in spec order."""
        return list(self.study['controllers'])

    @property
    def groups(self) -> list:
        """Return what has its own study per condition: each controller, or SHARED."""
        return [SHARED] if self.shared else self.controllers

    def members(self, group: str) -> list:
        """Return the controllers one trial of ``group`` runs."""
        return self.controllers if group == SHARED else [group]

    def study_names(self) -> list:
        """Return (condition, group, Optuna study name) for every study, in order."""
        return [(c, k, study_name(c, k)) for c in self.conditions for k in self.groups]


def study_name(condition: str, controller: str) -> str:
    """Return the Optuna study name of one controller under one condition."""
    return f'{condition}/{controller}'


def spec_file(arg: str) -> Path:
    """Return a tune spec's path: a file, or a built-in tune's name (config/tunes/)."""
    return study_spec_file(arg, 'tunes')


def _fail(where, msg):
    raise SpecError(f'{where}: {msg}')


def _int(v, where, low=1):
    if isinstance(v, bool) or not isinstance(v, int) or v < low:
        _fail(where, f'{v!r} must be an integer >= {low}')
    return v


def _map(v, where):
    if v is None:
        return {}
    if not isinstance(v, dict):
        _fail(where, f'expected a mapping, got {v!r}')
    return v


def _keys(d, known, where):
    bad = sorted(set(d) - set(known))
    if bad:
        _fail(where, f'unknown key(s) {bad}; known: {list(known)}')


def resolve_tune(spec: dict, trials: int | None = None) -> TunePlan:
    """
    Check a tune spec whole and resolve it; nothing has run yet.

    Parameters
    ----------
    spec : dict
        The spec (``load_spec``).
    trials : int, optional
        ``--trials``: replaces ``tune.trials`` (for every controller alike).

    Returns
    -------
    TunePlan

    Raises
    ------
    SpecError
        Naming the spec path (``tune.space.PD.Lambda1.low``) and the value.

    """
    _keys(spec, STUDY_PART + ('tune',), 'tune spec')
    assert set(STUDY_PART) <= set(STUDY_KEYS)
    tune = _map(spec.get('tune'), 'tune')
    if not tune:
        _fail('tune spec', "needs a 'tune' section (docs/tuning.md)")
    _keys(tune, TUNE_KEYS, 'tune')
    study = {k: spec[k] for k in STUDY_PART if k in spec}
    n = _int(trials if trials is not None else tune.get('trials'),
             '--trials' if trials is not None else 'tune.trials')
    sampler = tune.get('sampler', 'tpe')
    if sampler not in SAMPLERS:
        _fail('tune.sampler', f'{sampler!r}; known: {list(SAMPLERS)}')
    seed = _int(tune.get('seed', 0), 'tune.seed', 0)
    parallel = _int(tune.get('parallel', 1), 'tune.parallel')
    conditions = _conditions(tune.get('conditions'))
    objective = _objective(_map(tune.get('objective'), 'tune.objective'))
    train = _part(tune.get('train'), 'tune.train', ('monte_carlo', 'seeds', 'extra_delay_steps'))
    heldout = _part(tune.get('heldout'), 'tune.heldout', ('monte_carlo', 'seeds'))
    if not isinstance(study.get('controllers'), list) or not study['controllers']:
        _fail('tune spec', "'controllers' must be a non-empty list")
    if objective['target'] == TABLE3:
        _table3_rules(tune, study, train, heldout)
    _disjoint(train, heldout, needs_draws=objective['target'] != TABLE3)
    plan = TunePlan(spec.get('name'), spec, study, n, sampler, seed, parallel, conditions,
                    objective, train, heldout, {}, shared='shared' in tune)
    fixed = set(_shared(study)) | {p for c in conditions.values() for p in c}
    if plan.shared:
        if 'space' in tune:
            _fail('tune.space', 'a shared tune has one search space (tune.shared), not one '
                                'per controller')
        plan.space = {SHARED: shared_space(_map(tune['shared'], 'tune.shared'), fixed)}
    else:
        plan.space = {c: _space(c, _map(tune.get('space'), 'tune.space'), fixed)
                      for c in plan.controllers}
    extra = sorted(set(_map(tune.get('space'), 'tune.space')) - set(plan.controllers))
    if extra:
        _fail(f'tune.space.{extra[0]}', f"not one of the spec's controllers {plan.controllers}")
    for cond in conditions:       # every trial's and the held-out runs resolve (checked)
        for group in plan.groups:
            for end in ('low', 'high'):
                p = trial_plan(plan, cond, group, _ends(plan.space[group], end))
            plan.runs_per_trial = len(p.runs)
        heldout_plan(plan, {(cond, g): {} for g in plan.groups})
    plan.fingerprint = _fingerprint(plan)
    return plan


def _defaults(cache={}):   # noqa: B006 (config/paper.yaml once per process, on purpose)
    if 'c' not in cache:
        cache['c'] = load_config()
    return cache['c']


def _train_keys(train):
    return {k: train[k] for k in ('monte_carlo', 'seeds') if k in train}


def _conditions(v):
    v = _map(v, 'tune.conditions') or {'nominal': {}}
    out = {}
    for name, body in v.items():
        where = f'tune.conditions.{name}'
        if not isinstance(name, str) or not name or any(c in name for c in '/\\ '):
            _fail(where, 'a condition name must be a word')
        body = _map(body, where)
        _keys(body, ('params_files', 'set'), where)
        paths = file_paths(body.get('params_files') or [], f'{where}.params_files')
        for p, x in _map(body.get('set'), f'{where}.set').items():
            try:
                split_path(p)
            except SpecError as exc:
                _fail(f'{where}.set', str(exc))
            paths[p] = x
        out[name] = paths
    return out


def _objective(o):
    _keys(o, ('target', 'metric', 'aggregate', 'q', 'chatter_penalty', 'diverged_value'),
          'tune.objective')
    if o.get('target') is not None:
        return _table3_objective(o)
    metric = o.get('metric', ['rms_1', 'rms_2'])
    metrics = [metric] if isinstance(metric, str) else metric
    if not isinstance(metrics, list) or not metrics:
        _fail('tune.objective.metric', f'{metric!r} must be a row column or a list of them')
    for m in metrics:
        if m not in METRICS:
            _fail('tune.objective.metric', f'{m!r} is not a study-row metric; known: '
                                           f'{list(METRICS)}')
    agg = o.get('aggregate', 'mean')
    if agg not in AGGREGATES:
        _fail('tune.objective.aggregate', f'{agg!r}; known: {list(AGGREGATES)}')
    q = o.get('q', 0.9)
    if agg == 'quantile' and (isinstance(q, bool) or not isinstance(q, (int, float))
                              or not 0.0 < q <= 1.0):
        _fail('tune.objective.q', f'{q!r} must be in (0, 1]')
    pen = o.get('chatter_penalty', 1.0)
    if isinstance(pen, bool) or not isinstance(pen, (int, float)) or not pen >= 1.0:
        _fail('tune.objective.chatter_penalty', f'{pen!r} must be a factor >= 1')
    dv = o.get('diverged_value', 1.0e6)
    if isinstance(dv, bool) or not isinstance(dv, (int, float)) or not math.isfinite(dv):
        _fail('tune.objective.diverged_value', f'{dv!r} must be a finite number')
    return {'target': None, 'metric': list(metrics), 'aggregate': agg, 'q': float(q),
            'chatter_penalty': float(pen), 'diverged_value': float(dv)}


def _table3_objective(o):
    """Return the objective ``target: table3``: worst or mean |log10(ours/paper)|."""
    if o['target'] != TABLE3:
        _fail('tune.objective.target', f"{o['target']!r}; known: [{TABLE3!r}] (or leave it out "
                                       'for a metric objective)')
    for k in ('metric', 'q', 'chatter_penalty'):
        if k in o:
            _fail(f'tune.objective.{k}', 'not used by target table3 (its entries are rms_1 '
                                         "and rms_2 against the paper's)")
    agg = o.get('aggregate', 'worst')
    if agg not in ('worst', 'mean'):
        _fail('tune.objective.aggregate', f"{agg!r}; target table3 knows ['worst', 'mean']")
    dv = o.get('diverged_value', TABLE3_MISS)
    if isinstance(dv, bool) or not isinstance(dv, (int, float)) or not math.isfinite(dv):
        _fail('tune.objective.diverged_value', f'{dv!r} must be a finite number')
    return {'target': TABLE3, 'metric': ['rms_1', 'rms_2'], 'aggregate': agg, 'q': 0.9,
            'chatter_penalty': 1.0, 'diverged_value': float(dv)}


def _table3_rules(tune, study, train, heldout):
    """Refuse a table3 tune that is not Table 3's set-up: its controllers, Case I, one plant."""
    if 'shared' not in tune:
        _fail('tune.objective.target', 'table3 scores one configuration of all the '
                                       'controllers: it needs tune.shared (docs/tuning.md)')
    for c in study['controllers']:
        if c not in PAPER_TABLE3:
            _fail('controllers', f'{c!r} has no Table 3 entry; target table3 knows '
                                 f'{list(PAPER_TABLE3)}')
    if study.get('cases', [TABLE3_CASE]) != [TABLE3_CASE]:
        _fail('cases', f"{study.get('cases')!r}: Table 3 is Case {TABLE3_CASE} alone")
    for where, part in (('tune.train', train), ('tune.heldout', heldout)):
        if part.get('monte_carlo'):
            _fail(f'{where}.monte_carlo', "Table 3 is the paper's nominal plant: no draws")


def _part(v, where, known):
    v = _map(v, where)
    _keys(v, known, where)
    out = dict(v)
    out['seeds'] = list(v.get('seeds') or [1])
    delays = v.get('extra_delay_steps', [0])
    if 'extra_delay_steps' in known:
        if (not isinstance(delays, list) or not delays
                or any(isinstance(d, bool) or not isinstance(d, int) or d < 0 for d in delays)
                or len(set(delays)) != len(delays)):
            _fail(f'{where}.extra_delay_steps', f'{delays!r} must be a list of distinct '
                                                'integers >= 0')
        out['extra_delay_steps'] = list(delays)
    return out


def _disjoint(train, heldout, needs_draws=True):
    """Refuse held-out draws or seeds the tuner also trains on."""
    both = sorted(set(map(str, train['seeds'])) & set(map(str, heldout['seeds'])))
    if both:
        _fail('tune.heldout.seeds', f'{both} are training seeds too (tune.train.seeds); the '
                                    'held-out runs need controller seeds the tuner never saw')
    mc = heldout.get('monte_carlo')
    if not mc and not needs_draws:       # table3: held out are other seeds, same plant
        return
    if not mc:
        _fail('tune.heldout.monte_carlo', 'needed: held-out plants are draws the tuner never '
                                          'saw')
    tmc = train.get('monte_carlo') or {}
    if tmc and isinstance(mc, dict) and mc.get('seed', 0) == tmc.get('seed', 0):
        _fail('tune.heldout.monte_carlo.seed', f"{mc.get('seed', 0)!r} is the training draws' "
                                               'seed: the held-out draws would repeat them')


def heldout_overlap(train_plan: Plan, held: Plan) -> list:
    """
    Return the held-out draws whose plant values equal a training draw's.

    Parameters
    ----------
    train_plan, held : Plan
        One trial's resolved study and the held-out one.

    Returns
    -------
    list of int
        Held-out draw indices that repeat a training plant.

    """
    def plant(r):
        return json.dumps({p: v for p, v in r['columns'].items() if p.startswith('plant_node.')
                           and p != DELAY}, sort_keys=True)
    seen = {plant(r) for r in train_plan.runs}
    return sorted({r['draw'] for r in held.runs if plant(r) in seen and r['draw'] >= 0})


def _space(ctrl, overrides, fixed) -> list:
    """Return the controller's searched numbers: the registry's tunables, spec overrides on top."""
    tun = {t.name: {'low': t.low, 'high': t.high, 'log': t.log, 'per_joint': t.per_joint}
           for t in entry(ctrl).tunables.get(FREE, ())}
    for name, o in _map(overrides.get(ctrl), f'tune.space.{ctrl}').items():
        where = f'tune.space.{ctrl}.{name}'
        if o is False:
            tun.pop(name, None)
            continue
        o = _map(o, where)
        _keys(o, ('low', 'high', 'log', 'per_joint'), where)
        if name not in SCHEMAS['controller_node']:
            _fail(where, f'controller_node has no parameter {name!r}')
        base = tun.get(name, {'log': True, 'per_joint': True})
        tun[name] = {**base, **o}
        if 'low' not in tun[name] or 'high' not in tun[name]:
            _fail(where, 'a parameter the registry does not tune needs low and high')
    out = []
    for name, t in tun.items():
        where = f'tune.space.{ctrl}.{name}'
        if f'controller_node.{name}' in fixed:
            _fail(where, f'controller_node.{name} is also fixed by the spec (set / '
                         'params_files); hold it with `false` here or drop it there')
        out += _params(name, t, where)
    return out


def _params(name, t, where) -> list:
    spec = SCHEMAS['controller_node'][name]
    if spec.kind not in ('float', 'floats'):
        _fail(where, f'{name} is a {spec.kind}; only numbers are searched')
    lo, hi = t['low'], t['high']
    for end, x in (('low', lo), ('high', hi)):
        if isinstance(x, bool) or not isinstance(x, (int, float)) or not math.isfinite(x):
            _fail(f'{where}.{end}', f'{x!r} must be a finite number')
        try:
            check('controller_node', name, x if spec.kind == 'float' else [x] * spec.length)
        except ParameterError as exc:
            _fail(f'{where}.{end}', f"{x!r} is outside the schema's bounds: {exc}")
    if not lo < hi:
        _fail(where, f'low {lo!r} must be below high {hi!r}')
    if not isinstance(t['log'], bool) or not isinstance(t['per_joint'], bool):
        _fail(where, 'log and per_joint must be true or false')
    if t['log'] and lo <= 0:
        _fail(f'{where}.low', f'{lo!r}: a log scale needs a positive low end')
    if spec.kind == 'floats' and t['per_joint']:
        return [Param(f'{name}[{i}]', name, i, float(lo), float(hi), t['log'])
                for i in range(spec.length)]
    return [Param(name, name, None, float(lo), float(hi), t['log'])]


def _ends(space, end) -> dict:
    """Return every number at one end of its range (a choice: its first or last)."""
    return {p.name: (p.choices[0 if end == 'low' else -1] if getattr(p, 'choices', None)
                     else getattr(p, end)) for p in space}


# -- a shared space: one configuration for every controller ---------------------------------

def _element(key, where):
    """Split ``node.param`` or ``node.param[i]`` into (path, index or None)."""
    path, index = key, None
    if key.endswith(']') and '[' in key:
        path, _, i = key[:-1].partition('[')
        if not i.isdigit():
            _fail(where, f'{key!r}: an element is node.param[i] with an integer i')
        index = int(i)
    try:
        node, name = split_path(path)
    except SpecError as exc:
        _fail(where, str(exc))
    spec = SCHEMAS[node][name]
    if index is not None and (spec.kind != 'floats' or index >= spec.length):
        _fail(where, f'{path} has no element {index} (a {spec.kind}'
                     + (f' of {spec.length}' if spec.kind == 'floats' else '') + ')')
    return path, index


def _with(path, index, x):
    """Return the value ``path`` takes when ``x`` goes to element ``index`` (None: all)."""
    node, name = path.split('.')
    spec, default = SCHEMAS[node][name], _defaults()[node][name]
    if spec.kind != 'floats':
        return x
    if index is None:
        return [x] * spec.length
    return [x if i == index else d for i, d in enumerate(default)]


def _scaled_by(base, f):
    return [b * f for b in base] if isinstance(base, list) else base * f


def _checked(path, value, where):
    node, name = path.split('.')
    try:
        check(node, name, value)
    except ParameterError as exc:
        _fail(where, f"{path} = {value!r} is outside the schema's bounds: {exc}")


def shared_space(items: dict, fixed) -> list:
    """
    Return the items of a shared search space (``tune.shared``), each checked.

    Parameters
    ----------
    items : dict
        Item key -> ``{low, high, log, per_joint, choices, factor, why}``: a
        parameter, an element of one, or a named factor (docs/tuning.md, "Shared tunes").
    fixed : set of str
        The paths the spec or a condition fixes (refused here).

    Returns
    -------
    list of Item

    Raises
    ------
    SpecError
        Naming ``tune.shared.<item>[.low|.high|.choices]`` and the value: an end
        or a choice outside the schema's bounds, a path set twice or also fixed.

    """
    out, seen = [], {}
    for key, o in items.items():
        where = f'tune.shared.{key}'
        o = _map(o, where)
        _keys(o, ITEM_KEYS, where)
        why = str(o.get('why', ''))
        if 'factor' in o:
            targets = [(*_element(p, f'{where}.factor'), b)
                       for p, b in _map(o['factor'], f'{where}.factor').items()]
            if not targets or any(i is not None for _, i, _ in targets):
                _fail(f'{where}.factor', 'a factor needs {node.param: base} entries, whole '
                                         'parameters')
            new = [_range_item(key, tuple(targets), o, where, why)]
        elif '.' in key:
            path, index = _element(key, where)
            new = _parameter_items(key, path, index, o, where, why)
        else:
            _fail(where, 'an item is node.param, node.param[i], or a name with a factor')
        for item in new:
            for path, index, _ in item.targets:
                if path in fixed:
                    _fail(where, f'{path} is also fixed by the spec (set / params_files / a '
                                 'condition)')
                for i in ([index] if index is not None else [None]):
                    clash = [k for (p, j), k in seen.items()
                             if p == path and (i is None or j is None or i == j)]
                    if clash:
                        _fail(where, f'{path} is searched by {clash[0]} too')
                    seen[path, i] = key
        out += new
    if not out:
        _fail('tune.shared', 'no item to search')
    return out


def _parameter_items(key, path, index, o, where, why):
    node, name = path.split('.')
    spec = SCHEMAS[node][name]
    if 'choices' in o:
        choices = o['choices']
        if not isinstance(choices, list) or len(choices) < 2 or len(set(map(repr, choices))) \
                != len(choices):
            _fail(f'{where}.choices', f'{choices!r} must be a list of two or more distinct '
                                      'values')
        for c in choices:
            if not isinstance(c, (str, int, float)):
                _fail(f'{where}.choices', f'{c!r}: a choice is a number or a word')
            _checked(path, _with(path, index, c), f'{where}.choices')
        return [Item(key, ((path, index, None),), choices=tuple(choices), why=why)]
    if spec.kind not in ('float', 'floats'):
        _fail(where, f'{path} is a {spec.kind}: give it choices, not a range')
    if spec.kind == 'floats' and index is None and o.get('per_joint', True):
        return [_range_item(f'{key}[{i}]', ((path, i, None),), o, where, why)
                for i in range(spec.length)]
    return [_range_item(key, ((path, index, None),), o, where, why)]


def _range_item(name, targets, o, where, why):
    lo, hi, log = o.get('low'), o.get('high'), o.get('log', True)
    for end, x in (('low', lo), ('high', hi)):
        if isinstance(x, bool) or not isinstance(x, (int, float)) or not math.isfinite(x):
            _fail(f'{where}.{end}', f'{x!r} must be a finite number')
        for path, index, base in targets:
            value = _with(path, index, float(x)) if base is None else _scaled_by(base, x)
            _checked(path, value, f'{where}.{end}')
    if not lo < hi:
        _fail(where, f'low {lo!r} must be below high {hi!r}')
    if not isinstance(log, bool):
        _fail(f'{where}.log', 'log must be true or false')
    if log and lo <= 0:
        _fail(f'{where}.low', f'{lo!r}: a log scale needs a positive low end')
    return Item(name, targets, float(lo), float(hi), log, why=why)


def shared_values(space, values: dict) -> dict:
    """
    Return the parameters a shared trial's numbers make, as dotted paths.

    Parameters
    ----------
    space : list of Item
        The shared space.
    values : dict
        Optuna name -> value; an item left out keeps the default.

    Returns
    -------
    dict
        ``{'node.param': value}`` (arrays whole, the defaults filling the
        elements no item sets).

    """
    out = {}
    for item in space:
        if item.name not in values:
            continue
        v = values[item.name]
        v = float(v) if isinstance(v, float) else v
        for path, index, base in item.targets:
            node, name = path.split('.')
            if base is not None:
                out[path] = _scaled_by(base, v)
            elif index is None:
                out[path] = _with(path, None, v)
            else:
                out.setdefault(path, list(_defaults()[node][name]))[index] = v
    return out


def trial_paths(plan, group: str, params: dict) -> dict:
    """Return the paths a trial's numbers set: its controller's, or the shared ones."""
    if group == SHARED:
        return shared_values(plan.space[SHARED], params)
    return {f'controller_node.{k}': v
            for k, v in controller_values(plan.space[group], params).items()}


def controller_values(space, values: dict) -> dict:
    """
    Return the controller_node parameters a trial's searched numbers make.

    Parameters
    ----------
    space : list of Param
        The controller's search space.
    values : dict
        Optuna name -> value (a trial's ``params``); a name left out keeps the default.

    Returns
    -------
    dict
        ``{param: value}`` (arrays as lists, the defaults filling unsearched elements).

    """
    defaults = _defaults()['controller_node']
    out = {}
    for p in space:
        if p.name not in values:
            continue
        v = float(values[p.name])
        if SCHEMAS['controller_node'][p.param].kind == 'float':
            out[p.param] = v
        elif p.index is None:
            out[p.param] = [v] * SCHEMAS['controller_node'][p.param].length
        else:
            out.setdefault(p.param, list(defaults[p.param]))[p.index] = v
    return out


def _shared(study) -> dict:
    """Return the spec's params_files and set as paths (set wins)."""
    return {**file_paths(study.get('params_files') or [], 'params_files'),
            **_map(study.get('set'), 'set')}


def fixed_paths(plan, cond: str) -> dict:
    """
    Return what every run of a condition holds fixed: the spec's files and set, the condition's.

    Parameters
    ----------
    plan : TunePlan
        The tune.
    cond : str
        A condition of ``tune.conditions``.

    Returns
    -------
    dict
        'node.param' -> value (the condition's win over the spec's).

    """
    return {**_shared(plan.study), **plan.conditions[cond]}


def _study_spec(plan, cond, group, params, part, name):
    """Return the study spec of one group's runs: condition, numbers, part's runs."""
    s = {k: v for k, v in plan.study.items() if k not in ('description', 'params_files')}
    s.update(name=name, controllers=plan.members(group))
    fixed = fixed_paths(plan, cond)
    fixed.update(trial_paths(plan, group, params))
    delays = part.get('extra_delay_steps', [0])
    if delays != [0]:
        base = fixed.pop(DELAY, _defaults()['plant_node']['command_delay_steps'])
        s['variants'] = {f'delay+{d}': {DELAY: base + d} for d in delays}
    s['set'] = fixed
    s.update(_train_keys(part))
    return s


def trial_plan(plan: TunePlan, cond: str, ctrl: str, params: dict) -> Plan:
    """
    Return the study of one trial: its controller(s) with ``params`` on the training runs.

    Parameters
    ----------
    plan : TunePlan
        The tune.
    cond, ctrl : str
        The condition and the controller (``SHARED``: every controller of a
        shared tune, the same numbers for all).
    params : dict
        The trial's searched numbers (Optuna name -> value).

    Returns
    -------
    Plan
        Resolved by the study engine (keys, validation); its runs are the trial's.

    """
    return resolve(_study_spec(plan, cond, ctrl, params, plan.train,
                               f'{plan.name}-{cond}-{ctrl}'), _defaults())


def heldout_plan(plan: TunePlan, best: dict) -> Plan:
    """
    Return the held-out study: every controller's best numbers on the held-out runs.

    Parameters
    ----------
    plan : TunePlan
        The tune.
    best : dict
        (condition, controller or SHARED) -> the best trial's params.

    Returns
    -------
    Plan
        One study (name ``<tune>-heldout``) whose runs carry the condition as
        their ``variant``; refused if a held-out draw repeats a training plant.

    """
    out = Plan(f'{plan.name}-heldout', float(plan.study['duration']),
               float(plan.study.get('divergence_limit', 1.0)), {}, has_variants=True)
    for (cond, ctrl), params in best.items():
        p = resolve(_study_spec(plan, cond, ctrl, params, plan.heldout,
                                f'{plan.name}-heldout'), _defaults())
        overlap = heldout_overlap(trial_plan(plan, cond, ctrl, params), p)
        if overlap:
            _fail('tune.heldout.monte_carlo', f'held-out draw(s) {overlap} repeat a training '
                                              'plant exactly')
        for r in p.runs:
            out.runs.append({**r, 'index': len(out.runs), 'variant': cond})
        out.path_columns = [c for c in p.path_columns if c != DELAY]
        out.ranges = {**p.ranges, 'controllers': plan.controllers,
                      'conditions': list(plan.conditions)}
    out.spec = {'name': out.name, 'duration': out.duration, 'cases': plan.study.get('cases'),
                'controllers': plan.controllers, 'report': _heldout_report(plan)}
    return out


def _heldout_report(plan):
    m = plan.objective['metric']
    return ([{'kind': 'ecdf', 'metric': x} for x in m]
            + [{'kind': 'win_rate', 'metric': x} for x in m] + [{'kind': 'divergence'}])


def _fingerprint(plan) -> str:
    """Hash what a trial's value depends on (not the budget: --trials may grow it)."""
    # a metric objective hashes as before shared tunes existed (their tunes still resume)
    objective = {k: v for k, v in plan.objective.items() if k != 'target' or v is not None}
    blob = json.dumps({'study': plan.study, 'conditions': plan.conditions,
                       'objective': objective, 'train': plan.train,
                       'space': {c: [vars(p) for p in s] for c, s in plan.space.items()},
                       'sampler': plan.sampler, 'seed': plan.seed, 'parallel': plan.parallel},
                      sort_keys=True, default=str)
    return hashlib.sha256(blob.encode()).hexdigest()[:16]


def load(path, trials=None) -> TunePlan:
    """Read and resolve a tune spec file (see :func:`resolve_tune`)."""
    return resolve_tune(load_spec(path), trials)
