"""
The constrained task through the nodes, in one process and as rfnn sim.

The constrained task through the nodes (in one process): same executables,
parameters from config/constrained.yaml, bit-exact against the in-process run.
"""
from __future__ import annotations

import numpy as np
import pytest

rclpy = pytest.importorskip('rclpy')

from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from rfnn_control import interfaces as ifc  # noqa: E402
from rfnn_control.core import params as P  # noqa: E402
from rfnn_control.core.simulation import simulate_constrained  # noqa: E402
from rfnn_control.ros import qos  # noqa: E402
from rfnn_control.ros.controller_node import ControllerNode  # noqa: E402
from rfnn_control.ros.plant_node import PlantNode  # noqa: E402
from rfnn_control.ros.trajectory_node import TrajectoryNode  # noqa: E402
from ros_support import active, destroy, plant_opts, Probe, spin_until  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402

STEPS = 300


def overrides(node):
    """config/constrained.yaml's entries for one node, as parameter overrides."""
    raw = P.load_yaml(P.default_config_dir() / 'constrained.yaml')
    return [Parameter(k, value=v) for k, v in raw[node]['ros__parameters'].items()]


def test_constrained_lockstep_through_the_nodes_equals_the_in_process_run(ros):
    probe = Probe('probe_constrained')
    free = []
    probe.node.create_subscription(JointState, ifc.FREE_COORDINATE, free.append, qos.STATE_QOS)
    plant = active(PlantNode(plant_opts(STEPS * 1e-3, [f'{ifc.JOINT_STATES}=2']),
                             parameter_overrides=overrides('plant_node')))
    ctrl = active(ControllerNode(parameter_overrides=overrides('controller_node')))
    traj = TrajectoryNode(parameter_overrides=overrides('trajectory_node'))
    ex = SingleThreadedExecutor()
    for n in (probe.node, plant, ctrl, traj):
        ex.add_node(n)
    got = probe.got
    spin_until(ex, lambda: plant.finished and len(got[ifc.SIGNALS]) == STEPS + 1
               and len(free) == STEPS + 1, plants=[plant])
    destroy(ex, probe.node, plant, ctrl, traj)

    ref = simulate_constrained('RFNN_WDFO', STEPS * 1e-3)
    js = got[ifc.JOINT_STATES]
    q = np.array([list(m.position) for m in js])
    assert np.array_equal(q[:, 0], ref['q_1']) and np.array_equal(q[:, 1], ref['q_2'])
    cmd = np.array([list(m.data) for m in got[ifc.COMMANDS]])
    assert np.array_equal(cmd[:, 0], ref['tau_d_1']) and np.array_equal(cmd[:, 1], ref['tau_d_2'])
    # the free coordinate: s along the line, ṡ, and the contact friction
    assert all(list(m.name) == ['line_x'] for m in free)
    s = np.array([m.position[0] for m in free])
    assert np.array_equal(s, ref['s_true'])
    assert np.array_equal(np.array([m.effort[0] for m in free]), ref['Ff'])
    true_names = list(got[ifc.TRUE_SIGNALS][0].name)
    assert true_names == ['s_true', 'sd_true', 'z', 'Ff', 'constraint_residual']
    sig = got[ifc.SIGNALS]
    y1 = np.array([m.position[list(m.name).index('y1')] for m in sig])
    assert np.array_equal(y1, ref['y1'])
    assert np.max(np.abs(y1)) < 5e-3          # it tracks the line reference


def test_rfnn_sim_task_constrained_records_the_free_coordinate(tmp_path, ros_domain):
    """
    Check that rfnn sim task constrained records the free coordinate.

    `rfnn sim --task constrained` through four processes: the bag, read with
    rosbags, holds the free coordinate every step and equals the in-process run.
    """
    import subprocess
    import sys
    from pathlib import Path

    from rosbags.rosbag2 import Reader
    from rosbags.typesys import Stores, get_typestore

    out = tmp_path / 'constrained'
    proc = subprocess.run(
        [str(Path(sys.executable).parent / 'rfnn'), 'sim', '--task', 'constrained',
         '--controller', 'RFNN_WDFO', '--duration', '0.3', '--out', str(out), '--quiet',
         '--domain-id', str(ros_domain)], capture_output=True, text=True, timeout=180)
    assert proc.returncode == 0, proc.stderr[-3000:]
    store = get_typestore(Stores.ROS2_JAZZY)
    free, js, diags = [], [], []
    with Reader(out) as reader:
        for c, _, raw in reader.messages():
            if c.topic == ifc.FREE_COORDINATE:
                free.append(store.deserialize_cdr(raw, c.msgtype))
            elif c.topic == ifc.JOINT_STATES:
                js.append(store.deserialize_cdr(raw, c.msgtype))
            elif c.topic == ifc.DIAGNOSTICS:
                diags.append(store.deserialize_cdr(raw, c.msgtype))
    # a lockstep plant sends its waiting state again to a node that joins late (docs/nodes.md;
    # seen under load at state 0), and counts it: those copies may lead, then one per step
    again = max(int(kv.value) for m in diags for st in m.status for kv in st.values
                if kv.key == 'republished_states')
    for msgs in (free, js):
        ks = [round((m.header.stamp.sec * 10**9 + m.header.stamp.nanosec) / 1e6) for m in msgs]
        lead = len(ks) - 301
        assert 0 <= lead <= again and set(ks[:lead]) <= {0} and ks[lead:] == list(range(301))
    free, js = free[len(free) - 301:], js[len(js) - 301:]
    ref = simulate_constrained('RFNN_WDFO', 0.3)
    assert np.array_equal(np.array([m.position[0] for m in free]), ref['s_true'])
    assert np.array_equal(np.array([m.position[0] for m in js]), ref['q_1'])
