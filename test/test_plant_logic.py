"""The plant node's collaborators without a ROS graph: gate, statistics, steppers."""
from __future__ import annotations

import dataclasses
from fractions import Fraction
import functools
import math
import statistics
import time

from hypothesis import given, settings, strategies as st
import pytest
from rfnn_control.core import params as P
from rfnn_control.core.system import make_plant
from rfnn_control.ros.plant import stepping
from rfnn_control.ros.plant.gate import MATCH_GRACE, StartGate
from rfnn_control.ros.plant.stats import hist_percentile, LAT_BIN_US, LoopStats
from rfnn_control.ros.plant.stepping import FreeRunningStepper, LockstepStepper, Timing


class Log:
    """A logger and throttle standing in for the node's."""

    def __init__(self):
        self.lines = []

    def __getattr__(self, level):
        return lambda text: self.lines.append((level, text))


class Port:
    """The node's side of a stepper: records publications, deadlines, stops."""

    def __init__(self):
        self.stepper = None
        self.published, self.deadlines, self.stops, self.done = [], [], [], 0
        self.log = Log()

    def publish_state(self):
        plant = self.stepper.plant
        self.published.append((plant.k, plant.joint_state(), plant.applied))
        return time.time_ns()

    def wake_at(self, when):
        self.deadlines.append(when)

    def finished_run(self):
        self.done += 1

    def stop(self, code):
        self.stops.append(code)

    def logger(self):
        return self.log

    def throttle(self, level, key, text):
        self.log.lines.append((level, text))

    def timed_out(self, waited):
        self.stops.append(1)

    def republishing(self, joined, waited):
        self.log.lines.append(('warning', f'republishing {joined}'))


@functools.lru_cache(maxsize=1)
def _files():
    """config/paper.yaml's plant_node and config/cases.yaml, read once for the module."""
    return P.load_config()['plant_node'], P.load_cases()


def cfg(**over):
    c = dict(_files()[0])
    c.update(over)
    return P.validate('plant_node', c)


def stepper(kind, n_end=None, **over):
    c = cfg(**over)
    port = Port()
    plant = make_plant(c, _files()[1])
    st = kind(plant, c['dt'], n_end, Timing.from_params(c), LoopStats(), port)
    port.stepper = st
    return st, port


def reference_run(taus, **over):
    """Return the core plant's state after ``taus``, stepped directly (the expected)."""
    plant = make_plant(cfg(**over), _files()[1])
    for tau in taus:
        plant.step(tau)
    return plant.joint_state()


# -- the start gate -----------------------------------------------------------------------
class Graph:
    """The graph as the start gate asks it."""

    def __init__(self):
        self.subs, self.cmd_pubs, self.unmatched_topics = {}, 0, []

    def seen(self, topic):
        return self.subs.get(topic, 0)

    def command_publishers(self):
        return self.cmd_pubs

    def unmatched(self):
        return list(self.unmatched_topics)


def test_start_gate_waits_for_spec_command_publisher_match_and_settle():
    g, warnings = Graph(), []
    gate = StartGate({'/joint_states': 2}, 0.2, True, g, warnings.append)
    assert not gate.passes(0.0)
    g.subs['/joint_states'] = 2
    assert not gate.passes(0.1)              # lockstep: no command publisher yet
    g.cmd_pubs = 1
    g.unmatched_topics = ['/clock']
    assert not gate.passes(0.2)              # a reader the graph shows has not matched
    assert gate.passes(0.2 + MATCH_GRACE) is False   # grace over: ready, settling starts
    assert gate.passes(0.5 + MATCH_GRACE) and len(warnings) == 1 and '/clock' in warnings[0]
    g.subs['/joint_states'] = 1              # a reader leaves: settle starts again
    assert not gate.passes(10.0)
    g.subs['/joint_states'] = 2
    g.unmatched_topics = []
    assert not gate.passes(10.1) and gate.passes(10.3)


def test_an_unmatched_reader_holds_step_0_for_3_s_from_when_the_graph_is_complete():
    """docs/nodes.md: at most 3 s, then a warning names the topic; times of a real clock."""
    g, warnings = Graph(), []
    g.subs['/joint_states'], g.cmd_pubs, g.unmatched_topics = 1, 1, ['/clock']
    gate = StartGate({'/joint_states': 1}, 0.0, True, g, warnings.append)
    t0 = 7200.0                                  # monotonic seconds: two hours after boot
    assert not gate.passes(t0) and not gate.passes(t0 + 2.9) and warnings == []
    assert gate.passes(t0 + 3.01)                # settle 0: at the first check it is ready
    assert warnings == ['starting with unmatched subscriptions on /clock after 3 s '
                        '(incompatible QoS?)']


def test_a_lockstep_gate_waits_for_a_command_publisher_and_a_free_running_one_does_not():
    for lockstep in (True, False):
        g = Graph()
        g.subs['/joint_states'] = 1
        gate = StartGate({'/joint_states': 1}, 0.0, lockstep, g, print)
        assert gate.passes(100.0) is not lockstep and gate.passes(200.0) is not lockstep
        g.cmd_pubs = 1
        assert gate.passes(300.0)


