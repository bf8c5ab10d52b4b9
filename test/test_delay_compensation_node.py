"""
The controller node applies the delay compensation of its parameters.

The node calls the same core controller update, so a foreign client that
sends it states gets the commands of the core controller with the same
``delay_compensation`` parameters, which differ from the paper's.
"""
from __future__ import annotations


import pytest

rclpy = pytest.importorskip('rclpy')

from rclpy.executors import SingleThreadedExecutor  # noqa: E402,I100
from rclpy.lifecycle import TransitionCallbackReturn  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from rfnn_control import interfaces as ifc  # noqa: E402
from rfnn_control.core import params as P  # noqa: E402
from rfnn_control.core.control.factory import make as make_controller  # noqa: E402
from rfnn_control.core.trajectories import make_reference  # noqa: E402
from rfnn_control.ros import qos  # noqa: E402
from rfnn_control.ros.controller_node import ControllerNode  # noqa: E402
from ros_support import spin_until  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from std_msgs.msg import Float64MultiArray  # noqa: E402
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint  # noqa: E402

STATES = [((-0.1403, 2.3549), (0.0, 0.0)), ((-0.1402, 2.3548), (0.05, -0.04)),
          ((-0.1401, 2.3548), (0.08, -0.02)), ((-0.1400, 2.3547), (0.06, 0.01))]


def _state(k, q, qd):
    m = JointState(name=list(ifc.JOINT_NAMES), position=list(q), velocity=list(qd),
                   effort=[0.0, 0.0])
    m.header.stamp.nanosec = k * 1_000_000
    return m


def test_node_commands_are_the_compensated_core_controllers(ros):
    over = {'delay_compensation': 'fixed', 'command_age': 1e-3}
    ctrl = ControllerNode(parameter_overrides=[Parameter(k, value=v) for k, v in over.items()])
    assert ctrl.trigger_configure() == TransitionCallbackReturn.SUCCESS
    assert ctrl.trigger_activate() == TransitionCallbackReturn.SUCCESS
    tester = rclpy.create_node('delay_compensation_client')
    pub_js = tester.create_publisher(JointState, ifc.JOINT_STATES, qos.STATE_QOS)
    pub_ref = tester.create_publisher(JointTrajectory, ifc.TRAJECTORY, qos.reference_qos(10))
    cmds = []
    tester.create_subscription(Float64MultiArray, ifc.COMMANDS, cmds.append, qos.STATE_QOS)
    ex = SingleThreadedExecutor()
    for n in (ctrl, tester):
        ex.add_node(n)
    spin_until(ex, lambda: pub_js.get_subscription_count() >= 1
               and pub_ref.get_subscription_count() >= 1
               and ctrl.pub_cmd.get_subscription_count() >= 1)
    sample = make_reference(P.load_config()['trajectory_node']).sample
    tr = JointTrajectory(joint_names=list(ifc.JOINT_NAMES))
    for i in range(10):
        s = sample(i * 1e-3)
        p = JointTrajectoryPoint(positions=s.q, velocities=s.qd, accelerations=s.qdd)
        p.time_from_start.nanosec = i * 1_000_000
        tr.points.append(p)
    pub_ref.publish(tr)
    for k, (q, qd) in enumerate(STATES):
        pub_js.publish(_state(k, q, qd))
        spin_until(ex, lambda: len(cmds) == k + 1)
    compensated = make_controller(P.load_config(overrides={'controller_node': over})
                                  ['controller_node'])
    paper = make_controller(P.load_config()['controller_node'])
    want, plain = [], []
    for k, (q, qd) in enumerate(STATES):
        want.append(compensated.update(q, qd, sample(k * 1e-3), effort=(0.0, 0.0)))
        plain.append(paper.update(q, qd, sample(k * 1e-3), effort=(0.0, 0.0)))
    got = [tuple(c.data) for c in cmds]
    assert got == [tuple(w) for w in want]
    assert got[1:] != [tuple(p) for p in plain[1:]]     # the prediction changed them
    for n in (ctrl, tester):
        ex.remove_node(n)
        n.destroy_node()
