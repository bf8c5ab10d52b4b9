"""
urdf/rfnn_arm.urdf against core.dynamics, through an independent robotics library.

Pinocchio (the ``pin`` wheel) builds M(q), C(q, q̇)q̇ and G(q) of (93) from
the URDF alone. The URDF's masses are balls of positive inertia I1, I2 where
(93) has points: Pinocchio's M must be (93)'s plus exactly I1 + I2 in M11 and
I2 elsewhere (to 1e-9), so within I1 + I2 = 0.1 % of M11 of (93)'s; C and G
must equal dynamics.py's to 1e-9 at random states.
"""
from pathlib import Path
import xml.etree.ElementTree as ET

import numpy as np
import pinocchio as pin
import pytest

from rfnn_control.core import dynamics as D
from rfnn_control.core.params import load_config
from rfnn_control.core.urdf import (compose, joint_transform, moving_joints, parse_chain,
                                    urdf_from_config, urdf_text, UrdfError)
from rfnn_control.interfaces import FRAMES, JOINT_NAMES

ROOT = Path(__file__).resolve().parent.parent
URDF = ROOT / 'urdf' / 'rfnn_arm.urdf'
CONFIG = load_config(ROOT / 'config' / 'paper.yaml')


def arm(config=CONFIG):
    p = config['plant_node']
    return D.ArmParameters(m1=p['m1'], m2=p['m2'], L1=p['L1'], L2=p['L2'], g=p['g'])


def states(n=50, seed=3):
    rng = np.random.default_rng(seed)
    return zip(rng.uniform(-np.pi, np.pi, (n, 2)), rng.uniform(-5.0, 5.0, (n, 2)))


def pinocchio_model(text, g):
    model = pin.buildModelFromXML(text)
    model.gravity.linear = np.array([0.0, 0.0, -g])    # REP 103: gravity along -z of base_link
    return model, model.createData()


def test_checked_in_file_is_generated_from_paper_yaml():
    assert URDF.read_text(encoding='utf-8') == urdf_from_config(CONFIG), (
        'urdf/rfnn_arm.urdf differs from urdf_from_config(config/paper.yaml): regenerate it '
        '(docs/visualization.md)')


def test_joints_frames_and_limits():
    model, _ = pinocchio_model(URDF.read_text(), CONFIG['plant_node']['g'])
    assert list(model.names)[1:] == list(JOINT_NAMES)
    assert model.nq == model.nv == 2
    assert [f.name for f in model.frames if f.name in FRAMES] == list(FRAMES)
    np.testing.assert_array_equal(model.effortLimit, [CONFIG['plant_node']['effort_limit']] * 2)
    assert moving_joints(parse_chain(URDF.read_text())) == list(JOINT_NAMES)


@pytest.mark.parametrize('config', [CONFIG, load_config(
    overrides={'plant_node': {'m1': 1.25, 'm2': 2.5, 'L1': 0.7, 'L2': 1.1, 'g': 9.81}})])
def test_pinocchio_dynamics_equal_dynamics_py(config):
    """M(q), C(q, q̇)q̇ and G(q) of (93) from the URDF (rnea, crba) equal dynamics.py's."""
    p = arm(config)
    text = urdf_from_config(config)
    model, data = pinocchio_model(text, p.g)
    # the balls' inertia about the joint axis (y), read from the URDF itself
    i1, i2 = (float(ET.fromstring(text).find(f"link[@name='{n}']/inertial/inertia").get('iyy'))
              for n in ('link1', 'link2'))
    assert i1 > 0 and i2 > 0
    for q, qd in states():
        m11, m12, m22 = D.mass_matrix(p, q[1])
        M93 = np.array([[m11, m12], [m12, m22]])
        M = pin.crba(model, data, q)
        M = np.triu(M) + np.triu(M, 1).T      # crba fills the upper triangle
        np.testing.assert_allclose(M, M93 + [[i1 + i2, i2], [i2, i2]], rtol=0, atol=1e-9)
        np.testing.assert_array_less(np.abs(M - M93), i1 + i2 + 1e-12)
        G = pin.computeGeneralizedGravity(model, data, q)
        np.testing.assert_allclose(G, D.gravity(p, q[0], q[1]), rtol=0, atol=1e-9)
        Cqd = pin.nonLinearEffects(model, data, q, qd) - G
        np.testing.assert_allclose(Cqd, D.coriolis(p, q[1], qd[0], qd[1]), rtol=0, atol=1e-9)
        # the whole inverse dynamics: τ = M q̈ + C q̇ + G at a random q̈
        qdd = np.array([qd[1], -qd[0]])
        tau = pin.rnea(model, data, q, qd, qdd)
        np.testing.assert_allclose(tau, M @ qdd + Cqd + G, rtol=0, atol=1e-9)