# -- statistics ---------------------------------------------------------------------------
def test_loop_stats_latency_jitter_and_values():
    s = LoopStats()
    t0 = 1_000_000_000
    for k in range(4):
        s.published(k, t0 + k * 1_100_000, period=1e-3)   # 1.1 ms apart: 100 µs jitter
    s.answered(2, t0 + 2 * 1_100_000 + 250_000)          # 250 µs after state 2
    s.answered(7, t0)                                     # a state never published: ignored
    v = s.values()
    assert v['latency_mean_us'] == '250.0' and v['latency_run_max_us'] == '250.0'
    assert v['latency_run_p50_us'] == f'{260:.0f}'       # the 250-260 µs bin's upper edge
    assert v['period_jitter_p50_us'] == f'{100 + LAT_BIN_US:.0f}'
    assert s.values()['latency_mean_us'] == 'nan'         # the window restarts
    assert math.isnan(hist_percentile([0] * 10, 0.5))


def _bin_edge_us(values_us, q):
    """Return the upper edge (µs) of the 10 µs bin of the q-quantile (rank ceil(q n)), or nan."""
    if not values_us:
        return math.nan
    x = sorted(values_us)[math.ceil(Fraction(q) * len(values_us)) - 1]
    return min(math.floor(x / 10) + 1, 5000) * 10       # 10 µs bins up to 50 ms, last = more


@settings(max_examples=60, deadline=None)
@given(paced=st.booleans(), steps=st.lists(st.tuples(
    st.integers(-999, 60_000),                          # interval - period, µs (+ 0.5)
    st.booleans(),                                      # republished once more
    st.one_of(st.none(), st.integers(-50, 100), st.integers(0, 60_000),
              st.integers(0, 12_000_000)),              # latency of its answer, µs (+ 0.5)
    st.booleans(),                                      # an answer to a state not yet out
    st.booleans()), min_size=1, max_size=40))           # diagnostics after this step
def test_loop_stats_report_the_latencies_and_jitter_they_were_given(paced, steps):
    """
    Latency = answer - latest publication of its state, kept if within [0, 10 s).

    Jitter = |interval between publications - period| (paced, from state 1 on);
    quantiles are the upper edges of 10 µs bins; the window restarts at each report.
    """
    s, period = LoopStats(), (1e-3 if paced else 0.0)
    t, last_pub = 10**18, None                         # wall ns of the magnitude of time_ns()
    jitter, run, window, reports = [], [], [], []

    def publish(k):
        nonlocal last_pub
        if paced and last_pub is not None and k > 0:
            jitter.append(abs(t - last_pub - 1_000_000) / 1000)
        last_pub = t
        s.published(k, t, period)

    def report():
        v = s.values()
        reports.append((v, list(window), list(run), list(jitter)))
        window.clear()

    for k, (dev_us, again, lat_us, early, diag) in enumerate(steps):
        t += 1_000_000 + dev_us * 1000 + 500
        publish(k)
        if again:
            t += 300_500
            publish(k)
        if early:
            s.answered(k + 1, t + 1000)                 # state k+1 is not out: no latency
        if lat_us is not None:
            s.answered(k, t + lat_us * 1000 + 500)
            if 0 <= lat_us < 10_000_000:
                window.append(lat_us + 0.5)
                run.append(lat_us + 0.5)
        if diag:
            report()
    report()
    for v, win, lats, jit in reports:
        for key, q, values in (('latency_run_p50_us', 0.5, lats),
                               ('latency_run_p99_us', 0.99, lats),
                               ('period_jitter_p50_us', 0.5, jit),
                               ('period_jitter_p99_us', 0.99, jit)):
            assert v[key] == f'{_bin_edge_us(values, q):.0f}', (key, values)
        for key, fn, values in (('latency_mean_us', statistics.fmean, win),
                                ('latency_max_us', max, win), ('latency_min_us', min, win),
                                ('latency_run_mean_us', statistics.fmean, lats)):
            if values:
                assert float(v[key]) == pytest.approx(fn(values), abs=0.05 + 1e-6), key
            else:
                assert v[key] == 'nan', key
        assert float(v['latency_run_max_us']) == pytest.approx(max(lats, default=0.0),
                                                               abs=0.05 + 1e-6)
    assert s.mean_latency() == pytest.approx(statistics.fmean(run) * 1e-6 if run else 0.0,
                                             rel=1e-12)


def test_loop_stats_time_a_zero_latency_and_not_one_over_10_s():
    s, t = LoopStats(), 10**18
    s.published(0, t, 0.0)
    s.answered(0, t)                                 # in the same nanosecond: latency 0
    v = s.values()
    assert (v['latency_mean_us'], v['latency_run_mean_us'], v['latency_run_p50_us']) == \
        ('0.0', '0.0', '10')
    s.published(1, t + 10**9, 0.0)
    s.answered(1, t + 10**9 + 10_500_000_000)        # 10.5 s: a clock jump, not a latency
    s.published(2, t + 2 * 10**9, 0.0)
    s.answered(2, t + 2 * 10**9 + 10**10)            # exactly 10 s: not timed either
    v = s.values()
    assert v['latency_mean_us'] == 'nan' and v['latency_run_max_us'] == '0.0'


def test_loop_stats_bin_a_latency_just_short_of_an_edge_below_it():
    s, t = LoopStats(), 10**18
    s.published(0, t, 0.0)
    s.answered(0, t + 9_999_999)                     # 1 ns short of 10 ms
    v = s.values()
    assert (v['latency_max_us'], v['latency_run_p50_us']) == ('10000.0', '10000')


