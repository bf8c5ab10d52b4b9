"""
``rfnn bench``: benchmarks that print figures (never timed assertions).

``BENCHES`` is the table of ``rfnn bench WHAT`` (a :class:`Bench` each); the
benchmarks live in this package's other modules.

``rfnn bench core``: how many times faster than real time one Case I RFNN_WDFO
run goes in-process, and the CPU time per plant step and per controller step.
Timings are CPU time (time.process_time), best of ``--repeat`` runs, so other
load on the machine inflates them less than wall time would.
"""
from __future__ import annotations

from dataclasses import dataclass
import json
import math
import os
from pathlib import Path
import platform
import sys
import time
from typing import Callable

from ...core.control.registry import RFNN_WDFO
from ...core.params import load_config
from ...core.simulation import simulate
from ...core.system import build


def bench_core(duration=5.0, repeat=3) -> dict:
    """Speed of the in-process core on a Case I RFNN_WDFO run."""
    from .study_bench import _best
    cfg = load_config(overrides={'controller_node': {'controller': RFNN_WDFO}})
    dt = cfg['plant_node']['dt']
    result = {}
    whole = _best(lambda: result.setdefault('r', simulate('I', RFNN_WDFO, duration)), repeat)
    r = result['r']
    n = len(r.t)
    taus = list(zip(r['tau_d_1'], r['tau_d_2']))
    states = list(zip(zip(r['q_1'], r['q_2']), zip(r['qd_1'], r['qd_2'])))
    _, _, ref = build(cfg, 'I')
    refs = [ref.sample(k * dt) for k in range(n)]

    def plant_only():
        plant, _, _ = build(cfg, 'I')
        for k in range(n - 1):
            plant.step(taus[k])

    def controller_only():   # replays the run's states: the same work as in the loop
        _, ctrl, _ = build(cfg, 'I')
        for (q, qd), rs in zip(states, refs):
            ctrl.update(q, qd, rs)

    def reference_only():
        for k in range(n):
            ref.sample(k * dt)

    t_plant = _best(plant_only, repeat) / (n - 1)
    t_ctrl = _best(controller_only, repeat) / n
    t_ref = _best(reference_only, repeat) / n
    return {
        'case': 'I', 'controller': RFNN_WDFO, 'simulated_s': duration,
        'cpu_s': whole, 'times_real_time': duration / whole,
        'us_per_step': 1e6 * whole / n, 'us_per_plant_step': 1e6 * t_plant,
        'us_per_controller_step': 1e6 * t_ctrl, 'us_per_reference_sample': 1e6 * t_ref,
        'plant_substeps': cfg['plant_node']['substeps'],
    }


def bench_batch(duration=5.0, workers=(1, 2)) -> dict:
    """Time the reproduction's 16 runs (4 controllers x 4 cases) on 1 and all cores (wall)."""
    from ..experiments.reproduce import run_matrix
    out = {'runs': 16, 'simulated_s_each': duration}
    for w in workers:
        t0 = time.perf_counter()
        run_matrix(duration=duration, workers=w, progress=False, keep=set())
        wall = time.perf_counter() - t0
        out[f'wall_s_{w}_workers'] = wall
        out[f'times_real_time_{w}_workers'] = 16 * duration / wall
    if len(workers) > 1:
        out['speedup'] = out[f'wall_s_{workers[0]}_workers'] / out[f'wall_s_{workers[-1]}_workers']
    return out


def print_batch(res: dict):
    line = ', '.join(f"{k.split('_')[2]} worker(s) {v:.1f} s" for k, v in res.items()
                     if k.startswith('wall_s_'))
    speedup = (f"; speed-up {res['speedup']:.2f}x on {os.cpu_count()} cores"
               if 'speedup' in res else '')
    print(f"batch: {res['runs']} runs x {res['simulated_s_each']:g} s: {line}" + speedup)


def machine() -> dict:
    return {'cores': os.cpu_count(), 'python': platform.python_version(),
            'machine': platform.machine(), 'load_average': os.getloadavg()}


