"""
The contract (interfaces.py) as its readers rely on it: the stamp fields, the names, the QoS.

docs/interfaces.md is the contract's prose version: its QoS table and the rules it states
(``sec = k // 1000``, ``nanosec = (k % 1000) * 1_000_000``, the signal names' order) are
checked against the module here.
"""
import dataclasses
from pathlib import Path
import re

import pytest
from rfnn_control import interfaces as ifc
from rfnn_control.core.params import load_config
from rosbags.typesys import get_typestore, Stores

DOC = (Path(__file__).resolve().parent.parent / 'docs' / 'interfaces.md').read_text()


@pytest.mark.parametrize('little_endian', [True, False])
@pytest.mark.parametrize('sec,nanosec', [(0, 0), (1, 500_000_000), (86_400, 999_999_999)])
def test_the_stamp_of_a_serialized_message_is_read_in_either_byte_order(little_endian, sec,
                                                                        nanosec):
    ts = get_typestore(Stores.ROS2_JAZZY)
    Time, Header = ts.types['builtin_interfaces/msg/Time'], ts.types['std_msgs/msg/Header']
    JointState = ts.types['sensor_msgs/msg/JointState']
    import numpy as np
    msg = JointState(header=Header(stamp=Time(sec=sec, nanosec=nanosec), frame_id='x'),
                     name=['joint1'], position=np.array([1.0]), velocity=np.array([]),
                     effort=np.array([]))
    cdr = bytes(ts.serialize_cdr(msg, 'sensor_msgs/msg/JointState',
                                 little_endian=little_endian))
    assert ifc.cdr_stamp_ns(cdr) == sec * 10**9 + nanosec


