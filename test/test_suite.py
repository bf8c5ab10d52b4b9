"""
End to end: rfnn sim as four processes, and a colcon build.

End to end: `rfnn sim` as four processes, the bag opened with rosbags; and
a colcon build of the package whose installed executables start.
"""
from __future__ import annotations

import os
from pathlib import Path
import shutil
import subprocess
import sys
import time

import numpy as np
import pytest

pytest.importorskip('rclpy')
rosbags = pytest.importorskip('rosbags')

from rfnn_control.core.simulation import simulate  # noqa: E402
from rosbags.rosbag2 import Reader  # noqa: E402
from rosbags.typesys import get_types_from_msg, get_typestore, Stores  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
BIN = Path(sys.executable).parent
STEPS = 300

CONTRACT = {
    '/clock': 'rosgraph_msgs/msg/Clock',
    '/joint_states': 'sensor_msgs/msg/JointState',
    '/effort_controller/commands': 'std_msgs/msg/Float64MultiArray',
    '/reference/joint_trajectory': 'trajectory_msgs/msg/JointTrajectory',
    '/reference/point': 'geometry_msgs/msg/PointStamped',
    '/rfnn_controller/signals': 'sensor_msgs/msg/JointState',
    '/plant/diagnostics': 'diagnostic_msgs/msg/DiagnosticArray',
    '/plant/true_signals': 'sensor_msgs/msg/JointState',
}


def env_of(domain):
    return dict(os.environ, ROS_DOMAIN_ID=str(domain))


def test_rfnn_sim_end_to_end(tmp_path, ros_domain):
    out = tmp_path / 'run'
    proc = subprocess.run(
        [str(BIN / 'rfnn'), 'sim', '--case', 'I', '--controller', 'RFNN_WDFO', '--reference',
         'circle', '--duration', str(STEPS / 1000), '--out', str(out), '--quiet',
         '--domain-id', str(ros_domain), '--startup-timeout', '60'],
        capture_output=True, text=True, timeout=180)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert 'RMS tracking error joint 1' in proc.stdout

    store = get_typestore(Stores.ROS2_JAZZY)
    msgs = {}
    with Reader(out) as reader:
        types = {c.topic: c.msgtype for c in reader.connections}
        for topic, mtype in CONTRACT.items():
            assert types.get(topic) == mtype, (topic, types.get(topic))
        for c in reader.connections:
            # the recorded schema is a complete ros2msg definition rosbags can parse
            assert c.msgdef.data and get_types_from_msg(c.msgdef.data.split('\n' + '=' * 80)[0],
                                                        c.msgtype)
        for c, t, raw in reader.messages():
            msgs.setdefault(c.topic, []).append(store.deserialize_cdr(raw, c.msgtype))
    # one message per step on every per-step topic, with consecutive stamps; a lockstep
    # plant sends its waiting state again to a node that joins after 0.2 s (docs/nodes.md;
    # seen once under load: a late use_sim_time /clock reader at state 0), and says so
    again = max(int(kv.value) for m in msgs['/plant/diagnostics'] for st in m.status
                for kv in st.values if kv.key == 'republished_states')
    for topic in ('/joint_states', '/plant/true_signals', '/rfnn_controller/signals'):
        ks = [round((m.header.stamp.sec * 10**9 + m.header.stamp.nanosec) / 1e6)
              for m in msgs[topic]]
        lead = again if topic.startswith('/plant') or topic == '/joint_states' else 0
        assert ks[lead:] == list(range(STEPS + 1)) and set(ks[:lead]) <= {0}, topic
    msgs['/joint_states'] = msgs['/joint_states'][again:]
    assert len(msgs['/clock']) == STEPS + 1 + again
    assert len(msgs['/effort_controller/commands']) == STEPS + 1
    n_points = len(msgs['/reference/point'])
    assert n_points == 100 * len(msgs['/reference/joint_trajectory']) >= STEPS + 1

    # a lockstep run through four processes is the in-process simulator, to the bit
    ref = simulate('I', 'RFNN_WDFO', STEPS / 1000)
    q = np.array([m.position for m in msgs['/joint_states']])
    qd = np.array([m.velocity for m in msgs['/joint_states']])
    assert np.array_equal(q[:, 0], ref['q_1']) and np.array_equal(q[:, 1], ref['q_2'])
    assert np.array_equal(qd[:, 0], ref['qd_1']) and np.array_equal(qd[:, 1], ref['qd_2'])


