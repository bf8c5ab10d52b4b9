"""
Study run keys, Monte Carlo pairing and groups, and ``--resume`` after an edit.

A run's key hashes everything its row depends on (the resolved configuration, the case
and its definition, the duration, the divergence limit): ``rfnn study`` skips a run whose
key the journal holds, so a key that missed one of them would hand back a stale row
after an edit. Draws are paired: every controller, grid point, variant, seed and case
sees draw d's values, in every drawn column; ``group`` members share their raw draws.
"""
import copy
import json
import logging

from hypothesis import given, settings, strategies as st
import pytest

from rfnn_control.core.params import load_cases, load_config, ParameterError, SCHEMAS, validate
from rfnn_control.tools.cli import main
from rfnn_control.tools.study import study, study_spec
from rfnn_control.tools.study.study_spec import resolve, resolve_config, run_key, SpecError

DEFAULTS = load_config()
CASES = load_cases()
SOME = settings(max_examples=40, deadline=None)


def _key(config=None, case='I', duration=1.0, limit=1.0, cases=None):
    config = resolve_config({}, DEFAULTS) if config is None else config
    return run_key(config, case, duration, limit, CASES if cases is None else cases)


def _changed(spec, value):
    """Return another value the parameter accepts, or None (nothing else is allowed)."""
    if spec.choices:
        return next((c for c in spec.choices if c != value), None)
    if spec.kind == 'bool':
        return not value
    if spec.kind == 'str':
        return value + '_other'
    if spec.kind == 'floats':
        return [_changed_number(spec, value[0])] + list(value[1:])
    if spec.kind == 'strs':
        return list(reversed(value)) if len(set(value)) > 1 else [v + '_other' for v in value]
    return _changed_number(spec, value)


def _changed_number(spec, x):
    step = 1 if spec.kind == 'int' else (abs(x) * 0.25 or 0.5)
    for cand in (x + step, x - step):
        low_ok = cand > spec.low if spec.low_open else cand >= spec.low
        if low_ok and cand <= spec.high:
            return cand
    return None


def test_every_resolved_parameter_is_in_the_key():
    """Change any one parameter of any node (to a value it accepts): the run's key changes."""
    base, missed, tried = _key(), [], 0
    for node, schema in SCHEMAS.items():
        for name, spec in schema.items():
            config = copy.deepcopy(resolve_config({}, DEFAULTS))
            new = _changed(spec, config[node][name])
            try:
                config[node] = validate(node, {**config[node], name: new})
            except ParameterError:
                continue                    # a cross-field rule refuses this one change
            tried += 1
            if _key(config) == base:
                missed.append(f'{node}.{name}')
    assert not missed, f'the key ignores {missed}'
    assert tried > 0.9 * sum(len(s) for s in SCHEMAS.values())


@SOME
@given(a=st.floats(1e-3, 1e3), b=st.floats(1e-3, 1e3))
def test_duration_and_divergence_limit_are_in_the_key(a, b):
    assert (_key(duration=a) == _key(duration=b)) == (a == b)
    assert (_key(limit=a) == _key(limit=b)) == (a == b)


@SOME
@given(case=st.sampled_from(sorted(CASES)), factor=st.floats(0.5, 2.0).filter(lambda f: f != 1.0))
def test_a_cases_definition_is_in_its_runs_key_and_only_in_theirs(case, factor):
    edited = copy.deepcopy(CASES)
    scale = edited[case].setdefault('scale', {})
    scale['sigma2'] = scale.get('sigma2', 1.0) * factor
    for other in CASES:
        same = _key(case=other, cases=edited) == _key(case=other)
        assert same == (other != case), other


def _spec(**over):
    spec = {'name': 'keys', 'duration': 0.05, 'controllers': ['PD', 'RFNN'],
            'grid': {'controller_node.Lambda1': [[300.0, 300.0], [500.0, 500.0]]},
            'seeds': [1, 2]}
    spec.update(over)
    return spec


def _keys(spec):
    return [r['key'] for r in resolve(spec, DEFAULTS).runs]


