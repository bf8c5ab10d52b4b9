"""
Reliability end to end (issue 6): the suite as processes.

Reliability end to end (issue 6): the suite as processes, the controller
and then the trajectory node SIGKILLed and restarted mid-run, the recorder
SIGKILLed at the end; and the recorder stopped with SIGTERM.
"""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

pytest.importorskip('rclpy')
pytest.importorskip('rosbags')

from rfnn_control import interfaces as ifc  # noqa: E402
from rfnn_control.bag import reader as bagio  # noqa: E402
from rfnn_control.tools.cli import main  # noqa: E402
from rfnn_control.tools.sim import suite as S  # noqa: E402
from ros_support import OutputLines, retried  # noqa: E402
from ros_support import spin_until as _spin_until  # noqa: E402

DURATION = 0.9     # simulated s; lockstep paced at the wall clock


def _kill(p):
    if p is not None and p.poll() is None:
        p.kill()
        p.wait(10)


def _wait(cond, timeout, what):
    _spin_until(None, cond, timeout, what)


def _progress_lines(suite, n):
    """Wait for ``n`` more progress lines of the plant (every 0.25 s); return the last."""
    seen = [suite.progress]

    def more():
        if suite.progress is not seen[-1]:      # a line makes a new tuple
            seen.append(suite.progress)
        return len(seen) > n
    _wait(more, 60, f'{n} progress lines of the plant')
    return seen[-1]


def _steps_on_disk(out):
    """Return the /joint_states steps of the bag's readable prefix, as it is on disk now."""
    try:
        return [int(round(bagio.stamp_ns(m.header.stamp) / 1e6))
                for m in _decoded(out, '/joint_states')]
    except bagio.BagError:
        return []


@retried()
def test_controller_killed_and_restarted_mid_run(tmp_path, capsys, ros_domain):
    out = tmp_path / 'run'
    n_end = round(DURATION * 1000)
    ov = {'plant_node': {'case': 'I', 'lockstep': True, 'real_time_factor': 1.0,
                         'command_timeout': 30.0}}
    suite = S.Suite(out, ov, DURATION, S.environment(ros_domain), [], {'case': 'I'})
    # small chunks: the SIGKILLed recorder at the end loses at most the last 16 KiB
    spawn = suite._spawn
    suite._spawn = lambda node, extra, rp, stdout=None: spawn(
        node, extra + (['--chunk-size', '16384'] if node == 'recorder_node' else []), rp, stdout)
    new_ctrl = None
    try:
        suite.start()
        _wait(lambda: suite.progress[0] >= 150 or suite.failed(), 90,
              'the run never reached k=150')
        assert suite.failed() is None
        suite.procs['controller_node'].send_signal(signal.SIGKILL)
        suite.procs['controller_node'].wait(10)
        k_kill = _progress_lines(suite, 2)[0]          # the second line after the kill
        # lockstep: the plant waits (a command already on its way may still land)
        assert _progress_lines(suite, 2)[0] <= k_kill + 1
        log = open(suite.logs / 'controller_node.restart.log', 'w', encoding='utf-8')
        new_ctrl = subprocess.Popen(S.node_command('controller_node', {}, (), ['--autostart']),
                                    env=suite.env,
                                    stdout=log, stderr=log, stdin=subprocess.DEVNULL,
                                    start_new_session=True)
        suite.procs['controller_node'] = new_ctrl
        # then the trajectory node: killed, restarted, it resumes at the clock's chunk
        _wait(lambda: suite.progress[0] >= k_kill + 150 or suite.failed(), 90,
              "the run did not resume after the controller's restart")
        suite.procs['trajectory_node'].send_signal(signal.SIGKILL)
        suite.procs['trajectory_node'].wait(10)
        log2 = open(suite.logs / 'trajectory_node.restart.log', 'w', encoding='utf-8')
        suite.procs['trajectory_node'] = subprocess.Popen(
            S.node_command('trajectory_node', {}), env=suite.env, stdout=log2, stderr=log2,
            stdin=subprocess.DEVNULL, start_new_session=True)
        _wait(lambda: suite.procs['plant_node'].poll() is not None, 90, 'the plant never finished')
        assert suite.procs['plant_node'].returncode == 0, suite.log_tail('plant_node')
        # on disk up to the chunk still open (16 KiB: ~13 steps of every topic)
        _wait(lambda: max(_steps_on_disk(out), default=0) >= n_end - 50, 60,
              'the recording on disk')
        suite.procs['recorder_node'].send_signal(signal.SIGKILL)
        suite.procs['recorder_node'].wait(10)
    finally:
        for p in suite.procs.values():
            _kill(p)
        suite.stop_all()
    plant_log = (suite.logs / 'plant_node.log').read_text()
    traj_log = (suite.logs / 'trajectory_node.restart.log').read_text()
    assert 'resuming at chunk' in traj_log, traj_log[-2000:]
    assert 'republishing state' in plant_log, plant_log[-2000:]

    rec = bagio.read_bag(out)
    assert rec.status == 'truncated'                  # the recorder was SIGKILLed
    ks = sorted({int(round(bagio.stamp_ns(m.header.stamp) / 1e6))
                 for m in _decoded(out, '/joint_states')})
    assert ks == list(range(len(ks))) and ks[-1] >= n_end - 50   # the run went on, no step lost
    sig = _decoded(out, '/rfnn_controller/signals')
    sk = sorted({int(round(bagio.stamp_ns(m.header.stamp) / 1e6)) for m in sig})
    assert sk[-1] > k_kill + 250
    # the bag marks the gap: receive time, as the lockstep plant waited
    gaps = [g for g in rec.gaps if g[1] == 'receive' and g[0] == '/joint_states']
    assert gaps and gaps[0][3] - gaps[0][2] > 1.0, rec.gaps
    assert any('gap from' in n for n in rec.notes)
    rc = main(['analyze', str(out), '--out', str(tmp_path / 'a'), '--no-figures'])
    err = capsys.readouterr().err
    assert rc == 0 and 'truncated' in err and 'gap from' in err, err[-3000:]


