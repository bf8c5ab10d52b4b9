"""
Calibration against Table 3: which of the paper's unstated choices give its magnitudes.

Table 3 (Case I) gives eight RMS errors; ours are 3-500x below them at the
defaults of config/paper.yaml. This module measures the distance of one
configuration (one set-up for all four RFNN controllers) to the eight entries
as |log10(ours / paper)| per entry (worst and mean), sweeps each [choose] item
of MODEL.md one at a time over a range a reader of the paper could defend
(:data:`SPACE`, each range with its reason) and runs a seeded random search
over all of them jointly. Runs go through the compiled loop
(``core.fast.run_metrics``), which is the logged ``simulate()`` to the bit.

``python -m rfnn_control.tools.experiments.calibrate oat`` prints the
one-at-a-time table, ``... search --n 300 --seed 1`` the joint search's best
configurations, ``... refine --start '<json point>'`` a local search from a
point, ``... preset --start '<json point>'`` writes config/paper_closest.yaml
with its measured Table 3, ``... check`` prints that preset's Table 3 and
``... bound`` the link-2 observer ratio with and without gravity
(docs/model.md, "Calibration against Table 3").
"""
from __future__ import annotations

import argparse
import json
import math
from pathlib import Path
import random
import textwrap

from ...analysis.metrics import PAPER_TABLE3
from ...core.control.registry import RFNN, RFNN_WDFO, RFNN_WDO, RFNN_WFO
from ...core.fast import run_metrics
from ...core.params import default_config_dir, load_config, ParameterError

CONTROLLERS = tuple(PAPER_TABLE3)
MISS = 9.0            # log10 distance charged for a diverged run
DURATION = 5.0        # s, config/paper.yaml's reading (docs/model.md, Duration)
CALIBRATED_DURATION = DURATION   # s, the preset's Table 3 (rfnn reproduce's duration)
PRESET = 'paper_closest.yaml'   # in config/
PRESET_HEADER = """\
The closest configuration to Table 3 that the calibration found (docs/model.md,
"Calibration against Table 3"): one set-up for the four RFNN controllers, loaded on
top of config/paper.yaml. Written by
  python -m rfnn_control.tools.experiments.calibrate preset --start '<point>'
Distance to the paper's eight entries at {duration} s, Case I: worst |log10| {worst:.2f}
({worst_x:.1f}x), mean {mean:.2f}. Table 3 here (link 1 / link 2):
"""


def _both(name: str, base: tuple) -> callable:
    return lambda f: {'controller_node': {name: [b * f for b in base]}}


def _joint(name: str, base: tuple, joint: int) -> callable:
    return lambda f: {'controller_node': {name: [b * f if i == joint else None
                                                 for i, b in enumerate(base)]}}


def _observer_start(f: float) -> dict:
    # Table 2's sigma0, sigma0*sigma1, sigma1+sigma2, a, times f (0.8 in paper.yaml)
    return {'controller_node': {
        'sigma0_hat0': [775.0 * f, 523.0 * f], 'sigma3_hat0': [775.0 * 20.8 * f, 523.0 * 12.0 * f],
        'sigma4_hat0': [52.8 * f, 17.0 * f], 'a_hat0': [0.3 * f, 0.5 * f]}}


def _observer_gains(f: float) -> dict:
    return {'controller_node': {'eta_sigma0': 1e7 * f, 'eta_sigma3': 1e9 * f,
                                'eta_sigma4': 1e5 * f, 'eta_a': 1e-2 * f}}