def chain_to(chain, q, tip):
    """Return the transforms from the root link to ``tip``, root first, at angles ``q``."""
    by_child, path = {j.child: j for j in chain}, []
    while tip in by_child:
        j = by_child[tip]
        path.append(joint_transform(j, q.get(j.name, 0.0)))
        tip = j.parent
    return path[::-1]


def test_tool0_is_forward_kinematics():
    """Pinocchio's tool0 and this package's URDF reader both put the tool at (102)."""
    p = arm()
    text = URDF.read_text()
    model, data = pinocchio_model(text, p.g)
    tool = model.getFrameId('tool0')
    chain = parse_chain(text)
    for q, _ in states(20):
        x, y = D.forward_kinematics(p.L1, p.L2, q[0], q[1])
        pin.framesForwardKinematics(model, data, q)
        np.testing.assert_allclose(data.oMf[tool].translation, [x, 0.0, y], rtol=0, atol=1e-12)
        pos, _ = compose(chain_to(chain, dict(zip(JOINT_NAMES, q)), 'tool0'))
        np.testing.assert_allclose(pos, [x, 0.0, y], rtol=0, atol=1e-12)


@pytest.mark.parametrize('text, what', [
    ('<robot', 'not valid XML'),
    ('<model/>', 'not <robot>'),
    ('<robot><joint name="j" type="prismatic"><parent link="a"/><child link="b"/></joint>'
     '</robot>', "type 'prismatic'"),
    ('<robot><joint name="j" type="fixed"><parent link="a"/><child link="b"/>'
     '<origin xyz="1 nan"/></joint></robot>', 'expected 3 finite numbers'),
])
def test_bad_urdf_is_named(text, what):
    with pytest.raises(UrdfError, match=what):
        parse_chain(text)


def test_ros2_control_block_declares_effort_commands_and_the_states():
    root = ET.fromstring(URDF.read_text())
    block = root.find('ros2_control')
    assert block is not None and block.find('hardware/plugin').text
    joints = block.findall('joint')
    assert [j.get('name') for j in joints] == list(JOINT_NAMES)
    for j in joints:
        assert [c.get('name') for c in j.findall('command_interface')] == ['effort']
        assert [s.get('name') for s in j.findall('state_interface')] == [
            'position', 'velocity', 'effort']


def test_urdf_names_the_joints_of_the_joints_parameter():
    text = urdf_from_config(load_config(overrides={'plant_node': {'joints': ['sh', 'el']}}))
    model, _ = pinocchio_model(text, 9.81)
    assert list(model.names)[1:] == ['sh', 'el']
    assert [j.get('name') for j in ET.fromstring(text).findall('ros2_control/joint')] == [
        'sh', 'el']


def test_urdf_text_is_valid_for_other_parameters():
    text = urdf_text(D.ArmParameters(m1=2.0, m2=1.0, L1=0.5, L2=0.25), 50.0)
    model, _ = pinocchio_model(text, 9.81)
    np.testing.assert_array_equal(model.effortLimit, [50.0, 50.0])
