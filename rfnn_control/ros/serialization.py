"""
Serialized messages: the CDR templates the nodes publish every step, and ``deserialize``.

The stamp and float64 values of a message of fixed layout are patched in its CDR
bytes in place; why and how fast: docs/nodes.md, "Performance" and "controller_node".
"""
from __future__ import annotations

import array
from itertools import groupby
from operator import attrgetter
import struct

import numpy as np
from rclpy.serialization import deserialize_message, serialize_message
from rosidl_parser import definition as D

from ..bag import cdr as fast_cdr

# bytes of each primitive in CDR (its alignment too)
_PRIMITIVE_SIZE = {
    'boolean': 1, 'octet': 1, 'char': 1, 'uint8': 1, 'int8': 1,
    'int16': 2, 'uint16': 2, 'wchar': 2,
    'int32': 4, 'uint32': 4, 'float': 4,
    'int64': 8, 'uint64': 8, 'double': 8,
}
_ENCAPSULATION = 4     # CDR header: representation id and options


def deserialize(cdr: bytes, msg_type):
    """
    Return the message of bytes taken raw; a clear error if they are no such message.

    The types the suite sends every step are decoded by the recording's own
    fast decoders (``bag.cdr``) into objects with the message's field names;
    anything they cannot parse exactly goes to rclpy's deserialiser, which decides.

    Parameters
    ----------
    cdr : bytes
        The serialized message.
    msg_type : type
        The ROS message class the topic carries.

    Returns
    -------
    message
        The decoded message (a ``bag.cdr`` object or a ``msg_type``).

    Raises
    ------
    ValueError
        The bytes are not a ``msg_type`` (truncated, garbled, not UTF-8 names).

    """
    typename = f"{msg_type.__module__.split('.')[0]}/msg/{msg_type.__name__}"
    if typename in fast_cdr.DECODERS:
        try:
            return fast_cdr.decode(cdr, typename)
        except ValueError:
            pass
    try:
        return deserialize_message(cdr, msg_type)
    except Exception as exc:   # noqa: BLE001 - rclpy's RMWError, UnicodeDecodeError, ...
        raise ValueError(f'{len(cdr)} bytes that are not a {msg_type.__name__} '
                         f'({type(exc).__name__}: {str(exc)[:120]})') from None


def darray(n: int):
    """
    Return a float64 array for a message field, filled in place each step.

    Parameters
    ----------
    n : int
        Number of values.

    Returns
    -------
    array.array
        ``n`` zeros of type 'd'.

    """
    return array.array('d', bytes(8 * n))


def _align(offset: int, size: int, pads=None) -> int:
    aligned = (offset + size - 1) // size * size
    if pads is not None and aligned > offset:
        pads.append((offset, aligned))
    return aligned


def _size_of(value, slot, offset: int, pads=None) -> int:
    """
    Return the payload offset after ``value`` of type ``slot`` starting at ``offset``.

    ``pads``, if given, collects the (start, end) payload ranges of alignment padding.
    """
    if isinstance(slot, D.BasicType):
        size = _PRIMITIVE_SIZE[slot.typename]
        return _align(offset, size, pads) + size
    if isinstance(slot, D.AbstractString):
        if isinstance(slot, D.AbstractWString):
            raise NotImplementedError('cdr_size: wide strings are not supported')
        n = len(value.encode('utf-8') if isinstance(value, str) else value)
        return _align(offset, 4, pads) + 4 + n + 1          # length, characters, NUL
    if isinstance(slot, D.NamespacedType):
        for name, sub in zip(value.__slots__, value.SLOT_TYPES):
            offset = _size_of(getattr(value, name), sub, offset, pads)
        return offset
    if isinstance(slot, D.AbstractNestedType):
        if isinstance(slot, D.AbstractSequence):
            offset = _align(offset, 4, pads) + 4             # the element count
        inner = slot.value_type
        if isinstance(inner, D.BasicType) and len(value):
            size = _PRIMITIVE_SIZE[inner.typename]
            return _align(offset, size, pads) + size * len(value)
        for item in value:
            offset = _size_of(item, inner, offset, pads)
        return offset
    raise NotImplementedError(f'cdr_size: field type {type(slot).__name__}')


def _padding(msg) -> list:
    """Return the byte ranges of ``msg``'s CDR that are alignment padding (any value)."""
    pads, offset = [], 0
    for name, slot in zip(msg.__slots__, msg.SLOT_TYPES):
        offset = _size_of(getattr(msg, name), slot, offset, pads)
    return [(a + _ENCAPSULATION, b + _ENCAPSULATION) for a, b in pads]


def cdr_size(msg) -> int:
    """
    Return the exact length in bytes of ``msg`` serialized as CDR.

    Walks the message's layout with CDR's alignment rules (each primitive
    aligned to its size relative to the payload, strings and sequences led by
    a uint32 length), so no deserialiser has to be asked.

    Parameters
    ----------
    msg : ROS 2 message instance
        The message, with its arrays and strings at their final lengths.

    Returns
    -------
    int
        Encapsulation header plus payload, without trailing padding.

    """
    offset = 0
    for name, slot in zip(msg.__slots__, msg.SLOT_TYPES):
        offset = _size_of(getattr(msg, name), slot, offset)
    return _ENCAPSULATION + offset