def test_loop_stats_report_each_counter_under_its_own_key():
    fresh = LoopStats().values()
    counters = {'commands': 'commands', 'bad': 'bad_commands', 'unexpected': 'unexpected_commands',
                'overruns': 'overruns', 'republished': 'republished_states',
                'safe_steps': 'safe_command_steps', 'watchdog_steps': 'watchdog_steps',
                'stale': 'stale_steps', 'watchdog_trips': 'watchdog_trips'}
    assert {fresh[k] for k in counters.values()} == {'0'} and fresh['last_outage'] == 'none'
    s = LoopStats()
    for i, attr in enumerate(counters, 1):
        setattr(s, attr, i)
    s.last_outage = '0.5 s from step 7'
    v = s.values()
    assert {key: v[key] for key in counters.values()} == {
        key: str(i) for i, key in enumerate(counters.values(), 1)}
    assert v['last_outage'] == '0.5 s from step 7'


# -- lockstep -------------------------------------------------------------------------------
def test_lockstep_integrates_each_states_answer_like_the_core():
    st, port = stepper(LockstepStepper, n_end=3)
    st.start()
    taus = [(1.0, -1.0), (2.0, 0.5), (0.0, 3.0)]
    for tau in taus:
        st.on_command(tau, time.time_ns())
    assert [p[0] for p in port.published] == [0, 1, 2, 3]
    assert st.stats.overruns == 0 and not st.pending_publish   # as fast as possible: unpaced
    assert port.published[-1][1] == reference_run(taus)
    st.on_command((9.0, 9.0), time.time_ns())     # past the end
    assert port.done == 1 and st.finished
    assert [p[0] for p in port.published] == [0, 1, 2, 3] and st.plant.k == 3


def test_lockstep_extra_command_after_the_next_state_is_not_its_answer():
    """Issue 10.6: an extra command arriving after state k+1 went out was taken as k+1's answer."""
    st, port = stepper(LockstepStepper)
    st.start()
    st.on_command((1.0, 1.0), time.time_ns())      # state 0's answer (before any signals)
    st.on_signals(0)                               # its signals: commands are paired from now
    assert st.k == 1 and st.paired
    st.on_command((5.0, 5.0), time.time_ns())      # extra (a second controller's, for state 0)
    st.on_signals(0)                               # ... and its stamp says so
    assert st.k == 1 and st.stats.unexpected == 1
    st.on_command((6.0, 6.0), time.time_ns())      # extra with no signals at all
    st.on_command((2.0, 2.0), time.time_ns())      # the controller's answer to state 1
    st.on_signals(1)
    assert st.k == 2 and st.stats.unexpected == 2 and st.stats.commands == 2
    assert port.published[-1][1] == reference_run([(1.0, 1.0), (2.0, 2.0)])
    # signals first, command second: the pair completes on the command
    st.on_signals(2)
    st.on_command((3.0, 3.0), time.time_ns())
    assert st.k == 3
    assert port.published[-1][1] == reference_run([(1.0, 1.0), (2.0, 2.0), (3.0, 3.0)])
    # an intruder's command (another writer's sequence number) before the signals, the
    # controller's after them: the intruder's is counted, the controller's answers
    st.on_command((7.0, -7.0), time.time_ns(), seq=1)
    st.on_signals(3, seq=51)
    st.on_command((4.0, 4.0), time.time_ns(), seq=51)
    assert st.k == 4 and st.stats.unexpected == 3
    assert port.published[-1][1] == reference_run(
        [(1.0, 1.0), (2.0, 2.0), (3.0, 3.0), (4.0, 4.0)])


def test_lockstep_after_the_signals_a_command_with_another_sequence_number_is_not_the_answer():
    """Signals, an intruder's command, then the controller's: the controller's answers."""
    st, port = stepper(LockstepStepper)
    st.start()
    st.on_signals(0, seq=1)
    st.on_command((1.0, 1.0), time.time_ns(), seq=1)
    assert st.k == 1 and st.stats.unexpected == 0
    st.on_signals(1, seq=2)
    st.on_command((9.0, -9.0), time.time_ns(), seq=77)      # another writer's count
    assert st.k == 1 and st.stats.unexpected == 1 and st.cmd_for_k is None
    st.on_command((2.0, 2.0), time.time_ns(), seq=2)
    assert st.k == 2 and st.stats.commands == 2 and st.stats.unexpected == 1
    assert port.published[-1][1] == reference_run([(1.0, 1.0), (2.0, 2.0)])


def test_lockstep_pairs_by_sequence_number_not_by_arrival_order():
    """The controller's command, a newer intruder's, then the signals: the older answers."""
    st, port = stepper(LockstepStepper)
    st.start()
    st.on_signals(0, seq=1)
    st.on_command((1.0, 1.0), time.time_ns(), seq=1)
    st.on_command((2.0, 2.0), time.time_ns(), seq=2)         # the controller's, for state 1
    st.on_command((9.0, -9.0), time.time_ns(), seq=40)       # an intruder's, newer
    st.on_signals(1, seq=2)
    assert st.k == 2 and st.stats.unexpected == 1
    assert port.published[-1][1] == reference_run([(1.0, 1.0), (2.0, 2.0)])


