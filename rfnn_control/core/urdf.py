"""
The arm as a URDF, generated from the model's own parameters, and its transforms.

urdf/rfnn_arm.urdf is :func:`urdf_from_config` of config/paper.yaml (a test
checks they are equal), so the file and ``core.dynamics`` cannot disagree.
Frames ``base_link -> link1 -> link2 -> tool0`` follow REP 103 (z up, gravity
-z): the paper's vertical plane (x, y) is base_link's (x, z) plane, so the
joints turn about -y (``interfaces.JOINT_AXIS``, where the plane is stated),
and the point masses m1, m2 of (93) sit at the link ends, where
``dynamics.py`` puts them.
:func:`parse_chain` and :func:`joint_transform` read any such URDF back
(for /tf), so an exported recording shows the model it was given.
"""
from __future__ import annotations

from dataclasses import dataclass
import math
import xml.etree.ElementTree as ET

from .dynamics import ArmParameters
from ..interfaces import FRAMES, JOINT_AXIS, JOINT_NAMES

TOOL_JOINT = 'tool0_joint'
POSITION_LIMIT = 2 * math.pi       # rad: the range params.py allows for q0; the paper has none
VELOCITY_LIMIT = 100.0             # rad/s: the range params.py allows for q̇0
HARDWARE_PLUGIN = 'mock_components/GenericSystem'   # ros2_control's mock: replace by the arm's


def sphere_inertia(mass: float, radius: float) -> float:
    """
    Return the moment of inertia of a solid ball about a diameter, 2/5 m r² (kg m²).

    The paper's links are point masses (93): no rotational inertia, which a
    physics engine or a dynamics library may refuse. The URDF gives each mass
    the inertia of a ball of its drawn radius instead; M(q) then exceeds (93)'s
    by I1 + I2 in M11 and by I2 in M12 and M22 (0.1 % of M11 for Table 1), and
    G(q) and C(q, q̇) are unchanged (test/test_urdf.py).
    """
    return 0.4 * mass * radius * radius


class UrdfError(ValueError):
    """A URDF that cannot be read or does not describe a chain of the arm's kind."""


def _f(x: float) -> str:
    """Return a float as Python writes it back exactly (1.0, 0.8, 3.5)."""
    return repr(float(x))


def _vec(v) -> str:
    return ' '.join(_f(x) for x in v)


def _link(name: str, length: float, mass: float, radius: float, color: str) -> str:
    """Return one moving link: a point mass at its far end, a rod and a ball to see it."""
    half_pi = _f(math.pi / 2)
    i = _f(sphere_inertia(mass, 2 * radius))
    return f"""  <link name="{name}">
    <inertial>
      <!-- the point mass of (93) at the link end, as a solid ball of the drawn radius
           (2/5 m r^2): M(q) exceeds (93)'s by these inertias only -->
      <origin xyz="{_vec((length, 0, 0))}" rpy="0 0 0"/>
      <mass value="{_f(mass)}"/>
      <inertia ixx="{i}" ixy="0" ixz="0" iyy="{i}" iyz="0" izz="{i}"/>
    </inertial>
    <visual>
      <origin xyz="{_vec((length / 2, 0, 0))}" rpy="0 {half_pi} 0"/>
      <geometry><cylinder radius="{_f(radius)}" length="{_f(length)}"/></geometry>
      <material name="{color}"/>
    </visual>
    <visual>
      <origin xyz="{_vec((length, 0, 0))}" rpy="0 0 0"/>
      <geometry><sphere radius="{_f(2 * radius)}"/></geometry>
      <material name="mass"/>
    </visual>
  </link>
"""


def _joint(name: str, parent: str, child: str, offset: float, effort_limit: float) -> str:
    return f"""  <joint name="{name}" type="revolute">
    <parent link="{parent}"/>
    <child link="{child}"/>
    <origin xyz="{_vec((offset, 0, 0))}" rpy="0 0 0"/>
    <axis xyz="{_vec(JOINT_AXIS)}"/>
    <limit lower="{_f(-POSITION_LIMIT)}" upper="{_f(POSITION_LIMIT)}" effort="{_f(effort_limit)}"
           velocity="{_f(VELOCITY_LIMIT)}"/>
  </joint>
"""


