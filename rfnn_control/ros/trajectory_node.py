"""
trajectory_node: the circle or line reference, published ahead of the plant.

Chunks of ``horizon`` points (JointTrajectory) plus one PointStamped per point, kept
two to three chunks ahead of its clock (docs/nodes.md, "trajectory_node").
"""
from __future__ import annotations

import sys

from geometry_msgs.msg import PointStamped
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from trajectory_msgs.msg import JointTrajectory

from .executor import NodeLoop
from .parameters import declare_parameters
from .qos import LATCHED_QOS, LATEST_QOS, reference_qos
from .runtime import ACK_TIMEOUT, run_node
from .serialization import CdrTemplate, TrajectoryCdr
from .throttle import Throttle
from ..core.trajectories import make_reference
from ..interfaces import (BASE_FRAME, CLOCK, POINT, REFERENCE_TIME, relative, stamp_of, step_ns,
                          step_of, TRAJECTORY)

CHUNKS_AHEAD = 2


class TrajectoryNode(Node):
    """The reference, published in chunks ahead of /clock."""

    def __init__(self, opts=None, **node_kwargs):
        super().__init__('trajectory_node', **node_kwargs)
        self.throttle = Throttle(self.get_logger())
        cfg = declare_parameters(self, 'trajectory_node')
        self.cfg = cfg
        self.ref = make_reference(cfg)
        self.dt = cfg['dt']
        self.dt_ns = step_ns(self.dt)
        self.horizon = cfg['horizon']
        # latched: a subscriber that joins before the plant starts gets every
        # chunk published so far (at most CHUNKS_AHEAD + 1 before t = 0)
        n_ahead = CHUNKS_AHEAD + 1
        self.pub_traj = self.create_publisher(JointTrajectory, relative(TRAJECTORY),
                                              reference_qos(10))
        self.pub_point = self.create_publisher(PointStamped, relative(POINT),
                                               reference_qos(max(1000, n_ahead * self.horizon)))
        # its clock, needed only to stay ahead: the newest sample, read every 5 ms; the
        # reference time is latched: its last value arrives when the subscription matches
        clock_mode = cfg['time_base'] == 'clock'
        self.clock_topic = relative(REFERENCE_TIME) if clock_mode else CLOCK
        self.sub_clock = self.create_subscription(Clock, self.clock_topic, self._on_clock,
                                                  LATCHED_QOS if clock_mode else LATEST_QOS)
        self.next_k = 0       # first step not yet published
        self.clock_k = 0
        point = PointStamped()
        # the paper's (x_d, y_d) is (x_d, 0, y_d) in base_link (interfaces.plane_point)
        point.header.frame_id = BASE_FRAME
        # one per step: published as patched CDR bytes (serialization.CdrTemplate)
        self._point = CdrTemplate(point, ('point.x', 'point.z'))
        self._chunk = TrajectoryCdr(cfg['joints'])
        self.loop = NodeLoop(self)
        self.loop.every(0.005, self._poll_clock)
        self._fill()
        self.get_logger().info(f"reference {cfg['reference']}, {self.horizon} points per chunk, "
                               f'kept ahead of {self.resolve_topic_name(self.clock_topic)}')

    def _poll_clock(self):
        latest = None
        handle = self.sub_clock.handle
        for taken in iter(lambda: handle.take_message(Clock, False), None):
            latest = taken[0]
        if latest is not None:
            self._on_clock(latest)

    def _on_clock(self, msg):
        k = step_of(msg.clock, self.dt_ns)
        if k < 0:
            self.throttle('error', 'clock', f'{self.clock_topic}: ignored a negative time '
                          f'{msg.clock.sec} s {msg.clock.nanosec} ns (k={k})')
            return
        if k < self.clock_k:
            # a second run or a reset: what a subscriber holds from k on is the
            # old run's future, and the new run needs the chunks from k again
            back_to = (k // self.horizon) * self.horizon
            self.throttle('warning', 'back', f'{self.clock_topic}: time went back from '
                          f'k={self.clock_k} to k={k}; publishing again from chunk k={back_to}')
            self.next_k = back_to
        self.clock_k = k
        lag = k - self.next_k
        if lag > 0:
            # the clock is past everything published: this node was restarted
            # mid-run (or /clock jumped); publish from the chunk holding k on,
            # not every chunk since t = 0
            skip_to = (k // self.horizon) * self.horizon
            self.throttle('warning', 'jump', f'{self.clock_topic}: k={k} is past the published '
                          f'reference (next chunk k={self.next_k}); resuming at chunk k={skip_to}')
            self.next_k = skip_to
        if self.next_k <= k + CHUNKS_AHEAD * self.horizon - 1:
            self._fill()

    def _fill(self):
        while self.next_k <= self.clock_k + CHUNKS_AHEAD * self.horizon - 1:
            self.publish_chunk(self.next_k)
            self.next_k += self.horizon

    def publish_chunk(self, k0: int):
        dt, dt_ns = self.dt, self.dt_ns
        point = self._point
        values = []
        for k in range(k0, k0 + self.horizon):
            s = self.ref.sample(k * dt)
            values.append((s.q, s.qd, s.qdd))
            self.pub_point.publish(point.set(*stamp_of(k, dt_ns), s.xy))
        # as CDR bytes laid out once per chunk size (serialization.TrajectoryCdr)
        self.pub_traj.publish(self._chunk.write(*stamp_of(k0, dt_ns), values, dt_ns))

    def close(self):
        self.pub_traj.wait_for_all_acked(ACK_TIMEOUT)
        self.pub_point.wait_for_all_acked(ACK_TIMEOUT)


def main(argv=None):
    sys.exit(run_node(TrajectoryNode, 'trajectory_node', argv))


if __name__ == '__main__':
    main()
