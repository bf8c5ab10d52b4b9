"""
``rfnn bench floor``: what rclpy and Fast DDS themselves can do on this host, now.

A ping-pong, a bare paced 1 kHz publisher and the paced publisher answered by an echo,
with the suite's own means, so that every suite figure can be read as a ratio to its
floor (issue 13; what each measures: docs/performance.md, "The floor, measured in the
same run"). Each side runs in its own process (``python -m rfnn_control.ros.floor_nodes
--role ...``) in a private ROS domain; the parent only starts them and reads the figures
they print as one JSON line.
"""
from __future__ import annotations

import json
import signal
import subprocess
import sys

import numpy as np

# the child roles are ROS nodes: they live in the ros layer
from ...ros.floor_nodes import (distribution_us, main, ROLES, stale_periods,  # noqa: F401
                                START_TIMEOUT)


class FloorError(ValueError):
    """A floor option is out of range; the message names it and the value."""


def check_options(round_trips: int, pace_steps: int, warmup: int, priority: int,
                  period: float = 1e-3):
    """
    Refuse floor options that cannot give a figure.

    Parameters
    ----------
    round_trips : int
        Measured ping-pong round trips, >= 10.
    pace_steps : int
        Measured periods of the paced publisher, >= 10.
    warmup : int
        Round trips / periods run before measuring, >= 0.
    priority : int
        SCHED_FIFO priority 1..99, 0 = the normal scheduler.
    period : float
        The paced publisher's period (s), in (0, 1].

    Raises
    ------
    FloorError
        Naming the bad option and its value.

    """
    for name, value, low in (('round trips', round_trips, 10), ('pace steps', pace_steps, 10),
                             ('warm-up', warmup, 0)):
        if not isinstance(value, (int, np.integer)) or isinstance(value, bool) or value < low:
            raise FloorError(f'floor: {name} must be an integer >= {low}, got {value!r}')
    if not isinstance(priority, (int, np.integer)) or not 0 <= priority <= 99:
        raise FloorError(f'floor: --realtime-priority must be 0..99 (0 = the normal '
                         f'scheduler), got {priority!r}')
    if not 0 < period <= 1:
        raise FloorError(f'floor: period must be in (0, 1] s, got {period!r}')


# -- the parent ---------------------------------------------------------------------

def _child(role: str, env: dict, *args, hosts=None, host: str = 'a') -> subprocess.Popen:
    cmd = [sys.executable, '-m', 'rfnn_control.ros.floor_nodes', '--role', role,
           *map(str, args)]
    if hosts is not None:      # split_hosts.SplitHosts: the child runs in host ``host``
        cmd, env = hosts.net.prefix_command(hosts.ns[host], cmd), hosts.env(host, env)
    return subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)


def _result(proc: subprocess.Popen, role: str, timeout: float) -> dict:
    try:
        out, err = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        out, err = proc.communicate()
        raise RuntimeError(f'floor {role}: no result within {timeout:.0f} s') from None
    lines = [ln for ln in out.splitlines() if ln.startswith('{')]
    if proc.returncode or not lines:
        raise RuntimeError(f'floor {role} failed (exit {proc.returncode}): '
                           + (err.strip().splitlines() or ['no output'])[-1])
    return json.loads(lines[-1])


