"""
foxglove_node: the suite's topics served live over the Foxglove WebSocket protocol.

Each message's CDR bytes go out unchanged on a ``cdr`` channel, at the sim clock's
log time, with what robot_state_publisher would add (docs/visualization.md,
"foxglove_node on its own"; which viewers connect: ``ws_relay``).
"""
from __future__ import annotations

import argparse
import importlib
import ipaddress
import os
import struct
import sys
import threading
import time

from .ws_relay import Relay
from ..bag.export import reference_path
from ..bag.reader import typestore
from ..bag.writer import Messages
from ..core.params import load_config, ParameterError
from ..core.urdf import joint_transform, parse_chain, urdf_from_config
from ..interfaces import (cdr_stamp_ns, CLOCK, JOINT_STATES, POINT, Qos, REFERENCE_PATH,
                          ROBOT_DESCRIPTION, SIM_STAMPED, TF, TF_STATIC, TOPICS, TRAJECTORY,
                          VISUALIZATION_TOPICS)

DEFAULT_HOST, DEFAULT_PORT = '127.0.0.1', 8765
DEFAULT_MAX_RATE = 100.0      # Hz per topic: a screen needs no 1 kHz
LATCHED = (ROBOT_DESCRIPTION, TF_STATIC, REFERENCE_PATH)
AHEAD = (TRAJECTORY, POINT)   # stamped for a later step: sent when it is not yet that time
# the ROS topics the node subscribes to (rfnn sim raises the plant's start gate by one on each)
SUBSCRIBED = tuple(TOPICS)


class StartupError(Exception):
    """A bad option or an unusable configuration; the message names it."""


def parse_args(argv=None):
    p = argparse.ArgumentParser(prog='foxglove_node', description=__doc__.splitlines()[1])
    p.add_argument('--host', default=DEFAULT_HOST,
                   help=f'address to listen on (default {DEFAULT_HOST})')
    p.add_argument('--port', type=int, default=DEFAULT_PORT,
                   help=f'TCP port (default {DEFAULT_PORT}; 0 = any free port)')
    p.add_argument('--allow-remote', action='store_true',
                   help='allow a --host that is not a loopback address (the data is unencrypted)')
    p.add_argument('--max-rate', type=float, default=DEFAULT_MAX_RATE,
                   help=f'messages per second per topic (default {DEFAULT_MAX_RATE:g}; 0 = all)')
    p.add_argument('--params-file', action='append', default=[],
                   help='ros__parameters YAML on top of config/paper.yaml (repeatable): '
                        'the URDF and the reference path come from it')
    p.add_argument('--port-file', default=None,
                   help='write the port actually bound to this file once serving')
    p.add_argument('--wait-for-client', action='store_true',
                   help='subscribe to the ROS topics only once a client has subscribed to a '
                        "channel (a plant that waits for this node's subscriptions then holds "
                        'step 0 until a viewer is there)')
    return p.parse_args(argv)


def check_host(host: str, allow_remote: bool) -> None:
    """Refuse a non-loopback --host unless --allow-remote (the stream is unencrypted)."""
    try:
        loopback = host == 'localhost' or ipaddress.ip_address(host).is_loopback
    except ValueError:
        raise StartupError(f'--host {host!r}: not an IP address or localhost') from None
    if not loopback and not allow_remote:
        raise StartupError(f'--host {host}: not a loopback address; anyone who can reach it '
                           'sees the run. Pass --allow-remote to do so on purpose')


def _msg_class(type_name: str):
    pkg, ns, name = type_name.split('/')
    return getattr(importlib.import_module(f'{pkg}.{ns}'), name)


def _listener(bridge):
    """Return a ServerListener that resends the latched messages to a new subscriber."""
    from foxglove.websocket import ServerListener

    class Listener(ServerListener):

        def on_subscribe(self, client, channel):
            bridge.client_subscribed.set()
            if channel.topic in LATCHED:
                bridge.resend_latched(channel.topic)

    return Listener()


