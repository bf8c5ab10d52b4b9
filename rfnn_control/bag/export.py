"""
``rfnn export BAG --out DIR``: a recording that Foxglove and RViz show as a moving arm.

The output is a new rosbag2/MCAP directory with every message of BAG copied
byte for byte, plus what a viewer needs: ``/robot_description``,
``/tf_static``, ``/tf`` (one per ``/joint_states``), ``/reference/path``, all
on the simulation clock (``bag.writer.SimLogClock``); docs/visualization.md
says what each holds and where the URDF comes from. The directory is written
under a temporary name beside DIR and renamed when complete: a failed export
leaves nothing behind.
"""
from __future__ import annotations

import math
import os
from pathlib import Path
import shutil
import struct
import tempfile

import numpy as np
import yaml

from .reader import (BagError, METADATA_PREFIX, open_raw, PROGRESS_EVERY, StreamFailed,
                     typestore)
from .writer import McapBag, Messages, SimLogClock
from ..core.params import load_config, ParameterError
from ..core.trajectories import make_reference
from ..core.urdf import (compose, joint_transform, moving_joints, parse_chain, urdf_from_config,
                         UrdfError)
from ..interfaces import (cdr_stamp_ns, CLOCK, FRAMES, JOINT_STATES, plane_xy, POINT,
                          REFERENCE_PATH, ROBOT_DESCRIPTION, TF, TF_STATIC, VISUALIZATION_QOS,
                          VISUALIZATION_TOPICS)

PATH_POINTS = 200          # points of the reference circle's LINE_STRIP


class ExportError(Exception):
    """A user error: the message names the file, topic or value at fault."""


def _recorded_config(raw, notes: list):
    """Return the bag's recorded config, validated, or None (with a note why)."""
    text = raw.custom.get('config')
    if not text:
        notes.append('the bag records no config (custom_data rfnn_control.config)')
        return None
    try:
        recorded = yaml.safe_load(text) if isinstance(text, str) else text
        overrides = {n: dict(recorded.get(n) or {}) for n in ('plant_node', 'trajectory_node',
                                                              'controller_node')}
        return load_config(overrides=overrides)
    except (yaml.YAMLError, ParameterError, AttributeError, TypeError) as exc:
        notes.append(f'the recorded config is not usable ({exc})')
        return None


def _first_pass(src):
    """
    Read the bag through once for what the export needs before writing.

    Returns (raw, first, again): the bag (its status, types, metadata and
    notes settled), {'t0': the first state's stamp, 'description': the last
    (type, bytes) on /robot_description, 'states': /joint_states count,
    'clock': whether it has /clock}, and a function that gives the messages
    again as (topic, type, log, data, publish time). The bag is streamed; if
    rosbags fails partway, it is read into memory the salvage way instead.
    """
    for lazy in (True, False):
        raw = open_raw(src, lazy=lazy, publish=True)
        first = {'t0': None, 'description': None, 'states': 0, 'clock': False}
        try:
            for topic, mtype, _, data, _ in raw.messages:
                if topic == ROBOT_DESCRIPTION:
                    first['description'] = (mtype, data)
                elif topic == JOINT_STATES:
                    first['states'] += 1
                    t = _stamp_or_none(data)
                    if t is not None:
                        first['t0'] = t if first['t0'] is None else min(first['t0'], t)
                elif topic == CLOCK:
                    first['clock'] = True
        except StreamFailed:
            continue
        if lazy:
            return raw, first, lambda: open_raw(src, lazy=True, publish=True).messages
        return raw, first, lambda: iter(raw.messages)


def _stamp_or_none(data: bytes):
    try:
        return cdr_stamp_ns(data)
    except (struct.error, IndexError):    # a malformed message has no stamp to offer
        return None


def _choose_urdf(first, urdf_path, config, notes: list) -> tuple:
    """Return (URDF text, where it came from)."""
    if urdf_path is not None:
        try:
            return Path(urdf_path).read_text(encoding='utf-8'), str(urdf_path)
        except (OSError, UnicodeDecodeError) as exc:
            raise ExportError(f'--urdf {urdf_path}: cannot read it ({exc})') from None
    if first['description'] is not None:
        mtype, data = first['description']
        return typestore().deserialize_cdr(data, mtype).data, f"the bag's {ROBOT_DESCRIPTION}"
    if config is not None:
        return urdf_from_config(config), 'generated from the recorded config'
    return urdf_from_config(load_config()), 'generated from config/paper.yaml'