def test_spec_edits_change_exactly_the_keys_of_the_runs_they_change(monkeypatch):
    base = _keys(_spec())
    assert len(set(base)) == len(base) == 8 and _keys(_spec()) == base
    for edit in ({'duration': 0.06}, {'divergence_limit': 0.5},
                 {'set': {'plant_node.substeps': 8}}, {'cases': ['II']}):
        assert not set(_keys(_spec(**edit))) & set(base), edit
    # one more grid value: the old runs keep their keys, only the new ones are new
    grown = _keys(_spec(grid={'controller_node.Lambda1': [[300.0, 300.0], [500.0, 500.0],
                                                          [700.0, 700.0]]}))
    assert set(base) < set(grown) and len(grown) == 12
    # a controller less: a subset; an edited case definition: every run of that case
    assert set(_keys(_spec(controllers=['RFNN']))) < set(base)
    edited = copy.deepcopy(CASES)
    edited['I']['description'] = 'renamed'
    edited['I']['scale'] = {'sigma0': 1.1}
    monkeypatch.setattr(study_spec, 'load_cases', lambda: edited)
    assert not set(_keys(_spec())) & set(base)


# -- Monte Carlo: pairing and groups ------------------------------------------------------
DRAWABLE = {   # path: distributions it may be drawn with (each within the schema's range)
    'plant_node.sigma0': [{'uniform': [0.7, 1.3], 'relative': True}],
    'plant_node.m2': [{'uniform': [0.0, 1.0], 'add': True}, {'loguniform': [0.5, 2.0]}],
    'plant_node.deadzone_plus': [{'normal': [1.0, 0.2], 'relative': True,
                                  'truncate': [0.5, 1.5]}],
    'plant_node.command_delay_steps': [{'integers': [0, 3]}, {'choice': [0, 2]}],
    'controller_node.eta': [{'loguniform': [0.1, 1.0]}, {'normal': [0.5, 0.1],
                                                         'truncate': [0.2, 0.8]}],
    'controller_node.friction_adaptation': [{'choice': ['y2', 'oracle']}],
    'controller_node.Lambda2': [{'uniform': [-50.0, 50.0], 'add': True}],
}


@st.composite
def monte_carlo_specs(draw):
    # sigma0 always: draws of discrete distributions alone may repeat a run (refused)
    others = sorted(set(DRAWABLE) - {'plant_node.sigma0'})
    paths = ['plant_node.sigma0'] + draw(st.lists(st.sampled_from(others), max_size=3,
                                                  unique=True))
    params = {p: draw(st.sampled_from(DRAWABLE[p])) for p in paths}
    spec = _spec(controllers=draw(st.lists(st.sampled_from(['PD', 'RFNN', 'RFNN_WDFO',
                                                            'PID_FF']),
                                           min_size=1, max_size=3, unique=True)),
                 seeds=draw(st.lists(st.integers(0, 9), min_size=1, max_size=2, unique=True)),
                 cases=draw(st.lists(st.sampled_from(['I', 'II']), min_size=1, max_size=2,
                                     unique=True)),
                 monte_carlo={'n': draw(st.integers(1, 4)), 'seed': draw(st.integers(0, 99)),
                              'parameters': params})
    return spec


@settings(max_examples=30, deadline=None)
@given(spec=monte_carlo_specs())
def test_every_drawn_column_is_paired_across_all_other_axes(spec):
    plan = resolve(spec, DEFAULTS)
    mc = spec['monte_carlo']
    paths = list(mc['parameters'])
    by_draw = {}
    for r in plan.runs:
        values = json.dumps([r['columns'][p] for p in paths])
        by_draw.setdefault(r['draw'], set()).add(values)
        # and the run is configured with its draw: the column reaches the overrides
        for p in paths:
            node, name = p.split('.')
            assert r['overrides'][node][name] == r['columns'][p], p
    assert sorted(by_draw) == list(range(mc['n']))
    assert all(len(v) == 1 for v in by_draw.values()), by_draw
    runs_per_draw = len(plan.runs) // mc['n']
    assert all(sum(r['draw'] == d for r in plan.runs) == runs_per_draw for d in by_draw)
    # the same seed draws the same values; resolving is repeatable
    assert [r['columns'] for r in resolve(spec, DEFAULTS).runs] == \
        [r['columns'] for r in plan.runs]


def test_draws_of_a_continuous_distribution_differ_between_draws_and_seeds():
    def column(seed):
        spec = _spec(monte_carlo={'n': 5, 'seed': seed, 'parameters': {
            'plant_node.sigma0': {'uniform': [0.7, 1.3], 'relative': True}}})
        runs = resolve(spec, DEFAULTS).runs
        return [json.dumps(next(r for r in runs if r['draw'] == d)['columns']['plant_node.sigma0'])
                for d in range(5)]
    a, b = column(1), column(2)
    assert len(set(a)) == 5 and not set(a) & set(b) and column(1) == a


