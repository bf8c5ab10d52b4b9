"""
The fast CDR decoders (rfnn_control.bag.cdr) against rosbags.

The fast decoders the analysis uses for the 1 kHz topics agree with rosbags
(an independent implementation) on every message rosbags writes, and refuse
what is not exactly such a message.
"""
from __future__ import annotations

from hypothesis import given, settings
from hypothesis import strategies as st
import numpy as np
import pytest
from rfnn_control.bag import cdr

rosbags = pytest.importorskip('rosbags')
from rosbags.typesys import get_typestore, Stores  # noqa: E402

TS = get_typestore(Stores.ROS2_JAZZY)
T = TS.types
floats = st.floats(allow_nan=True, allow_infinity=True, width=64)
text = st.text(max_size=12)
stamps = st.tuples(st.integers(-2**31, 2**31 - 1), st.integers(0, 2**32 - 1))


def _header(stamp, frame):
    time = T['builtin_interfaces/msg/Time'](sec=stamp[0], nanosec=stamp[1])
    return T['std_msgs/msg/Header'](stamp=time, frame_id=frame)


def _same(a, b):
    return np.array_equal(np.asarray(a, dtype=float), np.asarray(b, dtype=float), equal_nan=True)


@settings(max_examples=300, deadline=None)
@given(stamp=stamps, frame=text, names=st.lists(text, max_size=6),
       pos=st.lists(floats, max_size=6), vel=st.lists(floats, max_size=3),
       eff=st.lists(floats, max_size=3), little=st.booleans())
def test_joint_state_matches_rosbags(stamp, frame, names, pos, vel, eff, little):
    msg = T['sensor_msgs/msg/JointState'](header=_header(stamp, frame), name=names,
                                          position=np.array(pos, dtype=float),
                                          velocity=np.array(vel, dtype=float),
                                          effort=np.array(eff, dtype=float))
    raw = bytes(TS.serialize_cdr(msg, 'sensor_msgs/msg/JointState', little_endian=little))
    got = cdr.joint_state(raw)
    ref = TS.deserialize_cdr(raw, 'sensor_msgs/msg/JointState')
    assert (got.header.stamp.sec, got.header.stamp.nanosec) == (ref.header.stamp.sec,
                                                                ref.header.stamp.nanosec)
    assert got.header.frame_id == ref.header.frame_id and got.name == list(ref.name)
    for f in ('position', 'velocity', 'effort'):
        assert _same(getattr(got, f), getattr(ref, f))
    # a truncated message is refused, never half-read
    for cut in (1, 4, 9):
        if len(raw) > cut + 4:
            with pytest.raises(ValueError):
                cdr.decode(raw[:-cut], 'sensor_msgs/msg/JointState')


@settings(max_examples=100, deadline=None)
@given(sets=st.lists(st.lists(st.sampled_from(['a', 'b', 'ab', 'joint1', 'tau_d_1', '']),
                              max_size=4), min_size=1, max_size=12),
       little=st.booleans())
def test_interleaved_topics_keep_their_own_names(sets, little):
    """A streamed bag interleaves topics: each message gets its own names, cached or not."""
    for names in sets + sets[::-1]:
        msg = T['sensor_msgs/msg/JointState'](header=_header((1, 2), ''), name=names,
                                              position=np.zeros(len(names)),
                                              velocity=np.zeros(0), effort=np.zeros(0))
        raw = bytes(TS.serialize_cdr(msg, 'sensor_msgs/msg/JointState', little_endian=little))
        assert cdr.joint_state(raw).name == names


@settings(max_examples=100, deadline=None)
@given(data=st.lists(floats, max_size=5), labels=st.lists(text, max_size=2), stamp=stamps,
       xyz=st.tuples(floats, floats, floats))
def test_commands_clock_and_point_match_rosbags(data, labels, stamp, xyz):
    dims = [T['std_msgs/msg/MultiArrayDimension'](label=lb, size=i, stride=2 * i)
            for i, lb in enumerate(labels)]
    m = T['std_msgs/msg/Float64MultiArray'](
        layout=T['std_msgs/msg/MultiArrayLayout'](dim=dims, data_offset=3),
        data=np.array(data, dtype=float))
    raw = bytes(TS.serialize_cdr(m, 'std_msgs/msg/Float64MultiArray'))
    got = cdr.float64_multi_array(raw)
    assert _same(got.data, data) and got.data_offset == 3
    assert got.layout_dim == [(lb, i, 2 * i) for i, lb in enumerate(labels)]
    c = T['rosgraph_msgs/msg/Clock'](clock=T['builtin_interfaces/msg/Time'](
        sec=stamp[0], nanosec=stamp[1]))
    got = cdr.clock(bytes(TS.serialize_cdr(c, 'rosgraph_msgs/msg/Clock')))
    assert (got.clock.sec, got.clock.nanosec) == stamp
    p = T['geometry_msgs/msg/PointStamped'](header=_header(stamp, 'world'),
                                            point=T['geometry_msgs/msg/Point'](x=xyz[0], y=xyz[1],
                                                                               z=xyz[2]))
    got = cdr.point_stamped(bytes(TS.serialize_cdr(p, 'geometry_msgs/msg/PointStamped')))
    assert _same((got.point.x, got.point.y, got.point.z), xyz) and got.header.frame_id == 'world'


def test_not_plain_cdr_is_refused():
    with pytest.raises(ValueError):
        cdr.decode(b'\x00\x03\x00\x00' + bytes(40), 'sensor_msgs/msg/JointState')   # PL_CDR
    with pytest.raises(ValueError):
        cdr.decode(b'\x00\x01', 'rosgraph_msgs/msg/Clock')
    with pytest.raises(ValueError):
        cdr.decode(b'\x00\x01\x00\x00', 'std_msgs/msg/String')     # no fast decoder


def test_a_topic_the_fast_decoder_misreads_is_decoded_with_rosbags(monkeypatch, tmp_path):
    """
    Check that rosbags stays the authority.

    If the fast decoder disagrees with it on a topic's first messages, the
    whole topic is decoded by rosbags.
    """
    from rfnn_control.bag import reader as bagio
    from rfnn_control.bag.writer import write_bag
    from rfnn_control.core.simulation import simulate
    bag = tmp_path / 'bag'
    write_bag(simulate('I', 'PD', 0.05), bag)
    honest = bagio.read_bag(bag)
    real = cdr.joint_state

    def wrong(data):
        m = real(data)
        m.position = type(m.position)('d', [v + 1.0 for v in m.position])
        return m
    monkeypatch.setitem(cdr.DECODERS, 'sensor_msgs/msg/JointState', wrong)
    rec = bagio.read_bag(bag)
    assert any('fast decoder disagreed' in n for n in rec.notes)
    assert np.array_equal(rec.data['q_1'], honest.data['q_1'])
