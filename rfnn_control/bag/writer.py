"""
Writing recordings: the recorder's rosbag2 pieces that need no ROS, and in-process runs as bags.

The ``ros2msg`` schema text exactly as rosbag2 builds it, offered-QoS YAML,
metadata.yaml; :class:`SimLogClock`, the log-time rule of docs/interfaces.md (the
recorder, ``rfnn export`` and :func:`write_bag` follow it); :class:`Messages`, the
messages the package writes; :func:`write_bag`, an in-process SimResult written as the
suite would record it. Reading recordings is rfnn_control.bag.reader's.
"""
from __future__ import annotations

import bisect
from collections import deque
import os
from pathlib import Path
import re
import struct
import sys

import numpy as np
import yaml

from ..interfaces import (BASE_FRAME, cdr_stamp_ns, CLOCK, COMMANDS, DEFAULT_DT, DIAGNOSTICS,
                          JOINT_NAMES, JOINT_STATES, plane_point, POINT, SIGNAL_NAMES, SIGNALS,
                          SIM_STAMPED, TOPICS, TRAJECTORY, TRUE_SIGNAL_NAMES, TRUE_SIGNALS)

DELIMITER = '=' * 80 + '\n'
_FIELD_TYPE = re.compile(r'(?:^|\n)\s*([a-zA-Z0-9_/]+)(?:\[[^\]]*\])?\s+')
_PRIMITIVES = {'bool', 'byte', 'char', 'float32', 'float64', 'int8', 'uint8', 'int16', 'uint16',
               'int32', 'uint32', 'int64', 'uint64', 'string'}


def _share_dirs(package: str):
    """Return where share/``package`` may be: the ament index, then the Python prefix (wheels)."""
    out = []
    for prefix in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep):
        if prefix:
            out.append(Path(prefix) / 'share' / package)
    out.append(Path(sys.prefix) / 'share' / package)
    return out


def _msg_file(type_name: str) -> Path:
    parts = type_name.split('/')
    if len(parts) == 2:
        pkg, ns, name = parts[0], 'msg', parts[1]
    elif len(parts) == 3:
        pkg, ns, name = parts
    else:
        raise ValueError(f'message type {type_name!r} not understood')
    for d in _share_dirs(pkg):
        f = d / ns / f'{name}.msg'
        if f.is_file():
            return f
    raise FileNotFoundError(f'no .msg definition for {type_name}')


def _dependencies(text: str, package: str):
    types = set(_FIELD_TYPE.findall(text)) - _PRIMITIVES
    return sorted({t if '/' in t else f'{package}/{t}' for t in types})


def message_definition(type_name: str) -> str:
    """
    Return the complete ``ros2msg`` definition of a message type.

    The .msg texts of the type and every type it uses, concatenated as rosbag2
    does (each dependency once, depth first, after a line of 80 '=' and
    ``MSG: pkg/Name``).

    Parameters
    ----------
    type_name : str
        E.g. ``sensor_msgs/msg/JointState``.

    Returns
    -------
    str
        The schema text of the MCAP channel.

    """
    seen = set()

    def walk(t, depth=50):
        if depth <= 0:
            raise RecursionError(f'message definition of {type_name} nests too deeply')
        text = _msg_file(t).read_text(encoding='utf-8')
        out = text
        for dep in _dependencies(text, t.split('/')[0]):
            if dep not in seen:
                seen.add(dep)
                out += '\n' + DELIMITER + f'MSG: {dep}\n' + walk(dep, depth - 1)
        return out

    return walk(type_name)


# -- QoS as rosbag2 writes it ---------------------------------------------------
def qos_profile_dict(reliability: str, durability: str, depth: int, history: str = 'keep_last'):
    inf = {'sec': 9223372036, 'nsec': 854775807}
    return {'history': history, 'depth': depth, 'reliability': reliability,
            'durability': durability, 'deadline': dict(inf), 'lifespan': dict(inf),
            'liveliness': 'automatic', 'liveliness_lease_duration': dict(inf),
            'avoid_ros_namespace_conventions': False}


