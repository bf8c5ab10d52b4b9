"""
The live view: a WebSocket client (not Foxglove's code) watches a run of the suite.

foxglove_node serves on a free port; ``rfnn sim`` runs the four nodes on the
same ROS domain; the client speaks the Foxglove WebSocket protocol itself
(serverInfo, advertise, subscribe, binary message data) and must receive
/joint_states messages whose bytes and values are the ones the plant
published (the recorder's bag is the witness), /tf consistent with them and
/robot_description.
"""
import json
import os
from pathlib import Path
import random
import struct
import subprocess
import sys
import threading
import time

import numpy as np
import pytest
from rfnn_control.bag.reader import open_raw, typestore
from rfnn_control.core import dynamics as D
from rfnn_control.core.params import load_config
from rfnn_control.core.urdf import urdf_from_config
from rfnn_control.interfaces import JOINT_STATES, ROBOT_DESCRIPTION, TF, TF_STATIC
from rfnn_control.ros.foxglove_node import check_host, StartupError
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
        while not stop.is_set():
            try:
                m = self.ws.recv()
            except websocket.WebSocketTimeoutException:
                continue
            if isinstance(m, bytes) and m[0] == 1:        # opcode 1: message data
                sub, log_ns = struct.unpack_from('<IQ', m, 1)
                self.got.setdefault(self.subs[sub], []).append((log_ns, m[13:]))


@pytest.fixture(scope='module')
def live_run(tmp_path_factory):
    tmp = tmp_path_factory.mktemp('live')
    domain = random.randint(120, 160)
    port_file = tmp / 'port'
    node = subprocess.Popen([sys.executable, '-m', 'rfnn_control.ros.foxglove_node', '--port', '0',
                             '--port-file', str(port_file), '--max-rate', '0'],
                            env=env_for(domain), stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                            text=True)
    try:
        for _ in range(240):
            if port_file.exists() or node.poll() is not None:
                break
            time.sleep(0.25)
        assert port_file.exists(), node.communicate(timeout=10)[0]
        client = Client(int(port_file.read_text()))
        client.subscribe(JOINT_STATES, TF, TF_STATIC, ROBOT_DESCRIPTION)
        stop = threading.Event()
        reader = threading.Thread(target=client.collect, args=(stop,), daemon=True)
        reader.start()
        time.sleep(2.0)          # the node's subscriptions are discovered before the plant starts
        sim = subprocess.run([sys.executable, '-m', 'rfnn_control.tools.cli', 'sim', '--duration',
                              '1.0', '--domain-id', str(domain), '--out', str(tmp / 'bag'),
                              '--quiet'], env=env_for(domain), capture_output=True, text=True,
                             timeout=240)
        assert sim.returncode == 0, sim.stdout + sim.stderr
        time.sleep(1.5)
        stop.set()
        reader.join(timeout=5)
        client.ws.close()
        yield client.got, tmp / 'bag'
    finally:
        node.terminate()
        node.wait(timeout=20)


def test_client_receives_what_the_plant_published(live_run):
    got, bag = live_run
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
    got, _ = live_run
    ts = typestore()
    urdf = ts.deserialize_cdr(got[ROBOT_DESCRIPTION][0][1], 'std_msgs/msg/String').data
    assert urdf == urdf_from_config(load_config())
    static = [ts.deserialize_cdr(got[TF_STATIC][0][1], 'tf2_msgs/msg/TFMessage')]
    states = {}
    for _, p in got[JOINT_STATES]:
        m = ts.deserialize_cdr(p, 'sensor_msgs/msg/JointState')
        states[(int(m.header.stamp.sec), int(m.header.stamp.nanosec))] = m
    assert len(got[TF]) == len(got[JOINT_STATES])
    for _, p in got[TF]:
        tf = ts.deserialize_cdr(p, 'tf2_msgs/msg/TFMessage')
        st = tf.transforms[0].header.stamp
        js = states[(int(st.sec), int(st.nanosec))]
        x, y = D.forward_kinematics(1.0, 0.8, *js.position)
        np.testing.assert_allclose(tool_position([tf], static), (x, 0.0, y), rtol=0, atol=1e-9)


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


def test_plant_publishes_robot_description_latched():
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
    rclpy.init(context=ctx, domain_id=random.randint(120, 160))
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
        end = time.monotonic() + 30
        while not got and time.monotonic() < end:
            ex.spin_once(timeout_sec=0.05)
        assert got and got[0].data == urdf_from_config(load_config())
        ex.shutdown()
        late.destroy_node()
        plant.destroy_node()
    finally:
        rclpy.try_shutdown(context=ctx)
