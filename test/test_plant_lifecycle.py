"""The managed plant from a separate client node (~/change_state, ~/get_state), and live checks."""
from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

rclpy = pytest.importorskip('rclpy')

from diagnostic_msgs.msg import DiagnosticArray  # noqa: E402,I100
from lifecycle_msgs.msg import Transition  # noqa: E402
from lifecycle_msgs.srv import ChangeState, GetState  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from rfnn_control import interfaces as ifc  # noqa: E402
from rfnn_control.core.simulation import simulate  # noqa: E402
from rfnn_control.ros import qos  # noqa: E402
from rfnn_control.ros.controller_node import ControllerNode  # noqa: E402
from rfnn_control.ros.plant_node import PlantNode  # noqa: E402
from rfnn_control.ros.trajectory_node import TrajectoryNode  # noqa: E402
from ros_support import active, destroy, Probe, spin_until  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from std_msgs.msg import Float64MultiArray  # noqa: E402


def opts():
    return SimpleNamespace(duration=None, wait_for=[], settle=0.0, progress=False)


class Operator:
    """A separate node driving the plant through its lifecycle services."""

    def __init__(self, executor):
        self.node = rclpy.create_node('lifecycle_operator')
        self.ex = executor
        executor.add_node(self.node)
        self.change = self.node.create_client(ChangeState, '/plant_node/change_state')
        self.get = self.node.create_client(GetState, '/plant_node/get_state')
        self.states, self.diags = [], []
        self.node.create_subscription(JointState, ifc.JOINT_STATES, self.states.append,
                                      qos.STATE_QOS)
        self.node.create_subscription(DiagnosticArray, ifc.DIAGNOSTICS, self.diags.append,
                                      qos.DIAG_QOS)
        self.commands = self.node.create_publisher(Float64MultiArray, ifc.COMMANDS,
                                                   qos.STATE_QOS)

    def spin_until(self, cond, what='condition'):
        spin_until(self.ex, cond, 20.0, what)

    def call(self, client, request):
        self.spin_until(client.service_is_ready)
        future = client.call_async(request)
        self.spin_until(future.done)
        return future.result()

    def state(self) -> str:
        return self.call(self.get, GetState.Request()).current_state.label

    def transition(self, tid) -> bool:
        return self.call(self.change, ChangeState.Request(transition=Transition(id=tid))).success


def test_lifecycle_through_the_services(ros):
    plant = PlantNode(opts(), parameter_overrides=[Parameter('safe_command', value=[0.5, -0.5])])
    ex = SingleThreadedExecutor()
    ex.add_node(plant)
    op = Operator(ex)
    assert op.state() == 'unconfigured' and plant.plant is None
    assert op.transition(Transition.TRANSITION_CONFIGURE) and op.state() == 'inactive'
    assert plant.plant is not None and not plant.started and op.states == []
    assert op.transition(Transition.TRANSITION_ACTIVATE) and op.state() == 'active'
    op.spin_until(lambda: plant.started and len(op.states) == 1)   # the gate, then step 0
    calls = []
    real = plant.plant.step
    plant.plant.step = lambda *a: (calls.append(a), real(*a))[1]
    for k in range(3):            # a foreign controller (no signals): the j-th answers state j
        op.commands.publish(Float64MultiArray(data=[1.0, 2.0]))
        op.spin_until(lambda: len(op.states) == k + 2)
    assert calls == [((1.0, 2.0),)] * 3
    # deactivate: one step under the safe command, published, then nothing more
    assert op.transition(Transition.TRANSITION_DEACTIVATE) and op.state() == 'inactive'
    assert calls[-1] == ((0.5, -0.5),)
    op.spin_until(lambda: len(op.states) == 5)
    assert ifc.step_of(op.states[-1].header.stamp, 1_000_000) == 4
    op.spin_until(lambda: any('safe_command [0.5, -0.5] applied at k=4' in d.status[0].message
                              for d in op.diags))
    op.commands.publish(Float64MultiArray(data=[3.0, 3.0]))   # held while inactive
    op.spin_until(lambda: plant.stepper.cmd_for_k is not None, 'the command taken')
    assert plant.stepper.cmd_for_k == (3.0, 3.0) and len(calls) == 4   # taken, not integrated
    assert len(op.states) == 5
    # activate again: the answer that came meanwhile is integrated
    assert op.transition(Transition.TRANSITION_ACTIVATE)
    op.spin_until(lambda: len(op.states) == 6)
    assert calls[-1] == ((3.0, 3.0),)
    assert op.transition(Transition.TRANSITION_DEACTIVATE)
    assert op.transition(Transition.TRANSITION_CLEANUP) and op.state() == 'unconfigured'
    assert plant.plant is None and plant.pubs == {}
    # configure again: a new run from step 0
    assert op.transition(Transition.TRANSITION_CONFIGURE) and plant.plant.k == 0
    assert op.transition(Transition.TRANSITION_INACTIVE_SHUTDOWN)
    assert op.state() == 'finalized' and not plant.loop.running and plant.loop.exit_code == 0
    ex.remove_node(plant)
    plant.destroy_node()
    op.node.destroy_node()


