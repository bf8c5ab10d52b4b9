"""
The floor's child processes: bare rclpy nodes measuring what rclpy and Fast DDS can do.

``rfnn bench floor`` (``rfnn_control.tools.bench.bench_floor``) starts each role as
``python -m rfnn_control.ros.floor_nodes --role ROLE ...`` in a private ROS
domain and reads the one JSON line it prints: ``ping`` and ``echo`` (a
state-sized JointState out, a command-sized Float64MultiArray back, one
outstanding, with the nodes' CDR templates, QoS, executor and SCHED_FIFO),
``pacer`` (a 1 kHz publisher paced as the plant paces), ``paced`` (the same
pacer answered by an echo: the free-running loop's floor) and ``listener`` (a
recorder-like reader for the profile).
"""
from __future__ import annotations

from contextlib import contextmanager
import gc
import json
import signal
import sys
import time

import numpy as np

from .. import interfaces

ROLES = ('ping', 'echo', 'pacer', 'paced', 'listener')
START_TIMEOUT = 30.0    # s for discovery and the first answered round trip
RESEND_AFTER = 0.5      # s: a ping unanswered this long (before discovery) is sent again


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

    from .serialization import CdrTemplate, darray
    js = JointState(name=list(interfaces.JOINT_NAMES), position=darray(2), velocity=darray(2),
                    effort=darray(2))
    return (CdrTemplate(js, ('position', 'velocity', 'effort')),
            CdrTemplate(Float64MultiArray(data=darray(2)), ('data',), None))


def _first_value(raw, msg_type, field):
    """Return the first float64 of ``field`` in a raw message (None if there is none)."""
    from .serialization import deserialize
    try:
        values = getattr(deserialize(raw, msg_type), field)
    except ValueError:
        return None
    return values[0] if len(values) else None


@contextmanager
def _floor_node(role: str, priority: int = 0, sim_time=False, batch=0.0):
    """Yield a node and its NodeLoop, started as ``run_node`` does (priority, slack); then end."""
    import rclpy
    from rclpy.parameter import Parameter

    from .executor import NodeLoop
    from .runtime import precise_timers, set_realtime_priority
    if priority:
        set_realtime_priority(priority, f'floor {role}')
    precise_timers()
    rclpy.init(args=[])
    node = rclpy.create_node(f'floor_{role}', parameter_overrides=[
        Parameter('use_sim_time', Parameter.Type.BOOL, bool(sim_time))])
    node.loop = NodeLoop(node, batch=batch)
    yield node
    node.destroy_node()
    rclpy.shutdown()


