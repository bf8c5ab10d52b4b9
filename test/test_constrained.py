"""The constrained arm (Section 4, 5.2): constraint, contact friction, closed loop."""
import math

import numpy as np
import pytest
from rfnn_control.core import friction as fr
from rfnn_control.core.constrained import ConstrainedPlant, contact_friction
from rfnn_control.core.dynamics import forward_kinematics, jacobian
from rfnn_control.core.params import load_config, task_config_files
from rfnn_control.core.simulation import rms, simulate_constrained


@pytest.fixture(scope='module')
def runs():
    return {c: simulate_constrained(c, 2.0) for c in ('PD', 'RFNN', 'RFNN_WDFO')}


def test_constraint_residual_stays_at_rounding_level(runs):
    for r in runs.values():
        assert np.max(np.abs(r['constraint_residual'])) < 1e-12
        x = [forward_kinematics(1.0, 0.8, a, b)[0] for a, b in zip(r['q_1'], r['q_2'])]
        assert np.allclose(x, r['s_true'], atol=1e-12)   # s is the end effector's x


def test_joint_velocities_keep_the_end_effector_on_the_line(runs):
    r = runs['RFNN_WDFO']
    for k in range(0, len(r.t), 97):
        (a, b), (c, d) = jacobian(1.0, 0.8, r['q_1'][k], r['q_2'][k])
        vx = a * r['qd_1'][k] + b * r['qd_2'][k]
        vy = c * r['qd_1'][k] + d * r['qd_2'][k]
        assert abs(vy) < 1e-12 and vx == pytest.approx(r['sd_true'][k], abs=1e-12)


def test_contact_friction_obeys_its_model(runs):
    p = load_config(task_config_files('constrained'))['plant_node']
    f = contact_friction(p)
    r = runs['RFNN_WDFO']
    for k in range(0, len(r.t), 53):
        assert r['Ff'][k] == fr.zdot_and_torque(f, r['z'][k], r['sd_true'][k])[1]
    # sliding along the line at 0.5 m/s: the constant-alpha steady level g/a + σ2 v
    z, v = 0.0, 0.5
    for _ in range(20000):
        z += 1e-5 * fr.zdot_and_torque(f, z, v)[0]
    g = fr.stribeck(p['contact_Fs'], p['contact_Fc'], p['contact_vs'], v)
    assert fr.zdot_and_torque(f, z, v)[1] == pytest.approx(g / p['contact_a'] + 18.0 * v, rel=1e-6)


def test_reduced_dynamics_match_the_constrained_lagrangian():
    """
    Check q̈ = J1 s̈ + b of the reduced model against the constrained Lagrangian.

    It satisfies M q̈ + C q̇ + G + Jᵀ(F_f, λ) = τ for some normal force λ: the
    joint-space residual has no tangential part.
    """
    p = load_config(task_config_files('constrained'))['plant_node']
    plant = ConstrainedPlant(p)
    plant.v = 0.3
    tau = (40.0, -12.0)
    from rfnn_control.core.dynamics import coriolis, gravity, mass_matrix
    arm, line = plant.arm, plant.line
    s_dot, s_ddot, _ = plant._rhs(plant.s, plant.v, plant.z, *tau)
    q1, q2, v1, v2 = plant.joint_state()
    j1, j2 = line.J1(q1, q2)
    b1, b2 = line.joint_acceleration_bias(q1, q2, v1, v2)
    a1, a2 = j1 * s_ddot + b1, j2 * s_ddot + b2
    m11, m12, m22 = mass_matrix(arm, q2)
    c1, c2 = coriolis(arm, q2, v1, v2)
    g1, g2 = gravity(arm, q1, q2)
    ff = plant.contact_force()
    (ja, jb), (jc, jd) = jacobian(1.0, 0.8, q1, q2)
    r1 = m11 * a1 + m12 * a2 + c1 + g1 + ja * ff - tau[0]
    r2 = m12 * a1 + m22 * a2 + c2 + g2 + jb * ff - tau[1]
    lam = (r1 * jc + r2 * jd) / (jc * jc + jd * jd)      # normal force that balances it
    assert abs(r1 - lam * jc) < 1e-9 and abs(r2 - lam * jd) < 1e-9
    # and the acceleration keeps y'' = 0
    w = v1 + v2
    ydd = jc * a1 + jd * a2 - math.sin(q1) * v1 * v1 - 0.8 * math.sin(q1 + q2) * w * w
    assert abs(ydd) < 1e-9


def test_rfnn_wdfo_tracks_better_than_pd_which_tracks_better_than_nothing(runs):
    nothing = simulate_constrained('PD', 2.0, overrides={'controller_node': {'c_M_bar': 0.0}})
    e = {name: rms(r['y1']) for name, r in runs.items()}
    e_none = rms(nothing['y1'][: len(runs['PD'].t)]) if not nothing.diverged else math.inf
    assert nothing.diverged or e_none > 2 * e['PD']
    assert e['PD'] > 5 * e['RFNN_WDFO']
    assert e['RFNN'] > e['RFNN_WDFO']
    assert not any(r.diverged for r in runs.values())


def test_start_off_the_workspace_is_refused():
    p = dict(load_config(task_config_files('constrained'))['plant_node'], s0=2.0)
    with pytest.raises(ValueError, match='out of reach'):
        ConstrainedPlant(p)


@pytest.mark.parametrize('tau, fault', [((2e4, 0.0), 'exceeds the effort limit'),
                                        ((0.0, float('nan')), 'entry 1 is nan'),
                                        ((1.0, 2.0, 3.0), '3 values, expected 2')])
def test_absurd_torques_are_rejected_as_the_free_arm_rejects_them(tau, fault):
    p = load_config(task_config_files('constrained'))['plant_node']
    plant = ConstrainedPlant(p)
    before = (plant.k, plant.s, plant.v, plant.z)
    with pytest.raises(ValueError, match=f'torque command rejected .*{fault}'):
        plant.step(tau)
    with pytest.raises(ValueError, match=fault):
        plant.step((0.0, 0.0), tau, 1)     # a late command's predecessor too
    assert (plant.k, plant.s, plant.v, plant.z) == before
    plant.step((p['effort_limit'], -p['effort_limit']))   # the limit itself is allowed
    assert plant.k == 1
