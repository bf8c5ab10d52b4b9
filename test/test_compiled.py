"""
The schema's ``compiled`` flag tells the truth, parameter by parameter.

For every parameter the schema marks compiled (core/params.py), a value away
from config/paper.yaml's gives the same metrics on the compiled loop
(core/fast.py) as on the logged path (``simulation.run``), for every
controller of a compiled kind: either the loop implements it as the logged
path does, or it does not act on an in-process lockstep run at all. For a
parameter marked ``compiled=False``, ``fast.unsupported`` names it, so
``simulation.run_metrics`` takes the logged path.
"""
import math

import pytest

from rfnn_control.core import fast
from rfnn_control.core.control.registry import REGISTRY
from rfnn_control.core.params import load_config, SCHEMAS
from rfnn_control.core.simulation import run, run_metrics

DURATION = 0.05                # s: 50 steps, long enough for every parameter to act
DEFAULTS = load_config()
COMPILED = [n for n, e in REGISTRY.items() if e.compiled is not None]
# a plant parameter acts on every law alike; IDEAL also reads the plant's truth
RUNS_WITH = {'controller_node': COMPILED, 'plant_node': ('RFNN_WDFO', 'IDEAL'),
             'trajectory_node': ('RFNN_WDFO',)}


def _moved(spec, value):
    """Return values away from ``value`` within the spec's range, first choice first."""
    if spec.kind == 'bool':
        return [not value]
    if spec.kind == 'str':
        return [c for c in spec.choices if c != value]
    if spec.kind in ('int', 'float'):
        out = [value + 1, value - 1] if spec.kind == 'int' else (
            [value * 1.1, value * 0.9] if value else [1e-3, 0.5, 1.0])
        return [v for v in out if _within(spec, v)]
    if spec.kind == 'floats':
        f = (1.1, 0.95)
        out = [[x * f[i % 2] for i, x in enumerate(value)],
               [x * f[(i + 1) % 2] for i, x in enumerate(value)]]
        return [v for v in out if v != list(value) and all(_within(spec, x) for x in v)]
    return [list(reversed(value))]          # strs: names in another order


def _within(spec, x) -> bool:
    return spec.low <= x <= spec.high and not (spec.low_open and x <= spec.low)


def _same(a, b) -> bool:
    return all(a[k] == b[k] or (math.isnan(a[k]) and math.isnan(b[k])) for k in a)


def _config(node, name, value, controller):
    ov = {node: {name: value}}
    if node != 'controller_node' or name != 'controller':
        ov.setdefault('controller_node', {})['controller'] = controller
    try:
        return load_config(overrides=ov)
    except ValueError:                      # a cross-parameter rule: try the next value
        return None


def _changes(node, name):
    """Yield (controller, config) for each compiled controller and a moved value."""
    spec = SCHEMAS[node][name]
    for controller in RUNS_WITH[node]:
        for value in _moved(spec, DEFAULTS[node][name]):
            cfg = _config(node, name, value, controller)
            if cfg is not None and fast.unsupported(cfg, DEFAULTS) is None:
                yield controller, cfg
                break


@pytest.mark.parametrize('node', sorted(SCHEMAS))
def test_a_compiled_parameter_moved_gives_the_logged_numbers(node):
    acting, checked, base = set(), 0, {}
    for name, spec in SCHEMAS[node].items():
        if not spec.compiled or name in ('task', 'controller'):
            continue
        for controller, cfg in _changes(node, name):
            case = cfg['plant_node']['case']
            a = fast.run_metrics(cfg, DURATION, case)
            b = fast.metrics_of(run(cfg, DURATION, case))
            assert _same(a, b), (node, name, cfg[node][name], controller, a, b)
            checked += 1
            if controller not in base:
                base[controller] = fast.run_metrics(load_config(overrides={'controller_node': {
                    'controller': controller}}), DURATION, 'I')
            if not _same(a, base[controller]):
                acting.add(name)
    # the check is not empty: many parameters change the run, and each node is checked
    assert checked >= len(SCHEMAS[node]) // 2, checked
    assert len(acting) >= {'plant_node': 15, 'controller_node': 20, 'trajectory_node': 5}[node], \
        sorted(acting)


def test_every_controller_is_compiled_but_the_constrained_task_s_own():
    assert set(COMPILED) == set(REGISTRY)


@pytest.mark.parametrize('node, name', [(n, k) for n, s in SCHEMAS.items()
                                        for k, v in s.items() if not v.compiled])
def test_a_parameter_the_loop_lacks_sends_the_run_to_the_logged_path(node, name, monkeypatch):
    spec = SCHEMAS[node][name]
    cfg = next(c for c in (_config(node, name, v, 'RFNN_WDFO')
                           for v in _moved(spec, DEFAULTS[node][name])) if c is not None)
    assert f'{node}.{name}' in fast.unsupported(cfg, DEFAULTS)
    monkeypatch.setattr(fast, 'run_metrics', lambda *a, **k: pytest.fail('compiled path'))
    out = run_metrics(cfg, 0.01)
    assert out['steps'] == 11
