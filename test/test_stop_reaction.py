"""
The free-running plant's stepper applies the watchdog_action once the watchdog trips.

Without ROS: the stepper with a recording stand-in for the node (as in
test_plant_logic.py) on a fake clock; the plant's step function is watched.
"""
import numpy as np
import pytest
from rfnn_control.core import params as P
from rfnn_control.core.system import make_plant
from rfnn_control.ros.plant.stats import LoopStats
from rfnn_control.ros.plant.stepping import FreeRunningStepper, Timing
from ros_support import FakeClock


class Port:
    """The node's side of a stepper: publications and log lines only."""

    def __init__(self, clock):
        self.lines, self.clock = [], clock

    def publish_state(self):
        return self.clock.time_ns()

    def wake_at(self, when):
        pass

    def logger(self):
        return self

    def warning(self, text):
        self.lines.append(text)

    info = warning


def tripped_stepper(action, **over):
    """Return a free-running stepper past one command and tripped, and its step calls."""
    c = dict(P.load_config()['plant_node'], lockstep=False, real_time_factor=1.0,
             watchdog_action=action, **over)
    c = P.validate('plant_node', c)
    clock = FakeClock()
    port = Port(clock)
    plant = make_plant(c, P.load_cases())
    calls = []
    real_step = plant.step
    plant.step = lambda *a: (calls.append(a), real_step(*a))[1]
    st = FreeRunningStepper(plant, c['dt'], None, Timing.from_params(c), LoopStats(), port,
                            clock)
    st.start()
    st.on_command((0.0, 0.0), clock.time_ns())
    step(st)
    clock.advance(1.0)                      # a second without commands
    st.check(clock.monotonic())
    assert st.watchdog_tripped
    return st, port, calls, c


def step(st):
    """Step when the step is due on the stepper's clock."""
    st.clock.advance(st.timing.period)
    st.step(st.clock.monotonic())


def test_hold_is_applied_at_the_tripped_position_and_logged():
    st, port, calls, c = tripped_stepper('hold')
    q_trip = st.plant.joint_state()[:2]
    assert any('a position hold at q = ' in t for t in port.lines), port.lines
    k_trip, moved = st.k, 0.0
    kp, kd, lim = np.array(c['hold_kp']), np.array(c['hold_kd']), c['effort_limit']
    for _ in range(5):
        q1, q2, v1, v2 = st.plant.joint_state()
        moved = max(moved, abs(q1 - q_trip[0]), abs(q2 - q_trip[1]))
        step(st)
        # the drive's position hold: Kp (q* - q) - Kd qdot, clipped to the effort limit
        expect = np.clip(kp * (np.array(q_trip) - (q1, q2)) - kd * np.array((v1, v2)), -lim, lim)
        assert np.allclose(calls[-1][0], expect, rtol=1e-12, atol=0.0), (calls[-1], expect)
    q1, q2 = st.plant.joint_state()[:2]
    moved = max(moved, abs(q1 - q_trip[0]), abs(q2 - q_trip[1]))
    assert 0.0 < moved < 1e-3               # held: it moves, but barely
    st.on_command((1.0, 2.0), st.clock.time_ns())      # commands return: the hold ends
    assert not st.watchdog_tripped
    # the outage is reported: when, how long, how far the arm moved
    assert st.stats.watchdog_trips == 1 and st.stats.values()['watchdog_trips'] == '1'
    assert f'tripped at k={k_trip}' in st.stats.last_outage
    assert f'at most {moved * 1e3:.2f} mrad' in st.stats.last_outage
    assert any('commands resumed' in t and 's without commands' in t for t in port.lines)


@pytest.mark.parametrize('action', ['torque', 'brake'])
def test_torque_applies_safe_command_brake_stops_the_joints(action):
    st, port, calls, c = tripped_stepper(action, safe_command=[0.5, -0.5])
    for _ in range(20):
        step(st)
    if action == 'torque':
        assert calls[-1] == ((0.5, -0.5),)
        assert any('safe_command [0.5, -0.5]' in t for t in port.lines)
    else:
        assert max(abs(v) for v in st.plant.joint_state()[2:]) < 1e-6
        assert any('joint brakes' in t for t in port.lines)