@SOME
@given(n=st.integers(1, 6), seed=st.integers(0, 10**6), lo=st.floats(0.7, 0.95),
       width=st.floats(0.01, 0.3))
def test_group_members_share_their_draws(n, seed, lo, width):
    """Ts and Tc in one group: the same factor per draw and element (Tc < Ts is kept)."""
    dist = {'uniform': [lo, lo + width], 'relative': True, 'group': 'stribeck'}
    spec = _spec(controllers=['PD'], seeds=[1], grid={}, monte_carlo={
        'n': n, 'seed': seed, 'parameters': {'plant_node.Ts': dist, 'plant_node.Tc': dist,
                                             'plant_node.sigma0': dict(dist, group='other')}})
    plan = resolve(spec, DEFAULTS)
    d = DEFAULTS['plant_node']
    factors = []
    for r in sorted(plan.runs, key=lambda r: r['draw']):
        c = r['columns']
        fts = [x / y for x, y in zip(c['plant_node.Ts'], d['Ts'])]
        ftc = [x / y for x, y in zip(c['plant_node.Tc'], d['Tc'])]
        assert fts == pytest.approx(ftc, rel=1e-12)
        assert all(lo - 1e-12 <= f <= lo + width + 1e-12 for f in fts)
        factors.append((fts, [x / y for x, y in zip(c['plant_node.sigma0'], d['sigma0'])]))
    # another group draws its own: the same distribution, other values
    assert all(f != pytest.approx(g, rel=1e-12) for f, g in factors)


def test_group_members_need_the_same_distribution():
    spec = _spec(monte_carlo={'n': 2, 'parameters': {
        'plant_node.Ts': {'uniform': [0.9, 1.1], 'relative': True, 'group': 'g'},
        'plant_node.Tc': {'uniform': [0.8, 1.1], 'relative': True, 'group': 'g'}}})
    with pytest.raises(SpecError, match=r"plant_node.Tc: group 'g' members need the same"):
        resolve(spec, DEFAULTS)


def test_integers_draw_an_integer_parameter():
    spec = _spec(monte_carlo={'n': 30, 'seed': 3, 'parameters': {
        'plant_node.command_delay_steps': {'integers': [1, 3]},
        'plant_node.m2': {'uniform': [0.0, 1.0], 'add': True}}})
    values = {r['columns']['plant_node.command_delay_steps'] for r in resolve(spec, DEFAULTS).runs}
    assert values == {1, 2, 3}
    spec['monte_carlo']['parameters']['plant_node.command_delay_steps'] = {'integers': [0.5, 2]}
    with pytest.raises(SpecError, match=r'command_delay_steps: integers needs two integers'):
        resolve(spec, DEFAULTS)


# -- --resume after an edit ---------------------------------------------------------------
def _in_process(scheduler, workers):
    """Return a one-thread in-process cluster: a LocalCluster without the start-up."""
    from distributed import Client
    return Client(processes=False, n_workers=1, threads_per_worker=1, dashboard_address=':0',
                  silence_logs=logging.ERROR), None


def _write(path, spec):
    path.write_text(json.dumps(spec), encoding='utf-8')    # JSON is YAML
    return path


def _journal_keys(out):
    return [json.loads(line)['key'] for line in (out / 'journal.jsonl').read_text().splitlines()]