def test_rfnn_sim_runs_the_ros2_control_config_on_the_project_plant(tmp_path, ros_domain):
    """
    config/ros2_control.yaml (time_base clock, limits, the approach) on the project's plant.

    Before, the controller took the plant's sim time 0 for a clock not yet started,
    ignored state 0, and the lockstep plant waited for its command until it gave up.
    Now a state stamped near 0 starts the clock; the run is the in-process
    simulation of the same config (to rounding: the clock base computes t from
    integer nanoseconds), and its bag is read on the controller's reference time.
    """
    from rfnn_control.bag.reader import read_bag
    from rfnn_control.core import params as P

    out, files = tmp_path / 'run', [ROOT / 'config' / 'paper.yaml',
                                    ROOT / 'config' / 'ros2_control.yaml']
    proc = subprocess.run(
        [str(BIN / 'rfnn'), 'sim', '--params-file', str(files[1]), '--duration', '1.5',
         '--out', str(out), '--quiet', '--domain-id', str(ros_domain)],
        capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-3000:]
    rec = read_bag(out)
    assert rec.clock['reference_time_from'] == 't_ref' and rec.clock['runs'][0]['t0_ns'] == 0
    ref = simulate('I', 'RFNN_WDFO', 1.5, config=P.load_config(files))
    d = rec.data
    assert len(rec.k) == len(ref.t) == 1501
    for name in ('q_1', 'q_2', 'qd_1', 'qd_2'):
        # a step with no state in the bag shows as NaN: name the steps (it happened once)
        gap = rec.k[~np.isfinite(d[name])]
        assert gap.size == 0, f'{name}: no state recorded at steps {gap[:20]} ({gap.size})'
        assert np.max(np.abs(d[name] - ref[name])) < 1e-9, name
    assert np.max(np.abs(d['tau_d_1'] - ref['tau_d_1'])) < 1e-6
    # every command found its step, the limited ones too; after the approach the error
    # the bag gives is the controller's own y1
    assert np.isfinite(d['cmd_1']).all() and rec.clock['commands_limited'] > 0
    after = d['t'] >= 1.0
    assert np.array_equal(d['qref_1'][after] - d['q_1'][after], d['y1_1'][after])


def _copy_source(dst: Path):
    dst.mkdir(parents=True)
    for name in ('setup.py', 'setup.cfg', 'package.xml'):
        shutil.copy2(ROOT / name, dst / name)
    for name in ('resource', 'config', 'rfnn_control'):
        shutil.copytree(ROOT / name, dst / name,
                        ignore=shutil.ignore_patterns('__pycache__', '*.pyc'))