def test_live_safe_command_beyond_effort_limit_is_refused(ros):
    plant = active(PlantNode(opts(), parameter_overrides=[Parameter('effort_limit', value=50.0)]))
    res = plant.set_parameters([Parameter('safe_command', value=[0.0, 60.0])])[0]
    assert not res.successful and 'safe_command' in res.reason and 'effort_limit' in res.reason
    assert plant.timing.safe_command == (0.0, 0.0)
    assert plant.set_parameters([Parameter('safe_command', value=[0.0, 50.0])])[0].successful
    assert plant.timing.safe_command == (0.0, 50.0)
    plant.destroy_node()


def test_extra_command_in_lockstep_is_not_taken_as_the_next_states_answer(ros):
    """Issue 10.6: a closed loop with an extra command injected after state 50 stays bit-equal."""
    steps = 300
    probe = Probe('probe_extra')
    intruder = probe.node.create_publisher(Float64MultiArray, ifc.COMMANDS, qos.STATE_QOS)

    injected = []

    def inject(msg):
        # once the plant and the probe have matched the intruder (discovery may
        # lag the start under load), inject one extra command after a state from k = 50 on
        k = ifc.step_of(msg.header.stamp, 1_000_000)
        if k >= 50 and not injected and intruder.get_subscription_count() >= 2:
            injected.append(k)
            intruder.publish(Float64MultiArray(data=[7.0, -7.0]))
    probe.node.create_subscription(JointState, ifc.JOINT_STATES, inject, qos.STATE_QOS)
    plant = active(PlantNode(SimpleNamespace(duration=steps * 1e-3, settle=0.1, progress=False,
                                             wait_for=[f'{ifc.JOINT_STATES}=3'])))
    ctrl = active(ControllerNode())
    traj = TrajectoryNode()
    ex = SingleThreadedExecutor()
    for n in (probe.node, plant, ctrl, traj):
        ex.add_node(n)
    spin_until(ex, lambda: plant.finished and len(probe.got[ifc.JOINT_STATES]) == steps + 1,
               plants=[plant])
    assert injected and plant.stats.unexpected == 1
    ref = simulate('I', 'RFNN_WDFO', steps * 1e-3)
    q = np.array([list(m.position) for m in probe.got[ifc.JOINT_STATES]])
    assert np.array_equal(q[:, 0], ref['q_1']) and np.array_equal(q[:, 1], ref['q_2'])
    destroy(ex, probe.node, plant, ctrl, traj)


class _CountingPublisher:
    """Stands in for a plant publisher: a given subscriber count, the bytes it was given."""

    def __init__(self, subscribers):
        self.subscribers, self.sent = subscribers, []

    def get_subscription_count(self):
        return self.subscribers

    def publish(self, data):
        self.sent.append(data)


@pytest.mark.parametrize('task', ['free', 'constrained'])
def test_truth_goes_out_only_to_a_reader(ros, task):
    """/plant/true_signals (and the free coordinate) only with a subscriber; the state always."""
    from rfnn_control.ros.serialization import deserialize
    plant = active(PlantNode(opts(), parameter_overrides=[Parameter('task', value=task)]))
    topics = [ifc.TRUE_SIGNALS] + ([ifc.FREE_COORDINATE] if task == 'constrained' else [])
    real = {t: plant.pubs[t] for t in topics}
    try:
        for readers in (0, 1):
            fakes = {t: _CountingPublisher(readers) for t in topics}
            plant.pubs.update(fakes)
            plant.publish_state()
            for t, fake in fakes.items():
                assert len(fake.sent) == readers, t
            if readers:
                got = deserialize(fakes[ifc.TRUE_SIGNALS].sent[0], JointState)
                assert list(got.name) == list(plant.plant.true_signal_names)
                assert np.array_equal(got.position, plant.plant.true_signals())
    finally:
        plant.pubs.update(real)
        plant.destroy_node()