# name: (kind, low, high, to_overrides, reason). kind log: log-uniform factor or
# value; lin: uniform; choice: low is the tuple of choices. None in a per-joint
# list keeps the other joint's config value.
SPACE = {
    'Lambda2': ('log', 1.0, 1000.0,
                lambda v: {'controller_node': {'Lambda2': [v, v]}},
                'not given; the constrained case prints 10, Lambda1 = 500; above 1000 one '
                'sample of delay or less destabilises (MODEL.md section 4)'),
    'M_bar_1': ('log', 0.01, 1.5, _joint('M_bar', (3.9, 0.48), 0),
                'factor on the joint-1 inertia: the paper has no explicit feedback (factor 0, '
                'the RFNN makes it all, diverges here) up to the inertia itself; above 1.5 '
                'the sampled loop diverges at Lambda = 500'),
    'M_bar_2': ('log', 0.01, 1.5, _joint('M_bar', (3.9, 0.48), 1), 'as M_bar_1, joint 2'),
    'y2_scale_1': ('log', 1e-4, 1.0, _joint('y2_scale', (1.0, 1.0), 0),
                   'rad/s: the learning error y2/y2_scale sets the RFNN rates against the '
                   "paper's eta = 0.5; 1e-4 is the steady y2, 1 a learning that barely acts"),
    'y2_scale_2': ('log', 1e-4, 1.0, _joint('y2_scale', (1.0, 1.0), 1), 'as y2_scale_1'),
    'output_scale': ('log', 0.1, 10.0, _both('output_scale', (100.0, 20.0)),
                     'factor on (100, 20) N m per unit output: the torque the network can make; '
                     'the paper gives no output scale'),
    'input_scale': ('log', 0.1, 100.0, _both('input_scale', (1e-3, 1e-2, 1e-3, 1e-2)),
                    "factor on (1 mrad, 10 mrad/s): 'initialised within the maximum value of "
                    "each input' - from the steady error (0.1) to the transient's (100)"),
    'observer_start': ('lin', 0.5, 1.0, _observer_start,
                       'initial sigma_hat, a_hat as a fraction of Table 2: Fig. 7e-h shows them '
                       'converging from below; 1.0 = started at the nominal values'),
    'observer_gain': ('log', 0.01, 100.0, _observer_gains,
                      'factor on the y2-driven adaptation gains (paper.yaml): not given'),
    'J_deadzone': ('log', 1e3, 1e6, lambda v: {'controller_node': {'J_deadzone': v}},
                   'deadzone width adaptation gain (46): not given'),
    'd_max_2': ('choice', (0.0, 200.0), None,
                lambda v: {'controller_node': {'d_max': [200.0, v]}},
                'Table 2 gives a deadzone on joint 1 only: an estimator on joint 1 only (0) '
                'or on both (200)'),
    'friction_model': ('choice', ('elasto_plastic_constant_alpha', 'elasto_plastic', 'lugre'),
                       None, lambda v: {'plant_node': {'friction_model': v}},
                       "the plant's friction model is not stated (MODEL.md section 2)"),
    'command_delay_steps': ('choice', (0, 1), None,
                            lambda v: {'plant_node': {'command_delay_steps': v}},
                            'the paper idealises a zero-delay sampled loop; one sample of '
                            'delay is what a digital controller has'),
    'duration': ('lin', 4.0, 10.0, None,
                 "s: not given; Case III's events at 1 s and 3 s need at least 4 s"),
}


def check_space(space: dict = SPACE) -> None:
    """
    Refuse a search space whose range leaves the parameter schema's bounds.

    Parameters
    ----------
    space : dict, optional
        As :data:`SPACE`.

    Raises
    ------
    ParameterError
        Naming the item, the end of its range and the schema's complaint.

    """
    for name, (kind, low, high, to_overrides, _) in space.items():
        if to_overrides is None:
            continue
        for value in (low if kind == 'choice' else (low, high)):
            try:
                load_config(overrides=overrides_of({name: value}, space))
            except ParameterError as e:
                raise ParameterError(f'calibration item {name} = {value!r} leaves the '
                                     f'schema: {e}') from None


def merge(*overrides: dict, base: dict | None = None) -> dict:
    """
    Merge ``{node: {param: value}}`` overrides; None in a list keeps the base's entry.

    Parameters
    ----------
    *overrides : dict
        Applied in order.
    base : dict, optional
        The validated configuration the None entries fall back to (paper.yaml).

    Returns
    -------
    dict
        One ``{node: {param: value}}``.

    """
    base = load_config() if base is None else base
    out = {}
    for ov in overrides:
        for node, params in ov.items():
            for name, value in params.items():
                if isinstance(value, list) and None in value:
                    old = out.get(node, {}).get(name, base[node][name])
                    value = [o if v is None else v for v, o in zip(value, old)]
                out.setdefault(node, {})[name] = value
    return out


def table3(config_files=None, overrides: dict | None = None,
           duration: float = DURATION, case: str = 'I') -> dict:
    """
    Run the four RFNN controllers under one configuration; return their RMS per link.

    Parameters
    ----------
    config_files : list, optional
        Parameter files (default config/paper.yaml).
    overrides : dict, optional
        ``{node: {param: value}}`` on top, the same for every controller.
    duration : float, optional
        Simulated seconds.
    case : str, optional
        The case of config/cases.yaml.

    Returns
    -------
    dict
        ``{controller: [rms link 1, rms link 2]}`` in rad; inf for a diverged run.

    """
    out = {}
    for name in CONTROLLERS:
        ov = merge(overrides or {}, {'controller_node': {'controller': name},
                                     'plant_node': {'case': case}})
        try:
            m = run_metrics(load_config(config_files, overrides=ov), duration, case)
            out[name] = ([math.inf, math.inf] if m['diverged']
                         else [m['rms_1'], m['rms_2']])
        except ValueError:      # an absurd state reached the controller: diverged
            out[name] = [math.inf, math.inf]
    return out


