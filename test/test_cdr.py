"""
CdrTemplate: the nodes publish patched CDR bytes.

An independent reader (rosbags, strict on size) must decode exactly the
message a Python message would give, and building a template must leave the
process's standard error alone.
"""
from __future__ import annotations

import pytest

pytest.importorskip('rclpy')
rosbags = pytest.importorskip('rosbags')

from rclpy.serialization import deserialize_message, serialize_message  # noqa: E402
from rfnn_control.core.control.backstepping import SIGNAL_NAMES  # noqa: E402
from rfnn_control.ros.serialization import cdr_size, CdrTemplate, darray  # noqa: E402
from rosbags.serde import SerdeError  # noqa: E402
from rosbags.typesys import get_typestore, Stores  # noqa: E402
from rosgraph_msgs.msg import Clock  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from std_msgs.msg import Float64MultiArray, MultiArrayDimension, String  # noqa: E402
from trajectory_msgs.msg import JointTrajectory  # noqa: E402

STORE = get_typestore(Stores.ROS2_JAZZY)


@pytest.mark.parametrize('names', [['joint1', 'joint2'], list(SIGNAL_NAMES),
                                   ['sig0', 'sig1', 'sig2']])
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


def _layouts():
    """Messages of several layouts: padding after strings, nested sequences, empty ones."""
    out = []
    for names in (['joint1', 'joint2'], list(SIGNAL_NAMES), ['a', 'bb', 'ccc'], [], ['x' * 5]):
        m = JointState(name=names)
        m.position = darray(len(names))
        m.header.frame_id = 'w' * len(names)
        out.append(('sensor_msgs/msg/JointState', m))
    f = Float64MultiArray()
    f.data = darray(3)
    f.layout.dim = [MultiArrayDimension(label='abc', size=3, stride=3)]
    out += [('std_msgs/msg/Float64MultiArray', f), ('rosgraph_msgs/msg/Clock', Clock()),
            ('std_msgs/msg/String', String(data='hello')), ('std_msgs/msg/String', String())]
    return out


@pytest.mark.parametrize('typename,msg', _layouts())
def test_cdr_size_is_the_length_a_strict_reader_accepts(typename, msg):
    raw = serialize_message(msg)
    n = cdr_size(msg)
    assert n <= len(raw)
    STORE.deserialize_cdr(raw[:n], typename)            # rosbags: exactly this long
    with pytest.raises(SerdeError, match=f"size mismatch for '{typename}'"):
        STORE.deserialize_cdr(raw[:n] + bytes(4), typename)


def test_building_a_template_leaves_stderr_alone(monkeypatch):
    """
    Build templates without redirecting file descriptor 2.

    The old template silenced fd 2 for the whole process while it probed
    lengths: another thread's error messages were lost meanwhile.
    """
    import os
    touched = []
    real_dup2 = os.dup2
    monkeypatch.setattr(os, 'dup2', lambda a, b, *r: (touched.append(b), real_dup2(a, b, *r))[1])
    m = JointState(name=list(SIGNAL_NAMES))
    m.position = darray(len(SIGNAL_NAMES))
    CdrTemplate(m, ('position',))
    cmd = Float64MultiArray()
    cmd.data = darray(2)
    CdrTemplate(cmd, ('data',), None)
    assert 2 not in touched


def test_a_float_field_template():
    from geometry_msgs.msg import PointStamped
    point = PointStamped()
    point.header.frame_id = 'world'
    p = CdrTemplate(point, ('point.x', 'point.y'))
    got = STORE.deserialize_cdr(p.set(4, 5, (0.5, -0.25)), 'geometry_msgs/msg/PointStamped')
    assert (got.header.stamp.sec, got.header.frame_id) == (4, 'world')
    assert (got.point.x, got.point.y, got.point.z) == (0.5, -0.25, 0.0)