class CdrTemplate:
    """
    A message of fixed layout kept as its serialized CDR bytes.

    The hot loop patches the stamp and the float64 values in place and
    publishes the bytes: rclpy publishes ``bytes`` as a serialized message
    instead of converting a Python message (docs/nodes.md, Performance). The
    layout comes from serializing ``msg`` once with sentinel values, so the
    bytes are rclpy's own serialization of the same message. ``stamp`` names
    the builtin_interfaces/Time field ('header.stamp' or 'clock', None for an
    unstamped message); ``arrays`` the float64 array fields (or float64 fields,
    dotted: 'point.x'), in the order ``set`` takes their values.
    """

    def __init__(self, msg, arrays=(), stamp='header.stamp'):
        if stamp is not None:
            t = attrgetter(stamp)(msg)
            t.sec, t.nanosec = 0x5A5A5A5A, 0x3C3C3C3C
        sentinels = []
        for name in arrays:
            path, _, last = name.rpartition('.')
            parent = attrgetter(path)(msg) if path else msg
            a = getattr(parent, last)
            if isinstance(a, float):          # a float64 field ('point.x')
                setattr(parent, last, 1e299 * (1.0 + (len(sentinels) + 1) / 4096.0))
                sentinels.append(getattr(parent, last))
                continue
            for i in range(len(a)):
                a[i] = 1e299 * (1.0 + (len(sentinels) + 1) / 4096.0)
                sentinels.append(a[i])
        cdr = self._exact(serialize_message(msg), msg)
        order = '<' if cdr[1] & 1 else '>'
        self.buf = bytearray(cdr)
        self._stamp = struct.Struct(order + 'iI')
        self._stamp_at = (None if stamp is None
                          else self._find(cdr, self._stamp.pack(0x5A5A5A5A, 0x3C3C3C3C)))
        at = [self._find(cdr, struct.pack(order + 'd', v)) for v in sentinels]
        # the values of one array are contiguous: pack runs of consecutive offsets at once
        self._runs = []
        for _, run in groupby(range(len(at)), lambda i: at[i] - 8 * i):
            run = list(run)
            i, j = run[0], run[-1] + 1
            self._runs.append((at[i], i, j, struct.Struct(f'{order}{j - i}d')))
        self.n_values = len(sentinels)

    @staticmethod
    def _exact(cdr: bytes, msg) -> bytes:
        """
        Cut ``serialize_message``'s output to the message's exact length.

        These wheels may return a few bytes of uninitialised memory after the
        message (seen: 108 bytes for a 100-byte JointState), which strict
        readers (rosbags) reject. The length comes from the layout
        (``cdr_size``); one deserialisation checks it.
        """
        n = cdr_size(msg)
        if n > len(cdr):
            raise ValueError(f'CdrTemplate: {type(msg).__name__} serialised to {len(cdr)} '
                             f'bytes, shorter than its layout ({n})')
        deserialize_message(cdr[:n], type(msg))
        return cdr[:n]

    @staticmethod
    def _find(cdr: bytes, pattern: bytes) -> int:
        at = cdr.find(pattern)
        if at < 0 or cdr.find(pattern, at + 1) >= 0:
            raise ValueError('CdrTemplate: a sentinel is missing or repeated in the CDR')
        return at

    def set(self, sec: int, nanosec: int, values=()) -> bytes:  # noqa: A003
        """
        Return the message's bytes with this stamp and these float64 values.

        Parameters
        ----------
        sec, nanosec : int
            The stamp (ignored for an unstamped message).
        values : sequence of float
            ``n_values`` values, the arrays' in the order given at construction.

        Returns
        -------
        bytes
            The serialized message.

        """
        buf = self.buf
        if self._stamp_at is not None:
            self._stamp.pack_into(buf, self._stamp_at, sec, nanosec)
        for at, i, j, packer in self._runs:
            packer.pack_into(buf, at, *values[i:j])
        return bytes(buf)