def _ros2_control(joints, effort_limit: float) -> str:
    """Return the <ros2_control> block: effort commands, position/velocity/effort states."""
    blocks = ''.join(f"""    <joint name="{j}">
      <command_interface name="effort">
        <param name="min">{_f(-effort_limit)}</param>
        <param name="max">{_f(effort_limit)}</param>
      </command_interface>
      <state_interface name="position"/>
      <state_interface name="velocity"/>
      <state_interface name="effort"/>
    </joint>
""" for j in joints)
    return f"""  <!-- ros2_control: joint_state_broadcaster reads the states, a
       JointGroupEffortController writes the efforts (config/ros2_control/controllers.yaml;
       docs/nodes.md). The mock hardware only checks the wiring: put the arm's plugin (or a
       simulator's) here -->
  <ros2_control name="rfnn_arm" type="system">
    <hardware>
      <plugin>{HARDWARE_PLUGIN}</plugin>
    </hardware>
{blocks}  </ros2_control>
"""


def urdf_text(arm: ArmParameters, effort_limit: float, name: str = 'rfnn_arm',
              joints=JOINT_NAMES) -> str:
    """
    Return the URDF of the two-link arm of (93).

    Parameters
    ----------
    arm : ArmParameters
        Masses m1, m2 (kg) and lengths L1, L2 (m) of Table 1; ``g`` is not in
        a URDF (gravity is the world's: -z of base_link, 9.806 m/s^2 here).
    effort_limit : float
        The plant's ``effort_limit`` (N m), the joints' effort limit.
    name : str
        The robot's name.
    joints : sequence of str
        The names of joint 1 and joint 2 (parameter ``joints``).

    Returns
    -------
    str
        The URDF document (XML text, ending with a newline).

    """
    base, link1, link2, tool = FRAMES
    j1, j2 = joints
    return f"""<?xml version="1.0"?>
<!-- Generated by rfnn_control.core.urdf from config/paper.yaml: do not edit.
     The paper's vertical plane (x, y) is base_link's x-z plane (z up, gravity -z);
     q = 0 points both links along +x; the joints turn about -y (docs/visualization.md). -->
<robot name="{name}">
  <material name="base"><color rgba="0.3 0.3 0.3 1"/></material>
  <material name="link1"><color rgba="0.2 0.4 0.8 1"/></material>
  <material name="link2"><color rgba="0.9 0.5 0.1 1"/></material>
  <material name="mass"><color rgba="0.1 0.1 0.1 1"/></material>
  <link name="{base}">
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><box size="0.1 0.1 0.1"/></geometry>
      <material name="base"/>
    </visual>
  </link>
{_joint(j1, base, link1, 0.0, effort_limit)}{_link(link1, arm.L1, arm.m1, 0.025, 'link1')}\
{_joint(j2, link1, link2, arm.L1, effort_limit)}{_link(link2, arm.L2, arm.m2, 0.02, 'link2')}\
  <joint name="{TOOL_JOINT}" type="fixed">
    <parent link="{link2}"/>
    <child link="{tool}"/>
    <origin xyz="{_vec((arm.L2, 0, 0))}" rpy="0 0 0"/>
  </joint>
  <link name="{tool}"/>
{_ros2_control((j1, j2), effort_limit)}</robot>
"""


def urdf_from_config(config: dict) -> str:
    """
    Return the URDF of a validated configuration (``params.load_config``).

    Parameters
    ----------
    config : dict
        ``{node: {param: value}}``; plant_node's m1, m2, L1, L2, g and
        effort_limit are used.

    Returns
    -------
    str
        The URDF text.

    """
    p = config['plant_node']
    arm = ArmParameters(m1=p['m1'], m2=p['m2'], L1=p['L1'], L2=p['L2'], g=p['g'])
    return urdf_text(arm, p['effort_limit'], joints=p['joints'])


@dataclass(frozen=True)
class JointSpec:
    """One URDF joint: its frames, its fixed origin and (if it moves) its axis."""

    name: str
    kind: str
    parent: str
    child: str
    xyz: tuple
    rpy: tuple
    axis: tuple


def _floats(text, n: int, what: str) -> tuple:
    try:
        v = tuple(float(x) for x in (text or ' '.join(['0'] * n)).split())
    except ValueError:
        v = ()
    if len(v) != n or not all(math.isfinite(x) for x in v):
        raise UrdfError(f'{what} = {text!r}: expected {n} finite numbers')
    return v