def measure_floor(round_trips: int = 5000, pace_steps: int = 5000, warmup: int = 200,
                  priority: int = 50, domain_id: int | None = None,
                  period: float = 1e-3, listeners: int = 0, clock: bool = False,
                  hosts=None, paced: bool = True) -> dict:
    """
    Measure the ping-pong and the paced publisher, one after the other.

    Parameters
    ----------
    round_trips : int
        Measured round trips (after ``warmup`` unmeasured ones).
    pace_steps : int
        Measured periods of the paced publisher (after ``warmup``).
    warmup : int
        Round trips / periods before measuring (discovery, first-message costs).
    priority : int
        SCHED_FIFO priority of the processes, 0 = the normal scheduler (as
        ``rfnn sim --realtime-priority``).
    domain_id : int, optional
        ROS domain of the measurement (default: one derived from the pid, as
        ``rfnn sim``).
    period : float
        The paced publisher's period (s).
    listeners : int
        Profiling the suite's overheads: this many recorder-like processes
        also take every message of the ping-pong (0: the bare floor).
    clock : bool
        Profiling: the ping side also publishes /clock per round trip and
        every process reads it as a use_sim_time node (False: the bare floor).
    hosts : split_hosts.SplitHosts, optional
        Measure across its namespace pair: ping, listeners and pacer in host
        A (the plant's), echo in host B (the controller's).
    paced : bool
        Also the paced publisher answered by an echo (``pace_steps`` periods):
        the answers' latency and the periods without a fresh answer, counted
        by the plant's rule for stale commands.

    Returns
    -------
    dict
        ``ping_pong`` (round_trips_per_s, round_trip_us p50/p99/max/mean),
        ``pacer`` (period_jitter_us p50/p99/max, rate_hz) and, with ``paced``,
        ``paced`` (answer_latency_us, stale_periods, stale_fraction), with the
        options.

    Raises
    ------
    FloorError
        An option out of range.
    RuntimeError
        A child process failed or gave no result.

    """
    check_options(round_trips, pace_steps, warmup, priority, period)
    if not isinstance(listeners, int) or listeners < 0:
        raise FloorError(f'floor: listeners must be an integer >= 0, got {listeners!r}')
    from ..sim.suite import default_domain_id, environment
    env = environment(default_domain_id() if domain_id is None else domain_id)
    flag = int(bool(clock))
    echo = _child('echo', env, 0, warmup, priority, period, flag, hosts=hosts, host='b')
    helpers = [echo]
    helpers += [_child('listener', env, 0, 0, 0, period, flag, hosts=hosts)
                for _ in range(listeners)]
    try:
        ping = _child('ping', env, round_trips, warmup, priority, period, flag, hosts=hosts)
        pp = _result(ping, 'ping', START_TIMEOUT + 60 + round_trips * 0.01)
    finally:
        for proc in helpers:
            proc.send_signal(signal.SIGTERM)
    pp['echo_cpu_us_per_round_trip'] = _result(echo, 'echo', 10).get('cpu_us_per_round_trip')
    for proc in helpers[1:]:
        _stop(proc)
    pacer = _child('pacer', env, pace_steps, warmup, priority, period, 0, hosts=hosts)
    pace = _result(pacer, 'pacer', START_TIMEOUT + 30 + (pace_steps + warmup) * period * 3)
    res = {'priority': priority, 'warmup': warmup, 'listeners': listeners,
           'clock': bool(clock), 'ping_pong': pp, 'pacer': pace}
    if paced:
        res['paced'] = _paced(env, pace_steps, warmup, priority, period, hosts)
    return res


def _paced(env, steps, warmup, priority, period, hosts) -> dict:
    """Measure the paced publisher answered by an echo: the free-running loop's own floor."""
    echo = _child('echo', env, 0, 0, priority, period, 0, hosts=hosts, host='b')
    try:
        paced = _child('paced', env, steps, warmup, priority, period, 0, hosts=hosts)
        return _result(paced, 'paced', START_TIMEOUT + 30 + (steps + warmup) * period * 3)
    finally:
        _stop(echo)


def _stop(proc: subprocess.Popen):
    """Stop a helper child: SIGTERM, killed if it has not ended 10 s later."""
    proc.send_signal(signal.SIGTERM)
    try:
        proc.communicate(timeout=10)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.communicate()


def print_floor(res: dict):
    """Print the floor's figures, one line per measurement."""
    pp, pa = res['ping_pong'], res['pacer']
    rt, jit = pp['round_trip_us'], pa['period_jitter_us']
    prio = res['priority'] or 'normal scheduler'
    print(f"floor (SCHED_FIFO {prio}): ping-pong {pp['round_trips']} round trips, "
          f"{pp['round_trips_per_s']:.0f} per s; round trip p50 / p99 / max "
          f"{rt['p50']:.0f} / {rt['p99']:.0f} / {rt['max']:.0f} µs; CPU per round trip "
          f"{pp['cpu_us_per_round_trip']:.0f} µs (state side), "
          f"{pp.get('echo_cpu_us_per_round_trip') or float('nan'):.0f} µs (command side)")
    print(f"floor: paced {1 / pa['period_s']:.0f} Hz publisher, {pa['steps']} periods, "
          f"{pa['rate_hz']:.2f} Hz; period jitter p50 / p99 / max "
          f"{jit['p50']:.0f} / {jit['p99']:.0f} / {jit['max']:.0f} µs")
    pc = res.get('paced')
    if pc:
        lat = pc['answer_latency_us']
        print(f"floor: the paced publisher answered by an echo, {pc['steps']} periods: answer "
              f"latency p50 / p99 / max {lat['p50']:.0f} / {lat['p99']:.0f} / "
              f"{lat['max']:.0f} µs; periods without a fresh answer (the plant's stale rule) "
              f"{pc['stale_periods']} ({100 * pc['stale_fraction']:.2f} %)")


PROFILE = (('bare ping-pong', 0, False), ('+ a recorder-like listener', 1, False),
           ('+ /clock to use_sim_time readers', 0, True), ('+ both', 1, True))


