"""
Fast CDR decoding of the suite's high-rate message types (no ROS imports).

JointState, Float64MultiArray, Clock and PointStamped, parsed with ``struct`` into
slotted objects with the attribute names the analysis reads (float64 sequences as
``array('d')``); docs/analysis.md ("Decoding speed") says why and how rosbags stays the
authority. Bytes that are not exactly the layout raise ValueError (rosbags decides).
"""
from __future__ import annotations

from array import array
import struct
import sys

_NATIVE_LE = sys.byteorder == 'little'
_LE = {c: struct.Struct('<' + c) for c in ('i', 'I', 'd')}
_BE = {c: struct.Struct('>' + c) for c in ('i', 'I', 'd')}


class Time:
    __slots__ = ('sec', 'nanosec')

    def __init__(self, sec, nanosec):
        self.sec, self.nanosec = sec, nanosec


class Header:
    __slots__ = ('stamp', 'frame_id')

    def __init__(self, stamp, frame_id):
        self.stamp, self.frame_id = stamp, frame_id


class JointState:
    __slots__ = ('header', 'name', 'position', 'velocity', 'effort')


class Float64MultiArray:
    __slots__ = ('layout_dim', 'data_offset', 'data')


class Clock:
    __slots__ = ('clock',)


class Point:
    __slots__ = ('x', 'y', 'z')


class PointStamped:
    __slots__ = ('header', 'point')


class _Reader:
    """
    Sequential CDR (XCDR1, plain) reader.

    Alignment is relative to the payload after the 4-byte encapsulation header.
    """

    __slots__ = ('b', 'p', 's', 'end')

    def __init__(self, data: bytes):
        if len(data) < 4 or data[0] != 0 or data[1] not in (0, 1):
            raise ValueError('not plain CDR')
        self.b, self.p, self.end = data, 4, len(data)
        self.s = _LE if data[1] == 1 else _BE

    def _align(self, n):
        r = (self.p - 4) % n
        if r:
            self.p += n - r

    def _scalar(code, size):
        """Return the method that reads one aligned scalar (struct ``code``, ``size`` bytes)."""
        def read(self):
            self._align(size)
            v = self.s[code].unpack_from(self.b, self.p)[0]
            self.p += size
            return v
        return read

    u32, i32, f64 = _scalar('I', 4), _scalar('i', 4), _scalar('d', 8)
    del _scalar

    def string(self):
        n = self.u32()
        if n < 1 or self.p + n > self.end or self.b[self.p + n - 1] != 0:
            raise ValueError('bad string')
        v = self.b[self.p:self.p + n - 1].decode('utf-8')
        self.p += n
        return v

    def strings(self):
        n = self.u32()
        if n > self.end:
            raise ValueError('bad sequence length')
        return [self.string() for _ in range(n)]

    def f64s(self):
        """
        Read a float64 sequence as array('d').

        8 bytes a value (a tuple of floats takes 32): what keeps a long
        recording in memory.
        """
        n = self.u32()
        if not n:
            return array('d')
        self._align(8)
        if self.p + 8 * n > self.end:
            raise ValueError('bad sequence length')
        v = array('d', self.b[self.p:self.p + 8 * n])
        if (self.s is _LE) != _NATIVE_LE:
            v.byteswap()
        self.p += 8 * n
        return v

    def time(self):
        return Time(self.i32(), self.u32())

    def header(self):
        return Header(self.time(), self.string())

    def done(self):
        # rosbags' rule: the payload ends within the final 4-byte alignment
        if not self.end - 3 <= self.p <= self.end:
            raise ValueError('CDR size mismatch')


# the names of a topic's JointStates are the same in every message: a name block
# seen before (its bytes, from the same alignment) is reused instead of parsed;
# a few are kept, since a streamed bag interleaves the topics
_NAMES = {}
_NAME_BLOCKS = 8