@settings(max_examples=80, deadline=None)
@given(st.lists(st.tuples(st.booleans(), st.lists(st.tuples(st.integers(0, 1),
                                                            st.integers(0, 999)), max_size=3)),
                min_size=1, max_size=8))
def test_lockstep_integrates_only_the_controllers_answers_whatever_intruders_send(states):
    """
    Any interleaving of intruders' commands (other sequence numbers) with the pairs.

    Per state: command or signals first, and intruders before the pair or between its
    two halves. The plant integrates exactly the controller's commands, counts each
    intruder's once as unexpected, and never takes an intruder's as an answer.
    """
    st_, port = stepper(LockstepStepper)
    st_.start()
    st_.on_signals(0, seq=1000)
    st_.on_command((0.5, 0.5), time.time_ns(), seq=1000)     # paired from here
    taus, n_intruders = [(0.5, 0.5)], 0
    for k, (command_first, intruders) in enumerate(states, start=1):
        tau, seq = (0.1 * k, -0.2 * k), 1000 + k
        halves = [lambda: st_.on_command(tau, time.time_ns(), seq=seq),
                  lambda: st_.on_signals(k, seq=seq)]
        if not command_first:
            halves.reverse()
        for where in (0, 1):
            for at, iseq in intruders:
                if at == where:
                    st_.on_command((50.0 + iseq, -50.0), time.time_ns(), seq=iseq)
                    n_intruders += 1
            assert st_.k == k
            halves[where]()
        taus.append(tau)
        assert st_.k == k + 1
    assert st_.stats.commands == len(taus) and st_.stats.unexpected == n_intruders
    assert port.published[-1][1] == reference_run(taus)


def test_lockstep_pause_applies_the_safe_command_and_resume_takes_the_answer():
    st, port = stepper(LockstepStepper, safe_command=[0.5, -0.5])
    calls = []
    real = st.plant.step
    st.plant.step = lambda *a: (calls.append(a), real(*a))[1]
    st.start()
    st.on_command((1.0, 1.0), time.time_ns())
    assert st.pause() and calls[-1] == ((0.5, -0.5),) and st.k == 2
    st.on_command((2.0, 2.0), time.time_ns())      # the answer to state 2, while paused
    assert st.k == 2 and st.cmd_for_k == (2.0, 2.0)
    st.resume()
    assert st.k == 3 and calls[-1] == ((2.0, 2.0),)
    st.on_command((3.0, 3.0), time.time_ns())      # the count rule skips the safe step
    assert st.k == 4 and st.stats.unexpected == 0


def test_lockstep_timeout_and_republish():
    st, port = stepper(LockstepStepper, command_timeout=0.05)
    st.start()
    counts = iter([(1, 1), (1, 1), (2, 1)])
    st.last_pub_mono -= 0.3                        # waiting for a while
    for _ in range(3):
        st.check(time.monotonic(), lambda: next(counts))
    assert st.stats.republished == 1 and [p[0] for p in port.published] == [0, 0]
    assert port.stops == [1, 1]     # over command_timeout: stop (the republish restarts the wait)


# -- free-running ---------------------------------------------------------------------------
def test_free_running_primes_steps_on_the_hold_rule_and_trips_the_watchdog():
    st, port = stepper(FreeRunningStepper, lockstep=False, real_time_factor=1.0,
                       watchdog_timeout=0.02, safe_command=[0.5, -0.5])
    st.start()
    assert st.priming and port.deadlines == []
    st.on_command((1.0, 2.0), time.time_ns())
    assert not st.priming and st.tau == (1.0, 2.0) and port.deadlines[-1] == st.due(1)
    st.on_wake(st.deadline - 1e-3)                 # not due yet
    assert st.k == 0
    st.step(time.monotonic())
    assert st.k == 1 and port.published[-1][1] == reference_run([(1.0, 2.0)])
    st.last_cmd_mono -= 1.0
    st.check(time.monotonic())
    assert st.watchdog_tripped and st.tau == (0.5, -0.5)
    st.on_command((3.0, 4.0), time.time_ns())
    assert not st.watchdog_tripped and st.arrivals
    assert st.pause() and st.arrivals == [] and st.tau == (0.5, -0.5)
    st.on_command((7.0, 8.0), time.time_ns())      # answered while paused
    st.resume()
    assert not st.priming and st.tau == (7.0, 8.0)


# -- paced runs, on a fake monotonic clock --------------------------------------------------
class Clock:
    """The stepper's monotonic clock, moved by hand."""

    def __init__(self, t=100.0):
        self.t = t

    def __call__(self):
        return self.t


def paced(kind, monkeypatch, **over):
    clock = Clock()
    monkeypatch.setattr(stepping.time, 'monotonic', clock)
    st, port = stepper(kind, **over)
    return st, port, clock


