"""
Recordings on the simulation clock (issue 23), checked by independent readers.

A recording of ``rfnn sim`` (lockstep and free-running), its ``rfnn export``
and the export of a recording made the old way (wall-clock log times, the
reference point in 'world') are read back with rosbags and with the mcap
library: every per-step topic's log time is its header stamp (to the
nanosecond), a command's is the stamp of the state it answers (lockstep: to
the nanosecond; free-running: never before it, within a stated bound), the
latched topics sit at the first state, metadata.yaml's start and duration are
the file's, and every series of the bundled Foxglove layout lies inside the
bag's time range. The live view, read by a client that offers only the old
subprotocol name ``foxglove.websocket.v1``, sends log times that never go back
on any channel and stay on the sim clock, latched messages included.
"""
from __future__ import annotations

import json
import os
from pathlib import Path
import subprocess
import sys
import threading
import time

from hypothesis import given, settings, strategies as st
import numpy as np
import pytest
from rfnn_control import interfaces as ifc
from rfnn_control.bag.export import export_bag
from rfnn_control.bag.reader import read_bag, typestore
from rfnn_control.bag.writer import SimLogClock
import yaml

LAYOUT = Path(__file__).resolve().parents[1] / 'foxglove' / 'rfnn_arm.json'
PER_STEP = (ifc.CLOCK, ifc.JOINT_STATES, ifc.TRUE_SIGNALS, ifc.SIGNALS)
LATCHED = (ifc.ROBOT_DESCRIPTION, ifc.TF_STATIC, ifc.REFERENCE_PATH)
DT_NS = ifc.step_ns(ifc.DEFAULT_DT)
# free-running: a command is logged at the sim time it was sent; the controller
# answers within the step (measured: 1998 of 2000 at 0, 2 at +1 ms, docs/interfaces.md);
# the test allows what the plant's 50 ms watchdog would let pass
FREE_RUNNING_BOUND_NS = 50_000_000


