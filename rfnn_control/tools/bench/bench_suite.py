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

from ..sim.suite import DEFAULT_RT_PRIORITY, environment, Suite
from ... import interfaces
from ...core import params as P
from ...core.control.registry import RFNN_WDFO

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
                  {'case': 'I', 'controller': RFNN_WDFO,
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
    log = np.asarray(js['wall_ns'], dtype=float)      # publish times: the wall clock
    period = np.diff(log) / 1e3                           # µs between publications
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


def lockstep_equals_in_process(out, duration: float, params_file=None) -> bool:
    """
    Whether the bag's joint states are the in-process simulator's, to the bit.

    ``params_file``: the file :func:`run_monitored` ran on top of paper.yaml
    (lockstep, so with its delay compensation off).
    """
    from ...bag.reader import read_bag
    from ...core.simulation import simulate
    rec = read_bag(out)
    config = None
    if params_file is not None:
        config = P.load_config([P.default_config_dir() / 'paper.yaml', Path(params_file)],
                               overrides={'controller_node': {'controller': RFNN_WDFO,
                                                              'delay_compensation': 'none'},
                                          'plant_node': {'case': 'I'}})
    ref = simulate('I', RFNN_WDFO, duration, config=config)
    n = min(len(ref.t), len(rec.data['q_1']))
    return bool(n == len(ref.t) and all(np.array_equal(rec.data[k][:n], ref[k][:n])
                                        for k in ('q_1', 'q_2', 'qd_1', 'qd_2')))