def print_core(res: dict):
    print(f"core: Case I RFNN_WDFO, {res['simulated_s']:g} s simulated in "
          f"{res['cpu_s']:.2f} s CPU = {res['times_real_time']:.1f}x real time (target >= 20x)")
    print(f"  per 1 ms step: {res['us_per_step']:.1f} us total; "
          f"plant {res['us_per_plant_step']:.1f} us ({res['plant_substeps']} RK4 substeps), "
          f"controller {res['us_per_controller_step']:.1f} us, "
          f"reference {res['us_per_reference_sample']:.1f} us")


def bench_suite_runs(out_dir: Path, realtime_s: float, lockstep_s: float,
                     realtime_priority: int | None = None, params_file=None,
                     hosts=None, bracket_round_trips: int = 0) -> dict:
    """
    Realtime and lockstep runs of the four processes, figures from bags and /proc.

    ``hosts``: a bench_suite.KeptHosts, both runs over its namespace pair.

    ``realtime_priority`` of the plant and controller in both runs (None: rfnn sim's default, 50).
    ``params_file``: both runs with it instead of config/realtime.yaml (bench_suite.run_monitored).
    ``bracket_round_trips``: also a floor ping-pong of this many round trips right
    before and right after the lockstep run (``lockstep['floor_bracket']``; this
    host's floor moves within a minute, and the ratio divides by their mean).
    """
    from . import bench_suite as B
    from ..sim.suite import DEFAULT_RT_PRIORITY, default_domain_id
    res = {}
    prio = DEFAULT_RT_PRIORITY if realtime_priority is None else realtime_priority
    for mode, dur, lockstep in (('realtime', realtime_s, False), ('lockstep', lockstep_s, True)):
        out = out_dir / mode
        bracket = []
        if lockstep and bracket_round_trips:
            bracket.append(_floor_round_trips(bracket_round_trips, prio, hosts))
        print(f'{mode}: running the suite for {dur:g} simulated s ...', flush=True)
        run = B.run_monitored(out, dur, lockstep, default_domain_id(), realtime_priority=prio,
                              params_file=params_file, hosts=hosts)
        if bracket:
            bracket.append(_floor_round_trips(bracket_round_trips, prio, hosts))
        fig = B.bag_figures(out)
        fig['processes'] = B.process_figures(run['samples'])
        fig['exit_codes'] = run['exit_codes']
        fig['failure'] = run['failure']
        fig['realtime_priority'] = prio
        fig['params_file'] = None if params_file is None else str(params_file)
        if lockstep:
            fig['equals_in_process'] = B.lockstep_equals_in_process(out, dur, params_file)
        if bracket:
            fig['floor_bracket'] = {'before': bracket[0], 'after': bracket[1],
                                    'round_trips_per_s': sum(bracket) / len(bracket)}
        res[mode] = fig
    return res


def _floor_round_trips(n: int, prio: int, hosts) -> float:
    """Round trips per second of a floor ping-pong of ``n`` round trips, now."""
    from .bench_floor import measure_floor
    pp = measure_floor(n, 10, 100, prio, hosts=getattr(hosts, 'hosts', hosts),
                       paced=False)['ping_pong']
    return pp['round_trips_per_s']


def _pct(d, key):
    v = d.get(key) or {}
    return f"{v.get('median', float('nan')):.0f} / {v.get('p99', float('nan')):.0f}"