def test_paced_lockstep_publishes_a_computed_state_when_due_and_counts_overruns(monkeypatch):
    st, port, clock = paced(LockstepStepper, monkeypatch, real_time_factor=1.0)
    st.start()                                       # state 0 at t = 100 s: t_k = 100 + k ms
    clock.t = 100.0002
    st.on_command((1.0, 1.0), time.time_ns())        # answered early: state 1 waits
    assert st.pending_publish and port.deadlines[-1] == st.due(1) == 100.001
    assert [p[0] for p in port.published] == [0]
    st.on_command((5.0, 5.0), time.time_ns())        # nothing is awaited now: extra
    assert st.stats.unexpected == 1
    st.on_wake(100.0009)
    assert [p[0] for p in port.published] == [0]
    st.on_wake(100.001)
    assert [p[0] for p in port.published] == [0, 1] and not st.pending_publish
    assert port.deadlines[-1] is None
    clock.t = 100.0025                               # late, but within a period of due(2)
    st.on_command((2.0, 2.0), time.time_ns())
    assert [p[0] for p in port.published] == [0, 1, 2] and st.stats.overruns == 0
    clock.t = 100.0045                               # more than a period after due(3)
    st.on_command((3.0, 3.0), time.time_ns())
    assert [p[0] for p in port.published][-1] == 3 and st.stats.overruns == 1
    assert port.published[-1][1] == reference_run([(1.0, 1.0), (2.0, 2.0), (3.0, 3.0)])


def test_paced_lockstep_pause_sends_the_computed_state_before_the_safe_step(monkeypatch):
    st, port, clock = paced(LockstepStepper, monkeypatch, real_time_factor=1.0,
                            safe_command=[0.5, -0.5])
    st.start()
    st.on_command((1.0, 1.0), time.time_ns())        # state 1 computed, not yet due
    assert st.pending_publish
    assert st.pause()
    assert [p[0] for p in port.published] == [0, 1, 2] and not st.pending_publish
    assert port.published[-1][1] == reference_run([(1.0, 1.0), (0.5, -0.5)])
    clock.t = 250.0                                  # re-activated much later: paced from now
    st.resume()
    assert st.due(st.k) == 250.0 and [p[0] for p in port.published][-1] == 2


def test_retiming_a_paced_run_keeps_step_k_at_now(monkeypatch):
    st, port, clock = paced(LockstepStepper, monkeypatch, real_time_factor=1.0)
    st.start()
    clock.t = 100.002
    st.on_command((1.0, 1.0), time.time_ns())        # late: state 1 goes out at once
    clock.t = 100.005
    c = cfg(real_time_factor=0.5)
    st.retime(Timing.from_params(c))                 # half speed: 2 ms per step from here
    assert st.due(st.k) == 100.005 and st.due(st.k + 1) == 100.007


def test_a_joining_node_gets_the_awaited_state_again_a_few_times(monkeypatch):
    """
    A subscriber joining after a wait > REPUBLISH_AFTER gets state k again.

    Then every check while the plant waits more than 2 REPUBLISH_AFTER, until the repeats
    run out.
    """
    st, port, clock = paced(LockstepStepper, monkeypatch, command_timeout=60.0)
    st.start()
    counts = {'n': (1, 1)}
    check = lambda: st.check(clock.t, lambda: counts['n'])   # noqa: E731
    check()                                          # samples the counts for state 0
    clock.t += 0.5 * stepping.REPUBLISH_AFTER
    counts['n'] = (2, 1)
    check()                                          # joined, but not waited long enough
    assert st.stats.republished == 0
    counts['n'] = (1, 1)
    check()                                          # it left again
    clock.t = 100.0 + 1.5 * stepping.REPUBLISH_AFTER
    counts['n'] = (2, 1)
    check()                                          # joined after a long wait: again
    assert st.stats.republished == 1 and [p[0] for p in port.published] == [0, 0]
    joined_at = clock.t
    clock.t = st.last_pub_mono + 1.5 * stepping.REPUBLISH_AFTER
    check()                                          # waited < 2 REPUBLISH_AFTER since then
    assert st.stats.republished == 1
    clock.t = st.last_pub_mono + 2.5 * stepping.REPUBLISH_AFTER
    check()                                          # the joiner may not have matched yet
    assert st.stats.republished == 2
    repeat_end = joined_at + stepping.REPUBLISH_REPEAT * stepping.REPUBLISH_AFTER * 2
    clock.t = repeat_end + 0.01
    st.last_pub_mono = clock.t - 2.5 * stepping.REPUBLISH_AFTER
    check()                                          # the repeats are over
    assert st.stats.republished == 2


def test_free_running_catches_up_at_most_max_catch_up_times_real_time(monkeypatch):
    st, port, clock = paced(FreeRunningStepper, monkeypatch, lockstep=False,
                            real_time_factor=1.0, max_catch_up=4.0)
    st.start()
    st.on_command((1.0, 2.0), time.time_ns())        # the clock starts at t = 100 s
    assert port.deadlines[-1] == st.due(1) == 100.001
    clock.t = 100.5                                  # stalled for half a second
    st.step(clock.t)
    # far behind: the next step is a quarter period from now, not due(2) (long past)
    assert port.deadlines[-1] == 100.5 + 0.001 / 4.0 and st.stats.overruns == 1
    clock.t = 100.0015                               # back on time (a fresh clock reading)
    st.t_start = 100.0
    st.step(clock.t)
    assert port.deadlines[-1] == st.due(3) and st.stats.overruns == 1


def test_a_command_before_the_start_is_not_integrated():
    st, port = stepper(LockstepStepper)
    st.on_command((1.0, 1.0), time.time_ns())
    assert st.plant.k == 0 and st.stats.unexpected == 1 and port.published == []
    assert not st.pause()                            # nothing to pause before the start
    assert st.plant.k == 0


