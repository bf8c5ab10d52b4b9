"""
``rfnn bench study``: speed of the study path, and what Dask costs on top.

Per core, the logged path (``simulate``) against the compiled metrics-only loop
(core/fast.py) and their largest metric difference; the engine on a LocalCluster of 1
and 2 workers against 2x the bare single-core rate (the figures and their targets:
docs/studies.md, "Speed").
"""
from __future__ import annotations

import math
from pathlib import Path
import tempfile
import time

from ...core import fast
from ...core.control.registry import names, RFNN_WDFO
from ...core.params import CASES, load_config
from ...core.simulation import simulate

CONTROLLERS = names(task='free')        # every controller the compiled loop runs


def _best(fn, repeat):
    best = math.inf
    for _ in range(repeat):
        t0 = time.process_time()
        fn()
        best = min(best, time.process_time() - t0)
    return best


def max_difference(duration: float) -> dict:
    """
    Return the largest |metric difference| between the compiled and the logged path.

    Parameters
    ----------
    duration : float
        Simulated seconds per run (every controller x case).

    Returns
    -------
    dict
        max_abs_difference (0.0 when every metric is equal to the bit), runs
        compared and how many were bit-equal.

    """
    worst, equal, n = 0.0, 0, 0
    for case in CASES:
        for ctrl in CONTROLLERS:
            cfg = load_config(overrides={'controller_node': {'controller': ctrl},
                                         'plant_node': {'case': case}})
            a = fast.run_metrics(cfg, duration, case)
            b = fast.metrics_of(simulate(case, ctrl, duration))
            diffs = [abs(a[k] - b[k]) for k in a if isinstance(a[k], float)
                     and not (math.isnan(a[k]) and math.isnan(b[k]))]
            worst = max([worst] + diffs)
            equal += all(d == 0.0 for d in diffs) and a['diverged'] == b['diverged']
            n += 1
    return {'max_abs_difference': worst, 'runs_compared': n, 'bit_equal': equal,
            'duration_s': duration}


def controller_rates(duration: float, repeat: int) -> dict:
    """
    Return the compiled loop's rate per controller, Case I.

    Parameters
    ----------
    duration : float
        Simulated seconds per run.
    repeat : int
        Best of N (CPU time).

    Returns
    -------
    dict
        controller -> times real time per core.

    """
    out = {}
    for ctrl in CONTROLLERS:
        cfg = load_config(overrides={'controller_node': {'controller': ctrl}})
        fast.run_metrics(cfg, 0.01)         # compiled (or loaded from the cache) first
        out[ctrl] = duration / _best(lambda: fast.run_metrics(cfg, duration), repeat)
    return out


def _spec(runs, duration):
    return {'name': 'bench-study', 'duration': duration, 'cases': ['I'],
            'controllers': [RFNN_WDFO],
            'monte_carlo': {'n': runs, 'seed': 1, 'parameters': {
                'plant_node.sigma0': {'uniform': [0.9, 1.1], 'relative': True}}}}


def engine_rate(workers: int, runs: int, duration: float) -> dict:
    """
    Return the study throughput on a LocalCluster of ``workers`` workers.

    Parameters
    ----------
    workers : int
        Worker processes (one thread each).
    runs, duration : int, float
        Runs of the study and simulated seconds each.

    Returns
    -------
    dict
        wall_s of the runs and sim_s_per_wall_s.

    """
    from ..study.study import connect, execute
    from ..study.study_spec import resolve
    plan = resolve(_spec(runs, duration))
    client, cluster = connect(None, workers)
    try:
        client.run(_warm)          # compile/load the loop on every worker first
        with tempfile.TemporaryDirectory() as d:
            info = execute(plan, Path(d), client, progress=False)
    finally:
        client.close()
        cluster.close()
    return {'workers': workers, 'runs': info['ran'], 'wall_s': info['wall_s'],
            'sim_s_per_wall_s': info['ran'] * duration / info['wall_s']}


def bare_rate(runs: int, duration: float) -> float:
    """
    Return the engine study's rate run serially in this process, without Dask (wall time).

    Parameters
    ----------
    runs, duration : int, float
        As :func:`engine_rate`.

    Returns
    -------
    float
        Simulated seconds per wall second on one core.

    """
    from ..study.study import run_batch
    from ..study.study_spec import resolve
    plan = resolve(_spec(runs, duration))
    t0 = time.perf_counter()
    run_batch(plan.runs, duration, plan.divergence_limit)
    return runs * duration / (time.perf_counter() - t0)


def _warm():
    fast.run_metrics(load_config(), 0.01)


def bench_study(duration: float = 5.0, repeat: int = 3, runs: int = 1000) -> dict:
    """
    Measure the study path: per core, its equality to the logged path, and the engine.

    Parameters
    ----------
    duration : float, optional
        Simulated seconds per run.
    repeat : int, optional
        Best of N (per-core figures).
    runs : int, optional
        Runs of the engine study.

    Returns
    -------
    dict
        The figures ``print_study`` prints.

    """
    cfg = load_config(overrides={'controller_node': {'controller': RFNN_WDFO}})
    fast.run_metrics(cfg, 0.01)
    logged = _best(lambda: simulate('I', RFNN_WDFO, duration), repeat)
    compiled = _best(lambda: fast.run_metrics(cfg, duration), repeat)
    out = {'duration_s': duration, 'logged_times_real_time': duration / logged,
           'metrics_only_times_real_time': duration / compiled,
           'speedup_over_logged': logged / compiled,
           'per_controller_times_real_time': controller_rates(duration, repeat),
           'equality': max_difference(min(duration, 2.0))}
    one, two = engine_rate(1, runs, duration), engine_rate(2, runs, duration)
    bare = bare_rate(runs, duration)
    out['engine'] = {'one_worker': one, 'two_workers': two, 'bare_single_core_rate': bare,
                     'two_workers_vs_2x_bare': two['sim_s_per_wall_s'] / (2 * bare),
                     'one_to_two_workers': two['sim_s_per_wall_s'] / one['sim_s_per_wall_s']}
    return out


def print_study(res: dict):
    """Print ``bench_study``'s figures."""
    e, q, per = res['engine'], res['equality'], res['per_controller_times_real_time']
    print(f"study: Case I RFNN_WDFO, {res['duration_s']:g} s per run: logged path "
          f"{res['logged_times_real_time']:.0f}x real time, metrics-only compiled loop "
          f"{res['metrics_only_times_real_time']:.0f}x per core (target >= 200x), "
          f"{res['speedup_over_logged']:.1f}x faster")
    print('  compiled loop per controller (x real time per core): '
          + ', '.join(f'{c} {v:.0f}' for c, v in per.items()))
    print(f"  equal to the logged path: {q['bit_equal']} of {q['runs_compared']} runs "
          f"(every controller x case, {q['duration_s']:g} s) to the bit; largest metric "
          f"difference {q['max_abs_difference']:.3g}")
    print(f"  engine: {e['one_worker']['runs']} runs; 1 worker "
          f"{e['one_worker']['sim_s_per_wall_s']:.0f}, 2 workers "
          f"{e['two_workers']['sim_s_per_wall_s']:.0f} sim s per wall s; 2 workers / "
          f"(2 x bare {e['bare_single_core_rate']:.0f}) = {e['two_workers_vs_2x_bare']:.2f} "
          f"(target >= 0.9); 1 -> 2 workers {e['one_to_two_workers']:.2f}x (target >= 1.8)")