def distance(table: dict) -> dict:
    """
    Return the distance of a Table 3 to the paper's: |log10(ours / paper)| per entry.

    Parameters
    ----------
    table : dict
        As :func:`table3` returns.

    Returns
    -------
    dict
        ``worst`` and ``mean`` over the eight entries (a diverged entry counts
        :data:`MISS`), and ``entries`` ``{controller: [link 1, link 2]}`` signed
        (positive: ours above the paper).

    """
    entries = {}
    for name, paper in PAPER_TABLE3.items():
        entries[name] = [math.log10(x / p) if math.isfinite(x) and x > 0 else MISS
                         for x, p in zip(table[name], paper)]
    flat = [abs(v) for pair in entries.values() for v in pair]
    return {'worst': max(flat), 'mean': sum(flat) / len(flat), 'entries': entries}


def sample(rng: random.Random, space: dict = SPACE) -> dict:
    """
    Draw one point of ``space``.

    Parameters
    ----------
    rng : random.Random
        The seeded generator.
    space : dict, optional
        As :data:`SPACE`.

    Returns
    -------
    dict
        ``{name: value}``.

    """
    point = {}
    for name, (kind, low, high, _, _) in space.items():
        if kind == 'log':
            point[name] = math.exp(rng.uniform(math.log(low), math.log(high)))
        elif kind == 'lin':
            point[name] = rng.uniform(low, high)
        else:
            point[name] = rng.choice(low)
    return point


def overrides_of(point: dict, space: dict = SPACE) -> dict:
    """
    Return the ``{node: {param: value}}`` overrides of a point of the space.

    Parameters
    ----------
    point : dict
        ``{name: value}``; names absent keep config/paper.yaml.
    space : dict, optional
        As :data:`SPACE`.

    Returns
    -------
    dict
        The overrides (``duration`` is not a parameter and is left out).

    """
    return merge(*(space[n][3](v) for n, v in point.items() if space[n][3] is not None))


def evaluate(point: dict, space: dict = SPACE) -> dict:
    """
    Run one point: its Table 3 and its distance to the paper's.

    Parameters
    ----------
    point : dict
        ``{name: value}`` of ``space``.
    space : dict, optional
        As :data:`SPACE`.

    Returns
    -------
    dict
        ``point``, ``table`` (:func:`table3`) and the :func:`distance` fields.

    """
    table = table3(overrides=overrides_of(point, space),
                   duration=point.get('duration', DURATION))
    return {'point': point, 'table': table, **distance(table)}


def one_at_a_time(n: int = 7) -> list:
    """
    Sweep each item of :data:`SPACE` over its range, the others at paper.yaml's values.

    Parameters
    ----------
    n : int, optional
        Points per continuous range (both ends included).

    Returns
    -------
    list of dict
        One :func:`evaluate` result per point, with ``item`` the swept name.

    """
    rows = []
    for name, (kind, low, high, _, _) in SPACE.items():
        if kind == 'choice':
            values = list(low)
        elif kind == 'log':
            values = [low * (high / low) ** (i / (n - 1)) for i in range(n)]
        else:
            values = [low + (high - low) * i / (n - 1) for i in range(n)]
        rows += [{'item': name, **evaluate({name: v})} for v in values]
    return rows


def search(n: int, seed: int = 1, space: dict = SPACE) -> list:
    """
    Seeded random search over all of ``space``, sorted by worst then mean distance.

    Parameters
    ----------
    n : int
        Points to run (each runs four controllers).
    seed : int, optional
        Seed of Python's Mersenne Twister.
    space : dict, optional
        As :data:`SPACE` (checked against the schema first, :func:`check_space`).

    Returns
    -------
    list of dict
        :func:`evaluate` results, best first.

    """
    check_space(space)
    rng = random.Random(seed)
    rows = [evaluate(sample(rng, space), space) for _ in range(n)]
    return sorted(rows, key=lambda r: (r['worst'], r['mean']))


