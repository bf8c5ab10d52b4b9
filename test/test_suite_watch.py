"""
Suite.watch, the one loop that watches a running suite: real processes stand in for the nodes.

It ends when the plant finishes, when a node exits early, on a timeout, or when the plant
never takes its first step; it samples each process from /proc meanwhile.
"""
from __future__ import annotations

import subprocess
import sys
import time

import pytest
from rfnn_control.tools.sim.suite import proc_sample, Suite

pytestmark = pytest.mark.skipif(not sys.platform.startswith('linux'), reason='/proc is Linux')

# holds MB megabytes, says so, then waits for its stdin to close
HOLDER = ('import sys; block = bytearray(int(sys.argv[1]) * 2**20); '
          'print("ready", flush=True); sys.stdin.read()')


def _holder(mb):
    p = subprocess.Popen([sys.executable, '-c', HOLDER, str(mb)], stdin=subprocess.PIPE,
                         stdout=subprocess.PIPE, text=True)
    assert p.stdout.readline().strip() == 'ready'     # its memory is touched by now
    return p


@pytest.fixture
def suite(tmp_path):
    s = Suite(tmp_path, {}, 1.0, env={})
    yield s
    for p in s.procs.values():
        if p.poll() is None:
            p.kill()
        p.wait()


def test_the_watch_ends_with_the_plant_and_samples_every_process(suite):
    suite.procs = {'plant_node': _holder(1), 'controller_node': _holder(80)}
    suite.started_at = time.monotonic()
    ticks = []

    def tick(s):                    # the plant steps, then finishes after a few looks
        ticks.append(s.progress[0])
        s.progress = (len(ticks), 10, 1.0)
        if len(ticks) == 4:
            s.procs['plant_node'].stdin.close()

    seen = suite.watch(sample_every=0.0, on_tick=tick, tick=0.01)
    assert seen.failure is None and seen.node is None
    assert suite.procs['plant_node'].returncode == 0
    ctrl, plant = seen.samples['controller_node'], seen.samples['plant_node']
    assert len(ctrl) >= 4 and len(plant) >= 4
    assert [row[1] for row in ctrl[:4]] == [0, 1, 2, 3]          # the step at each sample
    t = [row[0] for row in ctrl]
    assert t == sorted(t) and 0 <= t[0] <= seen.at_s
    for _, _, cpu, rss, peak in ctrl + plant:
        assert cpu >= 0 and 0 < rss <= peak
    # the 80 MB the controller holds show in its RSS, not in the plant's
    assert min(r[3] for r in ctrl) > 80 * 1024 > max(r[3] for r in plant)


def test_a_node_that_exits_early_ends_the_watch_with_its_name_and_code(suite):
    bad = subprocess.Popen([sys.executable, '-c', 'import sys; sys.exit(3)'])
    suite.procs = {'plant_node': _holder(1), 'controller_node': bad}
    suite.started_at = time.monotonic()
    seen = suite.watch(tick=0.01)
    assert (seen.node, seen.returncode) == ('controller_node', 3)
    assert seen.failure == 'controller_node exited early with code 3'
    assert seen.samples == {}                          # none asked for


def test_a_plant_that_fails_is_a_failure_not_an_end(suite):
    suite.procs = {'plant_node': subprocess.Popen([sys.executable, '-c', 'raise SystemExit(1)'])}
    suite.started_at = time.monotonic()
    seen = suite.watch(tick=0.01)
    assert (seen.node, seen.returncode) == ('plant_node', 1)


def test_a_run_over_its_timeout_ends_the_watch(suite):
    suite.procs = {'plant_node': _holder(1)}
    suite.started_at = time.monotonic() - 5.0
    suite.progress = (7, 10, 1.0)
    seen = suite.watch(timeout=2.0, startup_timeout=1.0)      # stepping: no start-up failure
    assert seen.node == 'plant_node' and seen.returncode is None and seen.at_s > 2.0
    assert seen.failure == 'plant_node: the run did not finish within 2 s'


def test_a_plant_that_never_steps_ends_the_watch_after_the_startup_timeout(suite):
    suite.procs = {'plant_node': _holder(1)}
    suite.started_at = time.monotonic() - 5.0
    seen = suite.watch(startup_timeout=1.5)
    assert seen.node == 'plant_node'
    assert seen.failure.startswith('plant_node: the nodes did not find each other within 1.5 s')
    assert "'/joint_states': 2" in seen.failure               # what the plant waits for


def test_a_process_that_is_gone_gives_no_sample():
    p = subprocess.Popen([sys.executable, '-c', 'pass'])
    p.wait()
    assert proc_sample(p.pid) is None


def test_a_process_that_exited_but_is_not_reaped_gives_no_sample():
    p = subprocess.Popen([sys.executable, '-c', 'pass'])
    stat = f'/proc/{p.pid}/stat'
    deadline = time.monotonic() + 10
    while open(stat).read().rsplit(')', 1)[1].split()[0] != 'Z':   # a zombie until wait()
        assert time.monotonic() < deadline, 'the child never exited'
        time.sleep(0.01)
    try:
        assert proc_sample(p.pid) is None
    finally:
        p.wait()
