"""
Command-delay compensation (core/delay_compensation.py) in the transport emulation.

At the paper's gains (Lambda = 500) one step of command delay diverges (MODEL.md
section 4); predicting the state over the command age keeps the loop stable.
"""
from __future__ import annotations

import numpy as np
import pytest
from rfnn_control.core import simulation
from rfnn_control.core.delay_compensation import (advance, flight_segments,
                                                  IdentifiedPredictor, StatePredictor)
from rfnn_control.core.params import default_config_dir, load_config, ParameterError
from rfnn_control.core.simulation import simulate
from rfnn_control.core.trajectories import ReferenceSample
from rfnn_control.tools.experiments import transport
from rfnn_control.tools.experiments.transport import host_latency, run_transport

DT = 1e-3


def _preset(mode='identified', age=2e-3):
    """config/realtime_paper.yaml (paper gains) with this compensation."""
    cfg = load_config([default_config_dir() / 'paper.yaml',
                       default_config_dir() / 'realtime_paper.yaml'],
                      overrides={'controller_node': {'delay_compensation': mode,
                                                     'command_age': age}})
    assert cfg['controller_node']['Lambda1'] == [500.0, 500.0]
    return cfg


def _run(cfg, duration, latency, **kw):
    """run_transport with the config's own hold limit (the plant's hold_timeout)."""
    kw.setdefault('hold_timeout', cfg['plant_node']['hold_timeout'])
    return run_transport(cfg, duration, latency, **kw)


def _rms(r):
    return [float(np.sqrt(np.mean((r[f'qref_{j}'] - r[f'q_{j}']) ** 2))) for j in (1, 2)]


@pytest.mark.parametrize('age', [0.3e-3, 1e-3, 1.5e-3, 2e-3])
def test_flight_segments_cover_the_age_and_the_last_step(age):
    ahead = flight_segments(age, DT, 0.0, age)
    assert sum(h for _, h in ahead) == pytest.approx(age)
    assert [m for m, _ in ahead] == sorted({m for m, _ in ahead}, reverse=True)
    last = flight_segments(age, DT, -DT, 0.0)
    assert sum(h for _, h in last) == pytest.approx(DT)
    # the command from state k - m acts over [age - m T, age - (m - 1) T]
    assert ahead[-1][0] == 1 and all(m >= 1 for m, _ in last)


def test_prediction_is_exact_for_the_commanded_acceleration():
    p = StatePredictor(DT, 1.5e-3, (2.0, 0.5), beta=0.0)
    p.record((2.0 * 3.0, 0.5 * -4.0))          # accelerations 3 and -4 rad/s² in flight
    p.record((2.0 * 3.0, 0.5 * -4.0))
    ref = ReferenceSample((0.1, 0.2), (0.0, 0.0), (0.0, 0.0), (0.5, 0.5))
    q, qd, _ = p.predict((1.0, 2.0), (0.5, -0.5), ref)
    h = 1.5e-3
    assert q == pytest.approx((1.0 + 0.5 * h + 1.5 * h * h, 2.0 - 0.5 * h - 2.0 * h * h))
    assert qd == pytest.approx((0.5 + 3.0 * h, -0.5 - 4.0 * h))


def test_reference_advances_by_its_own_derivatives():
    ref = ReferenceSample((1.0, 2.0), (0.1, -0.2), (3.0, 4.0), (0.5, 0.5))
    r = advance(ref, 2e-3)
    assert r.q == pytest.approx((1.0 + 0.1 * 2e-3 + 1.5 * 4e-6, 2.0 - 0.2 * 2e-3 + 2.0 * 4e-6))
    assert r.qd == pytest.approx((0.1 + 6e-3, -0.2 + 8e-3)) and r.qdd == ref.qdd
    assert advance(ref, 0.0) is ref


def test_off_by_default_and_paper_runs_unchanged():
    cfg = load_config()
    assert cfg['controller_node']['delay_compensation'] == 'none'
    r = run_transport(cfg, 0.3, 0.0)
    ref = simulate('I', 'RFNN_WDFO', 0.3)
    for name in ('q_1', 'q_2', 'qd_1', 'qd_2'):
        assert np.array_equal(r[name], ref[name]), name


