"""
A free-running plant re-sends its held state 0 until a command answers it (ros/plant/stepping.py).

/joint_states is volatile: a controller started after the plant never saw state 0, so the
plant publishes it again every REPUBLISH_AFTER of silence (docs/reliability.md), not while
paused, and never once a command has come. Fake monotonic clock (test_plant_logic.paced).
"""
import time
from types import SimpleNamespace

from rfnn_control.core.system import make_plant
from rfnn_control.ros.plant import stepping
from rfnn_control.ros.plant.stats import LoopStats
from rfnn_control.ros.plant.stepping import FreeRunningStepper, Timing
from test_plant_logic import _files, cfg, paced, Port

AFTER = stepping.REPUBLISH_AFTER


def test_free_running_re_sends_state_0_after_each_silence_until_it_is_answered(monkeypatch):
    st, port, clock = paced(FreeRunningStepper, monkeypatch, lockstep=False,
                            real_time_factor=1.0)
    st.start()                                       # state 0 at t = 100 s
    sent = len(port.published)
    clock.t = 100.0 + 0.5 * AFTER
    st.check(clock.t)                                # not yet a silence of AFTER
    assert st.stats.republished == 0 and len(port.published) == sent
    clock.t = 100.0 + 1.5 * AFTER
    st.check(clock.t)                                # re-sent, once
    assert st.stats.republished == 1 and len(port.published) == sent + 1
    assert port.published[-1][0] == 0
    st.check(clock.t)                                # just re-sent: not again
    assert st.stats.republished == 1
    st.paused = True
    clock.t += 2.0 * AFTER
    st.check(clock.t)                                # paused: nothing
    assert st.stats.republished == 1
    st.paused = False
    st.check(clock.t)
    assert st.stats.republished == 2
    st.on_command((1.0, 2.0), time.time_ns())        # answered: no more re-sends
    clock.t += 3.0 * AFTER
    st.check(clock.t)
    assert st.stats.republished == 2


def test_the_re_sends_are_spaced_on_the_injected_clock():
    # the stepper's clock is a parameter: an object of another kind than the time module
    # must space the re-sends (resend() read time.monotonic() directly)
    now = SimpleNamespace(t=5.0)
    clock = SimpleNamespace(monotonic=lambda: now.t)
    c = cfg(lockstep=False, real_time_factor=1.0)
    port = Port()
    st = FreeRunningStepper(make_plant(c, _files()[1]), c['dt'], None, Timing.from_params(c),
                            LoopStats(), port, clock=clock)
    port.stepper = st
    st.start()
    now.t = 5.0 + 1.5 * AFTER
    st.check(now.t)
    assert st.stats.republished == 1
    now.t += 0.5 * AFTER                          # half a silence after the re-send: not again
    st.check(now.t)
    assert st.stats.republished == 1
    now.t += AFTER
    st.check(now.t)
    assert st.stats.republished == 2
