"""
The command path of a free-running plant, and an in-process emulation of it.

A free-running plant (realtime mode) steps on the wall clock and applies the
freshest command it has; commands arrive a fraction of a step late, sometimes
several steps late, and stop altogether while the host stalls the controller.
``substep_commands`` is the rule the plant node applies on every step;
``run_transport`` closes the loop in-process through the same rule with a
given latency sequence and stalls, so the rule's effect on stability can be
studied (and tested) without DDS or a wall clock.

Hold limit: a command is applied for at most ``hold_timeout`` after it
arrived; beyond that, until the next command arrives, the plant applies the
safe command. For this arm (joint-1 deadzone ~60 Nm, stiction, a reference
that moves at a few hundredths of a rad/s) a stale torque held through a
controller stall of tens of ms drives the arm away and the learning laws then
diverge, while the safe command (zero: inside the deadzone) lets friction hold
the arm; docs/performance.md has the numbers.
"""
from __future__ import annotations

import math

import numpy as np

from ... import interfaces
from ...core.command_path import LearningGate, step_arguments, substep_commands
from ...core.simulation import SimResult
from ...core.system import build


def run_transport(config: dict, duration: float, latency, stalls=(), hold_timeout=0.003,
                  safe=(0.0, 0.0), case: str | None = None, divergence_limit: float = 1.0,
                  pause_learning: bool = True):
    """
    Close the loop through a free-running plant's command path, in-process.

    ``latency[k]`` (s) is when the command for state k arrives after t_k;
    ``stalls`` = [(t_start, length)] (s): the controller answers no state
    published in [t_start, t_start + length) except the newest, which it
    answers at the stall's end plus that step's latency (a stalled process
    wakes and takes its newest message). Returns a SimResult with the state,
    reference and applied torque per step, the controller's signals of the
    command computed from state k (NaN where the stall skipped it), and
    ``settings["safe_steps"]``, the
    number of steps that applied the safe command at some substep. The
    controller learns through the LearningGate of its parameters, as the node
    does (``pause_learning`` False: it learns from every answered state).
    """
    case = case if case is not None else config['plant_node']['case']
    plant, ctrl, ref = build(config, case)
    dt = config['plant_node']['dt']
    n = int(round(duration / dt))
    latency = np.broadcast_to(np.asarray(latency, dtype=float), (n + 1,))
    answer_at = np.arange(n + 1) * dt + latency
    for t0, length in stalls:
        k0, k1 = int(math.ceil(t0 / dt)), int(math.ceil((t0 + length) / dt))
        if k1 > k0:
            answer_at[k0:k1 - 1] = np.inf                    # never answered
            answer_at[k1 - 1] = t0 + length + latency[k1 - 1]  # the newest, late
    p = config['controller_node']
    gate = LearningGate(p['learning_max_gap'], p['learning_pause']) if pause_learning else None
    h = dt / plant.substeps
    pending = []                        # (arrival, state index, tau), sorted by arrival
    prev, prev_arrival = safe, None
    newest_state = -1
    rows, diverged, safe_steps = [], False, 0
    nan_signals = (math.nan,) * len(ctrl.signal_names)
    for k in range(n + 1):
        q1, q2, v1, v2 = plant.joint_state()
        r = ref.sample(k * dt)
        if math.isfinite(answer_at[k]):
            learn = gate is None or gate.learn(k)
            pending.append((answer_at[k], k,
                            ctrl.update((q1, q2), (v1, v2), r, None, plant.applied, learn)))
            pending.sort()
            sig = ctrl.signals()
        else:
            sig = nan_signals
        arrivals = []
        while pending and pending[0][0] < (k + 1) * dt:
            a, j, tau = pending.pop(0)
            if j > newest_state:        # an answer to an older state than one applied: dropped
                newest_state = j
                arrivals.append((a, tau))
        cmds, n_safe, prev, prev_arrival = substep_commands(
            k * dt, h, plant.substeps, arrivals, prev, prev_arrival, hold_timeout, safe)
        safe_steps += n_safe > 0
        if k < n:
            try:
                plant.step(*step_arguments(cmds))
            except (FloatingPointError, ValueError):
                diverged = True
        rows.append((q1, q2, v1, v2, *plant.applied, *r.q, *sig))
        if diverged or abs(r.q[0] - q1) > divergence_limit or abs(r.q[1] - q2) > divergence_limit:
            diverged = True
            break
    data = np.asarray(rows, dtype=float)
    names = ('q_1', 'q_2', 'qd_1', 'qd_2', 'tau_1', 'tau_2', 'qref_1', 'qref_2',
             *ctrl.signal_names)
    settings = {'case': case, 'controller': config['controller_node']['controller'],
                'duration': duration, 'hold_timeout': hold_timeout, 'safe_steps': safe_steps}
    return SimResult(np.arange(len(rows)) * dt, {nm: data[:, i] for i, nm in enumerate(names)},
                     settings, diverged or not np.all(np.isfinite(data[:, :8])))


def host_latency(n: int, seed: int = 1, base=(0.2e-3, 0.9e-3), late=0.08, late_max=5e-3):
    """
    Return a latency sequence like the one measured across processes on this VM.

    Mostly ``base`` (uniform, s), a fraction ``late`` of commands 1-5 ms late.
    """
    rng = np.random.default_rng(seed)
    lat = rng.uniform(*base, size=n)
    is_late = rng.random(n) < late
    lat[is_late] = rng.uniform(1e-3, late_max, size=int(is_late.sum()))
    return lat


def recorded_latency(bag, delivery: float = 0.1e-3, dt: float = 1e-3):
    """
    Per-state latency (s) of a free-running recording, to replay it here.

    For state k: the publish time of the controller's signals stamped k
    (sent right after the command for state k) minus that of state k (the
    DDS source timestamps), plus ``delivery`` for the command's own path to
    the plant; ``inf``
    where the controller skipped the state. ``run_transport(config, T,
    recorded_latency(bag))`` then replays the run's timing with any settings.
    """
    from ...bag import reader as bagio
    raw = bagio.open_raw(bag, publish=True)
    ts = bagio.typestore()
    got = {interfaces.JOINT_STATES: {}, interfaces.SIGNALS: {}}
    dt_ns = interfaces.step_ns(dt)
    for topic, msgtype, _, data, published in raw.messages:
        if topic in got:
            m = ts.deserialize_cdr(data, msgtype)
            got[topic][interfaces.step_of(m.header.stamp, dt_ns)] = published
    states, signals = got[interfaces.JOINT_STATES], got[interfaces.SIGNALS]
    if not states:
        raise ValueError(f'{bag}: no /joint_states recorded')
    lat = np.full(max(states) + 1, np.inf)
    for k, t in signals.items():
        if k in states:
            lat[k] = max((t - states[k]) * 1e-9, 0.0) + delivery
    return lat
