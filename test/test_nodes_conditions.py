"""Lockstep nodes with real-arm conditions and a baseline: simulate() bit for bit."""
from __future__ import annotations

import numpy as np
import pytest

rclpy = pytest.importorskip('rclpy')

from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from rfnn_control import interfaces as ifc  # noqa: E402
from rfnn_control.core.simulation import simulate  # noqa: E402
from rfnn_control.ros.controller_node import ControllerNode  # noqa: E402
from rfnn_control.ros.plant_node import PlantNode  # noqa: E402
from rfnn_control.ros.trajectory_node import TrajectoryNode  # noqa: E402
from ros_support import active, destroy, plant_opts, Probe, spin_until  # noqa: E402

STEPS = 200
CONDITIONS = {'encoder_counts_per_rev': 2**20, 'velocity_estimate': 'filtered',
              'velocity_filter_hz': 200.0, 'command_delay_steps': 1,
              'position_noise_std': 1e-7, 'actuator_lag_s': 2e-4}
GAINS = {'controller': 'CT_LuGre', 'Lambda1': [250.0, 250.0], 'Lambda2': [250.0, 250.0]}


def test_lockstep_with_conditions_and_ct_lugre_matches_simulate(ros):
    probe = Probe()
    plant = active(PlantNode(plant_opts(STEPS * 1e-3, [f'{ifc.JOINT_STATES}=2']),
                             parameter_overrides=[Parameter(k, value=v)
                                                  for k, v in CONDITIONS.items()]))
    ctrl = active(ControllerNode(parameter_overrides=[Parameter(k, value=v)
                                                      for k, v in GAINS.items()]))
    traj = TrajectoryNode()
    ex = SingleThreadedExecutor()
    for n in (probe.node, plant, ctrl, traj):
        ex.add_node(n)
    got = probe.got
    spin_until(ex, lambda: plant.finished and len(got[ifc.JOINT_STATES]) == STEPS + 1
               and len(got[ifc.TRUE_SIGNALS]) == STEPS + 1
               and len(got[ifc.COMMANDS]) == STEPS + 1, plants=[plant])
    destroy(ex, probe.node, plant, ctrl, traj)

    ref = simulate('I', 'CT_LuGre', STEPS * 1e-3,
                   overrides={'plant_node': CONDITIONS, 'controller_node': GAINS})
    js = got[ifc.JOINT_STATES]
    q = np.array([list(m.position) for m in js])
    qd = np.array([list(m.velocity) for m in js])
    for i in (0, 1):     # the measurement the controller saw
        assert np.array_equal(q[:, i], ref[f'q_{i + 1}'])
        assert np.array_equal(qd[:, i], ref[f'qd_{i + 1}'])
    true = got[ifc.TRUE_SIGNALS]
    names = list(true[0].name)
    for name in ('q_true_1', 'q_true_2', 'qd_true_1', 'qd_true_2'):
        col = np.array([m.position[names.index(name)] for m in true])
        assert np.array_equal(col, ref[name]), name
    assert not np.array_equal(q[:, 0], ref['q_true_1'])    # the encoder did act
    cmd = np.array([list(m.data) for m in got[ifc.COMMANDS]])
    assert np.array_equal(cmd[:, 0], ref['tau_d_1'])


@pytest.mark.parametrize('name,value,words', [
    ('velocity_filter_hz', 600.0, 'Nyquist'),
    ('encoder_counts_per_rev', -4, 'out of range'),
    ('velocity_estimate', 'kalman', 'not an allowed choice'),
])
def test_plant_node_refuses_bad_conditions_at_startup_naming_them(ros, name, value, words):
    from rfnn_control.core.params import ParameterError
    with pytest.raises(ParameterError) as e:
        PlantNode(plant_opts(None, []), parameter_overrides=[Parameter(name, value=value)])
    assert f"'{name}'" in str(e.value) and words in str(e.value)


def test_controller_node_refuses_ideal_at_startup(ros):
    from rclpy.lifecycle import TransitionCallbackReturn
    node = ControllerNode(parameter_overrides=[Parameter('controller', value='IDEAL')])
    try:
        assert node.trigger_configure() == TransitionCallbackReturn.FAILURE
        assert "'IDEAL'" in node.transition_error and 'in-process' in node.transition_error
    finally:
        node.destroy_node()
