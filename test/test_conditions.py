"""Real-arm conditions (core/conditions.py): sensor, command delay, actuator lag, validation."""
import math

import numpy as np
import pytest
from rfnn_control.core.conditions import (ActuatorLag, CommandDelay, JointSensor, lowpass_gain,
                                          quantize)
from rfnn_control.core.params import load_config, ParameterError
from rfnn_control.core.plant import ArmPlant
from rfnn_control.core.simulation import simulate
from rfnn_control.core.system import make_plant

DT = 1e-3


def _plant(**plant):
    cfg = load_config(overrides={'plant_node': plant})
    return make_plant(cfg['plant_node'])


def test_quantized_angles_are_multiples_of_two_pi_over_counts_within_half_a_count():
    step = 2 * math.pi / 2**12
    rng = np.random.default_rng(0)
    for q in rng.uniform(-3, 3, 200):
        m = quantize(q, step)
        n = m / step
        assert abs(n - round(n)) < 1e-9
        assert abs(m - q) <= 0.5 * step + 1e-15
    assert quantize(0.123, 0.0) == 0.123


def test_the_plant_publishes_quantized_positions_and_keeps_the_true_state_in_true_signals():
    counts = 2**10
    plant = _plant(encoder_counts_per_rev=counts)
    step = 2 * math.pi / counts
    for _ in range(20):
        plant.step((70.0, 10.0))
        q1, q2, v1, v2 = plant.joint_state()
        true = dict(zip(plant.true_signal_names, plant.true_signals()))
        assert (q1, q2) == (quantize(true['q_true_1'], step), quantize(true['q_true_2'], step))
        assert (v1, v2) == (true['qd_true_1'], true['qd_true_2'])   # velocity 'true'
        assert q1 != true['q_true_1']


def test_differenced_velocity_is_the_backward_difference_of_the_measured_positions():
    plant = _plant(encoder_counts_per_rev=2**16, velocity_estimate='difference')
    prev = plant.joint_state()
    assert prev[2:] == (0.0, 0.0)          # step 0: the known initial speed
    for _ in range(30):
        plant.step((90.0, 15.0))
        now = plant.joint_state()
        assert now[2] == (now[0] - prev[0]) / DT
        assert now[3] == (now[1] - prev[1]) / DT
        prev = now


def test_filtered_velocity_is_the_first_order_low_pass_of_the_difference():
    f, v0, slope = 50.0, (0.3, -0.7), (1.0, -2.0)
    s = JointSensor(0, 'filtered', f, 0.0, 1, DT, v0)
    assert s.measure(0.0, 0.0, 5.0, 5.0)[2:] == v0          # step 0: the known initial speed
    # ramps of slope 1 and -2 rad/s: the difference is the slope from the first step, the
    # filter approaches it from v0 as slope + (v0 - slope) (1 − α)^k, α = 1 − exp(−2π f dt)
    a = lowpass_gain(f, DT)
    for k in range(1, 60):
        v = s.measure(k * DT * slope[0], k * DT * slope[1], 5.0, 5.0)[2:]
        assert v == pytest.approx([m + (v0[j] - m) * (1.0 - a) ** k
                                   for j, m in enumerate(slope)], rel=1e-9)
    assert a == pytest.approx(1.0 - math.exp(-2 * math.pi * f * DT))


def test_noise_is_seeded_same_seed_same_run_other_seed_other_run():
    ov = {'plant_node': {'position_noise_std': 1e-6, 'noise_seed': 3}}
    a = simulate('I', 'PD', 0.05, overrides=ov)
    b = simulate('I', 'PD', 0.05, overrides=ov)
    c = simulate('I', 'PD', 0.05, overrides={'plant_node': {'position_noise_std': 1e-6,
                                                            'noise_seed': 4}})
    assert np.array_equal(a['q_1'], b['q_1']) and np.array_equal(a['tau_d_1'], b['tau_d_1'])
    assert not np.array_equal(a['q_1'], c['q_1'])
    for j in (1, 2):                          # white, zero-mean, the configured 1e-6 rad
        noise = a[f'q_{j}'] - a[f'q_true_{j}']
        assert 0.5e-6 < np.std(noise) < 2e-6
        assert abs(np.mean(noise)) < 5 * 1e-6 / math.sqrt(len(noise))
    assert not np.array_equal(a['q_1'] - a['q_true_1'], a['q_2'] - a['q_true_2'])


def test_command_delay_fifo_gives_out_what_went_in_d_steps_before():
    d = CommandDelay(3, 'fill')
    out = [d.step(k) for k in range(8)]
    assert out == ['fill'] * 3 + [0, 1, 2, 3, 4]
    assert CommandDelay(0, None).step(7) == 7


@pytest.mark.parametrize('steps', [-1, -3, 1.5, True, '2'])
def test_command_delay_refuses_what_is_not_an_integer_of_at_least_zero(steps):
    with pytest.raises(ValueError, match=f'command_delay_steps {steps!r} is not an integer'):
        CommandDelay(steps, None)