def parse_chain(text: str) -> list:
    """
    Return the joints of a URDF as JointSpec, parents before children.

    Parameters
    ----------
    text : str
        URDF XML.

    Returns
    -------
    list of JointSpec
        Every joint, ordered from the root link outwards.

    Raises
    ------
    UrdfError
        If the XML is malformed, is not a <robot>, or a joint lacks its links
        or has an unsupported type.

    """
    try:
        root = ET.fromstring(text)
    except ET.ParseError as exc:
        raise UrdfError(f'not valid XML ({exc})') from None
    if root.tag != 'robot':
        raise UrdfError(f'the root element is <{root.tag}>, not <robot>')
    joints = []
    for j in root.findall('joint'):
        name, kind = j.get('name'), j.get('type')
        parent, child = j.find('parent'), j.find('child')
        if not name or parent is None or child is None:
            raise UrdfError(f'joint {name!r} has no name, parent or child')
        if kind not in ('revolute', 'continuous', 'fixed'):
            raise UrdfError(f'joint {name!r} has type {kind!r}: only revolute, continuous '
                            'and fixed are supported')
        origin, axis = j.find('origin'), j.find('axis')
        joints.append(JointSpec(
            name, kind, parent.get('link'), child.get('link'),
            _floats(None if origin is None else origin.get('xyz'), 3, f'joint {name} origin xyz'),
            _floats(None if origin is None else origin.get('rpy'), 3, f'joint {name} origin rpy'),
            _floats('1 0 0' if axis is None else axis.get('xyz'), 3, f'joint {name} axis')))
    children = {j.child for j in joints}
    order, frontier = [], [j.parent for j in joints if j.parent not in children]
    while frontier:
        link = frontier.pop(0)
        for j in joints:
            if j.parent == link:
                order.append(j)
                frontier.append(j.child)
    if len(order) != len(joints):
        raise UrdfError('the joints do not form a tree (a loop or a link with two parents)')
    return order


def moving_joints(chain: list) -> list:
    """Return the names of the chain's revolute/continuous joints, in chain order."""
    return [j.name for j in chain if j.kind != 'fixed']


def _quat_mul(a, b):
    ax, ay, az, aw = a
    bx, by, bz, bw = b
    return (aw * bx + ax * bw + ay * bz - az * by, aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw, aw * bw - ax * bx - ay * by - az * bz)


def _quat_rpy(r, p, y):
    """Return the quaternion (x, y, z, w) of URDF's fixed-axis roll, pitch, yaw."""
    qx = (math.sin(r / 2), 0.0, 0.0, math.cos(r / 2))
    qy = (0.0, math.sin(p / 2), 0.0, math.cos(p / 2))
    qz = (0.0, 0.0, math.sin(y / 2), math.cos(y / 2))
    return _quat_mul(qz, _quat_mul(qy, qx))


def _quat_axis(axis, angle: float):
    n = math.sqrt(sum(a * a for a in axis))
    s = math.sin(angle / 2) / n
    return (axis[0] * s, axis[1] * s, axis[2] * s, math.cos(angle / 2))


def joint_transform(joint: JointSpec, q: float = 0.0):
    """
    Return the transform parent -> child of a joint at angle q (URDF semantics).

    Parameters
    ----------
    joint : JointSpec
        The joint.
    q : float
        Its position (rad); ignored for a fixed joint.

    Returns
    -------
    tuple
        (translation (x, y, z) in m, rotation quaternion (x, y, z, w)).

    """
    rot = _quat_rpy(*joint.rpy)
    if joint.kind != 'fixed':
        rot = _quat_mul(rot, _quat_axis(joint.axis, q))
    return joint.xyz, rot


def _rotate(qt, v):
    """Return v rotated by the unit quaternion qt."""
    x, y, z, w = qt
    tx, ty, tz = 2 * (y * v[2] - z * v[1]), 2 * (z * v[0] - x * v[2]), 2 * (x * v[1] - y * v[0])
    return (v[0] + w * tx + y * tz - z * ty, v[1] + w * ty + z * tx - x * tz,
            v[2] + w * tz + x * ty - y * tx)


def compose(transforms) -> tuple:
    """
    Return the product of transforms T1 T2 ... Tn (each a (translation, quaternion)).

    Parameters
    ----------
    transforms : iterable of tuple
        Transforms parent -> child along a chain, root first.

    Returns
    -------
    tuple
        The root -> tip transform (translation, quaternion).

    """
    p, r = (0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0)
    for t, qt in transforms:
        d = _rotate(r, t)
        p = (p[0] + d[0], p[1] + d[1], p[2] + d[2])
        r = _quat_mul(r, qt)
    return p, r
