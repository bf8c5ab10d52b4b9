"""
Parameters: one YAML file in ROS 2 ``ros__parameters`` form, validated once.

The nodes declare exactly the parameters listed in :data:`SCHEMAS` (with the
file's values as defaults) and the in-process simulator reads the same file
through :func:`load_config`, so both run on the same numbers.
"""
from __future__ import annotations

from dataclasses import dataclass
import math
import os
from pathlib import Path
import sys

import yaml

NODES = ('plant_node', 'controller_node', 'trajectory_node')
CONTROLLERS = ('PD', 'RFNN', 'RFNN_WFO', 'RFNN_WDO', 'RFNN_WDFO')
FRICTION_MODELS = ('lugre', 'elasto_plastic', 'elasto_plastic_constant_alpha', 'none')
REFERENCES = ('circle', 'line')


class ParameterError(ValueError):
    """A parameter has a bad value; the message names it, the value and the range."""


@dataclass(frozen=True)
class Spec:
    """What one parameter may hold: a kind, a length for arrays, a range."""

    kind: str                 # "float", "int", "bool", "str", "floats"
    length: int = 0           # for "floats": required length
    low: float = -math.inf
    high: float = math.inf
    low_open: bool = False    # True: value must be > low
    choices: tuple = ()

    def describe(self) -> str:
        if self.choices:
            return 'one of ' + ', '.join(self.choices)
        lo = '(' if self.low_open else '['
        rng = f'{lo}{self.low:g}, {self.high:g}]'
        if self.kind == 'floats':
            return f'{self.length} numbers, each in {rng}'
        return f'a {self.kind} in {rng}'


def _pos(n=0):
    return Spec('floats', n, 0.0, math.inf, True) if n else Spec('float', 0, 0.0, math.inf, True)


def _nonneg(n=0):
    return Spec('floats', n, 0.0) if n else Spec('float', 0, 0.0)


_COMMON = {'L1': _pos(), 'L2': _pos(), 'dt': Spec('float', 0, 0.0, 0.1, True),
           'line_height': _pos()}