def qos_yaml(profiles) -> str:
    return yaml.safe_dump(list(profiles), sort_keys=False)


def read_previous_segments(directory) -> dict | None:
    """
    Return the rosbag2_bagfile_information of a recording already in ``directory``.

    A recorder restarted into it appends a segment.

    Parameters
    ----------
    directory : str or pathlib.Path
        The recording directory.

    Returns
    -------
    dict or None
        The parsed information of its metadata.yaml, None if there is none.

    """
    path = Path(directory) / 'metadata.yaml'
    try:
        info = (yaml.safe_load(path.read_text(encoding='utf-8')) or {}).get(
            'rosbag2_bagfile_information')
    except (OSError, yaml.YAMLError, AttributeError):
        return None
    return info if isinstance(info, dict) else None


def write_metadata(directory, file_name: str, topics: list, starting_ns: int, duration_ns: int,
                   ros_distro: str = 'jazzy', custom: dict | None = None,
                   previous: dict | None = None):
    """
    metadata.yaml of an mcap recording (rosbag2 format version 9).

    ``topics``: dicts with name, type, qos (list of profile dicts),
    type_hash, count, of the file being written. ``previous``: the metadata of
    the segments recorded before into the same directory (a restarted
    recorder), whose files and counts are kept ahead of this one's.
    """
    previous = previous or {}
    files = [f for f in previous.get('files') or [] if f.get('path') != file_name]
    files.append({'path': file_name,
                  'starting_time': {'nanoseconds_since_epoch': int(starting_ns)},
                  'duration': {'nanoseconds': int(duration_ns)},
                  'message_count': sum(t['count'] for t in topics)})
    counts, meta = {}, {}
    for e in previous.get('topics_with_message_count') or []:
        tm = e.get('topic_metadata') or {}
        if tm.get('name'):
            meta[tm['name']] = tm
            counts[tm['name']] = counts.get(tm['name'], 0) + int(e.get('message_count') or 0)
    for t in topics:
        meta.setdefault(t['name'], {'name': t['name'], 'type': t['type'],
                                    'serialization_format': 'cdr',
                                    'offered_qos_profiles': t['qos'],
                                    'type_description_hash': t.get('type_hash', '')})
        counts[t['name']] = counts.get(t['name'], 0) + t['count']
    starts = [f['starting_time']['nanoseconds_since_epoch'] for f in files]
    ends = [f['starting_time']['nanoseconds_since_epoch'] + f['duration']['nanoseconds']
            for f in files]
    info = {
        'version': 9,
        'storage_identifier': 'mcap',
        'duration': {'nanoseconds': int(max(ends) - min(starts))},
        'starting_time': {'nanoseconds_since_epoch': int(min(starts))},
        'message_count': sum(f['message_count'] for f in files),
        'topics_with_message_count': [{'topic_metadata': meta[n], 'message_count': counts[n]}
                                      for n in meta],
        'compression_format': '',
        'compression_mode': '',
        'relative_file_paths': [f['path'] for f in files],
        'files': files,
        'custom_data': {**(previous.get('custom_data') or {}), **(custom or {})},
        'ros_distro': ros_distro,
    }
    _write_metadata(directory, info)


def _write_metadata(directory, info: dict):
    """metadata.yaml written whole or not at all (a temporary file, then a rename)."""
    path = Path(directory) / 'metadata.yaml'
    tmp = path.with_suffix('.yaml.tmp')
    tmp.write_text(yaml.safe_dump({'rosbag2_bagfile_information': info}, sort_keys=False),
                   encoding='utf-8')
    os.replace(tmp, path)