def test_pause_at_the_runs_last_state_takes_no_safe_step():
    st, port = stepper(LockstepStepper, n_end=2)
    st.start()
    for tau in ((1.0, 1.0), (2.0, 2.0)):
        st.on_command(tau, time.time_ns())
    assert st.k == 2 and not st.finished
    assert not st.pause() and st.plant.k == 2 and st.safe_steps_taken == 0


def broken_stepper(exc):
    """Return a started lockstep stepper whose plant raises ``exc`` on every step."""
    st, port = stepper(LockstepStepper)
    st.start()

    def broken(*args):
        raise exc
    st.plant.step = broken
    return st, port


def test_a_plant_that_cannot_step_stops_the_node_and_publishes_nothing_more():
    st, port = broken_stepper(FloatingPointError('overflow in the integrator'))
    st.on_command((1.0, 1.0), time.time_ns())
    assert port.stops == [1] and st.finished and [p[0] for p in port.published] == [0]
    assert any('plant stopped at step k=0' in text for _, text in port.log.lines)


def test_a_late_signal_takes_one_leftover_command_and_the_other_still_answers():
    """Signals of an earlier state pair one unstamped leftover; the next signals the other."""
    st, port = stepper(LockstepStepper)
    st.start()
    st.on_signals(0, seq=None)
    st.on_command((1.0, 1.0), time.time_ns())
    st.on_command((9.0, 9.0), time.time_ns())        # no sequence numbers known
    st.on_command((2.0, 2.0), time.time_ns())
    st.on_signals(0)                                 # state 0's late duplicate: takes one
    assert st.k == 1 and st.stats.unexpected == 1
    st.on_signals(1)
    assert st.k == 2 and port.published[-1][1] == reference_run([(1.0, 1.0), (9.0, 9.0)])


def test_a_paced_state_not_yet_due_neither_times_out_nor_republishes(monkeypatch):
    st, port, clock = paced(LockstepStepper, monkeypatch, real_time_factor=0.001,
                            command_timeout=0.05)
    st.start()
    st.on_command((1.0, 1.0), time.time_ns())        # state 1 is due a second later
    clock.t += 0.5
    st.check(clock.t, lambda: (5, 5))
    st.check(clock.t, lambda: (9, 9))
    assert port.stops == [] and st.stats.republished == 0 and st.pending_publish


def test_a_paced_republish_resumes_the_clock_from_now(monkeypatch):
    st, port, clock = paced(LockstepStepper, monkeypatch, real_time_factor=1.0,
                            command_timeout=60.0)
    st.start()
    for k in (1, 2, 3):
        clock.t = 100.0 + k * 0.001
        st.on_command((1.0, 1.0), time.time_ns())
    assert st.k == 3
    st.check(clock.t, lambda: (1, 1))
    clock.t += 3 * stepping.REPUBLISH_AFTER
    st.check(clock.t, lambda: (2, 1))
    assert st.stats.republished == 1 and st.due(st.k) == clock.t


def test_the_republish_schedule_over_a_long_wait(monkeypatch):
    """At the join, then every 0.4 s for 2 s, as docs/reliability.md promises."""
    st, port, clock = paced(LockstepStepper, monkeypatch, command_timeout=60.0)
    st.start()
    st.check(clock.t, lambda: (1, 1))
    clock.t += 1.5 * stepping.REPUBLISH_AFTER
    times = []
    for _ in range(500):                             # 10 s of 20 ms checks
        before = st.stats.republished
        st.check(clock.t, lambda: (2, 1))
        if st.stats.republished > before:
            times.append(clock.t)
        clock.t += 0.02
    # docs/reliability.md: "and again every 0.4 s for 2 s while the command is still missing"
    assert times[-1] - times[0] < 2.0 < times[-1] - times[0] + 0.4
    assert len(times) == 5                           # checks 20 ms apart: 1 + 4 repeats
    gaps = [b - a for a, b in zip(times, times[1:])]
    assert all(0.4 < g <= 0.4 + 0.021 for g in gaps), gaps


def test_free_running_wakes_to_step_only_when_due(monkeypatch):
    st, port, clock = paced(FreeRunningStepper, monkeypatch, lockstep=False,
                            real_time_factor=1.0)
    st.start()
    st.on_wake(clock.t + 1.0)                        # priming: no step before a command
    assert st.k == 0
    st.on_command((1.0, 2.0), time.time_ns())
    st.on_wake(st.deadline - 1e-4)
    assert st.k == 0
    st.on_wake(st.deadline)
    assert st.k == 1
    st.set_deadline(None)
    st.on_wake(clock.t + 1.0)                        # no deadline: nothing to do
    assert st.k == 1