class FoxgloveBridge:
    """The WebSocket server and one channel per topic (no ROS in here)."""

    def __init__(self, config: dict, host: str, port: int, max_rate: float):
        import foxglove
        from foxglove.websocket import Capability
        self.server = self.relay = None
        self.fg = foxglove
        self.ts = typestore()
        self.mk = Messages()
        self.period_ns = int(1e9 / max_rate) if max_rate > 0 else 0
        self.last = {}
        self.sim_ns = 0
        urdf = urdf_from_config(config)
        self.chain = parse_chain(urdf)
        self.moving = [j for j in self.chain if j.kind != 'fixed']
        every = {**TOPICS, **VISUALIZATION_TOPICS}
        self.channels = {t: self._channel(t, ty) for t, ty in every.items()}
        path = reference_path(config['trajectory_node'])
        fixed = [(j.parent, j.child, joint_transform(j)) for j in self.chain if j.kind == 'fixed']
        self.latched = {ROBOT_DESCRIPTION: self.mk.string(urdf),
                        TF_STATIC: self.mk.tf(0, fixed),
                        REFERENCE_PATH: self.mk.path_marker(0, path)}
        self.lock = threading.Lock()
        self.client_subscribed = threading.Event()    # set from the server's thread
        # the SDK's server on a private loopback port, the relay where the user asked
        self.server = foxglove.start_server(name='rfnn_control', host='127.0.0.1', port=0,
                                            capabilities=[Capability.Time],
                                            server_listener=_listener(self))
        try:
            self.relay = Relay(host, port, ('127.0.0.1', self.server.port))
        except OSError:
            self.server.stop()
            raise
        self.port = self.relay.port
        self.resend_latched()

    def _channel(self, topic: str, type_name: str):
        text = self.ts.generate_msgdef(type_name, ros_version=2)[0]
        schema = self.fg.Schema(name=type_name, encoding='ros2msg', data=text.encode())
        return self.fg.Channel(topic, schema=schema, message_encoding='cdr')

    def resend_latched(self, topic=None):
        """Log the latched messages again (for clients that subscribed since), at the sim time."""
        for t, data in self.latched.items():
            if topic in (None, t):
                self.channels[t].log(data, log_time=self.sim_ns)

    def log_time(self, topic: str, data: bytes) -> int:
        """Return a forwarded message's log time on the sim clock (docs/visualization.md)."""
        if topic in SIM_STAMPED:
            try:
                stamp = cdr_stamp_ns(data)
            except (struct.error, IndexError):   # too short for a stamp: the server's time
                return self.sim_ns
            return min(stamp, self.sim_ns) if topic in AHEAD else stamp
        return self.sim_ns

    def forward(self, topic: str, data: bytes, now_ns: int) -> bool:
        """Log one received message if its topic is due; return whether it was sent."""
        if self.period_ns and now_ns - self.last.get(topic, -self.period_ns) < self.period_ns:
            return False
        self.last[topic] = now_ns
        if topic == CLOCK:
            msg = self.ts.deserialize_cdr(data, TOPICS[CLOCK])
            self.sim_ns = max(self.sim_ns,
                              int(msg.clock.sec) * 1_000_000_000 + int(msg.clock.nanosec))
            self.server.broadcast_time(self.sim_ns)
        self.channels[topic].log(data, log_time=self.log_time(topic, data))
        if topic == JOINT_STATES:
            self._tf(data)
        return True

    def _tf(self, data: bytes):
        m = self.ts.deserialize_cdr(data, TOPICS[JOINT_STATES])
        q = dict(zip(list(m.name), (float(v) for v in m.position)))
        if not all(j.name in q for j in self.moving):
            return
        stamp = int(m.header.stamp.sec) * 1_000_000_000 + int(m.header.stamp.nanosec)
        tfs = [(j.parent, j.child, joint_transform(j, q[j.name])) for j in self.moving]
        self.channels[TF].log(self.mk.tf(stamp, tfs), log_time=stamp)

    def stop(self):
        if self.relay is not None:
            self.relay.stop()
        if self.server is not None:
            self.server.stop()


def run(argv=None) -> int:
    """Serve until SIGINT/SIGTERM; return the exit code (2 for a start-up error)."""
    args = parse_args(argv)
    try:
        check_host(args.host, args.allow_remote)
        if not 0 <= args.port <= 65535:
            raise StartupError(f'--port {args.port}: must be in [0, 65535]')
        if args.max_rate < 0:
            raise StartupError(f'--max-rate {args.max_rate}: must be >= 0')
        config = load_config([*_base_files(), *args.params_file])
    except (StartupError, ParameterError, OSError) as exc:
        print(f'foxglove_node: {exc}', file=sys.stderr)
        return 2
    try:
        bridge = FoxgloveBridge(config, args.host, args.port, args.max_rate)
    except Exception as exc:   # noqa: BLE001 - a port in use, an address not ours
        print(f'foxglove_node: cannot serve on {args.host}:{args.port}: {exc}', file=sys.stderr)
        return 2
    port = bridge.port
    if args.port_file:    # written whole, then renamed: a reader never sees half a number
        with open(args.port_file + '.tmp', 'w') as f:
            f.write(str(port))
        os.replace(args.port_file + '.tmp', args.port_file)
    print(f'foxglove_node: serving ws://{args.host}:{port} (open it in Foxglove: '
          'Open connection > Foxglove WebSocket)'
          + ('; the ROS topics are subscribed once a client subscribes' if args.wait_for_client
             else ''), flush=True)
    try:
        return _spin(bridge, args.wait_for_client)
    finally:
        bridge.stop()


def _base_files():
    from ..core.params import default_config_dir
    return [default_config_dir() / 'paper.yaml']


def _spin(bridge, wait_for_client: bool = False) -> int:
    import rclpy
    from rclpy.executors import ExternalShutdownException
    from rclpy.node import Node

    from .qos import to_profile
    rclpy.init(args=[])
    node = Node('foxglove_node')
    # best effort: a viewer must never hold the reliable writers of the loop back
    qos = to_profile(Qos('best_effort', 'volatile', 100))

    def subscribe():
        for topic in SUBSCRIBED:
            def forward(data, t=topic):
                bridge.forward(t, data, time.monotonic_ns())
            node.create_subscription(_msg_class(TOPICS[topic]), topic, forward, qos, raw=True)

    if wait_for_client:    # subscribe in the executor's thread once a client is there
        def poll():
            if bridge.client_subscribed.is_set():
                waiting.cancel()
                subscribe()
                node.get_logger().info('a client subscribed: subscribing to the ROS topics')
        waiting = node.create_timer(0.05, poll)
    else:
        subscribe()
    node.create_timer(1.0, bridge.resend_latched)
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        if rclpy.ok():
            rclpy.shutdown()
    return 0


def main(argv=None):
    sys.exit(run(argv))


if __name__ == '__main__':
    main()
