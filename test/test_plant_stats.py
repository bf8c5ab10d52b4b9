"""
The plant's latency window (ros/plant/stats.py, docs/nodes.md "Latency").

The plant remembers the publication times of its last 4096 published states: the
answer to an older state is not timed, however soon it comes (4096 states are 4.1 s at
1 kHz, so a lagging answer is dropped before the 10 s rule would drop it).
"""
from rfnn_control.ros.plant.stats import LoopStats

WINDOW = 4096       # docs/nodes.md


def _published(n, t0=10**18, period_ns=10**6):
    s = LoopStats()
    for k in range(n):
        s.published(k, t0 + k * period_ns, 1e-3)
    return s, t0 + n * period_ns


def test_the_answer_to_the_oldest_remembered_state_is_timed():
    s, now = _published(WINDOW + 1)          # state 0 has left the window, state 1 has not
    s.answered(1, now)
    v = s.values()
    assert s.latency_all[0] == 1
    assert float(v['latency_max_us']) == (now - (10**18 + 10**6)) * 1e-3   # 4.096 s


def test_the_answer_to_a_state_older_than_the_window_is_not_timed():
    s, now = _published(WINDOW + 1)
    s.answered(0, now)                       # 4.097 s after state 0: under 10 s, but gone
    assert s.latency_all[0] == 0 and s.values()['latency_mean_us'] == 'nan'
    s, now = _published(WINDOW)              # 4096 states: state 0 is still remembered
    s.answered(0, now)
    assert s.latency_all[0] == 1