def test_free_running_counts_stale_safe_and_watchdog_steps(monkeypatch):
    st, port, clock = paced(FreeRunningStepper, monkeypatch, lockstep=False,
                            real_time_factor=0.0, watchdog_timeout=0.9,
                            safe_command=[0.5, -0.5])
    st.start()
    st.on_command((1.0, 2.0), time.time_ns())
    st.step(clock.t)
    st.on_command((3.0, -1.0), time.time_ns())       # as fast as possible: the newest applies
    for _ in range(3):
        clock.t += 0.001
        st.step(clock.t)                             # no new command: stale from the 2nd on
    assert st.k == 4 and st.stats.stale == 1 and st.stats.watchdog_steps == 0
    assert st.stats.overruns == 0 and st.stats.commands == 2    # unpaced: never late
    clock.t += 0.1
    st.check(clock.t)                                # silent for less than the timeout
    assert not st.watchdog_tripped
    assert port.published[-1][1] == reference_run([(1.0, 2.0)] + [(3.0, -1.0)] * 3)
    clock.t += 1.9
    st.check(clock.t)
    assert st.watchdog_tripped
    st.step(clock.t)
    st.check(clock.t + 0.02)                         # still silent: it trips once
    st.step(clock.t)
    assert st.stats.watchdog_steps == 2
    warnings = [text for level, text in port.log.lines if level == 'warning']
    assert len(warnings) == 1
    assert 'no command for 2003 ms (> watchdog_timeout 900 ms) at k=4' in warnings[0]
    clock.t += 0.25
    st.on_command((1.0, 1.0), time.time_ns())        # the outage ends: reported
    assert st.stats.watchdog_trips == 1
    assert st.stats.last_outage.startswith('2.253 s without commands (tripped at k=4)')
    assert st.stats.commands == 3
    moved = max(abs(a - b) for a, b in zip(st.plant.joint_state()[:2],
                                           st.reaction.q_hold)) * 1e3
    assert f'moved at most {moved:.2f} mrad' in st.stats.last_outage


def test_paced_free_running_after_a_pause_runs_on_from_the_held_answer(monkeypatch):
    st, port, clock = paced(FreeRunningStepper, monkeypatch, lockstep=False,
                            real_time_factor=1.0, safe_command=[0.5, -0.5])
    st.start()
    st.on_command((1.0, 2.0), time.time_ns())
    st.step(clock.t + 0.001)
    assert st.pause() and st.k == 2
    clock.t = 300.0
    st.on_command((3.0, 3.0), time.time_ns())        # the answer to the paused state
    st.resume()
    assert st.tau == (3.0, 3.0) and st.due(st.k) == 300.0 and not st.priming


def test_only_a_paced_free_running_plant_measures_its_period_jitter(monkeypatch):
    for kind, lockstep, want_jitter in ((FreeRunningStepper, False, True),
                                        (LockstepStepper, True, False)):
        st, port, clock = paced(kind, monkeypatch, lockstep=lockstep, real_time_factor=1.0)
        st.start()
        for k in range(4):
            clock.t += 0.002
            st.on_command((1.0, 1.0), time.time_ns())
            if kind is FreeRunningStepper:
                st.step(clock.t)
        assert (st.stats.values()['period_jitter_p50_us'] != 'nan') == want_jitter, kind


def test_a_pause_whose_safe_step_fails_reports_no_step():
    st, port = broken_stepper(ValueError('pushed off the workspace'))
    assert not st.pause() and st.safe_steps_taken == 0 and port.stops == [1]


def test_paced_free_running_counts_the_steps_that_needed_the_safe_command(monkeypatch):
    st, port, clock = paced(FreeRunningStepper, monkeypatch, lockstep=False,
                            real_time_factor=1.0, hold_timeout=0.003)
    st.start()
    st.on_command((1.0, 2.0), time.time_ns())
    clock.t += 0.001
    st.on_command((2.0, 2.0), st.step_wall_ns)       # fresh when step 1 began
    st.step(clock.t)
    assert st.stats.safe_steps == 0
    clock.t += 0.001
    st.on_command((3.0, 3.0), st.step_wall_ns - 10_000_000)   # 10 ms old when it began
    st.step(clock.t)
    assert st.stats.safe_steps == 1


def test_the_timing_of_the_parameters_and_its_immutability():
    """The period is dt / real_time_factor, 0 when as fast as possible (Timing.from_params)."""
    assert Timing.from_params(cfg(real_time_factor=0.0)).period == 0.0
    assert Timing.from_params(cfg(real_time_factor=0.5)).period == 2e-3
    t = Timing.from_params(cfg())
    with pytest.raises(dataclasses.FrozenInstanceError):
        t.rtf = 1.0                                  # retime() is the only way to change it


def test_a_lockstep_plant_has_no_watchdog():
    st, _ = stepper(LockstepStepper)
    st.start()
    assert st.watchdog_tripped is False


def test_a_paced_paired_lockstep_takes_no_command_while_its_state_waits(monkeypatch):
    st, port, clock = paced(LockstepStepper, monkeypatch, real_time_factor=1.0)
    st.start()
    st.on_signals(0, seq=1)
    st.on_command((1.0, 1.0), time.time_ns(), seq=1)   # state 1 computed, not yet due
    assert st.pending_publish
    st.on_command((5.0, 5.0), time.time_ns(), seq=2)
    assert st.stats.unexpected == 1 and st._cmds == []


def test_a_sequence_number_unknown_on_one_side_pairs_with_any():
    st, port = stepper(LockstepStepper)
    st.start()
    st.on_signals(0, seq=None)                        # a middleware without the count
    st.on_command((1.0, 1.0), time.time_ns(), seq=7)
    assert st.k == 1
    st.on_signals(1, seq=9)
    st.on_command((2.0, 2.0), time.time_ns(), seq=None)
    assert st.k == 2 and st.stats.unexpected == 0


