"""
``rfnn bench floor``: what rclpy and Fast DDS themselves can do on this host, now.

Two measurements with the suite's own means, so that every suite figure can be
read as a ratio to its floor (issue 13):

- a ping-pong between two processes: a state-sized ``JointState`` on
  ``/joint_states`` out, a command-sized ``Float64MultiArray`` on the command
  topic back, one outstanding, both as patched CDR bytes (``CdrTemplate``),
  the contract's per-step QoS, the nodes' executor (``NodeLoop`` on a
  ``RealtimeExecutor``) and SCHED_FIFO priority: round trips per second and
  the round trip's p50 / p99 / max;
- a bare paced 1 kHz publisher with the plant's pacing method (absolute
  deadlines on ``time.monotonic`` through the executor's wait with timeout,
  1 µs timer slack, ``gc.freeze``): period jitter |Δt − T| at publication,
  p50 / p99 / max.

Each side runs in its own process (``python -m rfnn_control.tools.bench_floor
--role ...``) in a private ROS domain; the parent only starts them and reads
the figures they print as one JSON line.
"""
from __future__ import annotations

import json
import signal
import subprocess
import sys
import time

import numpy as np

from .. import interfaces

ROLES = ('ping', 'echo', 'pacer', 'listener')
START_TIMEOUT = 30.0    # s for discovery and the first answered round trip
RESEND_AFTER = 0.5      # s: a ping unanswered this long (before discovery) is sent again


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


def distribution_us(seconds) -> dict:
    """
    Return p50 / p99 / max / mean of durations, in µs.

    Parameters
    ----------
    seconds : sequence of float
        Durations in s.

    Returns
    -------
    dict
        ``p50``, ``p99``, ``max``, ``mean`` (µs) and ``n``; empty without data.

    """
    x = np.asarray(seconds, dtype=float) * 1e6
    if not x.size:
        return {}
    return {'p50': float(np.percentile(x, 50)), 'p99': float(np.percentile(x, 99)),
            'max': float(x.max()), 'mean': float(x.mean()), 'n': int(x.size)}


# -- the child processes ------------------------------------------------------------

def _templates():
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray

    from ..ros.serialization import CdrTemplate, darray
    js = JointState(name=list(interfaces.JOINT_NAMES))
    js.position, js.velocity, js.effort = darray(2), darray(2), darray(2)
    cmd = Float64MultiArray()
    cmd.data = darray(2)
    return (CdrTemplate(js, ('position', 'velocity', 'effort')),
            CdrTemplate(cmd, ('data',), None))


def _start(role: str, priority: int):
    """Scheduler, timer slack and rclpy, as ``run_node`` starts a node."""
    from ..ros.runtime import precise_timers, set_realtime_priority
    if priority:
        set_realtime_priority(priority, f'floor {role}')
    precise_timers()
    import rclpy
    rclpy.init(args=[])
    return rclpy


def _node(rclpy, role, sim_time=False, batch=0.0):
    """Create a node with its NodeLoop; ``sim_time``: a /clock reader like the suite's."""
    from rclpy.parameter import Parameter

    from ..ros.executor import NodeLoop
    node = rclpy.create_node(f'floor_{role}', parameter_overrides=[
        Parameter('use_sim_time', Parameter.Type.BOOL, bool(sim_time))])
    node.loop = NodeLoop(node, batch=batch)
    return node