def print_suite(res: dict):
    rt, ls = res['realtime'], res['lockstep']
    lat = rt['plant_latency_us']
    rows = [
        ('realtime /joint_states rate (target 1000 Hz ± 0.1 %)', f"{rt['rate_hz']:.2f} Hz"),
        ('realtime period jitter |Δt − 1 ms|, median / p99 (target p99 < 250 µs)',
         '{} / {} µs (plant, at publication); {} µs at the recorder'.format(
             (rt.get('plant_period_jitter_us') or {}).get('p50'),
             (rt.get('plant_period_jitter_us') or {}).get('p99'), _pct(rt, 'period_jitter_us'))),
        ('SCHED_FIFO priority of plant and controller', str(rt.get('realtime_priority'))),
        ('realtime command latency p50 / p99 (target p99 < 1 ms)',
         f"{lat.get('p50')} / {lat.get('p99')} µs "
         f"(plant-measured; mean {lat.get('mean')}, max {lat.get('max')})"),
        ('realtime steps applying a command > 1 step old (target < 0.1 %)',
         f"{100 * rt['stale_fraction']:.3f} %" if rt.get('stale_fraction') is not None else 'n/a'),
        ('realtime tracking RMS joint 1 / 2 (realtime gains)',
         '{:.2e} / {:.2e} rad'.format(*rt['tracking_rms_rad'])
         + ('' if rt.get('stable') else '  — the loop DIVERGED (|q_d - q| > 0.05 rad)')),
        ('lockstep tracking RMS joint 1 / 2 ('
         + ('same parameters)' if rt.get('params_file') else "paper.yaml's gains)"),
         '{:.2e} / {:.2e} rad'.format(*ls['tracking_rms_rad'])),
        ('realtime / lockstep tracking RMS, joint 1 / 2 (target <= 2 with --realtime-params)',
         '{:.2f} / {:.2f}'.format(*(a / b if b else float('nan') for a, b in
                                    zip(rt['tracking_rms_rad'], ls['tracking_rms_rad'])))),
        ('parameters on top of paper.yaml', rt.get('params_file') or 'config/realtime.yaml '
         '(realtime; lockstep: paper.yaml)'),
        ('lockstep sim s per wall s (target >= 1, aim 2)', f"{ls['sim_s_per_wall_s']:.2f}"),
        ('lockstep equals in-process, to the bit', str(ls.get('equals_in_process'))),
        ('lockstep: floor round trips/s right before / after the run',
         '{:.0f} / {:.0f}'.format(ls['floor_bracket']['before'], ls['floor_bracket']['after'])
         if ls.get('floor_bracket') else 'not measured'),
        ('recorder: messages lost (realtime / lockstep)',
         f"{rt['messages_lost']} / {ls['messages_lost']}"),
        ('recorder: bytes per simulated s', f"{rt['bytes_per_sim_s'] / 1e6:.2f} MB"),
    ]
    for mode in ('realtime', 'lockstep'):
        if res[mode].get('failure'):
            rows.append((f'{mode} run ended early', res[mode]['failure'].replace('\n', ' ')[:160]))
    for node, f in rt['processes'].items():
        rows.append((f'realtime {node}: CPU share, peak RSS, RSS growth',
                     f"{100 * f['cpu_share']:.0f} %, {f['peak_rss_mb']:.0f} MB, "
                     f"{f['rss_growth_mb']:+.1f} MB"))
    width = max(len(r[0]) for r in rows)
    for name, value in rows:
        print(f'  {name:<{width}}  {value}')


SPLIT_ROWS = (
    ('realtime /joint_states rate (Hz)', ('realtime', 'rate_hz'), '.2f'),
    ('realtime command latency p50 (µs)', ('realtime', 'plant_latency_us', 'p50'), '.0f'),
    ('realtime command latency p99 (µs)', ('realtime', 'plant_latency_us', 'p99'), '.0f'),
    ('realtime plant period jitter p99 (µs)', ('realtime', 'plant_period_jitter_us', 'p99'),
     '.0f'),
    ('realtime stale-command steps (fraction)', ('realtime', 'stale_fraction'), '.2e'),
    ('realtime tracking RMS joint 1 (rad)', ('realtime', 'tracking_rms_rad', 0), '.2e'),
    ('realtime messages lost', ('realtime', 'messages_lost'), 'd'),
    ('lockstep sim s per wall s', ('lockstep', 'sim_s_per_wall_s'), '.2f'),
    ('lockstep equals in-process', ('lockstep', 'equals_in_process'), ''),
    ('lockstep messages lost', ('lockstep', 'messages_lost'), 'd'),
    ('floor round trip p50 (µs)', ('floor', 'ping_pong', 'round_trip_us', 'p50'), '.0f'),
    ('floor round trip p99 (µs)', ('floor', 'ping_pong', 'round_trip_us', 'p99'), '.0f'),
    ('floor round trips per s', ('floor', 'ping_pong', 'round_trips_per_s'), '.0f'),
    ('floor publisher jitter p99 (µs)', ('floor', 'pacer', 'period_jitter_us', 'p99'), '.0f'),
    ('latency p99 / floor round-trip p99', ('ratios', 'command_latency_p99', 'ratio'), '.2f'),
    ('jitter p99 / floor publisher jitter p99', ('ratios', 'period_jitter_p99', 'ratio'), '.2f'),
    ('lockstep steps per s / floor round trips per s',
     ('ratios', 'lockstep_steps_per_s', 'ratio'), '.2f'),
)