def test_a_delayed_command_acts_from_step_k_plus_d():
    """A torque pulse commanded at step 5 moves a delayed plant exactly d steps later."""
    for d in (0, 1, 3):
        plant = _plant(command_delay_steps=d, deadzone_plus=[0.0, 0.0],
                       deadzone_minus=[0.0, 0.0], friction_model='none', g=0.0)
        applied = []
        for k in range(12):
            plant.step((50.0, 0.0) if k == 5 else (0.0, 0.0))
            applied.append(plant.applied[0])
        assert applied == [50.0 if k == 5 + d else 0.0 for k in range(12)], d


def test_actuator_lag_is_a_first_order_response():
    T = 0.01
    lag = ActuatorLag(T)
    h = 1e-4
    means = [lag.advance((1.0, -2.0), h) for _ in range(1000)]
    # the state follows 1 − exp(−t/T); its mean over each interval lies between the ends
    t = 1000 * h
    assert lag.state[0] == pytest.approx(1.0 - math.exp(-t / T), rel=1e-9)
    assert lag.state[1] == pytest.approx(-2.0 * (1.0 - math.exp(-t / T)), rel=1e-9)
    k = 99        # interval [k h, (k+1) h]
    lo, hi = 1.0 - math.exp(-k * h / T), 1.0 - math.exp(-(k + 1) * h / T)
    assert lo < means[k][0] < hi
    assert ActuatorLag(0.0).advance((3.0, 4.0), h) == (3.0, 4.0)


def test_actuator_lag_returns_the_mean_of_its_response_over_the_held_interval():
    T, h, t0, cmd = 0.004, 1e-3, (3.0, -1.0), (-5.0, 7.0)
    lag = ActuatorLag(T, initial=t0)
    mean = lag.advance(cmd, h)
    for j in range(2):
        def torque(s):                    # T t' + t = cmd from t0: the first-order response
            return cmd[j] + (t0[j] - cmd[j]) * math.exp(-s / T)

        n = 2000                          # Simpson's rule over [0, h]
        xs = [i * h / n for i in range(n + 1)]
        simpson = (h / (3 * n)) * sum((1 if i in (0, n) else 4 if i % 2 else 2) * torque(x)
                                      for i, x in enumerate(xs))
        assert mean[j] == pytest.approx(simpson / h, rel=1e-12)
        assert lag.state[j] == pytest.approx(torque(h), rel=1e-12)


def test_the_plant_applies_the_lag_before_the_deadzone():
    plant = _plant(actuator_lag_s=0.005, deadzone_plus=[10.0, 0.0], friction_model='none')
    for _ in range(50):
        plant.step((20.0, 0.0))
    # 50 ms = 10 T after the step: the lag output is ~20 Nm, minus the 10 Nm width
    assert plant.applied[0] == pytest.approx(10.0, abs=2e-3)
    fresh = _plant(actuator_lag_s=0.005, deadzone_plus=[10.0, 0.0], friction_model='none')
    fresh.step((20.0, 0.0))
    assert fresh.applied[0] == 0.0      # lag output below the width after one step


def test_conditions_off_leave_the_paper_run_bit_equal():
    """The defaults bypass every condition: joint_state is the true state."""
    r = simulate('I', 'RFNN_WDFO', 0.3)
    for i in (1, 2):
        assert np.array_equal(r[f'q_{i}'], r[f'q_true_{i}'])
        assert np.array_equal(r[f'qd_{i}'], r[f'qd_true_{i}'])


@pytest.mark.parametrize('name,value,words', [
    ('encoder_counts_per_rev', -1, 'out of range'),
    ('velocity_filter_hz', 600.0, 'Nyquist'),
    ('velocity_filter_hz', 500.0, 'Nyquist'),
    ('command_delay_steps', 1.5, 'not an integer'),
    ('velocity_estimate', 'kalman', 'not an allowed choice'),
    ('position_noise_std', -1e-3, 'out of range'),
    ('actuator_lag_s', -0.1, 'out of range'),
])
def test_bad_condition_values_are_named_in_the_error(name, value, words):
    with pytest.raises(ParameterError) as e:
        load_config(overrides={'plant_node': {name: value}})
    msg = str(e.value)
    assert f"'{name}'" in msg and repr(value) in msg and words in msg


def test_conditions_on_the_constrained_arm_are_refused_by_name():
    cfg = load_config(overrides={'plant_node': {'task': 'constrained',
                                                'command_delay_steps': 2}})
    with pytest.raises(ValueError, match="'command_delay_steps' = 2"):
        make_plant(cfg['plant_node'])


def test_arm_plant_without_condition_parameters_is_ideal():
    """Parameter sets from before the conditions existed still build an ideal plant."""
    p = {k: v for k, v in load_config()['plant_node'].items()
         if k not in ('encoder_counts_per_rev', 'velocity_estimate', 'command_delay_steps')}
    plant = ArmPlant(p)
    assert plant.sensor.ideal and plant.delay.steps == 0