def perturb(rng: random.Random, point: dict, step: float = 0.25,
            space: dict = SPACE) -> dict:
    """
    Return a neighbour of ``point``: each item moved with probability 1/3.

    Parameters
    ----------
    rng : random.Random
        The seeded generator.
    point : dict
        ``{name: value}`` of ``space``.
    step : float, optional
        Standard deviation of the move, in decades for a log range and as a
        fraction of the range for a linear one; the move is clipped to the range.
    space : dict, optional
        As :data:`SPACE`.

    Returns
    -------
    dict
        The neighbour.

    """
    out = dict(point)
    for name, (kind, low, high, _, _) in space.items():
        if name not in out or rng.random() > 1 / 3:   # absent: held at its default
            continue
        if kind == 'log':
            v = math.log10(out[name]) + rng.gauss(0.0, step)
            out[name] = min(max(10 ** v, low), high)
        elif kind == 'lin':
            out[name] = min(max(out[name] + rng.gauss(0.0, step) * (high - low), low), high)
        else:
            out[name] = rng.choice(low)
    return out


def refine(start: dict, n: int, seed: int = 1, log=None) -> list:
    """
    Improve ``start`` by a (1+1) random local search on (worst, mean) distance.

    Parameters
    ----------
    start : dict
        A point of :data:`SPACE` (e.g. the joint search's best).
    n : int
        Neighbours to run.
    seed : int, optional
        Seed of Python's Mersenne Twister.
    log : callable, optional
        Called with each accepted result.

    Returns
    -------
    list of dict
        The :func:`evaluate` results of every accepted point, the best last.
        Items absent from ``start`` stay at their defaults (``duration``: 5 s).

    """
    check_space()
    rng = random.Random(seed)
    best = evaluate(start)
    accepted = [best]
    for _ in range(n):
        row = evaluate(perturb(rng, best['point']))
        if (row['worst'], row['mean']) < (best['worst'], best['mean']):
            best = row
            accepted.append(row)
            if log is not None:
                log(row)
    return accepted


def preset_text(point: dict, title: str) -> str:
    """
    Return a ros__parameters file of ``point``, each choice commented with its reason.

    Parameters
    ----------
    point : dict
        ``{name: value}`` of :data:`SPACE` (``duration`` goes into the header).
    title : str
        The header's first comment lines (what the preset is, its Table 3).

    Returns
    -------
    str
        YAML to load on top of config/paper.yaml.

    """
    chosen = {n: v for n, v in point.items() if SPACE[n][3] is not None}
    why = {}                        # (node, param): the items that set it, with reasons
    for name, value in chosen.items():
        item = f'{name} = {value:.4g}' if isinstance(value, float) else f'{name} = {value}'
        for node, params in SPACE[name][3](value).items():
            for param in params:
                why.setdefault((node, param), []).append(f'{item}: {SPACE[name][4]}')
    lines, said = [f'# {t}' if t else '#' for t in title.splitlines()], set()
    for node, params in overrides_of(chosen).items():
        lines += ['', f'{node}:', '  ros__parameters:']
        for param, v in params.items():
            # 12 digits: in the soft regimes the 6th digit can move an entry 2x
            v = [float(f'{x:.12g}') for x in v] if isinstance(v, list) else (
                float(f'{v:.12g}') if isinstance(v, float) else v)
            for reason in why[(node, param)]:
                item = reason.split(':')[0]
                text = reason if item not in said else f'{item} (above)'
                said.add(item)
                lines += textwrap.wrap(text, 96, initial_indent='    # ',
                                       subsequent_indent='    #   ')
            lines.append(f'    {param}: {json.dumps(v)}')
    return '\n'.join(lines) + '\n'


def write_preset(point: dict, path) -> dict:
    """
    Write ``point`` as a preset, run its Table 3 from the file and state it in the header.

    Parameters
    ----------
    point : dict
        ``{name: value}`` of :data:`SPACE` without ``duration``.
    path : str or pathlib.Path
        The file to write.

    Returns
    -------
    dict
        The preset's :func:`table3` at :data:`CALIBRATED_DURATION` and its distance.

    """
    path = Path(path)
    path.write_text(preset_text(point, ''))
    table = table3([default_config_dir() / 'paper.yaml', path], duration=CALIBRATED_DURATION)
    row = {'table': table, **distance(table)}
    head = PRESET_HEADER.format(duration=CALIBRATED_DURATION, worst=row['worst'],
                                mean=row['mean'], worst_x=10 ** row['worst'])
    head += '\n'.join(f'{n}: {a:.3g} / {b:.3g} rad (paper {p[0]:.3g} / {p[1]:.3g})'
                      for (n, (a, b)), p in zip(table.items(), PAPER_TABLE3.values()))
    path.write_text(preset_text(point, head))
    return row


