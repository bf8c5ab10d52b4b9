"""Physics invariants of the arm (MODEL.md §1)."""
import math
import random

import numpy as np
import pytest
from rfnn_control.core.dynamics import (ArmParameters, forward_kinematics, inverse_kinematics,
                                        kinetic_energy, mass_matrix, potential_energy,
                                        UnreachableError)
from rfnn_control.core.params import load_config
from rfnn_control.core.plant import ArmPlant
from rfnn_control.core.trajectories import CircleReference, LineReference

ARM = ArmParameters()


def test_mass_matrix_symmetric_positive_definite_over_the_workspace():
    rng = random.Random(0)
    for _ in range(200):
        m11, m12, m22 = mass_matrix(ARM, rng.uniform(-math.pi, math.pi))
        eig = np.linalg.eigvalsh(np.array([[m11, m12], [m12, m22]]))
        assert eig.min() > 0.0


def _frictionless_plant(g, q0=(-0.1403, 2.3549), qd0=(4.0, -6.0), substeps=2):
    p = dict(load_config()['plant_node'])
    p.update(friction_model='none', g=g, q0=list(q0), qdot0=list(qd0), substeps=substeps,
             deadzone_plus=[0.0, 0.0], deadzone_minus=[0.0, 0.0])
    return ArmPlant(p)


def _energy(plant):
    s = plant.state
    return (kinetic_energy(plant.arm, (s.q1, s.q2), (s.v1, s.v2))
            + potential_energy(plant.arm, (s.q1, s.q2)))


@pytest.mark.parametrize('g', [0.0, 9.806])
def test_energy_is_conserved_without_friction_and_input(g):
    """
    With friction off and no input the arm is conservative.

    E changes only by integrator error (RK4, 0.5 ms substeps), and the error
    shrinks with the step.
    """
    drifts = []
    for substeps in (1, 4):
        plant = _frictionless_plant(g, substeps=substeps)
        e0 = _energy(plant)
        worst = 0.0
        for _ in range(2000):
            plant.step((0.0, 0.0))
            worst = max(worst, abs(_energy(plant) - e0))
        drifts.append(worst / max(abs(e0), 1.0))
    assert drifts[1] < 1e-9
    assert drifts[1] < drifts[0]     # converges with the substep


def test_gravity_alone_accelerates_the_arm_downward():
    plant = _frictionless_plant(9.806, q0=(0.0, 0.0), qd0=(0.0, 0.0))
    for _ in range(100):
        plant.step((0.0, 0.0))
    assert plant.state.q1 < -1e-3   # a horizontal arm falls (q1 decreases)


def test_inverse_kinematics_inverts_forward_kinematics_on_the_circle():
    ref = CircleReference(1.0, 0.8)
    for k in range(0, 5000, 37):
        s = ref.sample(k * 1e-3)
        x, y = forward_kinematics(1.0, 0.8, *s.q)
        assert x == pytest.approx(s.xy[0], abs=1e-12)
        assert y == pytest.approx(s.xy[1], abs=1e-12)
        assert s.q[1] > 0.0   # elbow branch of (104)


def test_paper_initial_condition_lies_on_the_circle():
    q0 = load_config()['plant_node']['q0']
    x, y = forward_kinematics(1.0, 0.8, *q0)
    # the printed q(0) has 4 decimals: it is the circle's first point to ~1e-4 m
    assert math.hypot(x - 0.51, y - 0.50) < 1e-4
    assert inverse_kinematics(1.0, 0.8, 0.51, 0.50) == pytest.approx(q0, abs=1e-4)


@pytest.mark.parametrize('ref', [CircleReference(1.0, 0.8), LineReference(1.0, 0.8)])
def test_reference_derivatives_match_finite_differences(ref):
    h = 1e-5
    for t in (0.0, 0.7, 2.3):
        a, b, c = ref.sample(t - h), ref.sample(t), ref.sample(t + h)
        for i in range(2):
            assert b.qd[i] == pytest.approx((c.q[i] - a.q[i]) / (2 * h), rel=1e-5, abs=1e-9)
            assert b.qdd[i] == pytest.approx((c.qd[i] - a.qd[i]) / (2 * h), rel=1e-4, abs=1e-8)


def test_circle_joint_speeds_stay_far_below_the_stribeck_velocity():
    ref = CircleReference(1.0, 0.8)
    peak = max(abs(v) for k in range(0, 5000, 10) for v in ref.sample(k * 1e-3).qd)
    assert 0.01 < peak < 0.03   # MODEL.md: ~0.021 rad/s, far under qdot_s = 0.08-0.13


def test_unreachable_point_is_refused_with_the_point_named():
    with pytest.raises(UnreachableError, match=r'2\.5'):
        inverse_kinematics(1.0, 0.8, 2.5, 0.0)
    with pytest.raises(UnreachableError):
        CircleReference(1.0, 0.8, center=(1.75, 0.0), radius=0.1)