class TrajectoryCdr:
    """
    Read (and write) the points of a serialized ``JointTrajectory`` at computed offsets.

    For the chunks the trajectory node publishes (these joint names in this
    order, an empty frame id, each point with one position, velocity and
    acceleration per joint and no effort, little-endian CDR) the points are
    gathered with numpy from offsets computed once per point count
    (docs/nodes.md, "controller_node"). ``read`` returns None for anything
    else and the caller deserialises it the general way.

    Parameters
    ----------
    joint_names : sequence of str
        The joint names, in the order the fast path accepts.

    """

    def __init__(self, joint_names):
        from trajectory_msgs.msg import JointTrajectory
        msg = JointTrajectory(joint_names=list(joint_names))
        msg.header.stamp.sec, msg.header.stamp.nanosec = 0x5A5A5A5A, 0x3C3C3C3C
        cdr = CdrTemplate._exact(serialize_message(msg), msg)
        self.n_joints = len(joint_names)
        self._stamp_at = CdrTemplate._find(cdr, struct.pack('<iI', 0x5A5A5A5A, 0x3C3C3C3C))
        self._count_at = len(cdr) - 4          # the (empty) points sequence's length
        dont_care = [(2, 4), (self._stamp_at, self._stamp_at + 8)] + _padding(msg)
        self._fixed = [(a, b, bytes(cdr[a:b])) for a, b in _complement(dont_care,
                                                                       self._count_at)]
        self._prefix = bytearray(cdr[:self._count_at])
        for a, b in dont_care:                 # written as zeros, as rosbags writes them
            if b <= self._count_at and a >= 4:
                self._prefix[a:b] = bytes(b - a)
        self._layouts = {}

    def _layout(self, n: int):
        """Return (end, count indices, time indices, value indices) for n points."""
        if n not in self._layouts:
            j = self.n_joints
            off = self._count_at + 4 - _ENCAPSULATION        # payload offset of point 0
            counts, times, values = [], [], []
            for _ in range(n):
                for _ in range(3):                           # positions, velocities, accelerations
                    off = _align(off, 4)
                    counts.append(off)
                    off = _align(off + 4, 8)
                    values.extend(range(off, off + 8 * j, 8))
                    off += 8 * j
                off = _align(off, 4)
                counts.append(off)                           # effort: empty
                times += [off + 4, off + 8]                  # time_from_start sec, nanosec
                off += 12
            u4 = np.asarray([(o + _ENCAPSULATION) // 4 for o in counts + times], dtype=np.intp)
            self._layouts[n] = (off + _ENCAPSULATION, u4[:len(counts)], u4[len(counts):],
                                np.asarray(values, dtype=np.intp) // 8)
        return self._layouts[n]

    def read(self, cdr: bytes, dt_ns: int):
        """
        Return ``(sec, nanosec, values)`` of a chunk of the fast layout, else None.

        Parameters
        ----------
        cdr : bytes
            A serialized ``trajectory_msgs/JointTrajectory``.
        dt_ns : int
            The spacing ``time_from_start`` must have (point i at i * dt_ns).

        Returns
        -------
        tuple or None
            The header stamp and a float64 array of shape (n points, 3, joints):
            positions, velocities, accelerations per point; None if the layout,
            the counts or the spacing differ (then deserialise and check the
            general way).

        """
        if len(cdr) < self._count_at + 4 or cdr[1] != 1:
            return None
        for start, end, ref in self._fixed:
            if cdr[start:end] != ref:
                return None
        n = struct.unpack_from('<I', cdr, self._count_at)[0]
        if n > (len(cdr) - self._count_at) // 40:             # 40 bytes: the smallest point
            return None
        end, counts, times, values = self._layout(n)
        if len(cdr) != end:
            return None
        u4 = np.frombuffer(cdr, '<u4', count=len(cdr) // 4)
        expect = np.tile([self.n_joints] * 3 + [0], n)
        tfs = np.arange(n, dtype=np.int64) * dt_ns
        if not (np.array_equal(u4[counts], expect)
                and np.array_equal(u4[times[0::2]], tfs // 1_000_000_000)
                and np.array_equal(u4[times[1::2]], tfs % 1_000_000_000)):
            return None
        f8 = np.frombuffer(cdr, '<f8', count=(len(cdr) - 4) // 8, offset=4)
        sec, nsec = struct.unpack_from('<iI', cdr, self._stamp_at)
        return sec, nsec, f8[values].reshape(n, 3, self.n_joints)

    def write(self, sec: int, nanosec: int, values, dt_ns: int) -> bytes:
        """
        Return the CDR of a chunk of the fast layout (what ``read`` reads back).

        Parameters
        ----------
        sec, nanosec : int
            The header stamp (the first point's time).
        values : array_like
            Shape (n points, 3, joints): positions, velocities, accelerations.
        dt_ns : int
            The points' spacing: ``time_from_start`` of point i is i * dt_ns.

        Returns
        -------
        bytes
            The serialized ``trajectory_msgs/JointTrajectory``.

        """
        values = np.asarray(values, dtype=np.float64)
        n = len(values)
        end, counts, times, index = self._layout(n)
        buf = bytearray(end)
        buf[:self._count_at] = self._prefix
        struct.pack_into('<iI', buf, self._stamp_at, sec, nanosec)
        struct.pack_into('<I', buf, self._count_at, n)
        u4 = np.frombuffer(buf, '<u4', count=end // 4)
        u4[counts] = np.tile([self.n_joints] * 3 + [0], n)
        tfs = np.arange(n, dtype=np.int64) * dt_ns
        u4[times[0::2]] = tfs // 1_000_000_000
        u4[times[1::2]] = tfs % 1_000_000_000
        np.frombuffer(buf, '<f8', count=(end - 4) // 8, offset=4)[index] = values.reshape(-1)
        return bytes(buf)


def _complement(ranges, end: int) -> list:
    """Return the (start, end) byte ranges of [0, end) outside ``ranges``."""
    out, start = [], 0
    for a, b in sorted(ranges):
        if a > start:
            out.append((start, a))
        start = max(start, b)
    if start < end:
        out.append((start, end))
    return out