def reference_path(p: dict) -> list:
    """
    Return the path a trajectory_node parameter set describes, as points in the plane.

    Parameters
    ----------
    p : dict
        Validated ``trajectory_node`` parameters.

    Returns
    -------
    list of tuple
        [(x, y)] in m: one turn of the circle (103), or the line's two ends.

    """
    if p['reference'] == 'line':
        return [tuple(p['line_start']), tuple(p['line_end'])]
    ref, w = make_reference(p), p['circle_omega']
    # one turn of (103), sampled from the same reference the trajectory node uses
    span = 2 * math.pi / w if w > 0 else 0.0
    return [tuple(ref.sample(span * i / (PATH_POINTS - 1)).xy) for i in range(PATH_POINTS)]


def _reference_points(messages, config, notes: list) -> list:
    """Return the reference path [(x, y)] in the paper's plane (m)."""
    if config is not None:
        return reference_path(config['trajectory_node'])
    ts = typestore()
    msgs = [ts.deserialize_cdr(d, t) for topic, t, _, d, _ in messages() if topic == POINT]
    if msgs:
        notes.append(f'reference path: the recorded {POINT} points')
    return [plane_xy(m.point.x, m.point.y, m.point.z, m.header.frame_id) for m in msgs]


class _JointPositions:
    """The moving joints' positions of each /joint_states message, its names checked."""

    def __init__(self, ts, moving: list, urdf_from: str, path):
        self.ts, self.moving, self.urdf_from, self.path = ts, moving, urdf_from, path
        self.seen = 0

    def of(self, data, mtype):
        """Return (stamp ns, {joint: q}) of one message, or None if it is malformed."""
        m = self.ts.deserialize_cdr(data, mtype)
        names = list(m.name)
        self.seen += 1
        if self.seen == 1 and not set(self.moving) <= set(names):
            raise ExportError(
                f'the URDF ({self.urdf_from}) has joints {self.moving} but {JOINT_STATES} in '
                f'{self.path} names {names}: not the robot of this recording (pass --urdf with '
                'matching joint names)')
        pos = np.asarray(m.position, dtype=float)
        if len(pos) != len(names) or not set(self.moving) <= set(names):
            return None             # a malformed state: no transform for it
        stamp = int(m.header.stamp.sec) * 1_000_000_000 + int(m.header.stamp.nanosec)
        return stamp, {n: float(pos[names.index(n)]) for n in self.moving}


def export_bag(src, out, urdf=None, progress=None) -> dict:
    """
    Write a copy of a recording with the robot model, its transforms and the reference path.

    Parameters
    ----------
    src : str or Path
        A rosbag2 directory or .mcap file (bag.reader.open_raw reads it).
    out : str or Path
        The new rosbag2 directory (must not exist).
    urdf : str or Path, optional
        A URDF file to use instead of the bag's own or the generated one.
    progress : callable, optional
        Called as ``progress(messages copied, messages expected or None)``
        every ``reader.PROGRESS_EVERY`` messages and once at the end.

    Returns
    -------
    dict
        ``out``, ``urdf_from``, message ``counts`` per added topic, ``notes``.

    Raises
    ------
    ExportError
        For a user error: unreadable bag, no /joint_states, a URDF that cannot
        be read or whose joints are not the recording's, ``out`` exists.

    """
    out = Path(out)
    if out.exists():
        raise ExportError(f'--out {out}: already exists; give a new directory')
    try:
        raw, first, messages = _first_pass(src)
    except BagError as exc:
        raise ExportError(str(exc)) from None
    notes = list(raw.notes)
    config = _recorded_config(raw, notes)
    text, urdf_from = _choose_urdf(first, urdf, config, notes)
    try:
        chain = parse_chain(text)
    except UrdfError as exc:
        raise ExportError(f'URDF ({urdf_from}): {exc}') from None
    if not first['states']:
        topics = ', '.join(sorted(raw.topic_types)) or 'none'
        raise ExportError(f'{raw.path}: no {JOINT_STATES} messages, so nothing moves the arm '
                          f'(the bag has: {topics})')
    states = _JointPositions(typestore(), moving_joints(chain), urdf_from, raw.path)
    path = _reference_points(messages, config, notes)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f'.{out.name}.', suffix='.partial', dir=out.parent))
    try:
        clock = SimLogClock(ordered=True, start=first['t0'] or 0)
        counts = _write(tmp / out.name, raw, _counted(messages, raw.expected, progress),
                        (first['t0'] or 0, clock), chain, states, text, path)
        os.rename(tmp / out.name, out)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return {'out': str(out), 'urdf_from': urdf_from, 'counts': counts, 'notes': notes,
            'status': raw.status}


