"""common.CdrTemplate: the nodes publish patched CDR bytes; an independent
reader (rosbags) must decode exactly the message a Python message would give."""
from __future__ import annotations

import pytest

pytest.importorskip('rclpy')
rosbags = pytest.importorskip('rosbags')

from rclpy.serialization import deserialize_message  # noqa: E402
from rfnn_control.core.controllers import SIGNAL_NAMES  # noqa: E402
from rfnn_control.ros.common import CdrTemplate, darray  # noqa: E402
from rosbags.typesys import get_typestore, Stores  # noqa: E402
from rosgraph_msgs.msg import Clock  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from std_msgs.msg import Float64MultiArray  # noqa: E402

STORE = get_typestore(Stores.ROS2_JAZZY)


@pytest.mark.parametrize('names', [['joint1', 'joint2'], list(SIGNAL_NAMES), ['sig0', 'sig1', 'sig2']])
def test_joint_state_bytes_decode_to_the_patched_values(names):
    m = JointState(name=names)
    n = len(names)
    m.position = darray(n)
    if n == 2:
        m.velocity, m.effort = darray(2), darray(2)
        fields, values = ('position', 'velocity', 'effort'), (1.5, -2.5, 0.25, 1e-9, 60.5, -3.0)
    else:
        fields, values = ('position',), tuple(0.5 * i - 3.0 for i in range(n))
    t = CdrTemplate(m, fields)
    for sec, nsec in ((0, 0), (12, 345_000_000), (2**31 - 1, 999_999_999)):
        raw = t.set(sec, nsec, values)
        got = STORE.deserialize_cdr(raw, 'sensor_msgs/msg/JointState')   # strict on size
        assert (got.header.stamp.sec, got.header.stamp.nanosec) == (sec, nsec)
        assert list(got.name) == names
        flat = [*got.position, *got.velocity, *got.effort]
        assert flat == list(values)
        again = deserialize_message(raw, JointState)
        assert list(again.position) == list(got.position)


def test_clock_and_command_bytes():
    t = CdrTemplate(Clock(), (), 'clock')
    got = STORE.deserialize_cdr(t.set(3, 4), 'rosgraph_msgs/msg/Clock')
    assert (got.clock.sec, got.clock.nanosec) == (3, 4)
    cmd = Float64MultiArray()
    cmd.data = darray(2)
    t = CdrTemplate(cmd, ('data',), None)
    got = STORE.deserialize_cdr(t.set(0, 0, (108.0, -2.9)), 'std_msgs/msg/Float64MultiArray')
    assert list(got.data) == [108.0, -2.9] and list(got.layout.dim) == []