def gravity_bound(y2_scales=(1e-3, 1e-2, 3e-2, 1e-1, 1.0), durations=(5.0, 10.0)) -> list:
    """
    Link 2's friction-observer ratio with and without gravity in the plant.

    The friction observer starts at Table 2 and barely adapts (gains 1e-6x),
    joint 2 has no deadzone estimator, the rest is config/paper.yaml; joint
    2's learning speed (``y2_scale``) is swept. With gravity the RFNN must
    learn G2 from zero, which bounds RMS(RFNN)/RMS(RFNN_WFO) near 4-6;
    without it the ratio reaches the paper's 29x (docs/model.md).

    Parameters
    ----------
    y2_scales : sequence of float, optional
        Joint 2's ``y2_scale`` values (rad/s).
    durations : sequence of float, optional
        Run lengths (s).

    Returns
    -------
    list of dict
        ``g``, ``y2_scale_2``, ``duration``, ``table`` and the two link-2 ratios
        ``wfo`` (RFNN/RFNN_WFO) and ``wdfo`` (RFNN_WDO/RFNN_WDFO).

    """
    rows = []
    for g in (9.806, 0.0):
        for y2 in y2_scales:
            for duration in durations:
                ov = merge(overrides_of({'y2_scale_2': y2, 'observer_start': 1.0,
                                         'observer_gain': 1e-6, 'd_max_2': 0.0}),
                           {'plant_node': {'g': g}})
                t = table3(overrides=ov, duration=duration)
                rows.append({'g': g, 'y2_scale_2': y2, 'duration': duration, 'table': t,
                             'wfo': t[RFNN][1] / t[RFNN_WFO][1],
                             'wdfo': t[RFNN_WDO][1] / t[RFNN_WDFO][1]})
    return rows


def _line(row: dict) -> str:
    cells = ' '.join(f'{a:.2e}/{b:.2e}' for a, b in row['table'].values())
    return f"worst {row['worst']:.2f} mean {row['mean']:.2f}  {cells}"


def main(argv=None) -> int:
    """
    Run one of the calibration's experiments and print it (see the module's docstring).

    Parameters
    ----------
    argv : list of str, optional
        Command-line arguments (``oat``, ``search``, ``refine``, ``preset``, ``check``,
        ``bound``).

    Returns
    -------
    int
        0.

    """
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[1])
    parser.add_argument('what', choices=('oat', 'search', 'refine', 'check', 'preset', 'bound'))
    parser.add_argument('--start', help='refine: a JSON point of the space')
    parser.add_argument('--n', type=int, default=300)
    parser.add_argument('--seed', type=int, default=1)
    parser.add_argument('--out', help='preset: the file to write (config/paper_closest.yaml)')
    parser.add_argument('--jsonl', help='also write every row to this file')
    args = parser.parse_args(argv)
    if args.what == 'preset':
        point = {k: v for k, v in json.loads(args.start).items() if k != 'duration'}
        write_preset(point, args.out or default_config_dir() / PRESET)
        return 0
    if args.what == 'bound':
        for row in gravity_bound():
            print(f"g {row['g']:5.3f} y2_scale_2 {row['y2_scale_2']:6.0e} {row['duration']:4.1f} s"
                  f"  link 2 RFNN/RFNN_WFO {row['wfo']:5.1f}  RFNN_WDO/RFNN_WDFO "
                  f"{row['wdfo']:5.1f}", flush=True)
        return 0
    if args.what == 'check':
        rows = [{'point': {}, **distance(t), 'table': t} for t in [table3(
            [default_config_dir() / 'paper.yaml', default_config_dir() / PRESET],
            duration=CALIBRATED_DURATION)]]
    elif args.what == 'refine':
        rows = refine(json.loads(args.start), args.n, args.seed,
                      log=lambda row: print(_line(row), json.dumps(row['point']), flush=True))
    else:
        rows = one_at_a_time() if args.what == 'oat' else search(args.n, args.seed)
    for row in rows if args.what != 'search' else rows[:20]:
        label = row.get('item', '') + ' ' + json.dumps(row['point'], default=str)[:80]
        print(f'{label:100s} {_line(row)}', flush=True)
    if args.jsonl:
        with open(args.jsonl, 'w') as f:
            for row in rows:
                f.write(json.dumps(row, default=str) + '\n')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