# -- the rule itself, no ROS ------------------------------------------------------
def _clock(k):
    return b'\x00\x01\x00\x00' + (k * DT_NS // 10**9).to_bytes(4, 'little') + \
        (k * DT_NS % 10**9).to_bytes(4, 'little')


def test_stamped_topics_at_their_stamp_others_at_the_clock_sent_before():
    c = SimLogClock()
    assert c.place(ifc.ROBOT_DESCRIPTION, b'urdf', 5) == []      # waits for a clock
    # the first clock places it: sent before any, at t_0 (0, what the sim clock read)
    assert c.place(ifc.CLOCK, _clock(3), 10) == [(b'urdf', 0), (_clock(3), 3 * DT_NS)]
    assert c.place(ifc.JOINT_STATES, _clock(3), 11) == [(_clock(3), 3 * DT_NS)]
    assert c.place(ifc.COMMANDS, b'cmd3', 12) == []             # waits for a later clock
    assert c.place(ifc.CLOCK, _clock(4), 20) == [(b'cmd3', 3 * DT_NS), (_clock(4), 4 * DT_NS)]
    # taken after the clock that followed it (another subscription): placed by when it was sent
    assert c.place(ifc.COMMANDS, b'late', 15) == [(b'late', 3 * DT_NS)]
    assert c.place(ifc.COMMANDS, b'last', 25) == []
    assert c.flush() == [(b'last', 4 * DT_NS)]
    # too short for a stamp, or a negative one (garbled): the clock rule
    assert c.place(ifc.JOINT_STATES, b'\x00\x01', 30) == []
    assert c.place(ifc.JOINT_STATES, b'\x00\x01\x00\x00\xff\xff\xff\xff\x00\x00\x00\x00', 31) \
        == []
    assert [t for _, t in c.flush()] == [4 * DT_NS, 4 * DT_NS]


def _stamp(ns):
    return b'\x00\x01\x00\x00' + (ns // 10**9).to_bytes(4, 'little') + \
        (ns % 10**9).to_bytes(4, 'little')


def test_the_reference_is_at_its_stamp_on_the_sim_clock_and_at_the_clock_on_an_arm_s():
    """time_base clock: the reference time starts at 0, an arm's stamps are wall time."""
    sim = SimLogClock()
    assert sim.place(ifc.TRAJECTORY, _clock(500), 1) == []        # waits for the first clock
    assert sim.flush(before_ns=10) == []                         # ... not for a while only
    assert sim.place(ifc.CLOCK, _clock(0), 5) == [(_clock(500), 500 * DT_NS), (_clock(0), 0)]
    assert sim.place(ifc.POINT, _clock(1500), 6) == [(_clock(1500), 1500 * DT_NS)]
    wall = 1_797_446_450_702_000_000                # joint_state_broadcaster's stamps
    arm = SimLogClock()
    assert arm.place(ifc.TRAJECTORY, _clock(0), 1) == []
    assert arm.place(ifc.JOINT_STATES, _stamp(wall), 5) == [(_clock(0), wall),
                                                            (_stamp(wall), wall)]
    assert arm.place(ifc.POINT, _clock(700), 6) == [(_clock(700), wall)]
    # an export reads in log-time order: before any clock, against its start
    ordered = SimLogClock(ordered=True, start=wall)
    assert ordered.place(ifc.TRAJECTORY, _clock(0), 1) == [(_clock(0), wall)]


def test_a_command_answering_a_state_before_its_clock_is_at_the_state_stamp():
    """The plant sends state k, then /clock t_k; the answer may be sent in between."""
    c = SimLogClock()
    assert c.place(ifc.CLOCK, _clock(4), 10) == [(_clock(4), 4 * DT_NS)]
    assert c.place(ifc.JOINT_STATES, _clock(5), 20) == [(_clock(5), 5 * DT_NS)]
    assert c.place(ifc.COMMANDS, b'cmd5', 21) == []
    assert c.place(ifc.CLOCK, _clock(5), 22) == [(b'cmd5', 5 * DT_NS), (_clock(5), 5 * DT_NS)]


@settings(max_examples=100, deadline=None)
@given(st.lists(st.tuples(st.integers(0, 3), st.booleans()), min_size=1, max_size=40),
       st.randoms(use_true_random=False))
def test_the_log_time_depends_on_when_messages_were_sent_not_on_the_take_order(plan, rng):
    """
    Per topic in order (DDS), topics interleaved in any order: the same log times.

    As in a run, the first clock is t_0 = 0, what the sim clock reads before it.
    """
    sent, clocks, k = 0, [], -1
    streams = {ifc.CLOCK: [], ifc.COMMANDS: []}
    for gap, tick in plan:
        sent += gap + 1
        if tick:
            k += 1
            clocks.append((sent, k))
            streams[ifc.CLOCK].append((sent, _clock(k)))
        else:
            streams[ifc.COMMANDS].append((sent, f'c{sent}'.encode()))
    expected = {}
    for s, data in streams[ifc.COMMANDS]:
        before = [v for t, v in clocks if t <= s]
        expected[data] = before[-1] * DT_NS if before else 0
    queues = {t: list(v) for t, v in streams.items()}
    c, got = SimLogClock(), {}
    while any(queues.values()):
        topic = rng.choice([t for t, q in queues.items() if q])
        s, data = queues[topic].pop(0)
        got.update(c.place(topic, data, s))
    got.update(c.flush())
    assert {d: t for d, t in got.items() if d in expected} == expected


# -- recordings of rfnn sim ---------------------------------------------------------
def _sim_command(out: Path, domain: int, *extra) -> tuple:
    """Return (argv, env) of a 1 s ``rfnn sim`` on ROS domain ``domain``."""
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain), PYTHONUNBUFFERED='1')
    return ([sys.executable, '-m', 'rfnn_control.tools.cli', 'sim', '--quiet', '--duration',
             '1.0', '--out', str(out), '--domain-id', str(domain),
             '--startup-timeout', '120', *extra], env)