def _pick(d, path):
    for key in path:
        try:
            d = d[key]
        except (KeyError, IndexError, TypeError):
            return None
    return d


def _fmt(v, spec):
    try:
        return 'n/a' if v is None else format(v, spec)
    except (TypeError, ValueError):
        return str(v)


def print_split(single: dict, split: dict):
    """
    Print the split-host figures beside the single-host ones, each against its floor.

    Parameters
    ----------
    single, split : dict
        ``{'floor', 'realtime', 'lockstep', 'ratios'}`` of one host and of the pair.

    """
    width = max(len(r[0]) for r in SPLIT_ROWS)
    print(f"  {'':<{width}}  {'one host':>12}  {'split hosts':>12}")
    for name, path, spec in SPLIT_ROWS:
        print(f'  {name:<{width}}  {_fmt(_pick(single, path), spec):>12}  '
              f'{_fmt(_pick(split, path), spec):>12}')


def bench_split_hosts(args, bags: Path, prio: int) -> dict:
    """
    Measure the floor and the suite's runs across a namespace pair (rfnn sim --split-hosts).

    Parameters
    ----------
    args : argparse.Namespace
        ``rfnn bench``'s options.
    bags : Path
        Where the split runs' bags go.
    prio : int
        SCHED_FIFO priority of the floor and the loop.

    Returns
    -------
    dict
        ``hosts`` (a description), ``floor``, ``realtime``, ``lockstep`` and
        ``ratios_to_floor`` (to the floor across the pair).

    """
    from . import bench_floor as F
    from ..sim import netns, split_hosts
    from .bench_suite import KeptHosts
    netns.remove_stale('rfnn')        # what a killed run left
    hosts = split_hosts.SplitHosts(static_peers=args.static_peers)
    try:
        hosts.enter()                 # the lifecycle client runs in host B, as rfnn sim's
        print(f'split hosts: {hosts.describe()}', flush=True)
        res = {'hosts': hosts.describe(), 'static_peers': bool(args.static_peers)}
        res['floor'] = F.measure_floor(args.floor_round_trips, args.floor_steps,
                                       priority=prio, hosts=hosts)
        F.print_floor(res['floor'])
        res.update(bench_suite_runs(bags, args.realtime_duration, args.lockstep_duration,
                                    args.realtime_priority, args.realtime_params,
                                    hosts=KeptHosts(hosts),
                                    bracket_round_trips=args.floor_round_trips))
        res['ratios_to_floor'] = F.suite_ratios(res['floor'], res)
    finally:
        hosts.close()
    return res


class BenchError(Exception):
    """A benchmark cannot run as asked; the message says why (``rfnn bench`` exits 2)."""


def _priority(args) -> int:
    from ..sim.suite import DEFAULT_RT_PRIORITY
    return DEFAULT_RT_PRIORITY if args.realtime_priority is None else args.realtime_priority


def _floor(args, figures):
    from . import bench_floor as F
    try:
        figures['floor'] = F.measure_floor(args.floor_round_trips, args.floor_steps,
                                           priority=_priority(args))
    except F.FloorError as exc:
        raise BenchError(str(exc)) from None
    F.print_floor(figures['floor'])
    if args.floor_profile:
        figures['floor_profile'] = F.profile_floor(args.floor_round_trips, args.floor_profile,
                                                   _priority(args))
        print("floor profile: the ping-pong with the suite's extra traffic (medians)")
        F.print_profile(figures['floor_profile'])