def _chunk(k0=2500, n=100, names=('joint1', 'joint2'), spacing_ns=1_000_000, tamper=None):
    from builtin_interfaces.msg import Duration
    from rfnn_control.core.trajectories import make_reference
    from rfnn_control.core import params as P
    from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint
    ref = make_reference(P.load_config()['trajectory_node'])
    tr = JointTrajectory(joint_names=list(names))
    tr.header.stamp.sec, tr.header.stamp.nanosec = divmod(k0 * 1_000_000, 1_000_000_000)
    for i in range(n):
        s = ref.sample((k0 + i) * 1e-3)
        p = JointTrajectoryPoint(positions=s.q, velocities=s.qd, accelerations=s.qdd)
        p.time_from_start = Duration(sec=i * spacing_ns // 10**9, nanosec=i * spacing_ns % 10**9)
        if tamper is not None:
            tamper(i, p)
        tr.points.append(p)
    return tr, serialize_message(tr)[:cdr_size(tr)]


@pytest.mark.parametrize('n', [0, 1, 2, 3, 100, 1001])
def test_trajectory_reader_gives_the_deserialised_points(n):
    from rfnn_control.ros.serialization import TrajectoryCdr
    tr, raw = _chunk(n=n)
    got = TrajectoryCdr(['joint1', 'joint2']).read(raw, 1_000_000)
    assert got is not None and got[:2] == (2, 500_000_000) and got[2].shape == (n, 3, 2)
    for i, p in enumerate(tr.points):
        assert got[2][i].tolist() == [list(p.positions), list(p.velocities),
                                      list(p.accelerations)]
    # an independent writer's bytes (its own padding) read the same
    again = STORE.serialize_cdr(STORE.deserialize_cdr(raw, 'trajectory_msgs/msg/JointTrajectory'),
                                'trajectory_msgs/msg/JointTrajectory')
    assert (TrajectoryCdr(['joint1', 'joint2']).read(bytes(again), 1_000_000)[2]
            == got[2]).all()


def _effort(i, p):
    p.effort = [0.0, 0.0]


def _three(i, p):
    if i == 7:
        p.positions = [1.0, 2.0, 3.0]


@pytest.mark.parametrize('kw', [
    {'names': ('joint2', 'joint1')}, {'names': ('joint1', 'jointX')},
    {'spacing_ns': 2_000_000}, {'tamper': _effort}, {'tamper': _three}])
def test_trajectory_reader_refuses_every_other_layout(kw):
    from rfnn_control.ros.serialization import TrajectoryCdr
    reader = TrajectoryCdr(['joint1', 'joint2'])
    _, raw = _chunk(n=10, **kw)
    assert reader.read(raw, 1_000_000) is None
    _, good = _chunk(n=10)
    assert reader.read(good[:-1], 1_000_000) is None and reader.read(b'', 1_000_000) is None
    assert reader.read(good + b'\0\0\0\0', 1_000_000) is None
    huge = bytearray(good)
    huge[reader._count_at:reader._count_at + 4] = (2**31).to_bytes(4, 'little')
    assert reader.read(bytes(huge), 1_000_000) is None


@pytest.mark.parametrize('n', [0, 1, 100, 1001])
def test_trajectory_writer_gives_the_message_rclpy_and_rosbags_read(n):
    from rfnn_control.ros.serialization import TrajectoryCdr
    tr, _ = _chunk(n=n)
    values = [(list(p.positions), list(p.velocities), list(p.accelerations)) for p in tr.points]
    raw = TrajectoryCdr(['joint1', 'joint2']).write(2, 500_000_000, values, 1_000_000)
    strict = STORE.deserialize_cdr(raw, 'trajectory_msgs/msg/JointTrajectory')   # exact size
    again = deserialize_message(raw, JointTrajectory)
    assert again == tr and list(strict.joint_names) == ['joint1', 'joint2']
    assert [p.time_from_start.sec * 10**9 + p.time_from_start.nanosec for p in strict.points] \
        == [i * 1_000_000 for i in range(n)]
