"""
Calibration against Table 3: the distance of a configuration to the paper's, and the link-2 bound.

One configuration (one set-up for all four RFNN controllers) against Table 3's eight
entries as |log10(ours / paper)| per entry (worst and mean), and the gravity diagnostic
that bounds link 2; the search itself is ``rfnn tune paper-calibration``.
``python -m rfnn_control.tools.experiments.calibrate check`` prints the preset's Table 3
and distance, ``... bound`` the link-2 observer ratio with and without gravity
(docs/model.md, "Calibration against Table 3"). The one-at-a-time sweep, the random
search and the refinement this module ran before the tune existed are in its history
(commit d13122f).
"""
from __future__ import annotations

import argparse
import math

from ...analysis.metrics import PAPER_TABLE3, table3_distance, TABLE3_MISS
from ...core.control.registry import RFNN, RFNN_WDFO, RFNN_WDO, RFNN_WFO
from ...core.fast import run_metrics
from ...core.params import default_config_dir, load_config

CONTROLLERS = tuple(PAPER_TABLE3)
MISS = TABLE3_MISS    # log10 distance charged for a diverged run
DURATION = 5.0        # s, config/paper.yaml's reading (docs/model.md, Duration)
CALIBRATED_DURATION = DURATION   # s, the preset's Table 3 (rfnn reproduce's duration)
PRESET = 'paper_closest.yaml'   # in config/

# Table 2's sigma0, sigma0*sigma1, sigma1+sigma2, a: the observer started at the plant's values
TABLE2_OBSERVER = {'sigma0_hat0': [775.0, 523.0], 'sigma3_hat0': [775.0 * 20.8, 523.0 * 12.0],
                   'sigma4_hat0': [52.8, 17.0], 'a_hat0': [0.3, 0.5]}
PAPER_GAINS = {'eta_sigma0': 1e7, 'eta_sigma3': 1e9, 'eta_sigma4': 1e5, 'eta_a': 1e-2}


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
    Return the distance of a Table 3 to the paper's (analysis.metrics.table3_distance).

    Parameters
    ----------
    table : dict
        As :func:`table3` returns.

    Returns
    -------
    dict
        ``worst``, ``mean`` (a diverged entry counts :data:`MISS`) and signed ``entries``.

    """
    return table3_distance(table, MISS)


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
                ov = merge({'controller_node': {
                    'y2_scale': [None, y2], 'd_max': [200.0, 0.0], **TABLE2_OBSERVER,
                    **{k: v * 1e-6 for k, v in PAPER_GAINS.items()}}},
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
    Print the preset's Table 3 (``check``) or the link-2 gravity bound (``bound``).

    Parameters
    ----------
    argv : list of str, optional
        Command-line arguments (``check`` or ``bound``).

    Returns
    -------
    int
        0.

    """
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[1])
    parser.add_argument('what', choices=('check', 'bound'))
    args = parser.parse_args(argv)
    if args.what == 'bound':
        for row in gravity_bound():
            print(f"g {row['g']:5.3f} y2_scale_2 {row['y2_scale_2']:6.0e} {row['duration']:4.1f} s"
                  f"  link 2 RFNN/RFNN_WFO {row['wfo']:5.1f}  RFNN_WDO/RFNN_WDFO "
                  f"{row['wdfo']:5.1f}", flush=True)
        return 0
    t = table3([default_config_dir() / 'paper.yaml', default_config_dir() / PRESET],
               duration=CALIBRATED_DURATION)
    print(_line({**distance(t), 'table': t}), flush=True)
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
