"""
The recorder's rosbag2 pieces that need no ROS.

The ``ros2msg`` schema text exactly as rosbag2 builds it, offered-QoS YAML,
and metadata.yaml.

Reading recordings is rfnn_control.bag.reader's (rosbags, and a sequential mcap
path for a recording cut off by SIGKILL).
"""
from __future__ import annotations

import os
from pathlib import Path
import re
import sys

import yaml

DELIMITER = '=' * 80 + '\n'
_FIELD_TYPE = re.compile(r'(?:^|\n)\s*([a-zA-Z0-9_/]+)(?:\[[^\]]*\])?\s+')
_PRIMITIVES = {'bool', 'byte', 'char', 'float32', 'float64', 'int8', 'uint8', 'int16', 'uint16',
               'int32', 'uint32', 'int64', 'uint64', 'string'}


def share_dirs(package: str):
    """
    Return where a ROS package's share/ folder may be.

    The ament index first, then the Python prefix (the ros-jazzy-* wheels
    install share/ there).

    Parameters
    ----------
    package : str
        The ROS package name.

    Returns
    -------
    list of pathlib.Path
        Candidate share/<package> directories, in search order.

    """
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
    for d in share_dirs(pkg):
        f = d / ns / f'{name}.msg'
        if f.is_file():
            return f
    raise FileNotFoundError(f'no .msg definition for {type_name}')


def _dependencies(text: str, package: str):
    deps = set()
    for m in _FIELD_TYPE.finditer(text):
        t = m.group(1)
        if t in _PRIMITIVES:
            continue
        deps.add(t if '/' in t else f'{package}/{t}')
    return sorted(deps)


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
    cache = {}

    def text_of(t):
        if t not in cache:
            cache[t] = _msg_file(t).read_text(encoding='utf-8')
        return cache[t]

    def walk(t, depth=50):
        if depth <= 0:
            raise RecursionError(f'message definition of {type_name} nests too deeply')
        text = text_of(t)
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
    total = sum(t['count'] for t in topics)
    if previous:
        return _write_appended(directory, file_name, topics, starting_ns, duration_ns,
                               ros_distro, custom, previous, total)
    info = {
        'version': 9,
        'storage_identifier': 'mcap',
        'duration': {'nanoseconds': int(duration_ns)},
        'starting_time': {'nanoseconds_since_epoch': int(starting_ns)},
        'message_count': total,
        'topics_with_message_count': [
            {'topic_metadata': {'name': t['name'], 'type': t['type'],
                                'serialization_format': 'cdr',
                                'offered_qos_profiles': t['qos'],
                                'type_description_hash': t.get('type_hash', '')},
             'message_count': t['count']}
            for t in topics],
        'compression_format': '',
        'compression_mode': '',
        'relative_file_paths': [file_name],
        'files': [{'path': file_name,
                   'starting_time': {'nanoseconds_since_epoch': int(starting_ns)},
                   'duration': {'nanoseconds': int(duration_ns)},
                   'message_count': total}],
        'custom_data': dict(custom or {}),
        'ros_distro': ros_distro,
    }
    _write_metadata(directory, info)


def _write_appended(directory, file_name, topics, starting_ns, duration_ns, ros_distro, custom,
                    previous, total):
    files = [f for f in previous.get('files') or [] if f.get('path') != file_name]
    files.append({'path': file_name,
                  'starting_time': {'nanoseconds_since_epoch': int(starting_ns)},
                  'duration': {'nanoseconds': int(duration_ns)},
                  'message_count': total})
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
