"""
A recording of an arm on its own clock (``time_base: clock``), read and analysed.

The bag is written here message by message, as the project's recorder writes
a run against a ros2_control arm: wall-clock stamps with jitter, a period of
1.25 ms against dt = 1 ms, a gripper joint first and the arm's joints in
another order, the commands in the effort controller's order (joint2,
joint1), some changed by the output limits, three runs of the reference (a
fault and a re-activation, then a reset that steps the stamps back). Every
expected value is computed here from the same construction, the reference
with the controller's own ``ReferenceBuffer``: the reader must put each state
at its reference time (docs/analysis.md, "Recordings of an arm on its own
clock"). The end-to-end recording of the foreign arm is in
test/test_ros2_control.py.
"""
from __future__ import annotations

import json

import numpy as np
import pytest
from rfnn_control import interfaces as ifc
from rfnn_control.analysis.report import analyze_recording
from rfnn_control.bag.export import export_bag
from rfnn_control.bag.reader import open_raw, read_bag, typestore
from rfnn_control.core import params as P
from rfnn_control.core.trajectories import make_reference
from rfnn_control.ros.controller.references import ReferenceBuffer
from rfnn_control.tools.animate import load_motion
from rfnn_control.tools.cli import main
import yaml

CONFIG = P.load_config([P.default_config_dir() / 'paper.yaml',
                        P.default_config_dir() / 'ros2_control.yaml'],
                       {'controller_node': {'command_joints': ['joint2', 'joint1']}})
DT_NS = 1_000_000
PERIOD = 1_250_000                       # the arm's period (ns): 800 Hz, not 1 / dt
S0 = 1_797_000_000_000_123_457           # wall-clock stamp of the first state
N_A, N_B = 1200, 800                     # states before and after the reset
RESET_BACK = 1_000_000_000     # segment B starts at S0 + 1 s: 0.5 s back, after run 2 began
RUNS = ((40, 600), (700, 1200), (1250, 2000))   # answered state ranges (index)
NAMES = ['gripper_joint', 'joint2', 'joint1']
CHUNK = 500


def _refs():
    ref = make_reference(CONFIG['trajectory_node'])
    buf = ReferenceBuffer(DT_NS)
    buf.add({k: ref.sample(k * 1e-3) for k in range(3000)})
    return ref, buf


