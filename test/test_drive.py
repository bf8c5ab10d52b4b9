"""
The watchdog's stop reactions (core/drive.py) and a loss of commands in-process.

The arm at its start pose carries ~38 Nm of gravity on joint 1 against 25 Nm
of stiction: under zero torque it falls, which is what ``hold`` and ``brake``
are for.
"""
import math

import numpy as np
import pytest

from rfnn_control.core.drive import brake_command, hold_command, StopReaction
from rfnn_control.core.dynamics import gravity
from rfnn_control.core.params import load_config, ParameterError
from rfnn_control.core.system import make_plant
from rfnn_control.tools.experiments.outage import command_loss, free_running_config


@pytest.fixture(scope='module')
def plant_params():
    return load_config()['plant_node']


def left_alone(params, action, seconds=3.0, **overrides):
    """Step the plant from rest at q0 under a reaction only; return q per step."""
    p = dict(params, watchdog_action=action, **overrides)
    plant = make_plant(p)
    reaction = StopReaction.from_params(p)
    reaction.engage(plant)
    q = [plant.joint_state()[:2]]
    for _ in range(int(round(seconds / p['dt']))):
        plant.step(reaction.command(plant))
        q.append(plant.joint_state()[:2])
    return np.array(q), plant


def test_hold_command_is_a_pd_law_around_the_held_position_clipped_to_the_limit():
    tau = hold_command((0.1, -0.2), (0.0, -0.2), (0.0, 0.5), (1000.0, 2000.0), (10.0, 20.0),
                       1e4)
    assert tau == pytest.approx((100.0, -10.0))
    assert hold_command((1.0, 0.0), (0.0, 0.0), (0.0, 0.0), (1e6, 1.0), (0.0, 0.0), 50.0)[0] \
        == 50.0


def test_paper_yaml_defaults_to_hold_and_a_bad_action_names_the_parameter(plant_params):
    assert plant_params['watchdog_action'] == 'hold'
    with pytest.raises(ParameterError, match="watchdog_action.*'stop'.*torque, hold, brake"):
        load_config(overrides={'plant_node': {'watchdog_action': 'stop'}})
    with pytest.raises(ValueError, match='watchdog_action must be one of torque, hold, brake'):
        StopReaction('stop')


def test_zero_torque_lets_joint_1_fall_hold_and_brake_keep_it(plant_params):
    q_t, plant = left_alone(plant_params, 'torque')
    q_h, _ = left_alone(plant_params, 'hold')
    q_b, braked = left_alone(plant_params, 'brake')
    fall = np.max(np.abs(q_t - q_t[0]), axis=0)
    assert fall[0] > 0.05, 'zero torque: gravity beats stiction on joint 1'
    # the hold droops by what its stiffness must carry: gravity plus the deadzone d+
    g1 = gravity(plant.arm, *q_h[0])[0]
    droop = (abs(g1) + plant_params['deadzone_plus'][0]) / plant_params['hold_kp'][0]
    assert np.max(np.abs(q_h[:, 0] - q_h[0, 0])) < 1.3 * droop < 0.1 * fall[0]
    assert np.max(np.abs(q_b - q_b[0])) < 1e-5
    assert max(abs(v) for v in braked.joint_state()[2:]) < 1e-6


def test_a_brake_slips_beyond_its_holding_torque(plant_params):
    q, plant = left_alone(plant_params, 'brake', brake_torque=[10.0, 10.0])
    assert abs(q[-1, 0] - q[0, 0]) > 0.05
    tau = brake_command(plant, (10.0, 10.0))
    # at most the rating at the joint: the command adds the deadzone it passes
    assert -10.0 - plant.d_minus[0] <= tau[0] <= 10.0 + plant.d_plus[0]


def test_three_seconds_without_commands_under_each_action():
    cfg = free_running_config()
    r = {a: command_loss(cfg, a, t_loss=1.0, length=3.0, after=1.5)
         for a in ('torque', 'hold', 'brake')}
    assert r['torque']['excursion'][0] > 5 * r['hold']['excursion'][0]
    assert r['brake']['excursion'][0] <= r['hold']['excursion'][0]
    p = cfg['plant_node']
    droop = (40.0 + p['deadzone_plus'][0]) / p['hold_kp'][0]
    assert r['hold']['after_trip'][0] < 1.3 * droop
    assert r['torque']['after_trip'][0] > 10 * r['hold']['after_trip'][0]
    # trips watchdog_timeout after the last command, which arrived one step before t_loss
    assert r['hold']['trip_s'] + p['dt'] == pytest.approx(p['watchdog_timeout'])
    for a, res in r.items():      # every one resumes tracking once commands return
        assert np.all(res['final_error'] < 1e-3), a
        assert res['rejected'] == 0, a
    again = command_loss(cfg, 'brake', t_loss=1.0, length=3.0, after=1.5)
    assert np.array_equal(again['q'], r['brake']['q']), 'deterministic to the bit'
    assert all(math.isfinite(v) for v in r['hold']['q'].ravel())