def _counted(messages, expected, progress):
    """Return ``messages`` (a callable giving the bag's messages) reporting its progress."""
    if progress is None:
        return messages

    def counted():
        n = 0
        for item in messages():
            yield item
            n += 1
            if n % PROGRESS_EVERY == 0:
                progress(n, expected)
        progress(n, expected)
    return counted


def _write(dst: Path, raw, messages, start, chain, states, urdf: str, path) -> dict:
    """
    Copy the bag's messages to ``dst`` with the model, /tf per state and the path.

    ``start`` is (the first state's stamp, the SimLogClock that gives each
    copied message its log time).
    """
    t0, clock = start

    mk = Messages()
    ts = mk.ts
    fixed = [(j.parent, j.child, joint_transform(j)) for j in chain if j.kind == 'fixed']
    moving_specs = [j for j in chain if j.kind != 'fixed']
    counts = {TF: 0}
    with McapBag(dst, 'rfnn_control export') as w:
        for key, value in raw.custom.items():
            w.set_custom_data(METADATA_PREFIX + key, str(value))
        w.set_custom_data(METADATA_PREFIX + 'exported_from', str(raw.path))
        conns = {}
        for topic, mtype in raw.topic_types.items():
            if topic == ROBOT_DESCRIPTION or topic in VISUALIZATION_TOPICS:
                continue                        # replaced by this export's own
            if mtype not in ts.types:
                raise ExportError(f'{raw.path}: topic {topic} has type {mtype}, unknown to the '
                                  'ROS 2 Jazzy type store: cannot copy it')
            conns[topic] = w.add_connection(topic, mtype, typestore=ts)
        added = {t: w.add_connection(t, ty, typestore=ts,
                                     qos=VISUALIZATION_QOS[t])
                 for t, ty in VISUALIZATION_TOPICS.items()}
        w.write(added[ROBOT_DESCRIPTION], t0, mk.string(urdf))
        w.write(added[TF_STATIC], t0, mk.tf(t0, fixed))
        counts.update({ROBOT_DESCRIPTION: 1, TF_STATIC: 1})
        if path:
            w.write(added[REFERENCE_PATH], t0, mk.path_marker(t0, path))
            counts[REFERENCE_PATH] = 1
        for topic, mtype, log, data, publish in messages():
            if topic in conns:
                # each keeps its publish time: the order it was sent in, whatever the clock did
                for (conn, blob, pub), t in clock.place(topic, data, log,
                                                        (conns[topic], data, publish)):
                    w.write(conn, t, blob, pub)
            state = states.of(data, mtype) if topic == JOINT_STATES else None
            if state is not None:
                stamp, q = state
                w.write(added[TF], stamp, mk.tf(stamp, [
                    (j.parent, j.child, joint_transform(j, q[j.name])) for j in moving_specs]))
                counts[TF] += 1
        for (conn, blob, pub), t in clock.flush():
            w.write(conn, t, blob, pub)
    return counts


def tool_position(tf_messages, static, tip: str = FRAMES[-1]):
    """
    Return the position of ``tip`` in the root frame, composed from decoded TFMessages.

    Parameters
    ----------
    tf_messages : iterable
        Decoded tf2_msgs/TFMessage of one instant (dynamic transforms).
    static : iterable
        Decoded tf2_msgs/TFMessage of /tf_static.
    tip : str
        The child frame to reach.

    Returns
    -------
    tuple of float
        (x, y, z) in m.

    """
    edges = {}
    for msg in list(static) + list(tf_messages):
        for t in msg.transforms:
            tr, r = t.transform.translation, t.transform.rotation
            edges[t.child_frame_id] = (t.header.frame_id, ((tr.x, tr.y, tr.z),
                                                           (r.x, r.y, r.z, r.w)))
    path = []
    while tip in edges:
        tip, tf = edges[tip]
        path.append(tf)
    return compose(path[::-1])[0]


__all__ = ['ExportError', 'export_bag', 'reference_path', 'tool_position']