class Arm:
    """The construction: states, answers, commands, diagnostics (ns, walls)."""

    def __init__(self, t_ref=True):
        rng = np.random.default_rng(3)
        n = N_A + N_B
        i = np.arange(n)
        jit = rng.integers(-100_000, 100_000, n)
        self.stamp = np.where(i < N_A, S0 + i * PERIOD,
                              S0 + RESET_BACK + (i - N_A) * PERIOD) + jit
        self.wall = S0 + 5_000_000 + i * PERIOD + jit // 2          # publish times
        self.q = np.column_stack([-0.14 + 0.01 * np.sin(i / 100), 2.35 + 0.01 * np.cos(i / 100)])
        self.ref, self.buf = _refs()
        self.run_of = np.full(n, -1)
        self.tau = np.full(n, np.iinfo(np.int64).min)
        self.answered = {}        # state index -> (tau ns, y1, tau_d, command sent)
        for r, (a, b) in enumerate(RUNS):
            t0 = int(self.stamp[a])
            end = RUNS[r + 1][0] if r + 1 < len(RUNS) else n
            for j in range(a, end):
                if r == 1 and j >= N_A:
                    break                       # after the reset: run 2 is over
                self.run_of[j], self.tau[j] = r, int(self.stamp[j]) - t0
                if j < b and j % 7 != 3:
                    s = self.buf.at(int(self.tau[j]))
                    y1 = (s.q[0] - self.q[j, 0], s.q[1] - self.q[j, 1])
                    tau_d = (10.0 + self.q[j, 0], -3.0 + self.q[j, 1])
                    sent = (tau_d[0] - 1.0 if len(self.answered) % 50 == 7 else tau_d[0],
                            tau_d[1])
                    self.answered[j] = (int(self.tau[j]), y1, tau_d, sent)
        # the reset's states before run 3 answers belong to run 3 (reference time < 0)
        for j in range(N_A, RUNS[2][0]):
            self.run_of[j], self.tau[j] = 2, int(self.stamp[j]) - int(self.stamp[RUNS[2][0]])
        self.t_ref = t_ref
        self.fault_wall = int(self.wall[610])

    def messages(self):
        """Yield (topic, type, log ns, publish ns, message) as a recorder gets them."""
        ts = typestore()
        T = ts.types
        Time = T['builtin_interfaces/msg/Time']

        def time(ns):
            return Time(sec=int(ns // 10**9), nanosec=int(ns % 10**9))

        def header(ns):
            return T['std_msgs/msg/Header'](stamp=time(ns), frame_id='')

        def js(ns, names, pos):
            return T['sensor_msgs/msg/JointState'](
                header=header(ns), name=names, position=np.asarray(pos, dtype=float),
                velocity=np.zeros(len(pos)), effort=np.zeros(len(pos)))

        def chunks(log, wall):
            P_ = T['trajectory_msgs/msg/JointTrajectoryPoint']
            Dur = T['builtin_interfaces/msg/Duration']
            for k0 in range(0, 3000, CHUNK):
                pts = []
                for i in range(CHUNK):
                    s = self.ref.sample((k0 + i) * 1e-3)
                    pts.append(P_(positions=np.asarray(s.q), velocities=np.asarray(s.qd),
                                  accelerations=np.asarray(s.qdd), effort=np.zeros(0),
                                  time_from_start=Dur(sec=0, nanosec=i * DT_NS)))
                yield (ifc.TRAJECTORY, 'trajectory_msgs/msg/JointTrajectory', log, wall,
                       T['trajectory_msgs/msg/JointTrajectory'](
                           header=header(k0 * DT_NS), joint_names=['joint1', 'joint2'],
                           points=pts))

        def cmd(values):
            return T['std_msgs/msg/Float64MultiArray'](
                layout=T['std_msgs/msg/MultiArrayLayout'](dim=[], data_offset=0),
                data=np.asarray(values, dtype=float))

        def diag(fault, wall):
            KV, St = T['diagnostic_msgs/msg/KeyValue'], T['diagnostic_msgs/msg/DiagnosticStatus']
            pairs = (('time_base', 'clock'), ('fault', fault), ('commands', '1'),
                     ('time_jumps', '0'))
            vals = [KV(key=k, value=v) for k, v in pairs]
            return T['diagnostic_msgs/msg/DiagnosticArray'](header=header(wall), status=[
                St(level=2 if fault else 0, name='controller_node: control', message='',
                   hardware_id='/controller_node', values=vals)])

        names = list(ifc.SIGNAL_NAMES) + ([ifc.REFERENCE_TIME_SIGNAL] if self.t_ref else [])
        yield from chunks(int(self.stamp[0]), int(self.wall[0]) - 10**9)
        for j in range(len(self.stamp)):
            st, w = int(self.stamp[j]), int(self.wall[j])
            if j in (RUNS[1][0], RUNS[2][0]):    # re-sent as the reference time went to 0
                yield from chunks(st, w - 100_000)
            yield (ifc.JOINT_STATES, 'sensor_msgs/msg/JointState', st, w,
                   js(st, NAMES, [0.0, self.q[j, 1], self.q[j, 0]]))
            if j == 600:                          # the fault: the safe command, no signals
                yield (ifc.COMMANDS, 'std_msgs/msg/Float64MultiArray', st, w + 100_000,
                       cmd([0.0, 0.0]))
            if j == 300 or j == 610:
                yield (ifc.ROS_DIAGNOSTICS, 'diagnostic_msgs/msg/DiagnosticArray', st, w + 1,
                       diag('' if j == 300 else 'stale_state: no valid state on joint_states '
                            'for 0.501 s since the last one (state_timeout 0.500 s)', w))
            if j in self.answered:
                tau, y1, tau_d, sent = self.answered[j]
                yield (ifc.COMMANDS, 'std_msgs/msg/Float64MultiArray', st, w + 150_000,
                       cmd([sent[1], sent[0]]))               # joint2, joint1
                values = dict.fromkeys(ifc.SIGNAL_NAMES, 0.0)
                values.update(y1_1=y1[0], y1_2=y1[1], tau_d_1=tau_d[0], tau_d_2=tau_d[1])
                pos = [values[n] for n in ifc.SIGNAL_NAMES] + ([tau / 1e9] if self.t_ref else [])
                yield (ifc.SIGNALS, 'sensor_msgs/msg/JointState', st, w + 200_000,
                       js(st, names, pos))

    def write(self, path, config=True):
        from mcap.writer import CompressionType, Writer
        ts = typestore()
        with open(path, 'wb') as f:
            w = Writer(f, compression=CompressionType.NONE)
            w.start(profile='ros2', library='rfnn tests')
            if config:
                w.add_metadata('rfnn_control', {'config': yaml.safe_dump(CONFIG)})
            channels = {}
            for topic, mtype, log, wall, msg in self.messages():
                if topic not in channels:
                    msgdef = ts.generate_msgdef(mtype, ros_version=2)[0]
                    sid = w.register_schema(mtype, 'ros2msg', msgdef.encode())
                    channels[topic] = w.register_channel(topic, 'cdr', sid)
                w.add_message(channels[topic], log, bytes(ts.serialize_cdr(msg, mtype)), wall)
            w.finish()
        return path


@pytest.fixture(scope='module')
def arm():
    return Arm()


@pytest.fixture(scope='module')
def bag(arm, tmp_path_factory):
    return arm.write(tmp_path_factory.mktemp('clock') / 'arm.mcap')


@pytest.fixture(scope='module')
def rec(bag):
    return read_bag(bag)


def _rows(rec, arm, idx):
    """Return the grid rows of states ``idx``: round(axis / step) of their axis times."""
    step = int(round(rec.dt * 1e9))
    zero = int(arm.stamp[RUNS[0][0]])
    back = int(arm.stamp[N_A - 1] - arm.stamp[N_A]) + PERIOD       # the reset, stitched
    axis = np.where(np.asarray(idx) < N_A, arm.stamp[idx] - zero,
                    arm.stamp[idx] - zero + back)
    return np.round(axis / step).astype(np.int64) - int(rec.k[0])


def test_the_time_base_is_the_reference_time_from_t_ref_on_the_arm_s_own_period(rec, arm):
    c = rec.clock
    assert c['reference_time_from'] == 't_ref' and c['restarts'] == 2
    assert [r['t0_ns'] for r in c['runs']] == [int(arm.stamp[a]) for a, _ in RUNS]
    assert c['resets_of_the_stamps'] == 1
    # 1.25 ms is not dt: the grid steps by the arm's period, one row per state
    assert c['step_s'] == pytest.approx(1.25e-3) and rec.dt == pytest.approx(1.25e-3)
    assert np.isfinite(rec.data['q_1']).sum() == N_A + N_B
    assert any('not dt = 1 ms: the grid steps by 1.25 ms' in n for n in rec.notes)
    p = c['state_period']
    assert p['median_ms'] == pytest.approx(1.25, abs=0.01) and p['stalls']['count'] == 0
    # joints by name among a gripper's, q1 is joint1
    rows = _rows(rec, arm, np.arange(N_A + N_B))
    assert np.array_equal(rec.data['q_1'][rows], arm.q[:, 0])
    assert np.array_equal(rec.data['q_2'][rows], arm.q[:, 1])


def test_each_state_gets_the_reference_of_its_run_at_its_exact_reference_time(rec, arm):
    idx = np.arange(N_A + N_B)
    rows = _rows(rec, arm, idx)
    t = rec.data['t'][rows]
    assert np.all(np.diff(t) > 0) and t[RUNS[0][0]] == 0.0    # continuous through the reset
    for j in idx[::7]:
        got = rec.data['qref_1'][rows[j]]
        if arm.tau[j] < 0 or arm.run_of[j] < 0:
            assert np.isnan(got), j                 # before its run started: no reference
        else:
            assert got == arm.buf.at(int(arm.tau[j])).q[0], j
    # the fault's aftermath (states 600-699, unanswered) is still run 1's time
    assert rec.data['qref_2'][rows[650]] == arm.buf.at(int(arm.tau[650])).q[1]
    # the reset's states before run 3 answers: run 3's, reference time < 0
    assert np.isnan(rec.data['qref_1'][rows[N_A + 10]])


def test_on_every_answered_state_the_error_is_the_controller_s_y1_to_the_bit(rec, arm):
    js = np.array(sorted(arm.answered))
    rows = _rows(rec, arm, js)
    d = rec.data
    y1 = np.array([arm.answered[j][1] for j in js])
    assert np.array_equal(d['qref_1'][rows] - d['q_1'][rows], y1[:, 0])
    assert np.array_equal(d['qref_2'][rows] - d['q_2'][rows], y1[:, 1])
    assert np.array_equal(np.round(d['t_ref'][rows] * 1e9), [arm.answered[j][0] for j in js])


def test_commands_in_joint_order_answer_their_state_even_when_the_limits_changed_them(rec, arm):
    js = np.array(sorted(arm.answered))
    rows = _rows(rec, arm, js)
    sent = np.array([arm.answered[j][3] for j in js])
    assert np.array_equal(rec.data['cmd_1'][rows], sent[:, 0])
    assert np.array_equal(rec.data['cmd_2'][rows], sent[:, 1])
    limited = int(np.sum(sent[:, 0] != [arm.answered[j][2][0] for j in js]))
    assert limited > 10 and rec.clock['commands_limited'] == limited
    # the safe command answers no state; every other command one
    assert any('1 of' in n and 'could not be assigned' in n for n in rec.notes), rec.notes


def test_the_report_gives_timing_latency_and_the_fault_on_the_arm_s_time(rec, arm, tmp_path):
    m = analyze_recording(rec, tmp_path / 'out', transient=0.2)
    c = m['timing']['clock']
    assert c['answered']['answered'] == len(arm.answered)
    assert c['answered']['before_first'] == RUNS[0][0]
    assert c['turnaround_us']['median'] == pytest.approx(200.0)
    (fault,) = m['timing']['controller']['faults']
    assert fault['kind'] == 'stale_state'
    # published at state 610's publish time: that state's time on the axis
    t610 = rec.data['t'][_rows(rec, arm, [610])[0]]
    assert fault['t_s'] == pytest.approx(t610, abs=2e-4)
    assert m['tracking']['joint1']['samples'] > 1000
    text = (tmp_path / 'out' / 'report.md').read_text()
    assert 'Time base clock' in text and 'grid step 1.25 ms' in text
    assert 'Fault stale_state at t = ' in text and '3 run(s)' in text


def test_without_t_ref_the_runs_are_inferred_and_a_re_activation_is_not_seen(tmp_path):
    """An i22 controller sent no t_ref: t0 from the first signal, and at each step back."""
    old = Arm(t_ref=False)
    rec = read_bag(old.write(tmp_path / 'old.mcap'))
    c = rec.clock
    assert c['reference_time_from'] == 'inferred'
    assert [r['t0_ns'] for r in c['runs']] == [int(old.stamp[RUNS[0][0]]),
                                               int(old.stamp[RUNS[2][0]])]
    assert any('inferred' in n and 're-activation' in n for n in rec.notes)
    rows = _rows(rec, old, np.arange(RUNS[2][0], N_A + N_B, 11))
    want = [old.buf.at(int(old.tau[j])).q[0] for j in range(RUNS[2][0], N_A + N_B, 11)]
    assert np.array_equal(rec.data['qref_1'][rows], want)     # after the reset: right again


def test_wall_clock_stamps_without_a_clock_mode_controller_are_named(tmp_path):
    old = Arm(t_ref=False)
    rec = read_bag(old.write(tmp_path / 'bare.mcap', config=False))
    assert rec.clock is None
    assert any('wall-clock time' in n and 'Recordings of an arm on its own clock' in n
               for n in rec.notes)


def test_animate_and_export_take_the_time_base_too(bag, arm, tmp_path):
    motion = load_motion(bag)
    assert np.all(np.diff(motion['t']) > 0)
    assert np.isfinite(motion['e']).sum() > 2 * len(arm.answered)
    out = export_bag(bag, tmp_path / 'export')
    assert out['counts'][ifc.TF] == N_A + N_B
    # the reference (stamped from 0 in reference time) is logged among the states, not
    # in 1970: the exported bag spans the run
    logs = {}
    for topic, _, log, _ in open_raw(tmp_path / 'export').messages:
        logs.setdefault(topic, []).append(log)
    lo, hi = min(logs[ifc.JOINT_STATES]), max(logs[ifc.JOINT_STATES])
    assert lo <= min(logs[ifc.TRAJECTORY]) and max(logs[ifc.TRAJECTORY]) <= hi


def test_rfnn_analyze_and_export_of_a_clock_bag_from_the_command_line(bag, arm, tmp_path, capsys):
    """``rfnn analyze`` (defaults, figures) and ``rfnn export`` of the clock-mode bag."""
    out = tmp_path / 'out'
    assert main(['analyze', str(bag), '--out', str(out)]) == 0
    assert str(out / 'report.md') in capsys.readouterr().out
    m = json.loads((out / 'metrics.json').read_text(), parse_constant=lambda c: pytest.fail(c))
    assert m['timing']['clock']['restarts'] == 2 and m['run']['dt_s'] == pytest.approx(1.25e-3)
    assert m['tracking']['joint1']['rms_after_transient'] > 0
    # the recorded approach_time (1 s) is longer than the default transient (0.5 s): said
    assert any('approach_time 1 s' in n and '--transient 1' in n for n in m['notes'])
    assert m['figures'] and all((out / f).stat().st_size > 10_000 for f in m['figures'].values())
    quiet = tmp_path / 'quiet'
    assert main(['analyze', str(bag), '--out', str(quiet), '--transient', '1.0',
                 '--no-figures']) == 0
    m = json.loads((quiet / 'metrics.json').read_text())
    assert not any('approach_time' in n for n in m['notes'])
    assert main(['export', str(bag), '--out', str(tmp_path / 'export')]) == 0
    # the copy keeps each message's publish time: read across the reset as the original
    copy, orig = read_bag(tmp_path / 'export'), read_bag(bag)
    assert copy.clock['runs'] == orig.clock['runs'] and copy.clock['restarts'] == 2
    for name in ('q_1', 'qref_1', 'y1_2', 'cmd_1', 'cmd_2', 't_ref'):
        assert np.array_equal(copy.data[name], orig.data[name], equal_nan=True), name
