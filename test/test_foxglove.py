"""
The live view: a WebSocket client (not Foxglove's code) watches a run of the suite.

``rfnn sim --foxglove --foxglove-port 0 --foxglove-wait`` starts foxglove_node
with the four nodes on a free port; the client speaks the Foxglove WebSocket
protocol itself (serverInfo, advertise, subscribe, binary message data) and
must receive /joint_states messages whose bytes and values are the ones the
plant published (the recorder's bag is the witness), /tf consistent with them
and /robot_description. The same run's bag carries the plant's latched
/robot_description, which ``rfnn export`` then uses.
"""
import json
import os
from pathlib import Path
import signal
import struct
import subprocess
import sys
import threading
from types import SimpleNamespace

import numpy as np
import pytest
from rfnn_control.bag.reader import open_raw, typestore
from rfnn_control.core import dynamics as D
from rfnn_control.core.params import load_config
from rfnn_control.core.urdf import urdf_from_config
from rfnn_control.interfaces import JOINT_STATES, ROBOT_DESCRIPTION, TF, TF_STATIC
from rfnn_control.ros.foxglove_node import check_host, StartupError
from ros_support import spin_until
import websocket

SUBPROTOCOL = 'foxglove.sdk.v1'      # foxglove-sdk 0.30's name of the protocol


def env_for(domain: int) -> dict:
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST',
               PYTHONUNBUFFERED='1')
    env.pop('ROS_LOCALHOST_ONLY', None)
    return env


class Client:
    """A minimal Foxglove WebSocket client: subscribe by topic, collect payloads."""

    def __init__(self, port: int):
        self.ws = websocket.create_connection(f'ws://127.0.0.1:{port}',
                                              subprotocols=[SUBPROTOCOL], timeout=10)
        self.channels, self.got, self.subs = {}, {}, {}
        while len(self.channels) < 12:
            msg = json.loads(self.ws.recv())
            if msg['op'] == 'advertise':
                self.channels.update({c['topic']: c for c in msg['channels']})

    def subscribe(self, *topics):
        subs = [{'id': i + 1, 'channelId': self.channels[t]['id']} for i, t in enumerate(topics)]
        self.subs = {s['id']: t for s, t in zip(subs, topics)}
        self.ws.send(json.dumps({'op': 'subscribe', 'subscriptions': subs}))

    def collect(self, stop: threading.Event):
        self.ws.settimeout(0.5)
        self.closed_by_server = False
        while not stop.is_set():
            try:
                m = self.ws.recv()
            except websocket.WebSocketTimeoutException:
                continue
            except (websocket.WebSocketConnectionClosedException, ConnectionError):
                self.closed_by_server = True      # the sim stopped foxglove_node
                return
            if isinstance(m, bytes) and m[0] == 1:        # opcode 1: message data
                sub, log_ns = struct.unpack_from('<IQ', m, 1)
                self.got.setdefault(self.subs[sub], []).append((log_ns, m[13:]))


@pytest.fixture(scope='module')
def live_run(tmp_path_factory, domain_pool):
    """Run ``rfnn sim --foxglove`` with a client that connects before step 0."""
    out = tmp_path_factory.mktemp('live') / 'bag'
    live = domain_pool.take()
    sim = subprocess.Popen([sys.executable, '-m', 'rfnn_control.tools.cli', 'sim', '--duration',
                            '1.0', '--domain-id', str(live), '--out', str(out), '--quiet',
                            '--foxglove', '--foxglove-port', '0', '--foxglove-wait',
                            '--foxglove-max-rate', '0', '--startup-timeout', '120'],
                           env=env_for(live), stdout=subprocess.PIPE,
                           stderr=subprocess.PIPE, text=True)
    try:
        port_file = out / 'logs' / 'foxglove_port'
        spin_until(None, lambda: port_file.exists() or sim.poll() is not None, 120, port_file)
        assert port_file.exists(), sim.communicate(timeout=60)
        # --foxglove-wait: the plant holds step 0 until this client has subscribed
        client = Client(int(port_file.read_text()))
        client.subscribe(JOINT_STATES, TF, TF_STATIC, ROBOT_DESCRIPTION)
        stop = threading.Event()
        reader = threading.Thread(target=client.collect, args=(stop,), daemon=True)
        reader.start()
        stdout, stderr = sim.communicate(timeout=300)
        assert sim.returncode == 0, stdout + stderr
        reader.join(timeout=10)
        stop.set()
        client.ws.close()
        yield SimpleNamespace(got=client.got, bag=out, stderr=stderr,
                              closed=client.closed_by_server)
    finally:
        if sim.poll() is None:
            sim.send_signal(signal.SIGINT)
            try:
                sim.wait(timeout=60)
            except subprocess.TimeoutExpired:
                sim.kill()
                sim.wait()
        domain_pool.release(live)