def _clock_publisher(node, clock):
    """Publish /clock before each state as the plant does (None: no clock)."""
    if not clock:
        return None
    from rosgraph_msgs.msg import Clock

    from .qos import CLOCK_QOS
    from .serialization import CdrTemplate
    pub = node.create_publisher(Clock, interfaces.CLOCK, CLOCK_QOS)
    template = CdrTemplate(Clock(), (), 'clock')
    return lambda k: pub.publish(template.set(k // 1000, (k % 1000) * 1000000))


def _role_ping(n: int, warmup: int, priority: int, clock: bool = False) -> dict:
    """Send a state, wait for the command back, n + warmup times; figures of the last n."""
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray

    from .qos import STATE_QOS
    with _floor_node('ping', priority, clock) as node:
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
    return {'round_trips': n, 'wall_s': wall, 'round_trips_per_s': n / wall,
            'round_trip_us': distribution_us(rtt), 'cpu_us_per_round_trip': 1e6 * cpu / n}


def _until_sigterm(node):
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

    from .qos import STATE_QOS
    with _floor_node('echo', priority, clock) as node:
        _, command = _templates()
        pub = node.create_publisher(Float64MultiArray, interfaces.COMMANDS, STATE_QOS)
        answered, cpu = [0], [0.0, 0.0]      # CPU s at the first measured and the last answer

        def answer(raw):
            k = _first_value(raw, JointState, 'position')   # the answer names its state (k)
            pub.publish(command.set(0, 0, (-1.0 if k is None else k, 2.0)))
            answered[0] += 1
            cpu[0 if answered[0] <= warmup + 1 else 1] = time.process_time()

        sub = node.create_subscription(JointState, interfaces.JOINT_STATES, answer, STATE_QOS,
                                       raw=True)
        node.loop.add_subscription(sub)
        _until_sigterm(node)
    measured = answered[0] - warmup - 1
    return {'answered': answered[0],
            'cpu_us_per_round_trip': 1e6 * (cpu[1] - cpu[0]) / measured if measured > 0 else None}


def _role_listener(clock: bool = False) -> dict:
    """Take every per-step message as the recorder does (raw, batched 4 ms), until SIGTERM."""
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray

    from .qos import STATE_QOS
    with _floor_node('listener', sim_time=clock, batch=0.004) as node:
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
    return {'taken': taken[0]}


def stale_periods(answered) -> int:
    """
    Count periods whose newest answer is more than one period old (the plant's rule).

    Parameters
    ----------
    answered : sequence of bool
        Per period: whether a new answer arrived during it.

    Returns
    -------
    int
        Periods that are the second (or later) in a row without a new answer,
        as ``FreeRunningStepper`` counts ``stale_steps``.

    """
    run = stale = 0
    for got in answered:
        run = 0 if got else run + 1
        stale += run >= 2
    return stale


def _role_pacer(n: int, warmup: int, priority: int, period: float,
                answered_by_echo: bool = False) -> dict:
    """
    Publish a state on absolute deadlines as the free-running plant does.

    ``answered_by_echo``: an echo answers each state; also the answers'
    latency and the periods without a fresh answer (``stale_periods``).
    """
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray

    from .qos import STATE_QOS
    role = 'paced' if answered_by_echo else 'pacer'
    with _floor_node(role, priority) as node:
        state, _ = _templates()
        pub = node.create_publisher(JointState, interfaces.JOINT_STATES, STATE_QOS)
        answers = []        # (k answered, arrival monotonic s)

        def on_answer(raw):
            k = _first_value(raw, Float64MultiArray, 'data')
            if k is not None:
                answers.append((int(k), time.monotonic()))

        # the plant waits on its command subscription too: the same wait set
        sub = node.create_subscription(Float64MultiArray, interfaces.COMMANDS, on_answer,
                                       STATE_QOS, raw=True)
        loop = node.loop
        loop.add_subscription(sub)
        stamps, fresh = [], []       # publication times; per period: a new answer came
        t_start = time.monotonic() + 0.05
        if answered_by_echo:         # the clock starts at the first answer, as the plant's does
            _wait_for_echo(node, pub, state, answers)
            t_start = time.monotonic()

        def on_wake():
            now = time.monotonic()
            if now < loop.deadline:
                return                               # woken early (housekeeping, a message)
            k = len(stamps)
            fresh.append(bool(answers) and answers[-1][1] > (stamps[-1] if stamps else 0.0))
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
    periods = np.diff(np.asarray(stamps[warmup:]))
    res = {'steps': int(periods.size), 'period_s': period,
           'rate_hz': float(periods.size / (stamps[-1] - stamps[warmup])),
           'period_jitter_us': distribution_us(np.abs(periods - period)),
           'late_periods': int(np.sum(periods > 2 * period))}
    if answered_by_echo:
        measured = fresh[warmup + 1:]
        latency = [t - stamps[k] for k, t in answers if warmup <= k < len(stamps)]
        res.update({'answer_latency_us': distribution_us(latency),
                    'answered_states': len(latency),
                    'stale_periods': stale_periods(measured),
                    'stale_fraction': stale_periods(measured) / max(len(measured), 1)})
    return res


def _wait_for_echo(node, pub, state, answers):
    """Send state -1 until the echo answers it (discovery), as step 0 waits in the plant."""
    deadline = time.monotonic() + START_TIMEOUT
    while not answers:
        if time.monotonic() > deadline:
            raise RuntimeError(f'floor paced: no answer from the echo within {START_TIMEOUT} s')
        pub.publish(state.set(0, 0, (-1.0, 0.0, 0.0, 0.0, 0.0, 0.0)))
        node.loop.spin_once(RESEND_AFTER)
    answers.clear()


def main(argv=None) -> int:
    """Run one child role (``--role ROLE N WARMUP PRIORITY PERIOD CLOCK``)."""
    args = sys.argv[1:] if argv is None else argv
    if len(args) != 7 or args[0] != '--role' or args[1] not in ROLES:
        print('usage: python -m rfnn_control.ros.floor_nodes --role '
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
        res = _role_pacer(n, warmup, priority, period, answered_by_echo=role == 'paced')
    print(json.dumps(res), flush=True)
    return 0


if __name__ == '__main__':
    sys.exit(main())