def _decoded(out, topic):
    raw = bagio.open_raw(out)
    ts = bagio.typestore()
    return [ts.deserialize_cdr(d, t) for tp, t, _, d in raw.messages if tp == topic]


def test_recorder_sigterm_leaves_a_complete_bag(tmp_path, ros_domain):
    from rosbags.rosbag2 import Reader

    env = S.environment(ros_domain)
    out = tmp_path / 'bag'
    rec = subprocess.Popen([sys.executable, '-m', 'rfnn_control.ros.recorder_node', '-o',
                            str(out)], env=env, stdout=subprocess.PIPE,
                           stderr=subprocess.STDOUT, text=True, start_new_session=True)
    log = OutputLines(rec)
    import rclpy
    from std_msgs.msg import String
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=ros_domain)
    try:
        _wait(lambda: log.seen('recording /rosout'), 60, 'the recorder never started')
        # a topic found by the recorder's periodic discovery: it spins (its handlers are set)
        node = rclpy.create_node('sigterm_probe', context=ctx)
        pub = node.create_publisher(String, '/sigterm_probe', 10)
        _wait(lambda: log.seen('recording /sigterm_probe'), 60, 'the recorder never spun')
        rec.send_signal(signal.SIGTERM)
        rec.wait(20)
        text = log.text()
        node.destroy_publisher(pub)
        node.destroy_node()
    finally:
        _kill(rec)
        rclpy.try_shutdown(context=ctx)
    assert rec.returncode == 0, text
    assert 'wrote' in text
    with Reader(out) as reader:                        # summary and footer: complete
        assert reader.message_count == sum(1 for _ in reader.messages())
    assert bagio.open_raw(out).status in ('complete', 'empty')