def test_client_receives_what_the_plant_published(live_run):
    got, bag = live_run.got, live_run.bag
    ts = typestore()
    published = {}
    for topic, mtype, _, data in open_raw(bag).messages:
        if topic == JOINT_STATES:
            m = ts.deserialize_cdr(data, mtype)
            published[int(m.header.stamp.sec) * 10**9 + int(m.header.stamp.nanosec)] = (data, m)
    states = got.get(JOINT_STATES, [])
    # best effort to a viewer, and the server drops what a slow client cannot take: a
    # lockstep run streams 1 kHz as fast as it can, so many but not all states arrive
    matched = 0
    for log_ns, payload in states:
        m = ts.deserialize_cdr(payload, 'sensor_msgs/msg/JointState')
        stamp = int(m.header.stamp.sec) * 10**9 + int(m.header.stamp.nanosec)
        assert log_ns == stamp                     # the server's time is the sim clock
        if stamp not in published:                 # the recorder, not the viewer, missed it
            continue
        data, ref = published[stamp]
        assert payload == data                     # the plant's bytes, unchanged
        np.testing.assert_array_equal(m.position, ref.position)
        np.testing.assert_array_equal(m.velocity, ref.velocity)
        matched += 1
    assert matched >= 20, (matched, len(states), len(published))


def test_tf_and_robot_description_are_served(live_run):
    from rfnn_control.bag.export import tool_position
    got = live_run.got
    ts = typestore()
    urdf = ts.deserialize_cdr(got[ROBOT_DESCRIPTION][0][1], 'std_msgs/msg/String').data
    assert urdf == urdf_from_config(load_config())
    static = [ts.deserialize_cdr(got[TF_STATIC][0][1], 'tf2_msgs/msg/TFMessage')]
    states = {}
    for _, p in got[JOINT_STATES]:
        m = ts.deserialize_cdr(p, 'sensor_msgs/msg/JointState')
        states[(int(m.header.stamp.sec), int(m.header.stamp.nanosec))] = m
    checked = 0
    for _, p in got[TF]:
        tf = ts.deserialize_cdr(p, 'tf2_msgs/msg/TFMessage')
        st = tf.transforms[0].header.stamp
        js = states.get((int(st.sec), int(st.nanosec)))
        if js is None:                 # the server dropped that /joint_states for the client
            continue
        x, y = D.forward_kinematics(1.0, 0.8, *js.position)
        np.testing.assert_allclose(tool_position([tf], static), (x, 0.0, y), rtol=0, atol=1e-9)
        checked += 1
    assert checked >= 20, (checked, len(got[TF]), len(states))


def test_sim_raised_the_start_gate_and_stopped_the_viewer(live_run):
    """The plant waited for foxglove_node's subscriptions too; the node ended with the run."""
    from rfnn_control.tools.sim.suite import graph_counts
    assert 'live view at ws://127.0.0.1:' in live_run.stderr
    log = (live_run.bag / 'logs' / 'plant_node.log').read_text(encoding='utf-8')
    assert f'activate waits for {graph_counts(True)}' in log
    assert live_run.closed             # the server went away when rfnn sim ended


