"""
The columns a bag is read into, against the rule written as a loop over messages.

docs/analysis.md: a message's values go to the step its stamp gives; of
messages with the same step the last received wins; a JointState's effort at
k is the torque of the step ending at t_k (row k-1); a command goes to the
step of the next controller signal carrying its τd.
"""
from types import SimpleNamespace

from hypothesis import given, settings, strategies as st
import numpy as np

from rfnn_control.bag import grid
from rfnn_control.interfaces import COMMANDS, JOINT_STATES, SIGNALS

DT = 1e-3


def _state(k, values):
    stamp = SimpleNamespace(sec=k // 1000, nanosec=(k % 1000) * 10**6)
    return SimpleNamespace(header=SimpleNamespace(stamp=stamp), name=['joint1', 'joint2'],
                           position=values, velocity=values[::-1], effort=values)


@settings(max_examples=60, deadline=None)
@given(st.lists(st.tuples(st.integers(0, 30), st.integers(0, 40),
                          st.lists(st.floats(-5, 5), max_size=3)), min_size=1, max_size=40))
def test_states_last_received_wins_and_effort_is_a_step_earlier(msgs):
    cols = grid.Columns()
    for k, log, values in msgs:
        cols.add(JOINT_STATES, log, _state(k, values))
    data, ks, _, _ = grid.assemble(cols, DT, [])
    kmin = min(k for k, _, _ in msgs)
    ref = {f'{n}_{j}': np.full(len(ks), np.nan) for n in ('q', 'qd', 'tau') for j in (1, 2)}
    for k, _, values in sorted(msgs, key=lambda m: (m[0], m[1])):      # stable, as received
        i = k - kmin
        for j in (0, 1):
            if j < len(values):
                ref[f'q_{j + 1}'][i] = values[j]
                if i >= 1:
                    ref[f'tau_{j + 1}'][i - 1] = values[j]
            if j < len(values[::-1]):
                ref[f'qd_{j + 1}'][i] = values[::-1][j]
    assert ks[0] == kmin and ks[-1] == max(k for k, _, _ in msgs)
    for name, col in ref.items():
        assert np.array_equal(data[name], col, equal_nan=True), name


@settings(max_examples=60, deadline=None)
@given(st.lists(st.tuples(st.integers(0, 50), st.floats(-1, 1)), max_size=30))
def test_assign_is_the_loop_it_replaces(pairs):
    idx = np.array([i for i, _ in pairs], dtype=np.int64)
    vals = np.array([v for _, v in pairs])
    got, want = np.full(51, np.nan), np.full(51, np.nan)
    grid.assign(got, idx, vals)
    for i, v in pairs:
        want[i] = v
    assert np.array_equal(got, want, equal_nan=True)


def _signal(k, tau_d):
    stamp = SimpleNamespace(sec=0, nanosec=k * 10**6)
    return SimpleNamespace(header=SimpleNamespace(stamp=stamp),
                           name=['y1_1', 'tau_d_1', 'tau_d_2'],
                           position=[0.0, *tau_d], velocity=[], effort=[])


def test_a_command_goes_to_the_signal_with_its_tau_d_even_when_states_were_skipped():
    cols = grid.Columns()
    for k in range(10):
        cols.add(JOINT_STATES, k * 10, _state(k, [0.1 * k, 0.0]))
    answered = [0, 1, 2, 5, 6, 9]                  # a lagging controller skipped 3, 4, 7, 8
    for k in answered:
        cols.add(SIGNALS, k * 10 + 3, _signal(k, [float(k), -float(k)]))
        cols.add(COMMANDS, k * 10 + 4, SimpleNamespace(data=[float(k), -float(k)]))
    notes = []
    data, _, timing, _ = grid.assemble(cols, DT, notes)
    assert data['_cmd_matching'] == "by the τd of the controller's stamped signals"
    assert timing[COMMANDS]['k'].tolist() == answered
    want = np.full(10, np.nan)
    want[answered] = answered
    assert np.array_equal(data['cmd_1'], want, equal_nan=True)
    assert any('6 commands for 10 states' in n for n in notes)


def test_commands_are_taken_in_receive_order_whatever_order_the_file_holds():
    """A salvaged file is read in write order; the commands' order is their receive time."""
    def columns(order):
        cols = grid.Columns()
        for k in range(6):
            cols.add(JOINT_STATES, k * 10, _state(k, [0.0, 0.0]))
            cols.add(SIGNALS, k * 10 + 3, _signal(k, [float(k), 0.5]))
        for k in order:
            cols.add(COMMANDS, k * 10 + 4, SimpleNamespace(data=[float(k), 0.5]))
        return grid.assemble(cols, DT, [])
    data, _, timing, _ = columns([0, 2, 1, 3, 5, 4])
    ref, _, ref_timing, _ = columns(range(6))
    assert timing[COMMANDS]['k'].tolist() == list(range(6)) == ref_timing[COMMANDS]['k'].tolist()
    assert timing[COMMANDS]['log_ns'].tolist() == [k * 10 + 4 for k in range(6)]
    assert np.array_equal(data['cmd_1'], ref['cmd_1'])