def test_bad_settings_refused_with_their_names():
    with pytest.raises(ParameterError, match='command_age'):
        load_config(overrides={'controller_node': {'command_age': -1e-3}})
    with pytest.raises(ParameterError, match='delay_compensation'):
        load_config(overrides={'controller_node': {'delay_compensation': 'smith'}})


def _uniform(low, high, n=2001):
    return np.random.default_rng(3).uniform(low, high, n)


@pytest.mark.parametrize('latency, mode, age', [
    (1e-3, 'fixed', 1e-3), (1.7e-3, 'fixed', 2e-3), ('host', 'fixed', 1e-3),
    (1e-3, 'identified', 2e-3), (1.7e-3, 'identified', 2e-3), ('host', 'identified', 2e-3),
    ('1-2 ms', 'identified', 2e-3)])
def test_lambda_500_stable_with_latency_only_when_compensated(latency, mode, age):
    n = 2001
    lat = {'host': host_latency(n), '1-2 ms': _uniform(1e-3, 2e-3)}.get(latency, latency)
    lockstep = _rms(_run(_preset('none'), 2.0, 0.0))
    plain = _run(_preset('none'), 2.0, lat)
    assert plain.diverged                      # the uncompensated law at Lambda = 500
    comp = _run(_preset(mode, age), 2.0, lat)
    assert not comp.diverged and len(comp.t) == n
    rms = _rms(comp)
    # within 2.5x of lockstep with the same parameters on both joints (measured 1.5-2.4x)
    assert rms[0] < 2.5 * lockstep[0] and rms[1] < 2.5 * lockstep[1], (rms, lockstep)
    assert np.std(comp['tau_2']) < 20 and np.std(comp['tau_1']) < 20    # no chatter (Nm)


def test_a_fixed_age_one_step_off_diverges_and_identification_finds_it(monkeypatch):
    # a fixed age 1 ms too long (lockstep: no delay) or too short both diverge
    assert _run(_preset('fixed', 1e-3), 0.5, 0.0).diverged
    assert _run(_preset('fixed', 0.5e-3), 1.0, _uniform(1e-3, 2e-3, 1001)).diverged
    # identified: the chosen candidate is the plant's effective age (arrival rounded
    # up to the next of its two substeps)
    built = []

    def build(*args, **kw):
        parts = simulation.build(*args, **kw)
        built.append(parts[1])
        return parts

    monkeypatch.setattr(transport, 'build', build)
    for lat, want in ((0.0, 0.0), (1e-3, 1e-3), (1.7e-3, 2e-3)):
        r = transport.run_transport(_preset(), 1.0, lat, hold_timeout=0.05)
        assert not r.diverged
        assert built[-1].predictor.age == pytest.approx(want), lat


def test_identified_candidates():
    p = IdentifiedPredictor(DT, 2e-3, (3.9, 0.48))
    assert p.ages == pytest.approx((0.0, 0.5e-3, 1e-3, 1.5e-3, 2e-3))


def test_compensated_loop_rides_out_a_short_stall():
    # the first state after a gap resets the commands in flight (LearningGate pauses)
    r = _run(_preset(), 3.0, host_latency(3001), stalls=[(1.5, 0.01)])
    assert not r.diverged
    err = np.abs(r['qref_1'] - r['q_1'])
    assert err[1600:].max() < 0.1 * err[1500:1520].max() + 1e-4   # back to tracking


@pytest.mark.parametrize('seed', [1, 2])
def test_preset_hold_limit_rides_out_a_40_ms_stall_the_3_ms_one_does_not(seed):
    # at Lambda = 500 the safe torque after 3 ms drops the arm; the preset holds 50 ms
    cfg = _preset()
    assert cfg['plant_node']['hold_timeout'] == 0.05
    lat = host_latency(3001, seed=seed)
    assert _run(cfg, 3.0, lat, stalls=[(1.5, 0.04)], hold_timeout=0.003).diverged
    r = _run(cfg, 3.0, lat, stalls=[(1.5, 0.04)])
    assert not r.diverged
    assert np.abs(r['qref_1'] - r['q_1'])[2000:].max() < 1e-4