def _suite(args, figures):
    from . import bench_floor as F
    bags = args.out or Path(time.strftime('runs/bench-%Y%m%d-%H%M%S'))
    suite = figures['suite'] = bench_suite_runs(
        bags, args.realtime_duration, args.lockstep_duration, args.realtime_priority,
        args.realtime_params, bracket_round_trips=args.floor_round_trips)
    print_suite(suite)
    suite['ratios_to_floor'] = F.suite_ratios(figures['floor'], suite)
    print('ratios to the floor measured in this run:')
    F.print_ratios(suite['ratios_to_floor'])
    if not args.split_hosts:
        return
    try:
        sp = figures['split_hosts'] = bench_split_hosts(args, bags / 'split_hosts',
                                                        _priority(args))
    except (F.FloorError, RuntimeError, OSError) as exc:
        raise BenchError(f'--split-hosts: {exc}') from None
    print('split hosts beside one host (each ratio to its own floor):')
    print_split(dict(suite, floor=figures['floor'], ratios=suite['ratios_to_floor']),
                dict(sp, ratios=sp['ratios_to_floor']))


def _core_s(args) -> float:
    return 5.0 if args.duration is None else args.duration


def _core(args, figures):
    figures['core'] = bench_core(_core_s(args), args.repeat)
    print_core(figures['core'])


def _batch(args, figures):
    figures['batch'] = bench_batch(_core_s(args), (1, os.cpu_count() or 1))
    print_batch(figures['batch'])


def _study(args, figures):
    from .study_bench import bench_study, print_study
    figures['study'] = bench_study(_core_s(args), args.repeat)
    print_study(figures['study'])


def _read(args, figures):
    from .bench_read import bench_read, BenchReadError, print_read
    try:
        figures['read'] = bench_read(60.0 if args.duration is None else args.duration,
                                     args.bag, args.repeat)
    except BenchReadError as exc:
        raise BenchError(f'--bag {exc}') from None
    print_read(figures['read'])


def _soak(args, figures):
    from .soak import soak
    bags = args.out or Path(time.strftime('runs/soak-%Y%m%d-%H%M%S'))
    figures['soak'] = soak(args.soak, bags)


@dataclass(frozen=True)
class Bench:
    """
    One benchmark of ``rfnn bench WHAT``.

    ``run(args, figures)`` measures, prints, and adds its figures to the dict
    (raising :class:`BenchError` for what cannot run); ``what`` says what it
    measures; ``in_all``: ``rfnn bench all`` runs it; ``needs``: benchmarks
    that run first, whose figures it uses.
    """

    run: Callable
    what: str
    in_all: bool = True
    needs: tuple = ()


# rfnn bench WHAT: every benchmark, in the order `all` runs them (--soak replaces the lot)
BENCHES = {
    'floor': Bench(_floor, "rclpy's and Fast DDS's own ping-pong and paced 1 kHz publisher "
                           '(also run first by suite, whose figures it divides)'),
    'suite': Bench(_suite, 'the four processes, realtime and lockstep', needs=('floor',)),
    'core': Bench(_core, "one in-process run's speed and per-step costs"),
    'batch': Bench(_batch, 'the 16 reproduction runs on 1 and on all cores'),
    'study': Bench(_study, 'the metrics-only study path and the Dask engine'),
    'read': Bench(_read, "reading a bag as rfnn analyze does, beside rosbags' bare iteration "
                         'of it', in_all=False),
}


def selected(what: str) -> list:
    """
    Return the benchmarks ``rfnn bench WHAT`` runs, in their order.

    Parameters
    ----------
    what : str
        ``all`` or a key of :data:`BENCHES`.

    Returns
    -------
    list of str
        Keys of :data:`BENCHES`: ``what`` and what it needs, or every one in ``all``.

    """
    names = ({n for n, b in BENCHES.items() if b.in_all} if what == 'all'
             else {what, *BENCHES[what].needs})
    return [n for n in BENCHES if n in names]


def _what_help() -> str:
    every = selected('all')
    return (f"all (default): {', '.join(every[:-1])} and {every[-1]}; "
            + '; '.join(f'{n}: {b.what}' for n, b in BENCHES.items()))