def _sim(out: Path, domain: int, *extra) -> subprocess.CompletedProcess:
    argv, env = _sim_command(out, domain, *extra)
    return subprocess.run(argv, env=env, capture_output=True, text=True, timeout=400)


@pytest.fixture(scope='module')
def lockstep(tmp_path_factory, domain_pool):
    out = tmp_path_factory.mktemp('clock') / 'lockstep'
    domain = domain_pool.take()
    proc = _sim(out, domain)
    domain_pool.release(domain)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return out


@pytest.fixture(scope='module')
def free_running(tmp_path_factory, domain_pool):
    base = tmp_path_factory.mktemp('clock')
    gains = base / 'gains.yaml'     # PD at Λ = 50 rides out a loaded host's stalls
    gains.write_text('controller_node:\n  ros__parameters:\n'
                     '    Lambda1: [50.0, 50.0]\n    Lambda2: [50.0, 50.0]\n')
    domain = domain_pool.take()
    proc = _sim(base / 'free', domain, '--free-running', '--controller', 'PD',
                '--params-file', str(gains))
    domain_pool.release(domain)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return base / 'free'


def read_both(path: Path) -> dict:
    """Return {topic: [(log ns, CDR bytes)]} in log-time order, rosbags and mcap agreeing."""
    from mcap.reader import make_reader
    from rosbags.rosbag2 import Reader
    theirs = {}
    with Reader(path) as r:
        for c, t, data in r.messages():
            theirs.setdefault(c.topic, []).append((t, bytes(data)))
    ours = {}
    for f in sorted(path.glob('*.mcap')):
        with open(f, 'rb') as fh:
            for _, ch, m in make_reader(fh).iter_messages(log_time_order=True):
                ours.setdefault(ch.topic, []).append((m.log_time, bytes(m.data)))
    assert {t: sorted(v) for t, v in ours.items()} == {t: sorted(v) for t, v in theirs.items()}
    return theirs


