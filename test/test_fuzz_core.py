"""Property-based tests of the core's public functions (hypothesis)."""
import math

from hypothesis import given, HealthCheck, settings
from hypothesis import strategies as st
import pytest
from rfnn_control.core.control.backstepping import BacksteppingController
from rfnn_control.core.deadzone import deadzone, precompensate
from rfnn_control.core.dynamics import forward_kinematics, inverse_kinematics, UnreachableError
from rfnn_control.core.params import check, load_cases, load_config, ParameterError, SCHEMAS
from rfnn_control.core.plant import ArmPlant, command_fault
from rfnn_control.core.trajectories import ReferenceSample

FAST = settings(max_examples=150, deadline=None,
                suppress_health_check=[HealthCheck.function_scoped_fixture])
anything = st.one_of(st.none(), st.booleans(), st.integers(), st.floats(allow_nan=True),
                     st.text(max_size=5), st.lists(st.floats(allow_nan=True), max_size=4))
finite = st.floats(min_value=-1e6, max_value=1e6, allow_nan=False)
DEFAULTS = load_config()


@FAST
@given(node=st.sampled_from(sorted(SCHEMAS)), data=st.data(), value=anything)
def test_parameter_check_accepts_or_names_the_parameter(node, data, value):
    name = data.draw(st.sampled_from(sorted(SCHEMAS[node])))
    try:
        out = check(node, name, value)
    except ParameterError as exc:
        assert f"'{name}'" in str(exc) and node in str(exc)
    else:
        vals = out if isinstance(out, list) else [out]
        assert all(not isinstance(v, float) or math.isfinite(v) for v in vals)
    # the shipped value is accepted as it is
    good = DEFAULTS[node][name]
    assert check(node, name, good) == good


@FAST
@given(u=finite, dp=st.floats(0, 500), dm=st.floats(0, 500), eps=st.floats(0, 10))
def test_deadzone_and_precompensator_stay_finite_and_exact_outside_the_band(u, dp, dm, eps):
    tau = deadzone(precompensate(u, dp, dm, eps), dp, dm)
    assert math.isfinite(tau)
    if abs(u) >= eps and u != 0.0:
        assert tau == pytest.approx(u, abs=1e-9 * max(1.0, abs(u), dp, dm))


@FAST
@given(x=st.floats(-3, 3), y=st.floats(-3, 3))
def test_inverse_kinematics_round_trips_or_refuses(x, y):
    try:
        q = inverse_kinematics(1.0, 0.8, x, y)
    except UnreachableError as exc:
        assert 'out of reach' in str(exc)
        return
    px, py = forward_kinematics(1.0, 0.8, *q)
    assert px == pytest.approx(x, abs=1e-6) and py == pytest.approx(y, abs=1e-6)


@pytest.fixture(scope='module')
def config():
    return load_config()


@FAST
@given(cmd=st.lists(st.floats(allow_nan=True, allow_infinity=True), min_size=0, max_size=3))
def test_plant_never_integrates_a_bad_command(config, cmd):
    plant = ArmPlant(config['plant_node'], load_cases()['I'])
    before = plant.state.as_tuple()
    fault = command_fault(cmd, 2, plant.effort_limit)
    if fault:
        with pytest.raises(ValueError, match='rejected'):
            plant.step(cmd)
        assert plant.state.as_tuple() == before
    else:
        try:
            s = plant.step(cmd)
        except FloatingPointError:
            assert plant.state.as_tuple() == before
        else:
            assert all(math.isfinite(v) for v in s.as_tuple())
    # whatever came before, a good command is still integrated
    k, before = plant.k, plant.state.as_tuple()
    s = plant.step([1.0, -1.0])
    assert plant.k == k + 1 and s.as_tuple() != before
    assert all(math.isfinite(v) for v in s.as_tuple())


@FAST
@given(q=st.lists(st.one_of(st.floats(allow_nan=True, allow_infinity=True),
                            st.floats(-1e4, 1e4)),
                  min_size=4, max_size=4))
def test_controller_rejects_non_finite_states_without_learning_them(config, q):
    ctrl = BacksteppingController(config['controller_node'])
    ref = ReferenceSample((-0.14, 2.35), (0.01, 0.01), (0.0, 0.0), (0.51, 0.5))
    w_before = ctrl.rfnn.parameter_vector().copy()
    if all(abs(v) < 1e4 for v in q):       # includes NaN: comparisons are False
        tau = ctrl.update(q[:2], q[2:], ref)
        assert all(math.isfinite(t) for t in tau)
    else:
        with pytest.raises(ValueError, match='non-finite or absurd'):
            ctrl.update(q[:2], q[2:], ref)
        assert (ctrl.rfnn.parameter_vector() == w_before).all()
        assert all(math.isfinite(z) for z in ctrl.observer.z_hat)
        # and a good state after the bad one is answered, and learnt from
        tau = ctrl.update((-0.1403, 2.3549), (0.0, 0.0), ref)
        assert all(math.isfinite(t) for t in tau)
        assert (ctrl.rfnn.parameter_vector() != w_before).any()