SCHEMAS = {
    'plant_node': {
        **_COMMON,
        'task': Spec('str', choices=('free', 'constrained')),
        'case': Spec('str', choices=('I', 'II', 'III_i', 'III_ii')),
        'm1': _pos(), 'm2': _pos(), 'g': _nonneg(),
        'q0': Spec('floats', 2, -2 * math.pi, 2 * math.pi),
        'qdot0': Spec('floats', 2, -100.0, 100.0),
        'friction_model': Spec('str', choices=FRICTION_MODELS),
        'sigma0': _pos(2), 'sigma1': _nonneg(2), 'sigma2': _nonneg(2),
        'Ts': _pos(2), 'Tc': _pos(2), 'qdot_s': _pos(2),
        'a': Spec('floats', 2, 0.0, 1.0),
        'z_ba_ratio': Spec('floats', 2, 0.0, 1.0),
        'deadzone_plus': _nonneg(2), 'deadzone_minus': _nonneg(2),
        'substeps': Spec('int', 0, 1, 1000),
        # constrained task (Section 5.2, Table 4)
        's0': Spec('float', 0, -10.0, 10.0),
        'contact_sigma0': _pos(), 'contact_sigma1': _nonneg(), 'contact_sigma2': _nonneg(),
        'contact_Fs': _pos(), 'contact_Fc': _pos(), 'contact_vs': _pos(),
        'contact_a': Spec('float', 0, 0.0, 1.0),
        'lockstep': Spec('bool'),
        'real_time_factor': Spec('float', 0, 0.0, 100.0),
        'command_timeout': _pos(),
        'watchdog_timeout': _pos(),
        'hold_timeout': _pos(),
        'max_catch_up': Spec('float', 0, 1.0, 100.0),
        'safe_command': Spec('floats', 2, -1e4, 1e4),
        'effort_limit': Spec('float', 0, 0.0, 1e6, True),
    },
    'controller_node': {
        **_COMMON,
        'task': Spec('str', choices=('free', 'constrained')),
        'controller': Spec('str', choices=CONTROLLERS),
        'seed': Spec('int', 0, 0, 2**31 - 1),
        'Lambda1': _pos(2), 'Lambda2': _pos(2), 'M_bar': _nonneg(2),
        'r': _pos(2),
        'eta': Spec('float', 0, 0.0, 1e3),
        'wf_limit': _nonneg(), 'input_scale': _pos(4), 'output_scale': _nonneg(2), 'y2_scale': _pos(2),
        'Ts_n': _pos(2), 'Tc_n': _pos(2), 'qdot_s_n': _pos(2),
        'sigma0_hat0': _pos(2), 'sigma3_hat0': _pos(2), 'sigma4_hat0': _pos(2),
        'a_hat0': Spec('floats', 2, 0.0, 1.0),
        'eta_sigma0': _nonneg(), 'eta_sigma3': _nonneg(), 'eta_sigma4': _nonneg(),
        'eta_a': _nonneg(), 'estimate_bounds': _pos(2),
        'friction_adaptation': Spec('str', choices=('y2', 'oracle')),
        'oracle_gain': _nonneg(),
        'J_deadzone': _nonneg(), 'd_hat0': _nonneg(2), 'd_max': _nonneg(2),
        'deadzone_selector': Spec('str', choices=('command', 'effort')),
        'learning_max_gap': Spec('int', 0, 1, 10**6),
        'learning_pause': Spec('int', 0, 0, 10**6),
        'precomp_smoothing': _nonneg(),
        # constrained task: gains and estimators of the free coordinate s (m)
        'c_Lambda1': _pos(), 'c_Lambda2': _pos(), 'c_M_bar': _nonneg(), 'c_r': _pos(),
        'c_input_scale': _pos(2), 'c_output_scale': _nonneg(), 'c_y2_scale': _pos(),
        'c_Fs_n': _pos(), 'c_Fc_n': _pos(), 'c_vs_n': _pos(),
        'c_sigma0_hat0': _pos(), 'c_sigma3_hat0': _pos(), 'c_sigma4_hat0': _pos(),
        'c_a_hat0': Spec('float', 0, 0.0, 1.0),
        'c_eta_sigma0': _nonneg(), 'c_eta_sigma3': _nonneg(), 'c_eta_sigma4': _nonneg(),
        'c_eta_a': _nonneg(),
    },
    'trajectory_node': {
        **_COMMON,
        'reference': Spec('str', choices=REFERENCES),
        'circle_center': Spec('floats', 2, -10.0, 10.0),
        'circle_radius': _pos(),
        'circle_omega': _nonneg(),
        'line_start': Spec('floats', 2, -10.0, 10.0),
        'line_end': Spec('floats', 2, -10.0, 10.0),
        'line_period': _pos(),
        'line_phase': Spec('float', 0, -2 * math.pi, 2 * math.pi),
        'horizon': Spec('int', 0, 1, 100000),
    },
}


def check(node: str, name: str, value):
    """Return ``value`` coerced to the spec's kind, or raise ParameterError."""
    spec = SCHEMAS[node][name]

    def bad(why):
        return ParameterError(
            f"{node}: parameter '{name}' = {value!r} is invalid ({why}); "
            f'allowed: {spec.describe()}')

    if spec.kind == 'str':
        if not isinstance(value, str) or (spec.choices and value not in spec.choices):
            raise bad('not an allowed choice')
        return value
    if spec.kind == 'bool':
        if not isinstance(value, bool):
            raise bad('not a boolean')
        return value
    if spec.kind == 'floats':
        if isinstance(value, (str, bytes)) or not hasattr(value, '__len__'):
            raise bad('not a list of numbers')
        if len(value) != spec.length:
            raise bad(f'length {len(value)}, expected {spec.length}')
        return [_check_number(v, spec, bad) for v in value]
    if spec.kind == 'int':
        if isinstance(value, bool) or not isinstance(value, int):
            raise bad('not an integer')
        _check_number(value, spec, bad)
        return int(value)
    return _check_number(value, spec, bad)