def joint_state(data: bytes) -> JointState:
    r = _Reader(data)
    m = JointState()
    m.header = r.header()
    start, phase = r.p, (r.p - 4) % 4
    blocks = _NAMES.get(phase)
    if blocks is None:          # not setdefault: no new list per message on the 1 kHz path
        blocks = _NAMES[phase] = []
    for block in blocks:
        if data.startswith(block[0], start):
            m.name, r.p = block[1], start + len(block[0])
            break
    else:
        m.name = r.strings()
        blocks.insert(0, (data[start:r.p], m.name))
        del blocks[_NAME_BLOCKS:]
    m.position, m.velocity, m.effort = r.f64s(), r.f64s(), r.f64s()
    r.done()
    return m


def float64_multi_array(data: bytes) -> Float64MultiArray:
    r = _Reader(data)
    m = Float64MultiArray()
    dims = []
    for _ in range(r.u32()):
        dims.append((r.string(), r.u32(), r.u32()))
        if len(dims) > r.end:
            raise ValueError('bad sequence length')
    m.layout_dim, m.data_offset, m.data = dims, r.u32(), r.f64s()
    r.done()
    return m


def clock(data: bytes) -> Clock:
    r = _Reader(data)
    m = Clock()
    m.clock = r.time()
    r.done()
    return m


def point_stamped(data: bytes) -> PointStamped:
    r = _Reader(data)
    m = PointStamped()
    m.header = r.header()
    p = Point()
    p.x, p.y, p.z = r.f64(), r.f64(), r.f64()
    m.point = p
    r.done()
    return m


DECODERS = {
    'sensor_msgs/msg/JointState': joint_state,
    'std_msgs/msg/Float64MultiArray': float64_multi_array,
    'rosgraph_msgs/msg/Clock': clock,
    'geometry_msgs/msg/PointStamped': point_stamped,
}


def decode(data: bytes, msgtype: str):
    """
    Decode one CDR message of a type the fast decoder knows.

    Parameters
    ----------
    data : bytes
        The serialized message (with its encapsulation header).
    msgtype : str
        ROS type name, e.g. ``sensor_msgs/msg/JointState``.

    Returns
    -------
    object
        The message, with the fields the analysis reads.

    Raises
    ------
    ValueError
        For bytes that are not exactly that layout, or a type without a fast
        decoder.

    """
    fn = DECODERS.get(msgtype)
    if fn is None:
        raise ValueError(f'no fast decoder for {msgtype}')
    try:
        return fn(data)
    except (struct.error, UnicodeDecodeError, IndexError) as exc:
        raise ValueError(str(exc)) from exc


def _eq(a, b) -> bool:
    """Float sequences equal bit for bit, NaN included."""
    a, b = list(a), list(b)
    return len(a) == len(b) and all(x == y or (x != x and y != y) for x, y in zip(a, b))


def agrees(fast, ref, msgtype: str) -> bool:
    """
    Return whether a fast-decoded message carries what the reference decoder's does.

    Compared in the fields the analysis reads; the reference is rosbags'.

    Parameters
    ----------
    fast : object
        The message from :func:`decode`.
    ref : object
        The same bytes decoded by rosbags.
    msgtype : str
        ROS type name.

    Returns
    -------
    bool
        True if every field the analysis reads is equal (floats bit for bit).

    """
    if msgtype == 'sensor_msgs/msg/JointState':
        return ((fast.header.stamp.sec, fast.header.stamp.nanosec)
                == (ref.header.stamp.sec, ref.header.stamp.nanosec)
                and list(fast.name) == list(ref.name)
                and all(_eq(getattr(fast, f), getattr(ref, f))
                        for f in ('position', 'velocity', 'effort')))
    if msgtype == 'std_msgs/msg/Float64MultiArray':
        return _eq(fast.data, ref.data)
    if msgtype == 'rosgraph_msgs/msg/Clock':
        return (fast.clock.sec, fast.clock.nanosec) == (ref.clock.sec, ref.clock.nanosec)
    if msgtype == 'geometry_msgs/msg/PointStamped':
        return ((fast.header.stamp.sec, fast.header.stamp.nanosec)
                == (ref.header.stamp.sec, ref.header.stamp.nanosec)
                and _eq((fast.point.x, fast.point.y, fast.point.z),
                        (ref.point.x, ref.point.y, ref.point.z)))
    return False