def test_the_step_stamps_are_the_documented_fields():
    """At 1 ms: sec = k // 1000, nanosec = (k % 1000) * 1_000_000 (docs/interfaces.md)."""
    assert ifc.step_ns(1e-3) == 1_000_000 and ifc.step_ns(2.5e-4) == 250_000
    for k in (0, 1, 999, 1000, 1500, 86_400_123):
        assert ifc.stamp_of(k, 1_000_000) == (k // 1000, (k % 1000) * 1_000_000)
    stamp = type('Time', (), {})()
    ifc.set_stamp(stamp, 1500, 1_000_000)
    assert (stamp.sec, stamp.nanosec) == (1, 500_000_000) and ifc.stamp_ns(stamp) == 1.5e9


def test_the_default_period_is_config_papers():
    assert ifc.DEFAULT_DT == load_config()['plant_node']['dt']


def test_signal_names_are_every_signal_per_joint_in_the_documented_order():
    names = ifc.SIGNAL_NAMES
    assert names[:3] == ('y1_1', 'y1_2', 'y2_1') and names[-1] == 'd_minus_hat_2'
    assert len(set(names)) == len(names) == 2 * len(ifc.CONTROLLER_SIGNALS)
    assert names == tuple(f'{s}_{j}' for s in ifc.CONTROLLER_SIGNAL_UNITS for j in (1, 2))


def _documented_qos():
    """Return the QoS table of docs/interfaces.md: {(profile, topic or ''): (rel, dur, depth)}."""
    rows = {}
    for line in DOC.splitlines():
        m = re.match(r'\| `(\w+_QOS)`(?: `(/[\w/]+)`)? \|[^|]*\| (\w+) \| (\w+) \| (\d+) \|',
                     line)
        if m:
            rows[(m[1], m[2] or '')] = (m[3], m[4], int(m[5]))
    return rows


def test_the_documented_qos_table_is_the_contracts():
    contract = {(n, ''): getattr(ifc, n) for n in ('PER_STEP_QOS', 'DIAGNOSTICS_QOS',
                                                   'LATEST_QOS', 'LATCHED_QOS')}
    contract.update({('VISUALIZATION_QOS', t): q for t, q in ifc.VISUALIZATION_QOS.items()})
    documented = _documented_qos()
    assert set(documented) == set(contract)
    for key, q in contract.items():
        assert documented[key] == (q.reliability, q.durability, q.depth), key
    # and the per-step topics all use the per-step profile
    assert {ifc.QOS[t] for t in (ifc.CLOCK, ifc.JOINT_STATES, ifc.COMMANDS, ifc.SIGNALS,
                                 ifc.TRUE_SIGNALS)} == {ifc.PER_STEP_QOS}


def test_the_contracts_records_cannot_be_changed_by_a_reader():
    """A node that assigned to a shared profile would change every other node's."""
    with pytest.raises(dataclasses.FrozenInstanceError):
        ifc.PER_STEP_QOS.depth = 1
    with pytest.raises(dataclasses.FrozenInstanceError):
        ifc.SUITE_TOPICS[0].name = '/other'


# -- the arm's plane and frames, as a viewer and a foreign node read them -----------------
def _rotate(v, axis, angle):
    """Rodrigues: v turned by ``angle`` about the unit ``axis`` (right hand)."""
    import numpy as np
    v, a = np.asarray(v, dtype=float), np.asarray(axis, dtype=float)
    return (v * np.cos(angle) + np.cross(a, v) * np.sin(angle)
            + a * np.dot(a, v) * (1.0 - np.cos(angle)))


@pytest.mark.parametrize('q', [0.3, 1.0, -2.0, 3.0])
def test_a_joint_turn_about_joint_axis_is_the_papers_planar_turn_in_base_link(q):
    """A positive q turns the paper's x towards its y (up): base_link's x towards z."""
    import numpy as np
    assert np.linalg.norm(ifc.JOINT_AXIS) == 1.0
    for x, y in ((1.0, 0.0), (0.0, 1.0), (0.6, -0.8)):
        turned = _rotate(ifc.plane_point(x, y), ifc.JOINT_AXIS, q)
        planar = (x * np.cos(q) - y * np.sin(q), x * np.sin(q) + y * np.cos(q))
        np.testing.assert_allclose(turned, ifc.plane_point(*planar), atol=1e-12)


def test_a_plane_point_is_x_0_y_in_base_link_and_reads_back():
    assert ifc.plane_point(0.45, -0.2) == (0.45, 0.0, -0.2)
    assert ifc.plane_xy(*ifc.plane_point(0.45, -0.2)) == (0.45, -0.2)
    assert ifc.plane_xy(0.45, 7.0, -0.2, ifc.BASE_FRAME) == (0.45, -0.2)
    # a recording from before issue 23: (x, y, 0) in 'world'
    assert ifc.plane_xy(0.45, -0.2, 7.0, ifc.LEGACY_POINT_FRAME) == (0.45, -0.2)


def test_the_base_frame_is_the_root_of_the_urdf_and_the_frames_run_base_to_tool():
    import xml.etree.ElementTree as ET
    root = ET.parse(Path(__file__).resolve().parent.parent / 'urdf' / 'rfnn_arm.urdf').getroot()
    parent = {j.find('child').get('link'): j.find('parent').get('link')
              for j in root.findall('joint')}          # the ros2_control block's are not
    links = {link.get('name') for link in root.findall('link')}
    assert links - set(parent) == {ifc.BASE_FRAME}
    chain = [ifc.FRAMES[-1]]
    while chain[-1] in parent:
        chain.append(parent[chain[-1]])
    assert tuple(reversed(chain)) == ifc.FRAMES


def test_contract_topics_are_relative_to_the_namespace_and_the_global_ones_stay_absolute():
    assert ifc.relative(ifc.JOINT_STATES) == ifc.JOINT_STATES.lstrip('/')
    assert not ifc.relative(ifc.COMMANDS).startswith('/')
    for topic in ifc.GLOBAL_TOPICS:
        assert ifc.relative(topic) == topic and topic.startswith('/')