def time_range(path: Path) -> tuple:
    """Return (start, end) of metadata.yaml, checked against the MCAP's own statistics."""
    from mcap.reader import make_reader
    info = yaml.safe_load((path / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    start = info['starting_time']['nanoseconds_since_epoch']
    end = start + info['duration']['nanoseconds']
    stats = []
    for f in sorted(path.glob('*.mcap')):
        with open(f, 'rb') as fh:
            s = make_reader(fh).get_summary().statistics
            stats.append((s.message_start_time, s.message_end_time))
    assert (start, end) == (min(a for a, _ in stats), max(b for _, b in stats))
    return start, end


def check_per_step_topics(msgs: dict) -> list:
    """Every per-step topic's log time is its stamp; return the states' stamps."""
    for topic in PER_STEP:
        assert msgs[topic], topic
        bad = [(t, ifc.cdr_stamp_ns(d)) for t, d in msgs[topic] if t != ifc.cdr_stamp_ns(d)]
        assert not bad, (topic, bad[:5])
    return [ifc.cdr_stamp_ns(d) for _, d in msgs[ifc.JOINT_STATES]]


def command_offsets(msgs: dict) -> np.ndarray:
    """Return each command's log time minus the stamp of the state it answers (ns)."""
    ts = typestore()
    answered = {}     # the controller's τd -> the stamps it was sent for, in order
    for _, d in msgs[ifc.SIGNALS]:
        m = ts.deserialize_cdr(d, ifc.TOPICS[ifc.SIGNALS])
        names = list(m.name)
        tau = tuple(float(m.position[names.index(n)]) for n in ('tau_d_1', 'tau_d_2'))
        answered.setdefault(tau, []).append(ifc.stamp_ns(m.header.stamp))
    out = []
    for t, d in msgs[ifc.COMMANDS]:
        tau = tuple(float(v) for v in ts.deserialize_cdr(d, ifc.TOPICS[ifc.COMMANDS]).data)
        out.append(t - answered[tau].pop(0))
    return np.array(out)


def layout_series() -> list:
    """Return (topic, timestamp method) of every plot series of the bundled layout."""
    found = []

    def walk(node):
        if isinstance(node, dict):
            if 'value' in node and 'timestampMethod' in node:
                found.append((node['value'].split('.')[0], node['timestampMethod']))
            for v in node.values():
                walk(v)
        elif isinstance(node, list):
            for v in node:
                walk(v)
    walk(json.loads(LAYOUT.read_text()))
    assert found
    return found


def check_layout_inside(path: Path, msgs: dict, states: list):
    """Each series' times (as its timestamp method takes them) lie in the bag's range."""
    start, end = time_range(path)
    for topic, method in layout_series():
        assert method in ('receiveTime', 'headerStamp'), method
        times = [t if method == 'receiveTime' else ifc.cdr_stamp_ns(d) for t, d in msgs[topic]]
        assert start <= min(times) and max(times) <= end, (topic, method)
        # and they span the run: from the first state to (about: free-running, the
        # last state may go unanswered) the last
        assert min(times) == states[0] and max(times) >= states[-1] - 100 * DT_NS, topic


def check_latched_at_first_state(msgs: dict, states: list, topics):
    for topic in topics:
        assert msgs[topic], topic
        assert {t for t, _ in msgs[topic]} == {states[0]}, topic


def test_lockstep_recording_is_on_the_sim_clock(lockstep):
    msgs = read_both(lockstep)
    states = check_per_step_topics(msgs)
    assert states == sorted(states) and states[0] == 0 and states[-1] == 10**9
    # a command at the stamp of the state it answers, to the nanosecond
    assert np.all(command_offsets(msgs) == 0)
    start, end = time_range(lockstep)
    assert start == states[0]
    for topic, items in msgs.items():      # every message of every topic on the sim clock
        assert all(start <= t <= end for t, _ in items), topic
    # the reference is logged at the time it is for, ahead of /clock when published
    assert all(t == ifc.cdr_stamp_ns(d) for t, d in msgs[ifc.POINT])
    check_latched_at_first_state(msgs, states, [ifc.ROBOT_DESCRIPTION])
    check_layout_inside(lockstep, msgs, states)


def test_the_recorder_had_every_topic_from_its_first_message(lockstep):
    """/parameter_events holds each node's declarations; only rclpy's own first two are missed."""
    info = yaml.safe_load((lockstep / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    missed = yaml.safe_load(info['custom_data'].get('rfnn_control.missed', '{}'))
    # what a node's constructor declares before it can wait for the recorder (use_sim_time, ...)
    assert all(k.startswith(ifc.PARAMETER_EVENTS + ' from ') and n <= 2
               for k, n in missed.items()), missed
    ts = typestore()
    declared = {}
    for _, d in read_both(lockstep)[ifc.PARAMETER_EVENTS]:
        m = ts.deserialize_cdr(d, ifc.OPTIONAL_TOPICS[ifc.PARAMETER_EVENTS])
        declared.setdefault(m.node, set()).update(p.name for p in m.new_parameters)
    for node, name in (('/controller_node', 'Lambda1'), ('/plant_node', 'dt'),
                       ('/trajectory_node', 'horizon')):
        assert name in declared.get(node, ()), (node, sorted(declared))
    counts = {t['topic_metadata']['name']: t['message_count']
              for t in info['topics_with_message_count']}
    # a managed node's transitions, all of them: configure and activate, each two events
    assert counts['/controller_node/transition_event'] >= 4


def test_free_running_recording_is_on_the_sim_clock(free_running):
    msgs = read_both(free_running)
    states = check_per_step_topics(msgs)
    off = command_offsets(msgs)
    # logged at the sim time it was sent: never before the state it answers
    assert off.min() >= 0 and off.max() <= FREE_RUNNING_BOUND_NS, (off.min(), off.max())
    steps, n = np.unique(off // DT_NS, return_counts=True)
    print(f'free-running: commands logged k steps after their state: {dict(zip(steps, n))}')
    check_latched_at_first_state(msgs, states, [ifc.ROBOT_DESCRIPTION])
    check_layout_inside(free_running, msgs, states)


def check_export(src: Path, out: Path) -> tuple:
    """Export ``src`` to ``out``; check it is on the sim clock; return (messages, stamps)."""
    export_bag(src, out)
    msgs = read_both(out)
    states = check_per_step_topics(msgs)
    assert np.all(command_offsets(msgs) == 0)
    check_latched_at_first_state(msgs, states, LATCHED)
    check_layout_inside(out, msgs, states)
    return msgs, states


def test_export_of_a_recording_is_on_the_sim_clock(lockstep, tmp_path):
    msgs, states = check_export(lockstep, tmp_path / 'export')
    ts = typestore()
    for topic in (ifc.TF_STATIC, ifc.REFERENCE_PATH):
        m = ts.deserialize_cdr(msgs[topic][0][1], ifc.VISUALIZATION_TOPICS[topic])
        stamp = m.transforms[0].header.stamp if topic == ifc.TF_STATIC else m.header.stamp
        assert ifc.stamp_ns(stamp) == states[0], topic
    stamps = [ifc.cdr_stamp_ns(d) for _, d in msgs[ifc.JOINT_STATES]]
    assert [t for t, _ in msgs[ifc.TF]] == stamps


def _as_recorded_before(src: Path, dst: Path) -> Path:
    """
    Rewrite a recording as the recorder wrote it before issue 23.

    Log times are the wall clock (its publish times stand in for the receive
    times) and /reference/point is (x_d, y_d, 0) in 'world'.
    """
    from mcap.reader import make_reader
    from mcap.writer import Writer
    ts = typestore()
    dst.mkdir(parents=True)
    (dst / 'metadata.yaml').write_bytes((src / 'metadata.yaml').read_bytes())
    f_in = next(src.glob('*.mcap'))
    with open(f_in, 'rb') as fin, open(dst / f_in.name, 'wb') as fo:
        r = make_reader(fin)
        w = Writer(fo)
        w.start(profile='ros2', library='the recorder before issue 23')
        summary = r.get_summary()
        schemas = {i: w.register_schema(s.name, s.encoding, s.data)
                   for i, s in summary.schemas.items()}
        channels = {i: w.register_channel(c.topic, c.message_encoding, schemas[c.schema_id],
                                          c.metadata) for i, c in summary.channels.items()}
        for m in r.iter_metadata():
            w.add_metadata(m.name, m.metadata)
        for _, ch, m in r.iter_messages(log_time_order=False):
            data = m.data
            if ch.topic == ifc.POINT:
                p = ts.deserialize_cdr(data, ifc.TOPICS[ifc.POINT])
                x, y = ifc.plane_xy(p.point.x, p.point.y, p.point.z, p.header.frame_id)
                p.header.frame_id, p.point.x, p.point.y, p.point.z = \
                    ifc.LEGACY_POINT_FRAME, x, y, 0.0
                data = bytes(ts.serialize_cdr(p, ifc.TOPICS[ifc.POINT]))
            w.add_message(channels[m.channel_id], m.publish_time, data, m.publish_time,
                          m.sequence)
        w.finish()
    return dst


def test_a_recording_made_before_reads_the_same_and_exports_on_the_sim_clock(lockstep, tmp_path):
    old = _as_recorded_before(lockstep, tmp_path / 'old' / lockstep.name)
    assert min(t for v in read_both(old).values() for t, _ in v) > 10**18     # wall clock
    new_rec, old_rec = read_bag(lockstep), read_bag(old)
    assert np.array_equal(new_rec.k, old_rec.k)
    assert set(new_rec.data) == set(old_rec.data)
    for name, col in new_rec.data.items():      # the analysis keys off stamps
        if isinstance(col, np.ndarray):
            assert np.array_equal(col, old_rec.data[name], equal_nan=True), name
    assert np.isfinite(new_rec.data['xref']).all() and np.isfinite(new_rec.data['yref']).all()
    check_export(old, tmp_path / 'export')


# -- the live view ---------------------------------------------------------------------
class LegacyClient:
    """A Foxglove WebSocket client that offers only the old name foxglove.websocket.v1."""

    def __init__(self, port: int):
        import websocket
        self.ws = websocket.create_connection(f'ws://127.0.0.1:{port}', timeout=10,
                                              subprotocols=['foxglove.websocket.v1'])
        self.subprotocol = self.ws.getsubprotocol()
        self.channels, self.got, self.times = {}, {}, []
        while len(self.channels) < len(ifc.TOPICS) + len(ifc.VISUALIZATION_TOPICS):
            msg = json.loads(self.ws.recv())
            if msg['op'] == 'advertise':
                self.channels.update({c['id']: c['topic'] for c in msg['channels']})
        self.ws.send(json.dumps({'op': 'subscribe', 'subscriptions': [
            {'id': cid, 'channelId': cid} for cid in self.channels]}))

    def collect(self):
        import struct

        import websocket
        self.ws.settimeout(0.5)
        while True:
            try:
                m = self.ws.recv()
            except websocket.WebSocketTimeoutException:
                continue
            except (websocket.WebSocketConnectionClosedException, ConnectionError):
                return
            if isinstance(m, bytes) and m[0] == 1:            # message data
                sub, log_ns = struct.unpack_from('<IQ', m, 1)
                self.got.setdefault(self.channels[sub], []).append((log_ns, m[13:]))
            elif isinstance(m, bytes) and m[0] == 2:          # the server's time
                self.times.append(struct.unpack_from('<Q', m, 1)[0])


def test_live_stream_is_on_the_sim_clock_for_an_old_client(tmp_path, ros_domain):
    pytest.importorskip('websocket')
    out = tmp_path / 'live'
    argv, env = _sim_command(out, ros_domain, '--foxglove', '--foxglove-port', '0',
                             '--foxglove-wait',
                             '--foxglove-max-rate', '0')
    sim = subprocess.Popen(argv, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                           text=True)
    port_file = out / 'logs' / 'foxglove_port'
    try:
        # --foxglove-wait: step 0 waits for this client; the port file says where to connect
        deadline = time.monotonic() + 120
        while sim.poll() is None and time.monotonic() < deadline and not port_file.exists():
            time.sleep(0.1)
        assert port_file.exists(), sim.communicate(timeout=60)
        client = LegacyClient(int(port_file.read_text()))
        reader = threading.Thread(target=client.collect, daemon=True)
        reader.start()
        _, stderr = sim.communicate(timeout=300)
        assert sim.returncode == 0, stderr[-3000:]
        reader.join(timeout=30)
    finally:
        if sim.poll() is None:
            sim.kill()
            sim.wait()
    assert client.subprotocol == 'foxglove.websocket.v1'
    # the server's time: the sim clock, forward only
    assert client.times == sorted(client.times) and 0 < client.times[-1] <= 10**9
    for topic in LATCHED + (ifc.JOINT_STATES, ifc.CLOCK, ifc.TF):
        assert client.got.get(topic), (topic, sorted(client.got))
    for topic, items in client.got.items():
        logs = [t for t, _ in items]
        assert logs == sorted(logs), topic                # never back, on any channel
        assert 0 <= logs[0] and logs[-1] <= 10**9, topic  # on the sim clock: no wall time
    for t, data in client.got[ifc.JOINT_STATES]:
        assert t == ifc.cdr_stamp_ns(data)