def test_colcon_build_installs_runnable_nodes(tmp_path, ros_domain):
    colcon = BIN / 'colcon'
    if not colcon.exists():
        pytest.skip('colcon is not installed')
    _copy_source(tmp_path / 'src' / 'rfnn_control')
    env = dict(os.environ)
    env['PATH'] = f"{BIN}{os.pathsep}{env.get('PATH', '')}"
    proc = subprocess.run([str(colcon), 'build', '--event-handlers', 'console_direct-'],
                          cwd=tmp_path, env=env, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    inst = tmp_path / 'install' / 'rfnn_control'
    for node in ('plant_node', 'controller_node', 'trajectory_node', 'recorder_node'):
        assert (inst / 'lib' / 'rfnn_control' / node).is_file(), node
    assert (inst / 'share' / 'rfnn_control' / 'package.xml').is_file()
    assert (inst / 'share' / 'rfnn_control' / 'config' / 'paper.yaml').is_file()
    index = inst / 'share' / 'ament_index' / 'resource_index' / 'packages'
    assert (index / 'rfnn_control').is_file()

    # the installed executables start (and stop at a bad parameter, naming it).
    # The venv's editable install of the source tree would shadow the installed
    # copy, so its finder is dropped: this runs the colcon-installed code.
    site = next(inst.glob('lib/python*/site-packages'))
    env['PYTHONPATH'] = f"{site}{os.pathsep}{env.get('PYTHONPATH', '')}"
    env['AMENT_PREFIX_PATH'] = str(inst)
    env['ROS_DOMAIN_ID'] = str(ros_domain)

    def run_installed(node, *args):
        script = inst / 'lib' / 'rfnn_control' / node
        boot = ('import sys, runpy; sys.meta_path = [f for f in sys.meta_path '
                "if 'editable' not in getattr(f, '__module__', '')]; "
                "sys.argv = sys.argv[1:]; runpy.run_path(sys.argv[0], run_name='__main__')")
        return subprocess.run([sys.executable, '-c', boot, str(script), *args], env=env,
                              cwd=tmp_path, capture_output=True, text=True, timeout=60)

    cfg = inst / 'share' / 'rfnn_control' / 'config' / 'paper.yaml'
    run = run_installed('plant_node', '--ros-args', '--params-file', str(cfg),
                        '-p', 'plant_node:case:=IV')
    assert run.returncode == 2, run.stderr
    assert "'case'" in run.stderr and 'IV' in run.stderr
    run = run_installed('controller_node', '--ros-args', '-p', 'Lambda1:=[1.0]')
    assert run.returncode == 2 and "'Lambda1'" in run.stderr, run.stderr
    run = run_installed('recorder_node', '--no-such-option')
    assert run.returncode == 2 and '--no-such-option' in run.stderr, run.stderr
    boot = ('import sys; sys.meta_path = [f for f in sys.meta_path '
            "if 'editable' not in getattr(f, '__module__', '')]; "
            'import rfnn_control.ros.parameters as c; print(c.__file__); print(c.config_dir())')
    probe = subprocess.run([sys.executable, '-c', boot], env=env, cwd=tmp_path,
                           capture_output=True, text=True, timeout=60)
    code_file, config = probe.stdout.split()
    assert code_file.startswith(str(site)), probe.stdout + probe.stderr
    assert Path(config).is_dir()


def test_recorder_records_late_topics_and_survives_sigkill(tmp_path, ros_domain):
    """
    Check that recorder records late topics and survives sigkill.

    Raw recording of a topic that appears after the recorder started; a
    SIGKILL leaves an MCAP whose complete prefix the project's reader reads.
    """
    import signal

    import rclpy
    from ros_support import OutputLines, spin_until
    from std_msgs.msg import String

    from rfnn_control.bag import reader as bagio

    out = tmp_path / 'bag'
    rec = subprocess.Popen([sys.executable, '-m', 'rfnn_control.ros.recorder_node', '-o',
                            str(out), '--chunk-size', '4096'], env=env_of(ros_domain),
                           stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    log = OutputLines(rec)
    ts = bagio.typestore()

    def recorded():
        """Return the /late_topic texts of the bag's readable prefix, as it is on disk now."""
        try:
            raw = bagio.open_raw(out)
        except bagio.BagError:
            return []
        return [ts.deserialize_cdr(d, 'std_msgs/msg/String').data
                for topic, _, _, d in raw.messages if topic == '/late_topic']

    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=ros_domain)
    try:
        node = rclpy.create_node('late_talker', context=ctx)
        # the recorder runs (it records its own /rosout) before the topic exists
        spin_until(None, lambda: log.seen('recording /rosout'), 60, 'the recorder')
        # reliable, deep enough for every message: none is overwritten unsent
        pub = node.create_publisher(String, '/late_topic', 1000)
        spin_until(None, lambda: log.seen('recording /late_topic'), 60, 'the late subscription')
        # warm-up messages until one is on disk: the recorder matched this writer
        warm = String(data='warm-up ' + 'x' * 50)
        spin_until(None, lambda: recorded() or pub.publish(warm), 60, 'a warm-up on disk')
        for i in range(400):
            pub.publish(String(data=f'message {i} ' + 'x' * 50))
        # chunks of 4096 bytes hold ~40 messages: all but the open chunk reach the disk
        spin_until(None, lambda: sum(t.startswith('message') for t in recorded()) >= 300, 60,
                   'the messages on disk')
        rec.send_signal(signal.SIGKILL)
        rec.wait(10)
        node.destroy_node()
    finally:
        rclpy.try_shutdown(context=ctx)
        if rec.poll() is None:
            rec.kill()
    raw = bagio.open_raw(out)
    texts = [t for t in recorded() if not t.startswith('warm-up')]
    assert raw.status == 'truncated' and len(texts) >= 300
    assert texts == [f'message {i} ' + 'x' * 50 for i in range(len(texts))]


def test_rfnn_sim_reports_a_failing_node(tmp_path, ros_domain):
    bad = tmp_path / 'bad.yaml'
    bad.write_text('controller_node:\n  ros__parameters:\n    friction_adaptation: oracle\n')
    proc = subprocess.run(
        [str(BIN / 'rfnn'), 'sim', '--duration', '0.2', '--out', str(tmp_path / 'run'), '--quiet',
         '--domain-id', str(ros_domain), '--params-file', str(bad)],
        capture_output=True, text=True, timeout=120)
    # the managed controller refuses to configure; rfnn sim says so with its log
    assert proc.returncode == 1
    assert 'controller_node refused to configure' in proc.stderr, proc.stderr[-3000:]
    assert "configure failed: friction_adaptation 'oracle'" in proc.stderr
    proc = subprocess.run([str(BIN / 'rfnn'), 'sim', '--duration', '0.2', '--quiet',
                           '--out', str(tmp_path / 'run2'), '--case', 'I',
                           '--params-file', str(tmp_path / 'missing.yaml')],
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2 and 'missing.yaml' in proc.stderr


def test_rfnn_sim_free_running_keeps_1khz(tmp_path, ros_domain):
    """
    Check that rfnn sim free running keeps 1khz.

    Realtime: one /joint_states per ms of simulated time, and the plant's
    own count of simulated per wall second (its last diagnostics) at most 1:
    paced by the wall clock, never run as fast as it can (unpaced, 1 s takes
    ~0.3 s here). How closely it keeps time under load is a benchmark figure
    (docs/performance.md), not a test assertion.
    """
    out = tmp_path / 'rt'
    # this test is about the clock, not the control: PD at Λ = 50 rides out the
    # stalls of a shared 2-core host that make the learning controllers diverge
    # in free-running (docs/performance.md), which would end the run early
    gains = tmp_path / 'gains.yaml'
    gains.write_text('controller_node:\n  ros__parameters:\n'
                     '    Lambda1: [50.0, 50.0]\n    Lambda2: [50.0, 50.0]\n')
    proc = subprocess.run(
        [str(BIN / 'rfnn'), 'sim', '--free-running', '--controller', 'PD', '--params-file',
         str(gains), '--duration', '1.0', '--out', str(out),
         '--quiet', '--domain-id', str(ros_domain)], capture_output=True, text=True, timeout=180)
    assert proc.returncode == 0, proc.stderr[-3000:]
    stamps, diags = [], []
    with Reader(out) as reader:
        conns = [c for c in reader.connections
                 if c.topic in ('/joint_states', '/plant/diagnostics')]
        store = get_typestore(Stores.ROS2_JAZZY)
        for c, t, raw in reader.messages(connections=conns):
            m = store.deserialize_cdr(raw, c.msgtype)
            if c.topic == '/joint_states':
                stamps.append(m.header.stamp.sec * 10**9 + m.header.stamp.nanosec)
            else:
                diags += [{kv.key: kv.value for kv in st.values} for st in m.status]
    # a free-running plant re-sends its held state 0 every 0.2 s until a command answers it
    # (docs/nodes.md): copies of state 0 may lead; after them, one state per ms
    first = next(i for i, s in enumerate(stamps) if s != 0) - 1 if any(stamps) else 0
    assert set(stamps[:first]) <= {0}
    assert stamps[first:] == [k * 1_000_000 for k in range(1001)]
    # the plant's last word: every step, at most one simulated second per wall second
    # (state k goes out at its deadline t_0 + k ms, or later)
    last = diags[-1]
    assert last['step'] == '1000' and last['mode'] == 'free-running', last
    assert 0.0 < float(last['sim_s_per_wall_s']) <= 1.0, last


def test_rfnn_bench_refuses_an_output_directory_that_holds_recordings(tmp_path, capsys):
    from rfnn_control.tools.cli import main
    (tmp_path / 'realtime').mkdir()
    (tmp_path / 'realtime' / 'metadata.yaml').write_text('rosbag2_bagfile_information: {}\n')
    assert main(['bench', 'core', '--out', str(tmp_path)]) == 2
    assert str(tmp_path) in capsys.readouterr().err


@pytest.mark.parametrize('prio, expected', [(50, ['--realtime-priority', '49']),
                                            (1, ['--realtime-priority', '1']), (0, [])])
def test_recorder_runs_just_below_the_loop_priority(tmp_path, prio, expected):
    """Under load a normal-priority recorder fell behind; a trajectory node, out of reference."""
    from rfnn_control.tools.sim.suite import Suite
    suite = Suite(tmp_path / 'run', {}, 1.0, dict(os.environ), realtime_priority=prio)
    assert suite.rt_recorder == expected
    # lockstep: the trajectory node at the lowest priority (it runs while the loop waits)
    assert suite.rt_trajectory == (['--realtime-priority', '1'] if prio else [])
    free = Suite(tmp_path / 'free', {'plant_node': {'lockstep': False}}, 1.0, dict(os.environ),
                 realtime_priority=prio)
    assert suite.rt == (['--realtime-priority', str(prio)] if prio else [])
    # free-running: the trajectory node below the recorder (at its priority its 500-point
    # bursts made it lose steps; on the normal scheduler the node starved)
    assert free.rt_trajectory == (['--realtime-priority', str(max(prio - 2, 1))]
                                  if prio else [])


def test_recorder_takes_a_best_effort_publisher_of_a_contract_topic_and_lists_matches(
        tmp_path, ros_domain):
    """
    /joint_states from a best-effort arm (a ros2_control driver may offer it).

    The recorder subscribes the contract's topics reliable before any
    publisher exists; a best-effort publisher cannot match that, so before
    it recorded nothing of such an arm. It now subscribes again with what
    the publishers offer; its --matched-file lists the publishers matched.
    """
    import signal

    import rclpy
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from ros_support import OutputLines, spin_until
    from sensor_msgs.msg import JointState

    from rfnn_control.bag import reader as bagio
    from rfnn_control.tools.sim.suite import unmatched_topics

    out, matched = tmp_path / 'bag', tmp_path / 'matched'
    rec = subprocess.Popen([sys.executable, '-m', 'rfnn_control.ros.recorder_node', '-o',
                            str(out), '--chunk-size', '4096', '--matched-file', str(matched)],
                           env=env_of(ros_domain), stdout=subprocess.PIPE,
                           stderr=subprocess.STDOUT, text=True)
    log = OutputLines(rec)
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=ros_domain)
    try:
        node = rclpy.create_node('best_effort_arm', context=ctx)
        spin_until(None, lambda: log.seen('recording /joint_states'), 60, 'the recorder')
        assert unmatched_topics(matched, ['/joint_states']) == ['/joint_states']
        pub = node.create_publisher(JointState, '/joint_states',
                                    QoSProfile(depth=10,
                                               reliability=ReliabilityPolicy.BEST_EFFORT))
        spin_until(None, lambda: not unmatched_topics(matched, ['/joint_states']), 60,
                   'the recorder to match the best-effort publisher')
        assert log.seen('subscribed again with what the publishers offer')
        # paced as a driver publishes: a burst of 50 overflows a loaded recorder's
        # keep-last queue, which best effort is allowed to do
        for i in range(50):
            msg = JointState(name=['joint1', 'joint2'], position=[float(i), 0.0])
            msg.header.stamp.sec = i
            pub.publish(msg)
            time.sleep(0.005)
        time.sleep(0.2)                    # the last ones in flight
        node.destroy_node()
    finally:
        rclpy.try_shutdown(context=ctx)
        rec.send_signal(signal.SIGINT)
        rec.wait(30)
    ts = bagio.typestore()
    got = [ts.deserialize_cdr(d, 'sensor_msgs/msg/JointState').position[0]
           for topic, _, _, d in bagio.open_raw(out).messages if topic == '/joint_states']
    # best effort on one host: all arrive; at least they are recorded, in order
    assert len(got) >= 40 and got == sorted(got)


def test_rfnn_sim_waits_for_the_recorder_to_match_the_controller_s_publishers(tmp_path):
    """Step 0's command and signals were once missing from a bag (the gate saw subscriptions)."""
    from rfnn_control.tools.sim.suite import Suite, SuiteError, unmatched_topics

    suite = Suite(tmp_path / 'run', {}, 1.0, dict(os.environ), startup_timeout=0.2)
    suite.logs.mkdir(parents=True)
    topics = ['/effort_controller/commands', '/rfnn_controller/signals']
    assert unmatched_topics(suite.matched_file, topics) == topics      # no file yet
    suite.matched_file.write_text('/effort_controller/commands 1\n/rfnn_controller/signals 0\n'
                                  '/joint_states 2\n')
    with pytest.raises(SuiteError, match='rfnn_controller/signals have matched no publisher'):
        suite.wait_recorder_matched()
    suite.matched_file.write_text('/effort_controller/commands 1\n/rfnn_controller/signals 1\n')
    suite.wait_recorder_matched()            # returns at once
