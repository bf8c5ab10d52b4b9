"""
Process-level benchmarks of the node suite (issue 5).

The realtime loop, lockstep throughput, the recorder, and each process's CPU
share and memory.

Everything is measured from what a user has after a run: the bag (read with the
analysis reader) and /proc samples of the node processes taken while it ran.
Figures are printed, never asserted.
"""
from __future__ import annotations

from pathlib import Path
import time

import numpy as np

from ..sim.suite import default_domain_id, DEFAULT_RT_PRIORITY, environment, Suite
from ... import interfaces
from ...core import params as P

# the plant publishes each of these exactly once per step: what the bag lacks of
# steps + 1 the recorder lost (the controller's topics can legitimately skip states)
PLANT_TOPICS, CONTROLLER_TOPICS = interfaces.PLANT_TOPICS, interfaces.CONTROLLER_TOPICS


def run_monitored(out, duration: float, lockstep: bool, domain_id: int,
                  sample_every: float = 0.5, timeout: float | None = None,
                  realtime_priority: int | None = None, params_file=None,
                  hosts=None) -> dict:
    """
    Run the four nodes (case I, RFNN_WDFO) and sample every process meanwhile.

    ``hosts``: a :class:`KeptHosts`, the nodes on its two namespaces
    (``rfnn sim --split-hosts``), left in place after the run.

    ``realtime_priority`` None: as ``rfnn sim`` (50). ``params_file``: on top
    of paper.yaml instead of realtime.yaml, in both modes (lockstep with its
    delay compensation off: no transport delay to compensate).
    """
    if realtime_priority is None:
        realtime_priority = DEFAULT_RT_PRIORITY
    files = [] if lockstep else [P.default_config_dir() / 'realtime.yaml']
    ov = {'plant_node': {'case': 'I', 'lockstep': lockstep,
                         'real_time_factor': 0.0 if lockstep else 1.0}}
    if params_file is not None:
        files = [Path(params_file)]
        if lockstep:
            ov['controller_node'] = {'delay_compensation': 'none'}
    suite = Suite(Path(out), ov, duration, environment(domain_id), files,
                  {'case': 'I', 'controller': 'RFNN_WDFO',
                   'mode': 'lockstep' if lockstep else 'free-running',
                   'realtime_priority': str(realtime_priority)},
                  realtime_priority=realtime_priority)
    suite.hosts = hosts
    t0 = time.monotonic()
    try:
        suite.start()       # inside: a failed bring-up still stops the nodes it started
        seen = suite.watch(timeout=timeout or 120.0 + 5.0 * duration, sample_every=sample_every)
    finally:
        codes = suite.stop_all()
    failure = seen.failure
    if failure is None and codes.get('plant_node'):
        failure = (f"plant_node exited with code {codes['plant_node']}: "
                   + suite.log_tail('plant_node', 2))
    return {'samples': seen.samples, 'exit_codes': codes, 'wall_s': time.monotonic() - t0,
            'failure': failure}


class KeptHosts:
    """
    A SplitHosts shared by several runs: a run's end leaves the namespaces.

    Parameters
    ----------
    hosts : split_hosts.SplitHosts
        The pair; its owner closes it once every run is done.

    """

    def __init__(self, hosts):
        self.hosts = hosts

    def __getattr__(self, name):
        return getattr(self.hosts, name)

    def close(self, suite=None):
        """Keep the namespaces: the benchmark removes them after its last run."""


def process_figures(samples: dict) -> dict:
    """
    Return per node: CPU share while stepping, peak RSS, RSS growth.

    The growth is between the first and the last third of the run (a leak
    shows as steady growth).
    """
    out = {}
    for node, rows in samples.items():
        rows = [r for r in rows if r[1] > 0]            # while the plant was stepping
        if len(rows) < 6:
            continue
        t, k, cpu, rss, hwm = (np.array(c, dtype=float) for c in zip(*rows))
        third = len(rows) // 3
        out[node] = {
            'cpu_share': float((cpu[-1] - cpu[0]) / (t[-1] - t[0])),
            'cpu_us_per_step': float((cpu[-1] - cpu[0]) / max(k[-1] - k[0], 1) * 1e6),
            'peak_rss_mb': float(hwm.max() / 1024),
            'rss_first_third_mb': float(np.median(rss[:third]) / 1024),
            'rss_last_third_mb': float(np.median(rss[-third:]) / 1024),
        }
        fig = out[node]
        fig['rss_growth_mb'] = fig['rss_last_third_mb'] - fig['rss_first_third_mb']
    return out


def _dist(x) -> dict:
    x = np.asarray(x, dtype=float)
    return {'median': float(np.median(x)), 'p99': float(np.percentile(x, 99)),
            'max': float(np.max(x))} if x.size else {}


