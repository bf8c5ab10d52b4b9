"""
The stamp -> step rule (interfaces.py) and the bag grid that uses it, with jittered stamps.

A node stamps state k with t_k = k dt exactly, but a foreign publisher, a clock that is
not the sim clock or a re-stamped bag does not: every consumer recovers the step as
round(stamp / dt), so a stamp anywhere strictly within half a step of t_k is step k,
whatever dt is (not only 1 ms, and not only stamps on the grid).
"""
from types import SimpleNamespace

from hypothesis import given, settings, strategies as st
import numpy as np

from rfnn_control.bag import grid
from rfnn_control.interfaces import (BASE_FRAME, CLOCK, JOINT_STATES, POINT, SIGNALS, stamp_of,
                                     step_ns, step_of, step_of_ns, steps_of_ns, TRAJECTORY)

# periods a config could hold: 1 ms, coarser and finer ones, and ones not dividing 1 s
PERIODS = st.sampled_from([1e-3, 2e-3, 5e-4, 1.25e-3, 7e-4, 3.3e-3, 1e-2, 1e-4])


def _jitter(dt_ns):
    """Offsets strictly inside half a step (a tie at exactly dt/2 is no one's step)."""
    half = (dt_ns - 1) // 2
    return st.integers(-half, half)


def _stamp(ns):
    sec, nanosec = divmod(ns, 1_000_000_000)
    return SimpleNamespace(sec=sec, nanosec=nanosec)


@settings(max_examples=300, deadline=None)
@given(dt=PERIODS, k=st.integers(1, 10**8), data=st.data())
def test_every_stamp_within_half_a_step_of_t_k_is_step_k(dt, k, data):
    dt_ns = step_ns(dt)
    assert dt_ns == round(dt * 1e9)
    ns = k * dt_ns + data.draw(_jitter(dt_ns))
    sec, nanosec = divmod(ns, 1_000_000_000)
    assert step_of(_stamp(ns), dt_ns) == k
    assert step_of_ns(sec, nanosec, dt_ns) == k
    assert steps_of_ns([ns], dt_ns).tolist() == [k]
    # the exact stamp of step k round-trips
    assert step_of(_stamp(sum(x * f for x, f in zip(stamp_of(k, dt_ns), (10**9, 1)))),
                   dt_ns) == k


@settings(max_examples=100, deadline=None)
@given(dt=PERIODS, data=st.data())
def test_steps_of_many_stamps_at_once_equal_the_scalar_rule(dt, data):
    dt_ns = step_ns(dt)
    ks = data.draw(st.lists(st.integers(1, 10**7), min_size=1, max_size=30))
    ns = [k * dt_ns + data.draw(_jitter(dt_ns)) for k in ks]
    got = steps_of_ns(np.array(ns, dtype=np.int64), dt_ns)
    assert got.dtype == np.int64 and got.tolist() == ks
    assert [step_of_ns(*divmod(x, 10**9), dt_ns) for x in ns] == ks


def _state(ns, values):
    return SimpleNamespace(header=SimpleNamespace(stamp=_stamp(ns)), name=['joint1', 'joint2'],
                           position=values, velocity=values, effort=values)


def _signals(ns, value):
    return SimpleNamespace(header=SimpleNamespace(stamp=_stamp(ns)), name=['y1_1'],
                           position=[value], velocity=[], effort=[])


def _point(ns, x):
    return SimpleNamespace(header=SimpleNamespace(stamp=_stamp(ns), frame_id=BASE_FRAME),
                           point=SimpleNamespace(x=x, y=0.0, z=-x))   # (x_d, 0, y_d)


def _trajectory(ns, offsets, values):
    points = [SimpleNamespace(time_from_start=_stamp(off), positions=[v, -v], velocities=[v, v],
                              accelerations=[]) for off, v in zip(offsets, values)]
    return SimpleNamespace(header=SimpleNamespace(stamp=_stamp(ns)),
                           joint_names=['joint1', 'joint2'], points=points)


@settings(max_examples=120, deadline=None)
@given(dt=PERIODS, data=st.data())
def test_the_bag_grid_puts_jittered_stamps_on_their_steps(dt, data):
    """States, signals, points, /clock and reference points land on round(stamp / dt)."""
    dt_ns = step_ns(dt)
    k0 = data.draw(st.integers(1, 10**6))
    ks = sorted(set(data.draw(st.lists(st.integers(0, 40), min_size=1, max_size=25))))
    cols = grid.Columns()
    for log, i in enumerate(ks):
        k = k0 + i
        cols.add(JOINT_STATES, log, _state(k * dt_ns + data.draw(_jitter(dt_ns)), [i, 2.0 * i]))
        cols.add(SIGNALS, log, _signals(k * dt_ns + data.draw(_jitter(dt_ns)), 3.0 * i))
        cols.add(POINT, log, _point(k * dt_ns + data.draw(_jitter(dt_ns)), 4.0 * i))
        cols.add(CLOCK, log, SimpleNamespace(clock=_stamp(k * dt_ns + data.draw(_jitter(dt_ns)))))
    # one reference chunk: a point's time is the chunk's stamp plus its time_from_start;
    # the stamp may be off by up to a step, each point's time by less than half a step
    shift = data.draw(st.integers(-dt_ns, dt_ns))
    stamp = k0 * dt_ns + shift
    offsets = [i * dt_ns - shift + data.draw(_jitter(dt_ns)) for i in ks]
    cols.add(TRAJECTORY, len(ks), _trajectory(stamp, offsets, [5.0 * i for i in ks]))
    data_, k, timing, _ = grid.assemble(cols, dt, [])
    assert k[0] == k0 + ks[0] and k[-1] == k0 + ks[-1]
    rows = np.array(ks) - ks[0]
    want = np.full(len(k), np.nan)
    for name, scale in (('q_1', 1.0), ('q_2', 2.0), ('y1_1', 3.0), ('xref', 4.0),
                        ('qref_1', 5.0)):
        want[:] = np.nan
        want[rows] = scale * np.array(ks)
        assert np.array_equal(data_[name], want, equal_nan=True), name
    assert timing[CLOCK]['k'].tolist() == [k0 + i for i in ks]
    assert timing[JOINT_STATES]['k'].tolist() == [k0 + i for i in ks]
    # the holes between stamps, found from the same rule
    gaps = [(g[1], g[2], g[3]) for g in grid.find_gaps(cols, dt) if g[0] == JOINT_STATES]
    steps = [k0 + i for i in ks]
    holes = [(a, b) for a, b in zip(steps, steps[1:]) if b - a > 1]
    want_gaps = [('stamps', a * dt, b * dt) for a, b in holes if b - a > grid.GAP_STEPS]
    assert [g for g in gaps if g[0] == 'stamps'] == want_gaps
    assert sum(g[0] == 'short' for g in gaps) == any(b - a <= grid.GAP_STEPS for a, b in holes)