def profile_floor(round_trips: int = 3000, repeat: int = 3, priority: int = 50) -> list:
    """
    Measure what the suite's extra traffic costs the ping-pong, alternating variants.

    Parameters
    ----------
    round_trips : int
        Round trips per measurement.
    repeat : int
        Rounds of the four variants (alternated, so load changes hit all alike).
    priority : int
        SCHED_FIFO priority of ping and echo.

    Returns
    -------
    list of dict
        Per variant: name, round trips per second and round-trip p50 of each
        round, and their medians.

    """
    if not isinstance(repeat, int) or repeat < 1:
        raise FloorError(f'floor: repeat must be an integer >= 1, got {repeat!r}')
    rows = [{'variant': name, 'listeners': n, 'clock': c, 'round_trips_per_s': [],
             'round_trip_p50_us': []} for name, n, c in PROFILE]
    for _ in range(repeat):
        for row in rows:
            pp = measure_floor(round_trips, 10, 100, priority, listeners=row['listeners'],
                               clock=row['clock'], paced=False)['ping_pong']
            row['round_trips_per_s'].append(pp['round_trips_per_s'])
            row['round_trip_p50_us'].append(pp['round_trip_us']['p50'])
    for row in rows:
        row['median_round_trips_per_s'] = float(np.median(row['round_trips_per_s']))
        row['median_round_trip_p50_us'] = float(np.median(row['round_trip_p50_us']))
    return rows


def print_profile(rows: list):
    """Print :func:`profile_floor`'s table."""
    base = rows[0]['median_round_trips_per_s']
    for row in rows:
        rate = row['median_round_trips_per_s']
        print(f"  {row['variant']:<34} {rate:6.0f} round trips/s ({rate / base:.2f} of bare), "
              f"p50 {row['median_round_trip_p50_us']:.0f} µs; rounds: "
              + ', '.join(f'{v:.0f}' for v in row['round_trips_per_s']))


def _number(x):
    """Return x as a float (diagnostics carry strings), None if it is not one."""
    try:
        return None if x is None else float(x)
    except (TypeError, ValueError):
        return None


def _ratio(num, den):
    num, den = _number(num), _number(den)
    return None if num is None or not den else num / den


def suite_ratios(floor: dict, suite: dict) -> dict:
    """
    Return the suite's figures as ratios to the floor measured in the same run.

    Parameters
    ----------
    floor : dict
        :func:`measure_floor`'s result.
    suite : dict
        ``bench.bench_suite_runs``' result (``realtime``, ``lockstep``).

    Returns
    -------
    dict
        Per figure: value, floor, ratio, target (issue 26's); None
        where a figure is missing.

    """
    rt, ls = suite.get('realtime', {}), suite.get('lockstep', {})
    pp, pa = floor['ping_pong'], floor['pacer']
    lat_p99 = (rt.get('plant_latency_us') or {}).get('p99')
    jit_p99 = (rt.get('plant_period_jitter_us') or {}).get('p99')
    steps_per_s = (ls['sim_s_per_wall_s'] / 1e-3 if ls.get('sim_s_per_wall_s') else None)
    # lockstep against the ping-pong measured right before and after it, if it was
    round_trips = (ls.get('floor_bracket') or {}).get('round_trips_per_s',
                                                      pp['round_trips_per_s'])
    pc = floor.get('paced') or {}
    rows = {
        'command_latency_p99': (lat_p99, pp['round_trip_us']['p99'], '<= 1.5'),
        'period_jitter_p99': (jit_p99, pa['period_jitter_us']['p99'], '<= 1.5'),  # issue 26
        'lockstep_steps_per_s': (steps_per_s, round_trips, '>= 0.8'),
        # the target is absolute (<= 0.1 %); the ratio says how much is the host's
        'stale_command_fraction': (rt.get('stale_fraction'), pc.get('stale_fraction'),
                                   '<= 0.001 absolute'),
    }
    return {k: {'value': _number(v), 'floor': f, 'ratio': _ratio(v, f), 'target': t}
            for k, (v, f, t) in rows.items()}


def print_ratios(ratios: dict):
    """Print :func:`suite_ratios`' table."""
    names = {'command_latency_p99': 'free-running command latency p99 / floor round-trip p99',
             'period_jitter_p99': 'plant period jitter p99 / floor publisher jitter p99',
             'lockstep_steps_per_s': 'lockstep steps per s / floor round trips per s',
             'stale_command_fraction': 'stale-command steps / floor paced stale periods'}
    for key, r in ratios.items():
        ratio = 'n/a' if r['ratio'] is None else f"{r['ratio']:.2f}"
        fmt = _percent if key == 'stale_command_fraction' else _count
        print(f"  {names[key]:<58} {ratio} (target {r['target']}; {fmt(r['value'])} against "
              f"{fmt(r['floor'])})")


def _count(x) -> str:
    return 'n/a' if x is None else f'{x:.0f}'


def _percent(x) -> str:
    return 'n/a' if x is None else f'{100 * x:.2f} %'
