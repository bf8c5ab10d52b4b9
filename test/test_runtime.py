"""
The node runtime: signals of one run_node call never leak into the next.

A process that runs two nodes one after the other (a test, a tool) must see
its first SIGINT of the second run stop that run cleanly, as the first one
did; the handlers in force before run_node are restored after it.
"""
from __future__ import annotations

import subprocess
import sys

import pytest

pytest.importorskip('rclpy')

TWO_RUNS = r"""
import os, signal, time
from types import SimpleNamespace
from rfnn_control.ros import runtime

ended = []

class Loop:
    running = True

    def spin(self):
        os.kill(os.getpid(), signal.SIGINT)       # a user's Ctrl-C while spinning
        end = time.monotonic() + 10
        while self.running and time.monotonic() < end:
            time.sleep(0.01)
        ended.append('stopped' if not self.running else 'timeout')
        return 0

class FakeNode:
    def __init__(self, opts):
        self.loop = Loop()

    def close(self):
        ended.append('closed')

    def destroy_node(self):
        pass

before = signal.getsignal(signal.SIGINT)
codes = []
for run in range(2):
    try:
        codes.append(runtime.run_node(FakeNode, 'fake_node', ['fake_node']))
    except KeyboardInterrupt:
        codes.append('KeyboardInterrupt')
print(codes, ended, signal.getsignal(signal.SIGINT) is before)
"""


def test_second_run_node_in_one_process_stops_cleanly_on_its_first_sigint():
    proc = subprocess.run([sys.executable, '-c', TWO_RUNS], capture_output=True, text=True,
                          timeout=120)
    assert proc.returncode == 0, proc.stderr[-2000:]
    # both runs: the first SIGINT stops the spin, the node is closed, exit code 0
    assert proc.stdout.split('\n')[-2] == \
        "[0, 0] ['stopped', 'closed', 'stopped', 'closed'] True", proc.stdout


def test_shutdown_signals_count_per_instance_and_restore_handlers():
    import signal

    from rfnn_control.ros.runtime import ShutdownSignals

    before = signal.getsignal(signal.SIGINT)
    stopped = []
    with ShutdownSignals() as s:
        s.add(lambda: stopped.append(1))
        s._on_signal(signal.SIGINT, None)
        assert stopped == [1] and s.count == 1
        with pytest.raises(KeyboardInterrupt):      # a second signal interrupts
            s._on_signal(signal.SIGINT, None)
    assert signal.getsignal(signal.SIGINT) is before
    with ShutdownSignals() as s2:
        s2.add(lambda: stopped.append(2))
        s2._on_signal(signal.SIGINT, None)          # a fresh count: a first signal again
    assert stopped == [1, 2]


SIGTERM_WHILE_BUILDING = r"""
import os, signal
from rfnn_control.ros import runtime

ended = []

class Loop:
    running = True

    def spin(self):
        ended.append('spun' if self.running else 'not spun')
        return 0

class SlowNode:
    def __init__(self, opts):
        os.kill(os.getpid(), signal.SIGTERM)      # rfnn sim stopping a recorder still starting
        self.loop = Loop()
        ended.append('built')

    def close(self):
        ended.append('closed')

    def destroy_node(self):
        pass

print(runtime.run_node(SlowNode, 'slow_node', ['slow_node']), ended)
"""


def test_a_signal_while_the_node_is_built_still_closes_it():
    # a recorder SIGTERMed in its constructor once exited 0 with its file unfinished
    proc = subprocess.run([sys.executable, '-c', SIGTERM_WHILE_BUILDING], capture_output=True,
                          text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert proc.stdout.split('\n')[-2] == "0 ['built', 'not spun', 'closed']", proc.stdout


def test_a_pending_signal_stops_the_node_when_it_registers():
    import signal

    from rfnn_control.ros.runtime import ShutdownSignals

    stopped = []
    with ShutdownSignals() as s:
        s._on_signal(signal.SIGTERM, None)          # before the node exists: kept
        assert s.pending and stopped == []
        s.add(lambda: stopped.append(1))
        assert stopped == [1]
        with pytest.raises(KeyboardInterrupt):
            s._on_signal(signal.SIGTERM, None)