def test_predictor_refuses_a_bad_period_or_age():
    with pytest.raises(ValueError, match='dt > 0'):
        StatePredictor(0.0, 1e-3, (2.0, 0.5))
    with pytest.raises(ValueError, match='age >= 0'):
        StatePredictor(DT, -1e-3, (2.0, 0.5))


def test_no_commands_yet_is_constant_velocity_and_a_zero_inertia_joint_ignores_its_command():
    ref = ReferenceSample((0.1, 0.2), (0.0, 0.0), (0.0, 0.0), (0.5, 0.5))
    h = 1.5e-3
    # nothing recorded, first state (no disturbance yet): q + q̇ h
    q, qd, _ = StatePredictor(DT, h, (2.0, 0.5), beta=0.5).predict((1.0, 2.0), (0.5, -0.5), ref)
    assert q == (1.0 + 0.5 * h, 2.0 - 0.5 * h) and qd == (0.5, -0.5)
    # M̄ = 0 on joint 1: its u_bs / M̄ is taken as no acceleration
    p = StatePredictor(DT, h, (0.0, 0.5), beta=0.0)
    p.record((6.0, 0.5 * -4.0))
    p.record((6.0, 0.5 * -4.0))
    q, qd, _ = p.predict((1.0, 2.0), (0.5, -0.5), ref)
    assert q[0] == 1.0 + 0.5 * h and qd[0] == 0.5
    assert qd[1] == pytest.approx(-0.5 - 4.0 * h)


def _history(p, ref):
    """Commands in flight and three states: the predictor has a disturbance to forget."""
    for k, qd in enumerate(((0.5, -0.5), (0.7, -0.2), (0.4, 0.1))):
        p.record((6.0 + k, -2.0 * k))
        p.predict((1.0, 2.0), qd, ref)


@pytest.mark.parametrize('kind', [StatePredictor, IdentifiedPredictor])
def test_reset_forgets_the_commands_in_flight_and_the_last_step(kind):
    ref = ReferenceSample((0.1, 0.2), (0.0, 0.0), (0.0, 0.0), (0.5, 0.5))
    used, fresh = kind(DT, 1.5e-3, (2.0, 0.5)), kind(DT, 1.5e-3, (2.0, 0.5))
    if kind is StatePredictor:
        used.beta = fresh.beta = 0.5
    _history(used, ref)
    used.reset()
    got, want = used.predict((1.0, 2.0), (0.5, -0.5), ref), fresh.predict((1.0, 2.0), (0.5, -0.5),
                                                                          ref)
    if kind is StatePredictor:
        assert got == want
    else:       # every candidate, whichever the kept scores choose
        assert ([c.extrapolate((1.0, 2.0), (0.5, -0.5), ref) for c in used.predictors]
                == [c.extrapolate((1.0, 2.0), (0.5, -0.5), ref) for c in fresh.predictors])


def test_identified_scores_are_the_torque_weighted_step_changes_averaged_over_the_window():
    M_bar, window = (3.9, 0.48), 50.0
    p = IdentifiedPredictor(DT, 2e-3, M_bar)
    ref = ReferenceSample((0.1, 0.2), (0.0, 0.0), (0.0, 0.0), (0.5, 0.5))
    assert p.age == 1e-3                       # the middle candidate until a step is scored
    rng = np.random.default_rng(5)
    alone = [StatePredictor(DT, a, M_bar) for a in p.ages]
    score, prev = [0.0] * len(alone), [None] * len(alone)
    keep = 1.0 - 1.0 / window
    for k in range(40):
        u, qd = tuple(rng.normal(0, 5, 2)), tuple(rng.normal(0, 1, 2))
        p.predict((1.0, 2.0), qd, ref)
        if k == 0:
            assert p.age == 1e-3               # the first state scores nothing
        for i, s in enumerate(alone):
            d = s.observe(qd)
            if prev[i] is not None:
                e = (d[0] - prev[i][0], d[1] - prev[i][1])
                score[i] = keep * score[i] + (1.0 - keep) * (
                    M_bar[0] ** 2 * e[0] ** 2 + M_bar[1] ** 2 * e[1] ** 2)
            prev[i] = d
            s.record(u)
        p.record(u)
    assert p.scores == pytest.approx(score, rel=1e-12)
    assert p.age == p.ages[int(np.argmin(score))]