def test_a_paused_free_running_plant_trips_no_watchdog(monkeypatch):
    st, port, clock = paced(FreeRunningStepper, monkeypatch, lockstep=False,
                            watchdog_timeout=0.05)
    st.start()
    st.on_command((1.0, 1.0), time.time_ns())
    assert st.pause()
    clock.t += 10.0
    st.check(clock.t)
    assert not st.watchdog_tripped


def test_free_running_resumed_without_an_answer_primes_again(monkeypatch):
    st, port, clock = paced(FreeRunningStepper, monkeypatch, lockstep=False,
                            watchdog_timeout=0.05)
    st.start()
    st.on_command((1.0, 1.0), time.time_ns())
    clock.t += 1.0
    st.check(clock.t)
    assert st.watchdog_tripped and st.pause()
    n = len(port.published)
    st.resume()
    assert st.priming and not st.watchdog_tripped and len(port.published) == n + 1
    k = st.k
    assert port.published[-1][0] == k                    # state k again, held
    st.on_wake(clock.t + 1.0)                            # no step until its command
    assert st.k == k and len(port.published) == n + 1


def test_free_running_resumed_at_step_one_keeps_the_runs_wall_origin(monkeypatch):
    st, port, clock = paced(FreeRunningStepper, monkeypatch, lockstep=False,
                            real_time_factor=1.0)
    st.start()
    st.on_command((1.0, 1.0), time.time_ns())        # the run's wall origin: t = 100 s
    assert st.pause() and st.k == 1
    clock.t = 300.0
    st.on_command((2.0, 2.0), time.time_ns())
    st.resume()
    assert st.t_wall0 == 100.0 and st.due(st.k) == 300.0


def test_a_free_running_command_before_the_start_starts_no_clock():
    st, port = stepper(FreeRunningStepper, lockstep=False, real_time_factor=1.0)
    st.on_command((1.0, 1.0), time.time_ns())
    assert port.deadlines == [] and not st.priming and st.plant.k == 0


def test_a_command_arriving_mid_step_applies_from_the_next_substep(monkeypatch):
    """Two substeps of 0.5 ms: arrived 0.25 ms in, it drives the second; 0.75 ms in, neither."""
    def state_after(offset_ms):
        st, port, clock = paced(FreeRunningStepper, monkeypatch, lockstep=False,
                                real_time_factor=1.0, hold_timeout=10.0, substeps=2)
        st.start()
        st.on_command((1.0, 2.0), time.time_ns())
        clock.t += 0.001
        st.step(clock.t)
        st.on_command((30.0, 30.0), st.step_wall_ns + int(offset_ms * 1e6))
        clock.t += 0.001
        st.step(clock.t)
        return port.published[-1][1]
    late, early = state_after(0.75), state_after(0.25)
    assert late == reference_run([(1.0, 2.0), (1.0, 2.0)], substeps=2)
    assert early != late and early != reference_run([(1.0, 2.0), (30.0, 30.0)], substeps=2)


def test_free_running_starts_its_wall_clock_at_the_first_command(monkeypatch):
    st, port, clock = paced(FreeRunningStepper, monkeypatch, lockstep=False,
                            real_time_factor=1.0)
    st.start()
    clock.t = 105.0                                  # state 0 was held 5 s
    st.on_command((1.0, 1.0), time.time_ns())
    assert st.t_wall0 == 105.0 and st.due(1) == 105.001


def test_an_outage_report_gives_how_far_the_arm_moved_in_mrad(monkeypatch):
    st, port, clock = paced(FreeRunningStepper, monkeypatch, lockstep=False,
                            watchdog_timeout=0.05, watchdog_action='torque',
                            safe_command=[80.0, 20.0])
    st.start()
    st.on_command((0.0, 0.0), time.time_ns())
    clock.t += 1.0
    st.check(clock.t)
    q0 = st.plant.joint_state()[:2]
    for _ in range(100):
        st.step(clock.t)
    moved = max(abs(a - b) for a, b in zip(st.plant.joint_state()[:2], q0))
    st.on_command((0.0, 0.0), time.time_ns())
    assert moved > 0.01                              # rad: tens of mrad
    assert f'the arm moved at most {moved * 1e3:.2f} mrad' in st.stats.last_outage


def test_as_fast_as_possible_the_newest_of_several_commands_applies(monkeypatch):
    st, port, clock = paced(FreeRunningStepper, monkeypatch, lockstep=False,
                            real_time_factor=0.0)
    st.start()
    st.on_command((1.0, 2.0), time.time_ns())
    for tau in ((5.0, 5.0), (-3.0, 1.0)):
        st.on_command(tau, time.time_ns())
    clock.t += 0.001
    st.step(clock.t)
    assert st.tau == (-3.0, 1.0) and port.published[-1][1] == reference_run([(-3.0, 1.0)])


def test_a_step_one_and_a_half_periods_late_is_an_overrun(monkeypatch):
    st, port, clock = paced(FreeRunningStepper, monkeypatch, lockstep=False,
                            real_time_factor=1.0)
    st.start()
    st.on_command((1.0, 2.0), time.time_ns())        # due(1) = 100.001
    st.step(100.001 + 0.0005)
    assert st.stats.overruns == 0
    st.step(100.002 + 0.0015)
    assert st.stats.overruns == 1