def _check_number(v, spec, bad):
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise bad('not a number')
    v = float(v)
    if not math.isfinite(v):
        raise bad('not finite')
    if v < spec.low or v > spec.high or (spec.low_open and v <= spec.low):
        raise bad('out of range')
    return v


def validate(node: str, params: dict) -> dict:
    """Validate every parameter of ``node``; unknown names are an error too."""
    schema = SCHEMAS[node]
    unknown = sorted(set(params) - set(schema))
    if unknown:
        raise ParameterError(f'{node}: unknown parameter(s) {unknown}')
    missing = sorted(set(schema) - set(params))
    if missing:
        raise ParameterError(f'{node}: missing parameter(s) {missing}')
    out = {name: check(node, name, params[name]) for name in schema}
    if node == 'plant_node':
        if out['contact_Fc'] > out['contact_Fs']:
            raise ParameterError(
                f"plant_node: parameter 'contact_Fc' = {out['contact_Fc']} is invalid: "
                f"Coulomb level must not exceed stiction 'contact_Fs' = {out['contact_Fs']}")
        for i in range(2):
            if out['Tc'][i] > out['Ts'][i]:
                raise ParameterError(
                    f"plant_node: parameter 'Tc' = {out['Tc']} is invalid: "
                    f"Coulomb level must not exceed stiction 'Ts' = {out['Ts']}")
    return out


def default_config_dir() -> Path:
    """Where config/*.yaml lives: $RFNN_CONFIG_DIR, the source tree, or share/."""
    env = os.environ.get('RFNN_CONFIG_DIR')
    candidates = [Path(env)] if env else []
    candidates += [Path(__file__).resolve().parents[2] / 'config',
                   Path(sys.prefix) / 'share' / 'rfnn_control' / 'config']
    for c in candidates:
        if (c / 'paper.yaml').is_file():
            return c
    raise FileNotFoundError(f"no config/paper.yaml in {', '.join(map(str, candidates))}")


def load_yaml(path) -> dict:
    with open(path, encoding='utf-8') as f:
        return yaml.safe_load(f) or {}


def load_config(path=None, overrides: dict | None = None) -> dict:
    """
    Return ``{node: {param: value}}`` from ros__parameters files, validated.

    ``path`` is one file or a list applied in order (later files override, as
    repeated ``--params-file`` do); the default is config/paper.yaml. ``/**``
    entries apply to every node, as in ROS 2. ``overrides`` is
    ``{node: {param: value}}`` applied last (as ``--ros-args -p`` would).
    """
    paths = [default_config_dir() / 'paper.yaml'] if path is None else (
        [Path(p) for p in path] if isinstance(path, (list, tuple)) else [Path(path)])
    raw_files = [load_yaml(p) for p in paths]
    config = {}
    for node in NODES:
        params = {}
        for raw in raw_files:
            # shared entries apply where the node has such a parameter
            shared = (raw.get('/**') or {}).get('ros__parameters', {})
            params.update({k: v for k, v in shared.items() if k in SCHEMAS[node]})
            params.update((raw.get(node) or {}).get('ros__parameters', {}))
        params.update((overrides or {}).get(node, {}))
        config[node] = validate(node, params)
    return config


def task_config_files(task: str) -> list:
    """The parameter files of a task: paper.yaml, plus constrained.yaml on top."""
    base = default_config_dir()
    return [base / 'paper.yaml'] + ([base / 'constrained.yaml'] if task == 'constrained' else [])


def load_cases(path=None) -> dict:
    """The simulation cases of Section 5.1, as data (config/cases.yaml)."""
    path = Path(path) if path else default_config_dir() / 'cases.yaml'
    return load_yaml(path)['cases']