class McapBag:
    """
    A rosbag2 directory (one MCAP file, metadata.yaml) whose messages keep a publish time.

    rosbags' Writer gives a message one time (log = publish); a copy of a
    recording that must keep the order its messages were sent in (``rfnn
    export`` of an arm whose clock went back) writes each with its own.
    Use as a context manager; metadata.yaml is written on exit.

    Parameters
    ----------
    directory : str or Path
        The new bag directory (created; must not exist).
    library : str
        The MCAP header's library field.

    """

    def __init__(self, directory, library: str):
        from mcap.writer import CompressionType, Writer
        self.dir = Path(directory)
        self.dir.mkdir(parents=True)
        self.file_name = f'{self.dir.name}_0.mcap'
        self._file = open(self.dir / self.file_name, 'wb')
        self.writer = Writer(self._file, compression=CompressionType.ZSTD)
        self.writer.start(profile='ros2', library=library)
        self.custom, self.topics, self._schemas = {}, {}, {}
        self.first = self.last = None

    def set_custom_data(self, key: str, value: str) -> None:
        """Store ``key: value`` in metadata.yaml's custom_data."""
        self.custom[key] = str(value)

    def add_connection(self, topic: str, mtype: str, typestore, qos=None) -> str:
        """
        Register ``topic`` of type ``mtype``; return the handle :meth:`write` takes.

        ``qos``: an interfaces.Qos offered in metadata.yaml (none given: none offered).
        """
        if mtype not in self._schemas:
            msgdef = typestore.generate_msgdef(mtype, ros_version=2)[0]
            self._schemas[mtype] = self.writer.register_schema(mtype, 'ros2msg', msgdef.encode())
        profiles = [] if qos is None else [qos_profile_dict(qos.reliability, qos.durability,
                                                            qos.depth)]
        channel = self.writer.register_channel(
            topic, 'cdr', self._schemas[mtype],
            {'offered_qos_profiles': qos_yaml(profiles), 'topic_type_hash': ''})
        self.topics[topic] = {'name': topic, 'type': mtype, 'qos': profiles, 'type_hash': '',
                              'count': 0, 'channel': channel}
        return topic

    def write(self, topic: str, log_ns: int, data: bytes, publish_ns: int | None = None):
        """Write one message at ``log_ns``, published at ``publish_ns`` (default: the log time)."""
        entry = self.topics[topic]
        self.writer.add_message(entry['channel'], log_time=int(log_ns), data=bytes(data),
                                publish_time=int(log_ns if publish_ns is None else publish_ns))
        entry['count'] += 1
        self.first = log_ns if self.first is None else min(self.first, log_ns)
        self.last = log_ns if self.last is None else max(self.last, log_ns)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.writer.finish()
        self._file.close()
        t0 = self.first or 0
        write_metadata(self.dir, self.file_name, list(self.topics.values()), t0,
                       (self.last or 0) - t0, custom=self.custom)
        return False


# -- the log time: the simulation clock -------------------------------------------
REFERENCE_STAMPED = (TRAJECTORY, POINT)   # stamped in the controller's reference time
_REF = object()          # marks a pending reference message (SimLogClock._place_reference)