def test_resume_after_an_edit_runs_what_changed_and_a_renamed_study_is_refused(
        tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(study, 'connect', _in_process)
    spec, out = tmp_path / 'spec.yaml', tmp_path / 'out'
    args = ['study', str(spec), '--out', str(out), '--no-progress']
    first = _spec(controllers=['PD'], seeds=[1])
    _write(spec, first)
    assert main(args) == 0
    done = _journal_keys(out)
    assert len(done) == 2
    # one more grid value: only its run runs
    grown = _spec(controllers=['PD'], seeds=[1], grid={'controller_node.Lambda1': [
        [300.0, 300.0], [500.0, 500.0], [700.0, 700.0]]})
    _write(spec, grown)
    assert main(args + ['--resume']) == 0
    assert _journal_keys(out)[:2] == done and len(_journal_keys(out)) == 3
    # a longer duration: every run runs again, and the table holds the new rows only
    longer = dict(grown, duration=0.08)
    _write(spec, longer)
    assert main(args + ['--resume']) == 0
    keys = _journal_keys(out)
    assert len(keys) == 6 and not set(keys[3:]) & set(keys[:3])
    meta = json.loads((out / 'study.json').read_text())
    assert meta['rows'] == 3 and meta['this_invocation']['ran'] == 3
    from rfnn_control.core import fast
    plan = resolve(longer, DEFAULTS)
    import pyarrow.parquet as pq
    rows = pq.read_table(out / 'runs.parquet').to_pylist()
    assert [r['key'] for r in rows] == [r['key'] for r in plan.runs]
    want = fast.run_metrics(resolve_config(plan.runs[0]['overrides'], DEFAULTS), 0.08, 'I',
                            1.0, CASES)
    assert rows[0]['rms_1'] == want['rms_1']
    # another study's name into the same directory: refused, nothing runs
    capsys.readouterr()
    _write(spec, dict(longer, name='other'))
    assert main(args + ['--resume']) == 2
    assert "holds study 'keys', not 'other'" in capsys.readouterr().err
    assert len(_journal_keys(out)) == 6


# -- what resolve refuses and what it keeps -----------------------------------------------
@pytest.mark.parametrize('edit,words', [
    ({'name': 'two words'}, "'name' = 'two words'"),
    ({'name': 'a/b'}, "'name' = 'a/b'"),
    ({'report': [{'kind': 'pie'}]}, "report section {'kind': 'pie'}"),
    ({'monte_carlo': {'n': 2, 'parameters': {
        'plant_node.m2': {'uniform': [0.0, 1.0, 2.0], 'add': True}}}},
     'uniform needs two numbers'),
    ({'monte_carlo': {'n': 2, 'parameters': {
        'plant_node.deadzone_plus': {'normal': [1.0, 0.2], 'relative': True,
                                     'truncate': [1.5, 0.5]}}}},
     'truncate applies to normal as [low, high]'),
    ({'monte_carlo': {'n': 2, 'parameters': {
        'plant_node.a': {'uniform': [0.5, 3.0], 'relative': True}}}},
     'can reach plant_node.a = 1.5'),
    ({'set': {'plant_node.substeps': 8},
      'variants': {'fine': {'plant_node.substeps': 16}}},
     'plant_node.substeps is set by both set and variants fine'),
])
def test_resolve_refuses_naming_the_key_and_value(edit, words):
    with pytest.raises(SpecError) as err:
        resolve(_spec(**edit), DEFAULTS)
    assert words in str(err.value)


def test_variants_are_one_axis_and_may_share_paths():
    plan = resolve(_spec(controllers=['PD'], seeds=[1], variants={
        'finer': {'plant_node.substeps': 32}, 'fine': {'plant_node.substeps': 16},
        'paper': {}}), DEFAULTS)
    got = {(r['variant'], r['columns']['plant_node.substeps']) for r in plan.runs}
    default = DEFAULTS['plant_node']['substeps']
    assert got == {('finer', 32), ('fine', 16), ('paper', default)}
    assert plan.has_variants and len(plan.runs) == 3 * 2


def test_monte_carlo_reach_and_edge_distributions_are_kept():
    """The reach of a relative draw is default × [lo, hi]; a point draw and vector choices run."""
    plan = resolve(_spec(controllers=['PD'], seeds=[1], grid={}, monte_carlo={
        'n': 1, 'parameters': {
            'plant_node.a': {'uniform': [0.5, 1.5], 'relative': True},
            'plant_node.m2': {'uniform': [0.25, 0.25], 'add': True},
            'controller_node.Lambda1': {'choice': [[300.0, 300.0], [500.0, 500.0]]}}}),
        DEFAULTS)
    a, m2 = DEFAULTS['plant_node']['a'], DEFAULTS['plant_node']['m2']
    assert plan.ranges['monte_carlo']['plant_node.a']['reach'] == \
        [[0.5 * a[0], 1.5 * a[0]], [0.5 * a[1], 1.5 * a[1]]]
    assert plan.ranges['monte_carlo']['plant_node.m2']['reach'] == [m2 + 0.25, m2 + 0.25]
    (run,) = plan.runs
    assert run['columns']['plant_node.m2'] == DEFAULTS['plant_node']['m2'] + 0.25
    assert run['columns']['controller_node.Lambda1'] in ([300.0, 300.0], [500.0, 500.0])


@pytest.mark.parametrize('duration', ['long', float('inf'), 0.0, -1.0, True])
def test_a_duration_that_is_not_a_positive_number_is_refused(duration):
    with pytest.raises(SpecError, match="'duration' = .* must be a positive number"):
        resolve(_spec(duration=duration), DEFAULTS)


@pytest.mark.parametrize('grid,words', [
    ({'controller_node.controller': ['PD']}, "swept by the spec's 'controllers' key"),
    ({'plant_node.task': ['constrained']}, 'a study runs the free task only'),
    ({'controller_node.Lambda1': {'relative': [1.0, 2.0], 'add': [1.0]}}, 'expected a list'),
    ({'controller_node.Lambda1': {'times': [2.0]}}, 'expected a list'),
])
def test_a_grid_axis_is_a_schema_path_with_a_list_or_one_scaling(grid, words):
    with pytest.raises(SpecError, match=words):
        resolve(_spec(grid=grid), DEFAULTS)
    ok = resolve(_spec(grid={'controller_node.Lambda1': {'relative': [1.0, 2.0]}}), DEFAULTS)
    assert {json.dumps(r['columns']['controller_node.Lambda1']) for r in ok.runs} == \
        {json.dumps([v * f for v in DEFAULTS['controller_node']['Lambda1']]) for f in (1, 2)}


def test_distribution_arguments_must_be_numbers():
    spec = _spec(monte_carlo={'n': 2, 'parameters': {
        'plant_node.m2': {'uniform': ['a', 2.0], 'add': True}}})
    with pytest.raises(SpecError, match='uniform needs two numbers'):
        resolve(spec, DEFAULTS)


def test_the_plan_counts_its_draws():
    plain = resolve(_spec(), DEFAULTS)
    assert plain.ranges['draws'] == 0 and {r['draw'] for r in plain.runs} == {-1}
    spec = _spec(monte_carlo={'n': 3, 'parameters': {
        'plant_node.m2': {'uniform': [0.0, 1.0], 'add': True}}})
    assert resolve(spec, DEFAULTS).ranges['draws'] == 3


def test_a_spec_file_that_is_not_a_yaml_mapping_is_refused(tmp_path):
    from rfnn_control.tools.study.study_spec import load_spec
    bad = tmp_path / 'bad.yaml'
    bad.write_text('name: [unclosed\n', encoding='utf-8')
    with pytest.raises(SpecError, match='not valid YAML'):
        load_spec(bad)
    bad.write_text('- a\n- b\n', encoding='utf-8')
    with pytest.raises(SpecError, match='expected a mapping of keys, got list'):
        load_spec(bad)
    with pytest.raises(SpecError, match='no such file'):
        load_spec(tmp_path / 'missing.yaml')


def test_a_truncated_normal_redraws_until_every_draw_is_inside():
    """A truncation narrower than the spread: many first draws fall outside and are redrawn."""
    spec = _spec(controllers=['PD'], seeds=[1], grid={}, monte_carlo={'n': 40, 'seed': 5,
                 'parameters': {'plant_node.m2': {'normal': [0.0, 1.0], 'add': True,
                                                  'truncate': [-0.1, 0.1]}}})
    m2 = DEFAULTS['plant_node']['m2']
    offsets = [r['columns']['plant_node.m2'] - m2 for r in resolve(spec, DEFAULTS).runs]
    assert len(offsets) == 40 and all(-0.1 <= x <= 0.1 for x in offsets)
    assert min(offsets) < -0.05 and max(offsets) > 0.05       # not all at one end


def test_the_key_does_not_depend_on_the_order_a_config_is_written_in():
    config = resolve_config({}, DEFAULTS)
    reordered = {node: dict(reversed(list(params.items())))
                 for node, params in reversed(list(config.items()))}
    assert list(reordered) != list(config) and _key(reordered) == _key(config)


def test_a_relative_draw_of_a_zero_default_stays_zero():
    """Zero times any factor is zero: even an unbounded normal cannot move a zero default."""
    defaults = copy.deepcopy(DEFAULTS)
    defaults['plant_node']['deadzone_minus'] = [0.0, 0.0]
    spec = _spec(controllers=['PD'], seeds=[1], grid={}, monte_carlo={'n': 1, 'parameters': {
        'plant_node.deadzone_minus': {'normal': [1.0, 0.2], 'relative': True}}})
    plan = resolve(spec, defaults)
    assert plan.ranges['monte_carlo']['plant_node.deadzone_minus']['reach'] == [[0.0, 0.0]] * 2
    assert plan.runs[0]['columns']['plant_node.deadzone_minus'] == [0.0, 0.0]


@pytest.mark.parametrize('edit,words', [
    ({'monte_carlo': {'n': 2, 'parameters': {
        'plant_node.m2': {'normal': [0.5, -0.1], 'add': True, 'truncate': [0.0, 1.0]}}}},
     'negative std'),
    ({'monte_carlo': {'n': 2, 'parameters': {
        'plant_node.m2': {'normal': [0.5, 0.1], 'add': True, 'truncate': [0.5, 0.5]}}}},
     'truncate applies to normal as [low, high]'),
    ({'monte_carlo': {'n': 2, 'parameters': {
        'plant_node.m2': {'normal': [0.5, 0.1], 'add': True, 'truncate': [0.5]}}}},
     'truncate applies to normal as [low, high]'),
    ({'monte_carlo': {'n': 2, 'seed': -1, 'parameters': {
        'plant_node.m2': {'uniform': [0.0, 1.0], 'add': True}}}}, "'seed' = -1"),
    ({'monte_carlo': {'n': 2, 'seed': 'x', 'parameters': {
        'plant_node.m2': {'uniform': [0.0, 1.0], 'add': True}}}}, "'seed' = 'x'"),
    ({'monte_carlo': {'n': 1, 'seed': 3, 'parameters': {
        'controller_node.friction_adaptation': {'choice': ['y2', 'bogus']}}}}, 'bogus'),
    ({'grid': {'Lambda1': [[1.0, 1.0]]}}, "parameter path 'Lambda1': expected node.param"),
    ({'grid': {'a.b.c': [1.0]}}, "parameter path 'a.b.c': expected node.param"),
    ({'name': ''}, "'name' = ''"),
    ({'cases': 'I'}, "'cases' = 'I' must be a non-empty list"),
    ({'monte_carlo': {'n': 2, 'parameters': {
        'controller_node.eta': {'loguniform': [0.0, 1.0]}}}}, 'needs a positive low end'),
])
def test_resolve_refuses_more_naming_the_key_and_value(edit, words):
    with pytest.raises(SpecError) as err:
        resolve(_spec(**edit), DEFAULTS)
    assert words in str(err.value)


def test_a_run_key_is_16_hex_digits_and_draws_default_to_seed_0():
    key = _key()
    assert len(key) == 16 and int(key, 16) >= 0
    mc = {'n': 3, 'parameters': {'plant_node.m2': {'uniform': [0.0, 1.0], 'add': True}}}
    default = [r['columns'] for r in resolve(_spec(monte_carlo=mc), DEFAULTS).runs]
    seeded = [r['columns'] for r in resolve(_spec(monte_carlo=dict(mc, seed=0)),
                                            DEFAULTS).runs]
    assert default == seeded


def test_one_at_a_time_varies_each_path_alone_around_the_defaults():
    d = DEFAULTS['controller_node']
    spec = _spec(controllers=['PD'], seeds=[1], grid={}, one_at_a_time={
        'controller_node.Lambda1': [d['Lambda1'], [300.0, 300.0]],
        'controller_node.Lambda2': [[200.0, 200.0], d['Lambda2']]})
    points = [(r['columns']['controller_node.Lambda1'], r['columns']['controller_node.Lambda2'])
              for r in resolve(spec, DEFAULTS).runs]
    assert points == [(d['Lambda1'], d['Lambda2']), ([300.0, 300.0], d['Lambda2']),
                      (d['Lambda1'], [200.0, 200.0])]


def _mc(n=2, **params):
    return {'monte_carlo': {'n': n, 'parameters': params}}


M2_UNIFORM = {'plant_node.m2': {'uniform': [0.0, 1.0], 'add': True}}


@pytest.mark.parametrize('edit,words', [
    (_mc(n=True, **M2_UNIFORM), "'n' = True must be a positive integer"),
    (_mc(n=2.5, **M2_UNIFORM), "'n' = 2.5 must be a positive integer"),
    (_mc(n=0, **M2_UNIFORM), "'n' = 0 must be a positive integer"),
    (_mc(n='3', **M2_UNIFORM), "'n' = '3' must be a positive integer"),
    (_mc(**{'plant_node.m2': {'uniform': [0.0, 1.0], 'normal': [0.5, 0.1], 'add': True}}),
     'must name exactly one of'),
    (_mc(**{'plant_node.m2': {'uniform': [0.0, 1.0], 'ad': True}}), 'must name exactly one of'),
    (_mc(**{'controller_node.friction_adaptation': {'choice': []}}),
     'choice needs a non-empty list, got []'),
    (_mc(**{'controller_node.friction_adaptation': {'choice': 'y2'}}),
     "choice needs a non-empty list, got 'y2'"),
    (_mc(**{'plant_node.m2': {'uniform': [0.0, 1.0], 'add': True, 'truncate': [0.0, 0.5]}}),
     'truncate applies to normal as [low, high]'),
    ({'seeds': [1, -1]}, 'seeds: -1 is refused'),
    ({'seeds': [1, 'x']}, "seeds: 'x' is refused"),
])
def test_resolve_refuses_bad_draws_and_seeds_naming_them(edit, words):
    with pytest.raises(SpecError) as err:
        resolve(_spec(**edit), DEFAULTS)
    assert words in str(err.value)


@pytest.mark.parametrize('pair', [['PD', 'NOPE'], ['PD'], ['PD', 'RFNN', 'PD'], 'PD',
                                  ['RFNN_WDFO', 'PD']])
def test_a_report_pair_must_be_two_of_the_specs_controllers(pair):
    report = [{'kind': 'win_rate', 'metric': 'rms_1', 'pairs': [['PD', 'RFNN'], pair]}]
    with pytest.raises(SpecError) as err:
        resolve(_spec(report=report), DEFAULTS)
    assert f"pairs entry {pair!r} must be two of the spec's controllers ['PD', 'RFNN']" in \
        str(err.value)
    ok = resolve(_spec(report=[dict(report[0], pairs=[['PD', 'RFNN'], ['RFNN', 'PD']])]),
                 DEFAULTS)
    assert ok.spec['report'][0]['pairs'] == [['PD', 'RFNN'], ['RFNN', 'PD']]


def test_a_choice_option_the_schema_refuses_is_refused_whichever_option_is_drawn():
    """Refused before any run, like an unbounded reach: not only when a draw picks it."""
    for seed in range(10):      # n = 1: with most seeds the one draw is not the bad option
        spec = _spec(monte_carlo={'n': 1, 'seed': seed, 'parameters': {
            'controller_node.friction_adaptation': {'choice': ['y2', 'bogus']}}})
        with pytest.raises(SpecError, match='monte_carlo controller_node.friction_adaptation'):
            resolve(spec, DEFAULTS)


def test_every_choice_option_is_drawn():
    options = [[300.0, 300.0], [400.0, 400.0], [500.0, 500.0]]
    spec = _spec(controllers=['PD'], seeds=[1], grid={}, monte_carlo={'n': 30, 'parameters': {
        'controller_node.Lambda1': {'choice': options}, **M2_UNIFORM}})
    drawn = [r['columns']['controller_node.Lambda1'] for r in resolve(spec, DEFAULTS).runs]
    assert len(drawn) == 30 and {tuple(x) for x in drawn} == {tuple(x) for x in options}


@pytest.mark.parametrize('low,high', [(1.3, 1.4), (0.6, 0.7)])
def test_a_truncation_in_a_tail_of_the_normal_holds_every_draw(low, high):
    """3 to 4 std from the mean: nearly every first draw is outside, on one side."""
    spec = _spec(controllers=['PD'], seeds=[1], grid={}, monte_carlo={'n': 20, 'parameters': {
        'plant_node.sigma0': {'normal': [1.0, 0.1], 'relative': True,
                              'truncate': [low, high]}}})
    s0 = DEFAULTS['plant_node']['sigma0']
    for r in resolve(spec, DEFAULTS).runs:
        for x, d in zip(r['columns']['plant_node.sigma0'], s0):
            assert low * d <= x <= high * d, (x, d)


def test_the_resolved_ranges_name_each_draws_mode_and_a_zero_std_is_a_point_draw():
    """study.json's resolved ranges: relative, add or absolute, as the spec wrote it."""
    plan = resolve(_spec(controllers=['PD'], seeds=[1], grid={}, monte_carlo={
        'n': 3, 'parameters': {
            'plant_node.a': {'uniform': [0.5, 1.5], 'relative': True},
            'plant_node.m2': {'normal': [0.25, 0.0], 'add': True, 'truncate': [0.0, 0.5]},
            'controller_node.eta': {'loguniform': [0.01, 0.1]}}}), DEFAULTS)
    mc = plan.ranges['monte_carlo']
    assert [mc[p]['mode'] for p in ('plant_node.a', 'plant_node.m2', 'controller_node.eta')] \
        == ['relative', 'add', 'absolute']
    m2 = DEFAULTS['plant_node']['m2'] + 0.25
    assert [r['columns']['plant_node.m2'] for r in plan.runs] == [m2] * 3


def test_an_integer_parameter_offset_by_integers_stays_an_integer():
    n = DEFAULTS['plant_node']['substeps']
    plan = resolve(_spec(controllers=['PD'], seeds=[1], grid={
        'plant_node.substeps': {'add': [0, 2]}}), DEFAULTS)
    got = [r['columns']['plant_node.substeps'] for r in plan.runs]
    assert got == [n, n + 2] and all(type(x) is int for x in got)
    doubled = resolve(_spec(controllers=['PD'], seeds=[1], grid={
        'plant_node.substeps': {'relative': [1, 2]}}), DEFAULTS)
    assert [r['columns']['plant_node.substeps'] for r in doubled.runs] == [n, 2 * n]


def test_the_divergence_limit_defaults_to_one_radian():
    """docs/studies.md: divergence_limit: 1.0  # rad (default 1.0)."""
    assert resolve(_spec(), DEFAULTS).divergence_limit == 1.0
    assert resolve(_spec(divergence_limit=0.5), DEFAULTS).divergence_limit == 0.5


# -- params_files: ros__parameters files under the spec -----------------------------------
def _params_yaml(path, nodes):
    import yaml
    path.write_text(yaml.safe_dump({n: {'ros__parameters': p} for n, p in nodes.items()},
                                   sort_keys=False))
    return path


def test_params_files_are_found_as_given_or_in_config_and_later_files_win(
        tmp_path, monkeypatch):
    # the controller comes first in the file: what the spec sweeps is skipped, not the rest
    first = _params_yaml(tmp_path / 'first.yaml', {
        'controller_node': {'controller': 'PD', 'Lambda1': [7.0, 8.0]},
        'plant_node': {'case': 'II', 'command_delay_steps': 2}})
    (tmp_path / 'cwd').mkdir()
    _params_yaml(tmp_path / 'cwd' / 'second.yaml', {'plant_node': {'command_delay_steps': 3},
                                                    'trajectory_node': None})
    monkeypatch.chdir(tmp_path / 'cwd')
    got = study_spec.file_paths([str(first), 'second.yaml', 'realistic.yaml'], 'params_files')
    assert got['controller_node.Lambda1'] == [7.0, 8.0]         # an absolute path
    assert got['plant_node.command_delay_steps'] == 1           # config/realistic.yaml, last
    assert got['plant_node.velocity_estimate'] == 'filtered'    # a bare name in config/
    assert 'controller_node.controller' not in got and 'plant_node.case' not in got
    assert study_spec.file_paths(['second.yaml'], 'p') == {'plant_node.command_delay_steps': 3}
    from pathlib import Path

    from rfnn_control.core.params import default_config_dir
    assert study_spec.params_file('second.yaml') == Path('second.yaml')   # the working dir's
    assert study_spec.params_file('realistic.yaml') == default_config_dir() / 'realistic.yaml'
    assert study_spec.file_paths([], 'params_files') == {}


def test_params_files_refuse_a_missing_file_a_foreign_parameter_and_a_non_list(tmp_path):
    with pytest.raises(SpecError, match=r"params_files: 'nope\.yaml': no such file \(.*config"):
        study_spec.file_paths(['nope.yaml'], 'params_files')
    bad = _params_yaml(tmp_path / 'bad.yaml', {'plant_node': {'no_such_parameter': 1.0}})
    with pytest.raises(SpecError, match=rf'params_files: {bad}: .*no_such_parameter'):
        study_spec.file_paths([str(bad)], 'params_files')
    with pytest.raises(SpecError, match="'params_files' = 'x.yaml' must be a list"):
        study_spec.file_paths('x.yaml', 'params_files')