def bag_figures(out) -> dict:
    """Rate, jitter, latency, staleness, loss and size, from the recording alone."""
    from ...analysis.report import compute_metrics, recording_data
    from ...bag.reader import read_bag
    rec = read_bag(out)
    js = rec.timing[interfaces.JOINT_STATES]
    log = np.asarray(js['log_ns'], dtype=float)
    period = np.diff(log) / 1e3                           # µs between receptions
    n_states = len(js['k'])
    wall = (log[-1] - log[0]) / 1e9
    diag = rec.diagnostics[-1][1] if rec.diagnostics else {}
    loop = next(iter(diag.values()), {}) if diag else {}
    steps = int(js['k'].max())
    counts = {t: rec.counts.get(t, 0) for t in PLANT_TOPICS + CONTROLLER_TOPICS}
    size = sum(f.stat().st_size for f in Path(out).glob('*.mcap'))
    tracking = compute_metrics(recording_data(rec), transient=0.5)['tracking']
    return {
        'status': rec.status,
        'steps': steps,
        'rate_hz': (n_states - 1) / wall if wall > 0 else None,
        'sim_s_per_wall_s': steps * rec.dt / wall if wall > 0 else None,
        'period_jitter_us': _dist(np.abs(period - 1e3)),
        'plant_latency_us': {k: loop.get(f'latency_run_{k}_us')
                             for k in ('p50', 'p99', 'mean', 'max')},
        'plant_period_jitter_us': {k: loop.get(f'period_jitter_{k}_us') for k in ('p50', 'p99')},
        'stale_fraction': ((int(loop['stale_steps']) / max(steps, 1))
                           if 'stale_steps' in loop else None),
        'overruns': loop.get('overruns'),
        'messages_expected_per_topic': steps + 1,
        'messages_recorded': counts,
        'messages_lost': sum(max(steps + 1 - counts[t], 0) for t in PLANT_TOPICS),
        'bytes_per_sim_s': size / max(steps * rec.dt, 1e-9),
        'tracking_rms_rad': [tracking[j]['rms'] for j in ('joint1', 'joint2')],
        'tracking_rms_after_0.5s_rad': [tracking[j]['rms_after_transient']
                                        for j in ('joint1', 'joint2')],
        'stable': bool(max(tracking[j]['max_abs'] for j in ('joint1', 'joint2')) < 0.05),
    }


def lockstep_equals_in_process(out, duration: float) -> bool:
    """Whether the bag's joint states are the in-process simulator's, to the bit."""
    from ...bag.reader import read_bag
    from ...core.simulation import simulate
    rec = read_bag(out)
    ref = simulate('I', 'RFNN_WDFO', duration)
    n = min(len(ref.t), len(rec.data['q_1']))
    return bool(n == len(ref.t) and all(np.array_equal(rec.data[k][:n], ref[k][:n])
                                        for k in ('q_1', 'q_2', 'qd_1', 'qd_2')))


def bench_suite_runs(out_dir: Path, realtime_s: float, lockstep_s: float,
                     realtime_priority: int | None = None, params_file=None,
                     hosts=None, bracket_round_trips: int = 0) -> dict:
    """
    Realtime and lockstep runs of the four processes, figures from bags and /proc.

    ``hosts``: a :class:`KeptHosts`, both runs over its namespace pair.

    ``realtime_priority`` of the plant and controller in both runs (None: rfnn sim's default, 50).
    ``params_file``: both runs with it instead of config/realtime.yaml (:func:`run_monitored`).
    ``bracket_round_trips``: also a floor ping-pong of this many round trips right
    before and right after the lockstep run (``lockstep['floor_bracket']``; this
    host's floor moves within a minute, and the ratio divides by their mean).
    """
    res = {}
    prio = DEFAULT_RT_PRIORITY if realtime_priority is None else realtime_priority
    for mode, dur, lockstep in (('realtime', realtime_s, False), ('lockstep', lockstep_s, True)):
        out = out_dir / mode
        bracket = []
        if lockstep and bracket_round_trips:
            bracket.append(_floor_round_trips(bracket_round_trips, prio, hosts))
        print(f'{mode}: running the suite for {dur:g} simulated s ...', flush=True)
        run = run_monitored(out, dur, lockstep, default_domain_id(), realtime_priority=prio,
                            params_file=params_file, hosts=hosts)
        if bracket:
            bracket.append(_floor_round_trips(bracket_round_trips, prio, hosts))
        fig = bag_figures(out)
        fig['processes'] = process_figures(run['samples'])
        fig['exit_codes'] = run['exit_codes']
        fig['failure'] = run['failure']
        fig['realtime_priority'] = prio
        fig['params_file'] = None if params_file is None else str(params_file)
        if lockstep and params_file is None:
            fig['equals_in_process'] = lockstep_equals_in_process(out, dur)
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