def test_recorder_unwritable_output_exits_nonzero_with_path_and_error(tmp_path, ros_domain):
    blocker = tmp_path / 'file'
    blocker.write_text('x')
    proc = subprocess.run([sys.executable, '-m', 'rfnn_control.ros.recorder_node', '-o',
                           str(blocker / 'bag')], env=S.environment(ros_domain),
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2
    assert str(blocker / 'bag') in proc.stderr and 'Not a directory' in proc.stderr


@retried()
def test_recorder_killed_and_restarted_appends_a_segment_and_the_bag_marks_the_gap(
        tmp_path, ros_domain):
    out = tmp_path / 'run'
    # paced at 0.15 of the wall clock: 1 s simulated = 6.7 s, so the run
    # outlasts the recorder's restart (~4 s with discovery)
    ov = {'plant_node': {'case': 'I', 'lockstep': True, 'real_time_factor': 0.15}}
    suite = S.Suite(out, ov, 1.0, S.environment(ros_domain), [], {'case': 'I'})
    spawn = suite._spawn
    suite._spawn = lambda node, extra, rp, stdout=None: spawn(
        node, extra + (['--chunk-size', '16384'] if node == 'recorder_node' else []), rp, stdout)
    try:
        suite.start()
        _wait(lambda: suite.progress[0] >= 100 or suite.failed(), 90,
              'the run never reached k=100')
        assert suite.failed() is None
        # past t = 0.2 s on disk (a chunk of 16 KiB holds ~13 steps)
        _wait(lambda: max(_steps_on_disk(out), default=0) > 200, 60, 'the recording on disk')
        suite.procs['recorder_node'].send_signal(signal.SIGKILL)
        suite.procs['recorder_node'].wait(10)
        k_kill = _progress_lines(suite, 2)[0]           # the plant's step after the kill
        log = open(suite.logs / 'recorder_node.restart.log', 'w', encoding='utf-8')
        suite.procs['recorder_node'] = subprocess.Popen(
            S.node_command('recorder_node', {}, (), ['-o', str(out)]), env=suite.env,
            stdout=log, stderr=log, stdin=subprocess.DEVNULL, start_new_session=True)
        _wait(lambda: suite.procs['plant_node'].poll() is not None, 90, 'the plant never finished')
        assert suite.procs['plant_node'].returncode == 0
        codes = suite.stop_all()                        # SIGINT: the new segment is complete
        assert codes['recorder_node'] == 0, (suite.logs / 'recorder_node.restart.log').read_text()
    finally:
        for p in suite.procs.values():
            _kill(p)
    assert sorted(p.name for p in out.glob('*.mcap')) == ['run_0.mcap', 'run_1.mcap']
    rec = bagio.read_bag(out)
    assert rec.status == 'truncated'                   # segment 0 was cut by the SIGKILL
    ks = sorted({int(round(bagio.stamp_ns(m.header.stamp) / 1e6))
                 for m in _decoded(out, '/joint_states')})
    assert ks[0] == 0 and ks[-1] == 1000               # both segments read, to the end
    stamp_gaps = [g for g in rec.gaps if g[0] == '/joint_states' and g[1] == 'stamps']
    assert len(stamp_gaps) == 1, rec.gaps
    t1, t2 = stamp_gaps[0][2:4]
    # the gap starts near the kill; how long it lasts depends on the host's pace
    # (a loaded CI host runs lockstep well below 0.15 of the wall clock), so the
    # check is that the gap the reader marks is exactly the stamps the bag lacks
    assert 0.2 < t1 <= k_kill * 1e-3, (t1, k_kill)
    k1, k2 = round(t1 * 1e3), round(t2 * 1e3)
    assert set(range(1001)) - set(ks) == set(range(k1 + 1, k2)), (t1, t2)
    assert f'({k2 - k1 - 1} steps missing)' in stamp_gaps[0][4]


def _freeze_mid_run(out, node, seconds, domain, duration=3.0):
    """
    Run freeze mid run.

    A free-running run (config/realtime.yaml, RFNN_WDFO) with ``node``'s
    process frozen (SIGSTOP) for ``seconds`` at t ≈ 1 s; returns the suite,
    with ``suite.frozen`` = (wall ns frozen, wall ns resumed).
    """
    from rfnn_control.core import params as P
    suite = S.Suite(out, {'plant_node': {'case': 'I'}}, duration,
                    S.environment(domain),
                    [P.default_config_dir() / 'realtime.yaml'], {'case': 'I'})
    try:
        suite.start()
        _wait(lambda: suite.progress[0] >= 1000 or suite.failed(), 90,
              'the run never reached t=1 s')
        assert suite.failed() is None
        proc = suite.procs[node]
        os.killpg(proc.pid, signal.SIGSTOP)
        t_stop = time.time_ns()
        time.sleep(seconds)                      # the stall under test, not a barrier
        t_cont = time.time_ns()
        os.killpg(proc.pid, signal.SIGCONT)
        suite.frozen = (t_stop, t_cont)
        _wait(lambda: suite.procs['plant_node'].poll() is not None, 60, 'the plant never finished')
        assert suite.procs['plant_node'].returncode == 0, suite.log_tail('plant_node')
        suite.stop_all()
    finally:
        for p in suite.procs.values():
            _kill(p)
        suite.stop_all()
    return suite


def _tracking_after(rec, t):
    from rfnn_control.analysis.metrics import compute_metrics, recording_data
    tracking = compute_metrics(recording_data(rec), transient=t)['tracking']
    return ([tracking[f'joint{j}']['rms_after_transient'] for j in (1, 2)],
            [tracking[f'joint{j}']['max_abs'] for j in (1, 2)])


def test_free_running_plant_stalled_catches_up_without_opening_the_loop(tmp_path, ros_domain):
    """
    Check that free running plant stalled catches up without opening the loop.

    The plant itself frozen for 0.3 s: it is behind the wall clock when it
    wakes and catches up at most max_catch_up (2x) real time, so the
    controller keeps answering. (Racing through the 300 late steps at once
    handed the controller a burst of states and diverged in 1 run of 2.)
    """
    out = tmp_path / 'run'
    _freeze_mid_run(out, 'plant_node', 0.3, ros_domain)
    rec = bagio.read_bag(out)
    ks = [int(round(bagio.stamp_ns(m.header.stamp) / 1e6)) for m in _decoded(out, '/joint_states')]
    assert ks == list(range(3001))
    after, peak = _tracking_after(rec, 2.5)
    # a loop opened by a burst diverges (~rad); the host's own stalls of the controller
    # cost up to ~1 mrad rms on a loaded 2-core host (1.2e-3 seen), as in the test below
    assert max(peak) < 0.2 and max(after) < 5e-3, (peak, after)


def test_free_running_loop_rides_out_a_stalled_controller(tmp_path, ros_domain):
    """
    Check that free running loop rides out a stalled controller.

    Realtime (config/realtime.yaml, RFNN_WDFO): the controller process is
    frozen (SIGSTOP) for 0.3 s mid-run, as a loaded host does. The plant keeps
    its clock, applies the safe command once the last command is older than
    hold_timeout, and the loop recovers when the controller wakes. (Host stalls
    during the run only add to the frozen time; the in-process study of the
    same rule, test_transport.py, covers stalls up to 0.4 s.)
    """
    out = tmp_path / 'run'
    duration = 3.0
    suite = _freeze_mid_run(out, 'controller_node', 0.3, ros_domain, duration)
    rec = bagio.read_bag(out)
    js = _decoded(out, '/joint_states')
    ks = [int(round(bagio.stamp_ns(m.header.stamp) / 1e6)) for m in js]
    assert ks == list(range(int(duration * 1000) + 1))     # the clock never stopped
    # the plant bridged the stall, with the safe command once the last command was older
    # than hold_timeout and with the stop reaction once the watchdog tripped, and said so
    diag = _decoded(out, '/plant/diagnostics')

    def most(key):
        return max(int(kv.value) for d in diag for s in d.status for kv in s.values
                   if kv.key == key)
    # the states the plant published while the controller was frozen (their publish
    # times, the wall clock; the log times are the sim clock): ~300 when the host let the
    # plant keep time, fewer on a loaded one
    t_stop, t_cont = suite.frozen
    frozen_ks = [round(ifc.cdr_stamp_ns(d) / 1e6)
                 for tp, _, _, d, t in bagio.open_raw(out, publish=True).messages
                 if tp == '/joint_states' and t_stop <= t <= t_cont]
    n_frozen = len(frozen_ks)
    assert n_frozen >= 20, n_frozen              # the plant went on while the controller slept
    bridged = most('safe_command_steps') + most('watchdog_steps')
    assert bridged >= 0.8 * n_frozen, (bridged, n_frozen)
    assert most('watchdog_steps') > 0
    assert 'watchdog: no command' in (suite.logs / 'plant_node.log').read_text()
    # and the loop recovered: tracking over the last 0.5 s, 1.2 s after the stall
    after, _ = _tracking_after(rec, 2.5)
    assert max(after) < 5e-3, after
    # the recording's timing replays in-process: the stall shows as skipped states
    from rfnn_control.tools.experiments.transport import recorded_latency
    lat = recorded_latency(out)
    # the freeze: the states published meanwhile went unanswered, at least half of them
    # (waking, the controller answers the newest of what it has taken, a few times over
    # while its backlog arrives: two such answers split the 306 of one run in three)
    unanswered = int(np.sum(~np.isfinite(lat[frozen_ks])))
    print(f'frozen for {(t_cont - t_stop) * 1e-9:.3f} s: {n_frozen} states published, '
          f'{unanswered} of them unanswered, {bridged} bridged')
    assert len(lat) == len(ks) and unanswered >= 0.5 * n_frozen, (unanswered, n_frozen)
    assert np.median(lat[np.isfinite(lat)]) < 0.01