def test_bag_carries_the_robot_description_and_export_uses_it(live_run, tmp_path):
    from rosbags.rosbag2 import Reader
    ts = typestore()
    urdf = urdf_from_config(load_config())
    recorded = [ts.deserialize_cdr(data, mtype).data
                for topic, mtype, _, data in open_raw(live_run.bag).messages
                if topic == ROBOT_DESCRIPTION]
    assert recorded == [urdf]          # latched at configure, recorded once
    r = subprocess.run([sys.executable, '-m', 'rfnn_control.tools.cli', 'export',
                        str(live_run.bag), '--out', str(tmp_path / 'fox')],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stdout + r.stderr
    assert f"URDF the bag's {ROBOT_DESCRIPTION}" in r.stdout + r.stderr
    with Reader(tmp_path / 'fox') as reader:
        exported = [ts.deserialize_cdr(d, c.msgtype).data for c, _, d in reader.messages()
                    if c.topic == ROBOT_DESCRIPTION]
    assert exported == [urdf]


def test_graph_counts_raised_where_the_viewer_listens():
    from rfnn_control.ros.foxglove_node import SUBSCRIBED
    from rfnn_control.tools.sim.suite import graph_counts, GRAPH
    raised = graph_counts(True)
    assert set(GRAPH) <= set(SUBSCRIBED)
    assert raised == {t: n + 1 for t, n in GRAPH.items()} and graph_counts(False) == GRAPH


@pytest.mark.parametrize('options, message', [
    (['--foxglove-host', '0.0.0.0'], '--foxglove-allow-remote'),
    (['--foxglove-host', 'my-laptop'], '--foxglove-host'),
    (['--foxglove-port', '70000'], '--foxglove-port 70000'),
    (['--foxglove-max-rate', '-1'], '--foxglove-max-rate -1')])
def test_sim_refuses_bad_foxglove_options(tmp_path, options, message):
    r = subprocess.run([sys.executable, '-m', 'rfnn_control.tools.cli', 'sim', '--foxglove',
                        *options, '--duration', '0.1', '--out', str(tmp_path / 'run')],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 2 and message in r.stderr and 'Traceback' not in r.stderr
    assert not (tmp_path / 'run').exists()        # refused before any node started


@pytest.mark.parametrize('host, allow, ok', [('127.0.0.1', False, True), ('::1', False, True),
                                             ('localhost', False, True),
                                             ('0.0.0.0', False, False), ('0.0.0.0', True, True),
                                             ('my-laptop', True, False)])
def test_only_loopback_without_allow_remote(host, allow, ok):
    if ok:
        check_host(host, allow)
    else:
        with pytest.raises(StartupError, match='--host'):
            check_host(host, allow)


def test_remote_bind_refused_as_a_user_runs_it():
    r = subprocess.run([sys.executable, '-m', 'rfnn_control.ros.foxglove_node', '--host',
                        '0.0.0.0'], capture_output=True, text=True, timeout=60,
                       cwd=Path(__file__).parent)
    assert r.returncode == 2 and '--allow-remote' in r.stderr and 'Traceback' not in r.stderr


def test_layout_file_is_generated_and_names_real_topics():
    import re
    from rfnn_control.interfaces import SIGNAL_NAMES, SIGNALS, TOPICS, VISUALIZATION_TOPICS
    from rfnn_control.tools.foxglove_layout import LAYOUT_FILE, layout_json
    text = LAYOUT_FILE.read_text(encoding='utf-8')
    assert text == layout_json(), 'foxglove/rfnn_arm.json is stale: regenerate it'
    layout = json.loads(text)
    assert layout['content']['items'][0]['content']['panelType'] == 'ThreeDee'
    known = {**TOPICS, **VISUALIZATION_TOPICS}
    for path in re.findall(r'"(/[a-z_/]+)[".]', text):
        assert path in known, path
    assert f'{SIGNALS}.position[{SIGNAL_NAMES.index("y1_2")}]' in text


def test_plant_publishes_robot_description_latched(ros_domain):
    """A subscriber that joins after configure still gets the URDF (transient local)."""
    from types import SimpleNamespace
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.lifecycle import TransitionCallbackReturn
    from rfnn_control.interfaces import VISUALIZATION_QOS
    from rfnn_control.ros.plant_node import PlantNode
    from rfnn_control.ros.qos import to_profile
    from std_msgs.msg import String
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=ros_domain)
    try:
        plant = PlantNode(SimpleNamespace(duration=None, wait_for=[], settle=0.1, progress=False),
                          context=ctx)
        assert plant.trigger_configure() == TransitionCallbackReturn.SUCCESS
        late = rclpy.create_node('late_viewer', context=ctx)
        got = []
        late.create_subscription(String, ROBOT_DESCRIPTION, got.append,
                                 to_profile(VISUALIZATION_QOS[ROBOT_DESCRIPTION]))
        ex = SingleThreadedExecutor(context=ctx)
        ex.add_node(late)
        spin_until(ex, lambda: got, 30, ROBOT_DESCRIPTION)
        assert got[0].data == urdf_from_config(load_config())
        ex.shutdown()
        late.destroy_node()
        plant.destroy_node()
    finally:
        rclpy.try_shutdown(context=ctx)


def test_sim_names_a_foxglove_port_in_use(tmp_path, ros_domain):
    import socket
    with socket.socket() as busy:
        busy.bind(('127.0.0.1', 0))
        busy.listen()
        port = busy.getsockname()[1]
        r = subprocess.run([sys.executable, '-m', 'rfnn_control.tools.cli', 'sim', '--foxglove',
                            '--foxglove-port', str(port), '--duration', '0.2', '--quiet',
                            '--domain-id', str(ros_domain), '--out', str(tmp_path / 'run')],
                           env=env_for(ros_domain), capture_output=True, text=True, timeout=240)
    assert r.returncode == 1 and 'Traceback' not in r.stderr
    assert 'foxglove_node exited early with code 2' in r.stderr
    assert f'cannot serve on 127.0.0.1:{port}' in r.stderr
