"""The recorder's rosbag2 pieces that need no ROS: the ``ros2msg`` schema
text exactly as rosbag2 builds it, offered-QoS YAML, and metadata.yaml.

Reading recordings is rfnn_control.bagio's (rosbags, and a sequential mcap
path for a recording cut off by SIGKILL).
"""
from __future__ import annotations

import os
import re
import sys
from pathlib import Path

import yaml

DELIMITER = "=" * 80 + "\n"
_FIELD_TYPE = re.compile(r"(?:^|\n)\s*([a-zA-Z0-9_/]+)(?:\[[^\]]*\])?\s+")
_PRIMITIVES = {"bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16", "uint16",
               "int32", "uint32", "int64", "uint64", "string"}


def share_dirs(package: str):
    """Where a ROS package's share/ folder may be: the ament index, then the
    Python prefix (the ros-jazzy-* wheels install share/ there)."""
    out = []
    for prefix in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep):
        if prefix:
            out.append(Path(prefix) / "share" / package)
    out.append(Path(sys.prefix) / "share" / package)
    return out


def _msg_file(type_name: str) -> Path:
    parts = type_name.split("/")
    if len(parts) == 2:
        pkg, ns, name = parts[0], "msg", parts[1]
    elif len(parts) == 3:
        pkg, ns, name = parts
    else:
        raise ValueError(f"message type {type_name!r} not understood")
    for d in share_dirs(pkg):
        f = d / ns / f"{name}.msg"
        if f.is_file():
            return f
    raise FileNotFoundError(f"no .msg definition for {type_name}")


def _dependencies(text: str, package: str):
    deps = set()
    for m in _FIELD_TYPE.finditer(text):
        t = m.group(1)
        if t in _PRIMITIVES:
            continue
        deps.add(t if "/" in t else f"{package}/{t}")
    return sorted(deps)


def message_definition(type_name: str) -> str:
    """The complete ``ros2msg`` definition of ``type_name`` (e.g.
    ``sensor_msgs/msg/JointState``): the .msg texts of the type and every type
    it uses, concatenated as rosbag2 does (each dependency once, depth first,
    after a line of 80 '=' and ``MSG: pkg/Name``)."""
    seen = set()
    cache = {}

    def text_of(t):
        if t not in cache:
            cache[t] = _msg_file(t).read_text(encoding="utf-8")
        return cache[t]

    def walk(t, depth=50):
        if depth <= 0:
            raise RecursionError(f"message definition of {type_name} nests too deeply")
        text = text_of(t)
        out = text
        for dep in _dependencies(text, t.split("/")[0]):
            if dep not in seen:
                seen.add(dep)
                out += "\n" + DELIMITER + f"MSG: {dep}\n" + walk(dep, depth - 1)
        return out

    return walk(type_name)


# -- QoS as rosbag2 writes it ---------------------------------------------------
def qos_profile_dict(reliability: str, durability: str, depth: int, history: str = "keep_last"):
    inf = {"sec": 9223372036, "nsec": 854775807}
    return {"history": history, "depth": depth, "reliability": reliability,
            "durability": durability, "deadline": dict(inf), "lifespan": dict(inf),
            "liveliness": "automatic", "liveliness_lease_duration": dict(inf),
            "avoid_ros_namespace_conventions": False}


def qos_yaml(profiles) -> str:
    return yaml.safe_dump(list(profiles), sort_keys=False)


def write_metadata(directory, file_name: str, topics: list, starting_ns: int, duration_ns: int,
                   ros_distro: str = "jazzy", custom: dict | None = None):
    """metadata.yaml of a one-file mcap recording (rosbag2 format version 9).

    ``topics``: dicts with name, type, qos (list of profile dicts),
    type_hash, count.
    """
    total = sum(t["count"] for t in topics)
    info = {
        "version": 9,
        "storage_identifier": "mcap",
        "duration": {"nanoseconds": int(duration_ns)},
        "starting_time": {"nanoseconds_since_epoch": int(starting_ns)},
        "message_count": total,
        "topics_with_message_count": [
            {"topic_metadata": {"name": t["name"], "type": t["type"],
                                "serialization_format": "cdr",
                                "offered_qos_profiles": t["qos"],
                                "type_description_hash": t.get("type_hash", "")},
             "message_count": t["count"]}
            for t in topics],
        "compression_format": "",
        "compression_mode": "",
        "relative_file_paths": [file_name],
        "files": [{"path": file_name,
                   "starting_time": {"nanoseconds_since_epoch": int(starting_ns)},
                   "duration": {"nanoseconds": int(duration_ns)},
                   "message_count": total}],
        "custom_data": dict(custom or {}),
        "ros_distro": ros_distro,
    }
    path = Path(directory) / "metadata.yaml"
    tmp = path.with_suffix(".yaml.tmp")
    tmp.write_text(yaml.safe_dump({"rosbag2_bagfile_information": info}, sort_keys=False),
                   encoding="utf-8")
    os.replace(tmp, path)
