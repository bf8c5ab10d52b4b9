"""
Soak: the realtime suite (free-running, real-time factor 1.0) for minutes.

A figure, not a test: nothing is asserted here (``rfnn bench --soak`` prints it; what it
samples and prints: docs/reliability.md, section 6).
"""
from __future__ import annotations

import math
from pathlib import Path
import time

from ..sim import suite as S
from ... import interfaces
from ...core import params as P
from ...core.control.registry import RFNN_WDFO


def _thirds(values):
    n = len(values)
    if n < 3:
        return (values[0], values[-1]) if values else (math.nan, math.nan)
    a = values[: n // 3]
    b = values[n - n // 3:]
    return sum(a) / len(a), sum(b) / len(b)


def _node_figures(ss) -> dict:
    """RSS of the first against the last third and CPU, of one node's [(t, RSS kB, CPU s)]."""
    rss = [s[1] for s in ss]
    first, last = _thirds(rss)
    dt = ss[-1][0] - ss[0][0] if len(ss) > 1 else math.nan
    return {
        'samples': len(ss),
        'rss_kb_first_third': round(first),
        'rss_kb_last_third': round(last),
        'rss_growth_kb': round(last - first),
        'rss_growth_pct': (round(100.0 * (last - first) / first, 2) if first else math.nan),
        'rss_kb_max': max(rss),
        'cpu_pct': (round(100.0 * (ss[-1][2] - ss[0][2]) / dt, 1) if dt and dt > 0
                    else math.nan),
    }


def soak(minutes: float, out_dir, sample_period: float = 3.0, domain_id: int | None = None,
         case: str = 'I', controller: str = RFNN_WDFO, verbose: bool = True) -> dict:
    """
    Run the free-running suite at real-time factor 1.0 and sample its processes.

    Parameters
    ----------
    minutes : float
        Wall (= simulated) time to run.
    out_dir : path-like
        Where the recording goes.
    sample_period : float, optional
        Seconds between samples of every node's RSS and CPU.
    domain_id : int, optional
        ROS_DOMAIN_ID (default: a free one).
    case, controller : str, optional
        The case and the controller to run.
    verbose : bool, optional
        Print the figures as well.

    Returns
    -------
    dict
        The figures: crashes, /joint_states rate per minute, RSS and CPU per
        node, tracking error.

    """
    import numpy as np

    from ...bag.reader import read_bag
    from ...core.control.base import rms

    out = Path(out_dir)
    duration = float(minutes) * 60.0
    files = [P.default_config_dir() / 'realtime.yaml']
    ov = {'plant_node': {'case': case, 'lockstep': False, 'real_time_factor': 1.0},
          'controller_node': {'controller': controller}}
    domain = domain_id if domain_id is not None else S.default_domain_id()
    suite = S.Suite(out, ov, duration, S.environment(domain), files,
                    {'case': case, 'controller': controller, 'mode': 'free-running',
                     'real_time_factor': '1', 'duration': f'{duration:g}', 'soak': 'true',
                     'realtime_priority': str(S.DEFAULT_RT_PRIORITY)},
                    realtime_priority=S.DEFAULT_RT_PRIORITY)
    t0 = time.monotonic()
    try:
        suite.start()
        seen = suite.watch(timeout=duration + 180.0, sample_every=sample_period)
    finally:
        codes = suite.stop_all()
    wall = time.monotonic() - t0
    crashes = []
    if seen.failure is not None:
        crashes.append({'node': seen.node, 'returncode': seen.returncode,
                        'at_s': round(seen.at_s, 1),
                        'log': (suite.log_tail(seen.node, 10) if seen.returncode is not None
                                else seen.failure)})
    for node, rc in codes.items():
        if rc not in (0, None) and not any(c['node'] == node for c in crashes):
            crashes.append({'node': node, 'returncode': rc, 'at_s': 'exit', 'log': ''})
    # from the first step on: start-up (imports, compiling) is not growth
    per_node = {node: _node_figures([(t, rss, cpu) for t, k, cpu, rss, _ in rows if k > 0])
                for node, rows in seen.samples.items() if any(r[1] > 0 for r in rows)}

    result = {'minutes': minutes, 'wall_s': round(wall, 1), 'out': str(out), 'crashes': crashes,
              'nodes': per_node}
    try:
        rec = read_bag(out)
    except Exception as exc:   # noqa: BLE001 - report what could not be read
        result['bag_error'] = str(exc)
        rec = None
    if rec is not None:
        result['bag_status'] = rec.status
        tm = rec.timing.get(interfaces.JOINT_STATES)
        if tm is not None and len(tm['wall_ns']):       # publish times: the wall clock
            lt = np.sort(tm['wall_ns']) - tm['wall_ns'].min()
            n_min = max(1, int(math.ceil(lt[-1] / 60e9)))
            counts = np.bincount((lt // 60_000_000_000).astype(int), minlength=n_min)
            spans = [min(60.0, lt[-1] * 1e-9 - 60.0 * i) for i in range(len(counts))]
            result['joint_states_hz_per_minute'] = [
                round(float(c) / float(s), 1) if s > 1 else None for c, s in zip(counts, spans)]
            result['joint_states'] = int(len(lt))
            result['joint_states_expected'] = int(round(duration / 1e-3)) + 1
        d = rec.data
        track = {}
        for j in (1, 2):
            if f'q_{j}' in d and f'qref_{j}' in d:
                e = d[f'qref_{j}'] - d[f'q_{j}']
                e = e[np.isfinite(e)]
                if len(e):
                    track[f'joint{j}'] = {'rms': rms(e),
                                          'max_abs': float(np.max(np.abs(e)))}
        result['tracking'] = track
        if rec.diagnostics:
            st = next(iter(rec.diagnostics[-1][1].values()), {})
            result['plant_diagnostics'] = {k: st[k] for k in (
                'sim_s_per_wall_s', 'overruns', 'latency_run_mean_us', 'latency_run_max_us',
                'bad_commands', 'watchdog') if k in st}
        result['gaps'] = [g[4] for g in rec.gaps]
    if verbose:
        print(format_soak(result), flush=True)
    return result


def _last_error(log: str) -> str:
    lines = [ln.strip() for ln in log.splitlines() if 'ERROR' in ln or 'error' in ln]
    return (lines[-1] if lines else (log.strip().splitlines() or [''])[-1])[:300]


def format_soak(r: dict) -> str:
    lines = [f"soak: {r['minutes']:g} min free-running at factor 1.0, {r['wall_s']} s wall, "
             f"bag {r.get('bag_status', '?')} ({r['out']})",
             f"  crashes: {len(r['crashes'])}" + ''.join(
                 f"\n    {c['node']} exit {c['returncode']} at {c['at_s']} s: "
                 + _last_error(c.get('log', '')) for c in r['crashes'])]
    if 'joint_states_hz_per_minute' in r:
        lines.append(f"  /joint_states: {r['joint_states']} of {r['joint_states_expected']}; "
                     f"Hz per minute (publish time): {r['joint_states_hz_per_minute']}")
    for node, v in sorted(r['nodes'].items()):
        lines.append(f"  {node:16s} RSS {v['rss_kb_first_third']} -> {v['rss_kb_last_third']} kB "
                     f"(first vs last third, {v['rss_growth_kb']:+d} kB, "
                     f"{v['rss_growth_pct']:+.2f} %), "
                     f"max {v['rss_kb_max']} kB, CPU {v['cpu_pct']} %, {v['samples']} samples")
    for j, t in (r.get('tracking') or {}).items():
        lines.append(f"  tracking {j}: RMS {t['rms']:.3e} rad, max |e| {t['max_abs']:.3e} rad")
    if r.get('plant_diagnostics'):
        lines.append(f"  plant: {r['plant_diagnostics']}")
    gaps = r.get('gaps') or []
    if gaps:
        lines.append(f'  gaps: {len(gaps)} (bagio notes), the first ones:')
        lines += [f'    {g}' for g in gaps[:5]]
    return '\n'.join(lines)


if __name__ == '__main__':    # python -m rfnn_control.tools.bench.soak MINUTES OUT_DIR
    import json
    import sys

    res = soak(float(sys.argv[1]), sys.argv[2])
    print(json.dumps(res, default=str, indent=1))