def add_arguments(name, p):
    p.add_argument('what', nargs='?', default='all', choices=['all', *BENCHES],
                   help=_what_help())
    p.add_argument('--floor-round-trips', type=int, default=5000,
                   help='measured ping-pong round trips of the floor (default 5000)')
    p.add_argument('--floor-steps', type=int, default=5000,
                   help="measured periods of the floor's paced 1 kHz publisher (default 5000)")
    p.add_argument('--floor-profile', type=int, default=0, metavar='ROUNDS',
                   help='floor only: also ROUNDS alternations of the ping-pong with a '
                        'recorder-like listener and/or /clock to use_sim_time readers (what '
                        "the suite's extra traffic costs; docs/performance.md)")
    p.add_argument('--realtime-duration', type=float, default=60.0,
                   help='simulated (= wall) seconds of the realtime run (default 60)')
    p.add_argument('--lockstep-duration', type=float, default=6.0,
                   help='simulated seconds of the lockstep run (default 6)')
    p.add_argument('--out', type=Path, default=None,
                   help="where the benchmark's bags go (default: a fresh runs/bench-*)")
    p.add_argument('--soak', type=float, default=None, metavar='MINUTES',
                   help='instead: the realtime suite for MINUTES, watching rate, memory, crashes')
    p.add_argument('--duration', type=float, default=None,
                   help='simulated seconds (core: default 5; read: of the run written as '
                        'the bag, default 60)')
    p.add_argument('--bag', type=Path, default=None,
                   help='read: this rosbag2 directory instead of a written run')
    p.add_argument('--repeat', type=int, default=3, help='best of N (core)')
    p.add_argument('--realtime-priority', type=int, default=None, metavar='N',
                   help="SCHED_FIFO priority of the suite's plant and controller "
                        '(default 50 as rfnn sim; 0 = the normal scheduler)')
    p.add_argument('--realtime-params', type=Path, default=None, metavar='FILE',
                   help='suite: both runs with FILE on top of paper.yaml instead of '
                        'config/realtime.yaml, lockstep with delay_compensation off (e.g. '
                        "config/realtime_paper.yaml: the paper's gains free-running)")
    p.add_argument('--split-hosts', action='store_true',
                   help='suite: also the floor and both runs over two network namespaces '
                        '(as rfnn sim --split-hosts; needs root and ip netns), printed beside '
                        "the single-host figures; in --json under 'split_hosts'")
    p.add_argument('--static-peers', action='store_true',
                   help='with --split-hosts: discover by ROS_STATIC_PEERS instead of SUBNET')
    p.add_argument('--json', type=str, default=None, help='also write the figures to this file')


def _holds_recordings(path: Path) -> bool:
    return path.exists() and (any(path.rglob('metadata.yaml')) or any(path.rglob('*.mcap')))


def _refusal(args) -> str | None:
    """Return why ``rfnn bench`` refuses these options, or None."""
    if args.out is not None and _holds_recordings(Path(args.out)):
        # a recorder appends a segment to an existing bag (a restarted recorder
        # resumes its run), so old messages would enter every figure
        return f'{args.out} already holds recordings; choose another --out'
    if args.realtime_params is not None and not Path(args.realtime_params).is_file():
        return f'--realtime-params {args.realtime_params}: no such file'
    if args.duration is not None and not (0 < args.duration < math.inf):
        return f'--duration {args.duration}: must be a finite number of seconds > 0'
    if args.bag is not None and not Path(args.bag).exists():
        return f'--bag {args.bag}: no such file or directory'
    if args.static_peers and not args.split_hosts:
        return '--static-peers needs --split-hosts'
    if args.split_hosts:
        from ..sim.netns import unavailable
        reason = ('it needs `rfnn bench suite`' if args.what != 'suite' or args.soak is not None
                  else unavailable())
        if reason:
            return f'--split-hosts cannot run here: {reason}'
    return None


def run(name, args) -> int:
    refusal = _refusal(args)
    if refusal:
        print(f'rfnn bench: {refusal}', file=sys.stderr)
        return 2
    figures = {'machine': machine()}
    m = figures['machine']
    print(f"machine: {m['cores']} cores, Python {m['python']}, load average "
          f"{m['load_average'][0]:.2f} (other load slows every figure below)")
    try:
        if args.soak is not None:
            _soak(args, figures)
        else:
            for what in selected(args.what):
                BENCHES[what].run(args, figures)
    except BenchError as exc:
        print(f'rfnn bench: {exc}', file=sys.stderr)
        return 2
    if args.json:
        with open(args.json, 'w', encoding='utf-8') as f:
            json.dump(figures, f, indent=2, default=str)
    return 0