def _clock_publisher(node, clock):
    """Publish /clock before each state as the plant does (None: no clock)."""
    if not clock:
        return None
    from rosgraph_msgs.msg import Clock

    from ..ros.qos import CLOCK_QOS
    from ..ros.serialization import CdrTemplate
    pub = node.create_publisher(Clock, interfaces.CLOCK, CLOCK_QOS)
    template = CdrTemplate(Clock(), (), 'clock')
    return lambda k: pub.publish(template.set(k // 1000, (k % 1000) * 1000000))


def _role_ping(n: int, warmup: int, priority: int, clock: bool = False) -> dict:
    """Send a state, wait for the command back, n + warmup times; figures of the last n."""
    import gc
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray

    from ..ros.qos import STATE_QOS
    rclpy = _start('ping', priority)
    node = _node(rclpy, 'ping', clock)
    tick = _clock_publisher(node, clock)
    state, _ = _templates()
    got = []
    pub = node.create_publisher(JointState, interfaces.JOINT_STATES, STATE_QOS)
    sub = node.create_subscription(Float64MultiArray, interfaces.COMMANDS,
                                   lambda m: got.append(time.perf_counter()), STATE_QOS,
                                   raw=True)
    node.loop.add_subscription(sub)
    gc.freeze()
    rtt, t_first, deadline = [], None, time.monotonic() + START_TIMEOUT
    k = 0
    while k < n + warmup:
        got.clear()
        t0 = time.perf_counter()
        if tick is not None:
            tick(k)
        pub.publish(state.set(k // 1000, (k % 1000) * 1000000, (k, 0.0, 0.0, 0.0, 0.0, 0.0)))
        while not got and time.perf_counter() - t0 < RESEND_AFTER:
            node.loop.spin_once(RESEND_AFTER)
        if not got:                              # before discovery: send again
            if k > 0 or time.monotonic() > deadline:
                raise RuntimeError(f'floor ping: no answer to round trip {k} within '
                                   f'{RESEND_AFTER} s')
            continue
        if k == warmup:
            t_first, cpu_first = t0, time.process_time()
        if k >= warmup:
            rtt.append(got[0] - t0)
        k += 1
    wall = time.perf_counter() - t_first
    cpu = time.process_time() - cpu_first
    node.destroy_node()
    rclpy.shutdown()
    return {'round_trips': n, 'wall_s': wall, 'round_trips_per_s': n / wall,
            'round_trip_us': distribution_us(rtt), 'cpu_us_per_round_trip': 1e6 * cpu / n}


def _until_sigterm(node):
    import gc
    running = [True]
    signal.signal(signal.SIGTERM, lambda *a: running.__setitem__(0, False))
    node.loop.spin_once(0.0)                   # builds the node's RealtimeExecutor
    executor = node.loop.executor
    gc.freeze()
    while running[0]:
        executor.spin_once(0.1)                # hot messages; /clock in its housekeeping


def _role_echo(priority: int, warmup: int = 0, clock: bool = False) -> dict:
    """Answer every state with a command, until SIGTERM."""
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray

    from ..ros.qos import STATE_QOS
    rclpy = _start('echo', priority)
    node = _node(rclpy, 'echo', clock)
    _, command = _templates()
    pub = node.create_publisher(Float64MultiArray, interfaces.COMMANDS, STATE_QOS)
    answered, cpu = [0], [0.0, 0.0]      # CPU s at the first measured and the last answer

    def answer(raw):
        pub.publish(command.set(0, 0, (1.0, 2.0)))
        answered[0] += 1
        cpu[0 if answered[0] <= warmup + 1 else 1] = time.process_time()

    sub = node.create_subscription(JointState, interfaces.JOINT_STATES, answer, STATE_QOS,
                                   raw=True)
    node.loop.add_subscription(sub)
    _until_sigterm(node)
    node.destroy_node()
    rclpy.shutdown()
    measured = answered[0] - warmup - 1
    return {'answered': answered[0],
            'cpu_us_per_round_trip': 1e6 * (cpu[1] - cpu[0]) / measured if measured > 0 else None}


def _role_listener(clock: bool = False) -> dict:
    """Take every per-step message as the recorder does (raw, batched 4 ms), until SIGTERM."""
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray

    from ..ros.qos import STATE_QOS
    rclpy = _start('listener', 0)
    node = _node(rclpy, 'listener', clock, batch=0.004)
    taken = [0]

    def take(raw):
        taken[0] += 1

    topics = [(JointState, interfaces.JOINT_STATES), (Float64MultiArray, interfaces.COMMANDS)]
    if clock:
        topics.append((Clock, interfaces.CLOCK))
    for msg_type, topic in topics:
        node.loop.add_subscription(node.create_subscription(msg_type, topic, take, STATE_QOS,
                                                            raw=True))
    _until_sigterm(node)
    node.destroy_node()
    rclpy.shutdown()
    return {'taken': taken[0]}


def _role_pacer(n: int, warmup: int, priority: int, period: float) -> dict:
    """Publish a state on absolute deadlines as the free-running plant does."""
    import gc
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray

    from ..ros.qos import STATE_QOS
    rclpy = _start('pacer', priority)
    node = _node(rclpy, 'pacer')
    state, _ = _templates()
    pub = node.create_publisher(JointState, interfaces.JOINT_STATES, STATE_QOS)
    # the plant waits on its command subscription too: the same wait set
    sub = node.create_subscription(Float64MultiArray, interfaces.COMMANDS, lambda m: None,
                                   STATE_QOS, raw=True)
    loop = node.loop
    loop.add_subscription(sub)
    stamps = []
    t_start = time.monotonic() + 0.05

    def on_wake():
        now = time.monotonic()
        if now < loop.deadline:
            return                               # woken early (housekeeping, a message)
        k = len(stamps)
        pub.publish(state.set(k // 1000, (k % 1000) * 1000000, (k, 0.0, 0.0, 0.0, 0.0, 0.0)))
        stamps.append(time.monotonic())
        if len(stamps) > n + warmup:
            loop.stop()
            return
        loop.deadline = t_start + len(stamps) * period

    loop.on_wake = on_wake
    loop.deadline = t_start
    gc.freeze()
    loop.spin()
    node.destroy_node()
    rclpy.shutdown()
    periods = np.diff(np.asarray(stamps[warmup:]))
    return {'steps': int(periods.size), 'period_s': period,
            'rate_hz': float(periods.size / (stamps[-1] - stamps[warmup])),
            'period_jitter_us': distribution_us(np.abs(periods - period)),
            'late_periods': int(np.sum(periods > 2 * period))}


# -- the parent ---------------------------------------------------------------------

def _child(role: str, env: dict, *args) -> subprocess.Popen:
    cmd = [sys.executable, '-m', 'rfnn_control.tools.bench_floor', '--role', role,
           *map(str, args)]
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
                  period: float = 1e-3, listeners: int = 0, clock: bool = False) -> dict:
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

    Returns
    -------
    dict
        ``ping_pong`` (round_trips_per_s, round_trip_us p50/p99/max/mean) and
        ``pacer`` (period_jitter_us p50/p99/max, rate_hz), with the options.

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
    from .suite import default_domain_id, environment
    env = environment(default_domain_id() if domain_id is None else domain_id)
    flag = int(bool(clock))
    echo = _child('echo', env, 0, warmup, priority, period, flag)
    helpers = [echo]
    helpers += [_child('listener', env, 0, 0, 0, period, flag) for _ in range(listeners)]
    try:
        ping = _child('ping', env, round_trips, warmup, priority, period, flag)
        pp = _result(ping, 'ping', START_TIMEOUT + 60 + round_trips * 0.01)
    finally:
        for proc in helpers:
            proc.send_signal(signal.SIGTERM)
    pp['echo_cpu_us_per_round_trip'] = _result(echo, 'echo', 10).get('cpu_us_per_round_trip')
    for proc in helpers[1:]:
        try:
            proc.communicate(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.communicate()
    pacer = _child('pacer', env, pace_steps, warmup, priority, period, 0)
    pace = _result(pacer, 'pacer', START_TIMEOUT + 30 + (pace_steps + warmup) * period * 3)
    return {'priority': priority, 'warmup': warmup, 'listeners': listeners,
            'clock': bool(clock), 'ping_pong': pp, 'pacer': pace}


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
                               clock=row['clock'])['ping_pong']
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
        Per figure: value, floor, ratio, target (issue 13's table); None
        where a figure is missing.

    """
    rt, ls = suite.get('realtime', {}), suite.get('lockstep', {})
    pp, pa = floor['ping_pong'], floor['pacer']
    lat_p99 = (rt.get('plant_latency_us') or {}).get('p99')
    jit_p99 = (rt.get('plant_period_jitter_us') or {}).get('p99')
    steps_per_s = (ls['sim_s_per_wall_s'] / 1e-3 if ls.get('sim_s_per_wall_s') else None)
    rows = {
        'command_latency_p99': (lat_p99, pp['round_trip_us']['p99'], '<= 1.5'),
        'period_jitter_p99': (jit_p99, pa['period_jitter_us']['p99'], '<= 1.2'),
        'lockstep_steps_per_s': (steps_per_s, pp['round_trips_per_s'], '>= 0.8'),
    }
    return {k: {'value': _number(v), 'floor': f, 'ratio': _ratio(v, f), 'target': t}
            for k, (v, f, t) in rows.items()}


def print_ratios(ratios: dict):
    """Print :func:`suite_ratios`' table."""
    names = {'command_latency_p99': 'free-running command latency p99 / floor round-trip p99',
             'period_jitter_p99': 'plant period jitter p99 / floor publisher jitter p99',
             'lockstep_steps_per_s': 'lockstep steps per s / floor round trips per s'}
    for key, r in ratios.items():
        ratio = 'n/a' if r['ratio'] is None else f"{r['ratio']:.2f}"
        value = 'n/a' if r['value'] is None else f"{r['value']:.0f}"
        print(f"  {names[key]:<58} {ratio} (target {r['target']}; {value} against "
              f"{r['floor']:.0f})")


def main(argv=None) -> int:
    """Run one child role (``--role ROLE N WARMUP PRIORITY PERIOD CLOCK``)."""
    args = sys.argv[1:] if argv is None else argv
    if len(args) != 7 or args[0] != '--role' or args[1] not in ROLES:
        print('usage: python -m rfnn_control.tools.bench_floor --role '
              f"{'|'.join(ROLES)} N WARMUP PRIORITY PERIOD CLOCK", file=sys.stderr)
        return 2
    role, n, warmup, priority = args[1], int(args[2]), int(args[3]), int(args[4])
    period, clock = float(args[5]), bool(int(args[6]))
    if role == 'ping':
        res = _role_ping(n, warmup, priority, clock)
    elif role == 'echo':
        res = _role_echo(priority, warmup, clock)
    elif role == 'listener':
        res = _role_listener(clock)
    else:
        res = _role_pacer(n, warmup, priority, period)
    print(json.dumps(res), flush=True)
    return 0


if __name__ == '__main__':
    sys.exit(main())