class SimLogClock:
    """
    Log times on the simulation clock, as ``ros2 bag record --use-sim-time`` gives them.

    The rule is docs/interfaces.md's "Recordings: the log time": a topic stamped
    in sim time (``interfaces.SIM_STAMPED``) at its stamp, any other message at
    the stamp of the last ``clock`` message sent before it (by the DDS source
    timestamps), at ``start`` before the first. A message sent after the last
    clock seen (or before any) waits in ``pending`` until a clock sent after it
    has been seen (the clock's subscription may be taken after the message's),
    or until :meth:`flush` (the recorder flushes what waited half a second).
    "When" below is that time of sending: any clock, the same for every message.

    The reference (``REFERENCE_STAMPED``: the trajectory chunks and points)
    is stamped in the controller's reference time, which is the sim time
    with ``time_base: stamps`` but starts at 0 at the controller's first
    state with ``time_base: clock`` (an arm stamping with wall-clock time:
    logged at its stamps, a recording spanned 57 years). A reference message
    is logged at its stamp when that is within ``REFERENCE_LEAD_NS`` of the
    clock when it was sent (of ``start`` before any clock when ``ordered``;
    else it waits for the first clock), otherwise at that clock.

    Parameters
    ----------
    clock : tuple of str
        The topics whose stamps advance the clock (``/clock`` and the
        plant's ``/joint_states``; a bag without /clock has the states).
    stamped : iterable of str
        The topics logged at their own stamp.
    ordered : bool
        The messages come in the order they were sent, a clock before a
        message sent at the same time (a bag read in log-time order): each is
        placed at once, none waits for a later clock.
    start : int
        The log time of what comes before the first clock (ns).

    """

    HISTORY = 4096          # clocks kept for messages that are placed late
    # the trajectory node is a few chunks ahead of its clock (a 500-point chunk: 0.5 s)
    REFERENCE_LEAD_NS = 60 * 1_000_000_000

    def __init__(self, clock: tuple = (CLOCK, JOINT_STATES), stamped=SIM_STAMPED,
                 ordered: bool = False, start: int = 0):
        self.clock = frozenset(clock)
        self.ordered = ordered
        self.start = start
        self.stamped = frozenset(stamped) | self.clock
        self._recv, self._value = [], []    # when the clocks kept were sent, and their values
        self.pending = deque()               # (when ns, item) not placed yet
        self._pruned = False

    def place(self, topic: str, data: bytes, recv_ns: int, item=None) -> list:
        """
        Return the messages that can be written now: [(item, log time ns)].

        Parameters
        ----------
        topic : str
            The message's topic.
        data : bytes
            Its CDR bytes (the stamp is read from them, nothing is deserialised).
        recv_ns : int
            When it was sent (or arrived).
        item : object, optional
            What to hand back with the log time (default: ``data``).

        Returns
        -------
        list of tuple
            This message if it could be placed, and any pending ones it placed,
            in the order they were sent.

        """
        item = data if item is None else item
        if topic in REFERENCE_STAMPED:
            return self._place_reference(data, recv_ns, item)
        if topic in self.stamped:
            try:
                t = cdr_stamp_ns(data)
            except (struct.error, IndexError):    # too short to hold a stamp: the clock rule
                t = None
            if t is not None and t >= 0:          # (< 0: no time of this run, garbled)
                if topic in self.clock:
                    return self._tick(recv_ns, t) + [(item, t)]
                return [(item, t)]
        if self.ordered or (self._recv and self._recv[-1] > recv_ns):
            return [(item, self._at(recv_ns))]
        self.pending.append((recv_ns, item))
        return []

    def _place_reference(self, data: bytes, recv_ns: int, item) -> list:
        """Place a reference message: at its stamp when near the clock, else at the clock."""
        try:
            t = cdr_stamp_ns(data)
        except (struct.error, IndexError):
            t = -1
        if not self._recv and not self.ordered:
            self.pending.append((recv_ns, (_REF, (item, t))))   # judged at the first clock
            return []
        return [(item, self._reference_time(t, self._at(recv_ns)))]

    def _reference_time(self, t: int, clock: int) -> int:
        return t if t >= 0 and abs(t - clock) <= self.REFERENCE_LEAD_NS else clock

    def _tick(self, recv_ns: int, value: int) -> list:
        if self._recv and recv_ns < self._recv[-1]:     # taken out of order: keep them sorted
            i = bisect.bisect_right(self._recv, recv_ns)
            self._recv.insert(i, recv_ns)
            self._value.insert(i, value)
        else:
            self._recv.append(recv_ns)
            self._value.append(value)
        if len(self._recv) > self.HISTORY:
            del self._recv[:self.HISTORY // 2], self._value[:self.HISTORY // 2]
            self._pruned = True
        return self.flush(recv_ns)

    def flush(self, before_ns: int | None = None) -> list:
        """
        Place the pending messages sent before ``before_ns`` (all: None), at their clock.

        Parameters
        ----------
        before_ns : int, optional
            Only those sent before this (the recorder: a while ago, so a
            stalled clock does not hold them).

        Returns
        -------
        list of tuple
            [(item, log time ns)] in the order they were sent.

        """
        if not self.pending:          # the usual case, once per /clock
            return []
        out, keep = [], deque()
        for r, item in self.pending:     # a handful: those of the last batch
            ref = isinstance(item, tuple) and len(item) == 2 and item[0] is _REF
            if ref and before_ns is not None and not self._recv:
                keep.append((r, item))       # a reference waits for the first clock
            elif before_ns is None or r < before_ns:
                if ref:
                    # sent before the first clock: judged against the first clock
                    first = self._recv and r < self._recv[0] and not self._pruned
                    clock = self._value[0] if first else self._at(r)
                    out.append((item[1][0], self._reference_time(item[1][1], clock)))
                else:
                    out.append((item, self._at(r)))
            else:
                keep.append((r, item))
        self.pending = keep
        return out

    def _at(self, recv_ns: int) -> int:
        """Return the value of the last clock sent at or before ``recv_ns``."""
        i = bisect.bisect_right(self._recv, recv_ns) - 1
        return self._value[i] if i >= 0 else (self._value[0] if self._pruned else self.start)


# -- the messages the package writes ------------------------------------------------
class Messages:
    """The message constructors of the Jazzy typestore that bags, exports and Foxglove use."""

    def __init__(self):
        from .reader import typestore
        self.ts = typestore()
        self.T = self.ts.types

    def time(self, ns: int):
        sec, nsec = divmod(int(ns), 1_000_000_000)
        return self.T['builtin_interfaces/msg/Time'](sec=sec, nanosec=nsec)

    def header(self, ns: int, frame: str = ''):
        return self.T['std_msgs/msg/Header'](stamp=self.time(ns), frame_id=frame)

    def joint_state(self, ns, names, pos, vel=(), eff=()):
        return self.T['sensor_msgs/msg/JointState'](
            header=self.header(ns), name=list(names), position=np.asarray(pos, dtype=np.float64),
            velocity=np.asarray(vel, dtype=np.float64), effort=np.asarray(eff, dtype=np.float64))

    def command(self, values):
        T = self.T
        return T['std_msgs/msg/Float64MultiArray'](
            layout=T['std_msgs/msg/MultiArrayLayout'](dim=[], data_offset=0),
            data=np.asarray(values, dtype=np.float64))

    def clock(self, ns):
        return self.T['rosgraph_msgs/msg/Clock'](clock=self.time(ns))

    def trajectory(self, ns, points):
        T = self.T
        P = T['trajectory_msgs/msg/JointTrajectoryPoint']
        Duration = T['builtin_interfaces/msg/Duration']
        return T['trajectory_msgs/msg/JointTrajectory'](
            header=self.header(ns), joint_names=list(JOINT_NAMES),
            points=[P(positions=np.asarray(p, dtype=np.float64),
                      velocities=np.asarray(v, dtype=np.float64),
                      accelerations=np.asarray(a, dtype=np.float64), effort=np.zeros(0),
                      time_from_start=Duration(sec=int(off // 1_000_000_000),
                                               nanosec=int(off % 1_000_000_000)))
                    for off, p, v, a in points])

    def point(self, ns, x, y):
        px, py, pz = plane_point(x, y)
        return self.T['geometry_msgs/msg/PointStamped'](
            header=self.header(ns, BASE_FRAME),
            point=self.T['geometry_msgs/msg/Point'](x=px, y=py, z=pz))

    def diagnostics(self, ns, name, values, level=0, message='OK'):
        T = self.T
        KV, St = T['diagnostic_msgs/msg/KeyValue'], T['diagnostic_msgs/msg/DiagnosticStatus']
        return T['diagnostic_msgs/msg/DiagnosticArray'](
            header=self.header(ns),
            status=[St(level=level, name=name, message=message, hardware_id='sim',
                       values=[KV(key=k, value=str(v)) for k, v in values.items()])])

    def tf(self, ns: int, items) -> bytes:
        """Return a serialized TFMessage of [(parent, child, (translation, quaternion))]."""
        T = self.T
        msgs = []
        for parent, child, (t, r) in items:
            msgs.append(T['geometry_msgs/msg/TransformStamped'](
                header=self.header(ns, parent), child_frame_id=child,
                transform=T['geometry_msgs/msg/Transform'](
                    translation=T['geometry_msgs/msg/Vector3'](x=t[0], y=t[1], z=t[2]),
                    rotation=T['geometry_msgs/msg/Quaternion'](x=r[0], y=r[1], z=r[2], w=r[3]))))
        return bytes(self.ts.serialize_cdr(T['tf2_msgs/msg/TFMessage'](transforms=msgs),
                                           'tf2_msgs/msg/TFMessage'))

    def string(self, text: str) -> bytes:
        return bytes(self.ts.serialize_cdr(self.T['std_msgs/msg/String'](data=text),
                                           'std_msgs/msg/String'))

    def path_marker(self, ns: int, points) -> bytes:
        """Return the reference path as a LINE_STRIP in base_link (``interfaces.plane_point``)."""
        T = self.T
        M = T['visualization_msgs/msg/Marker']
        pose = T['geometry_msgs/msg/Pose'](
            position=T['geometry_msgs/msg/Point'](x=0.0, y=0.0, z=0.0),
            orientation=T['geometry_msgs/msg/Quaternion'](x=0.0, y=0.0, z=0.0, w=1.0))
        marker = M(
            header=self.header(ns, BASE_FRAME), ns='reference', id=0, type=M.LINE_STRIP,
            action=M.ADD, pose=pose, scale=T['geometry_msgs/msg/Vector3'](x=0.001, y=0.0, z=0.0),
            color=T['std_msgs/msg/ColorRGBA'](r=0.1, g=0.7, b=0.2, a=1.0),
            lifetime=T['builtin_interfaces/msg/Duration'](sec=0, nanosec=0), frame_locked=False,
            points=[T['geometry_msgs/msg/Point'](**dict(zip('xyz', plane_point(x, y))))
                    for x, y in points],
            colors=[], texture_resource='', texture=T['sensor_msgs/msg/CompressedImage'](
                header=self.header(0, ''), format='', data=np.zeros(0, dtype=np.uint8)),
            uv_coordinates=[], text='', mesh_resource='',
            mesh_file=T['visualization_msgs/msg/MeshFile'](
                filename='', data=np.zeros(0, dtype=np.uint8)),
            mesh_use_embedded_materials=False)
        return bytes(self.ts.serialize_cdr(marker, 'visualization_msgs/msg/Marker'))


# -- in-process runs as bags (tests, and comparing a run with a recording) ------------
def _custom_data(settings: dict, config: dict) -> dict:
    """Return the run's metadata as write_bag stores it (custom_data keys without prefix)."""
    out = {key: str(settings[key]) for key in ('case', 'controller') if key in settings}
    out['mode'] = 'lockstep'
    if 'duration' in settings:
        out['duration'] = repr(float(settings['duration']))
    if config:
        out['config'] = yaml.safe_dump(config, sort_keys=False)
    try:
        from ..core.params import load_cases
        case_def = load_cases().get(settings.get('case'))
        if case_def is not None:
            out['case_definition'] = yaml.safe_dump(case_def)
    except Exception:   # noqa: BLE001 - optional
        pass
    return out


def write_bag(result, path, *, topics=None, metadata: bool = True, horizon: int | None = None,
              extra_topics: dict | None = None) -> Path:
    """
    Write an in-process SimResult as the suite would record it (docs/interfaces.md).

    Written by rosbags' Writer, with log times on the sim clock as the recorder
    writes them in lockstep (:class:`SimLogClock`): a stamped message at its
    stamp (the reference ahead of time at the time it is for), a command at t_k
    of the state it answers.

    Parameters
    ----------
    result : rfnn_control.core.simulation.SimResult
        The run.
    path : str or pathlib.Path
        The new bag directory (metadata.yaml + <name>.mcap).
    topics : iterable of str, optional
        The contract topics to write (default: all; fewer: tests of missing topics).
    metadata : bool
        Store the run's case, controller, mode and config as custom_data.
    horizon : int, optional
        Points per reference chunk (default: the config's trajectory_node horizon).
    extra_topics : dict, optional
        {topic: [(log ns, msgtype, message)]} written as given.

    Returns
    -------
    pathlib.Path
        ``path``.

    """
    from rosbags.rosbag2 import StoragePlugin, Writer

    from .reader import METADATA_PREFIX

    mk = Messages()
    ts = mk.ts
    s = result.signals
    settings = getattr(result, 'settings', {}) or {}
    config = settings.get('config') or {}
    dt = float((config.get('plant_node') or {}).get('dt', DEFAULT_DT))
    horizon = int(horizon or (config.get('trajectory_node') or {}).get('horizon', 100))
    topics = set(TOPICS if topics is None else topics)
    n = len(result.t)
    step = int(round(dt * 1e9))
    path = Path(path)
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as w:
        if metadata:
            for key, value in _custom_data(settings, config).items():
                w.set_custom_data(METADATA_PREFIX + key, value)
        conns = {t: w.add_connection(t, TOPICS[t], typestore=ts) for t in TOPICS if t in topics}
        extra = {}
        for topic, items in (extra_topics or {}).items():
            extra[topic] = w.add_connection(topic, items[0][1], typestore=ts)

        def put(topic, ns, msg):
            if topic in conns:
                w.write(conns[topic], ns, ts.serialize_cdr(msg, TOPICS[topic]))

        sig_cols = [s[name] for name in SIGNAL_NAMES]
        true_cols = [s[name] for name in TRUE_SIGNAL_NAMES]
        for k in range(n):
            ns = k * step
            if k % horizon == 0 and (TRAJECTORY in conns or POINT in conns):
                # the trajectory node publishes ahead of time: the next horizon now
                pts = []
                for i in range(k, min(k + horizon, n)):
                    pts.append(((i - k) * step, (s['qref_1'][i], s['qref_2'][i]),
                                (s['qdref_1'][i], s['qdref_2'][i]),
                                (s['qddref_1'][i], s['qddref_2'][i])))
                put(TRAJECTORY, ns, mk.trajectory(ns, pts))
                for i in range(k, min(k + horizon, n)):
                    put(POINT, i * step, mk.point(i * step, s['xref'][i], s['yref'][i]))
            put(CLOCK, ns, mk.clock(ns))
            # effort at k = torque over the step that ended at t_k = row k-1 of SimResult
            eff = (0.0, 0.0) if k == 0 else (s['tau_1'][k - 1], s['tau_2'][k - 1])
            put(JOINT_STATES, ns,
                mk.joint_state(ns, JOINT_NAMES, (s['q_1'][k], s['q_2'][k]),
                               (s['qd_1'][k], s['qd_2'][k]), eff))
            put(TRUE_SIGNALS, ns,
                mk.joint_state(ns, TRUE_SIGNAL_NAMES, [c[k] for c in true_cols]))
            put(COMMANDS, ns, mk.command((s['tau_d_1'][k], s['tau_d_2'][k])))
            put(SIGNALS, ns, mk.joint_state(ns, SIGNAL_NAMES, [c[k] for c in sig_cols]))
            if k % int(round(1.0 / dt)) == 0:
                put(DIAGNOSTICS, ns, mk.diagnostics(ns, 'plant_node', {
                    'mode': 'lockstep', 'watchdog': 'ok', 'step': k,
                    'source': 'write_bag (in-process)'}))
        for topic, items in (extra_topics or {}).items():
            for ns, mtype, msg in items:
                w.write(extra[topic], ns, ts.serialize_cdr(msg, mtype))
    return path
