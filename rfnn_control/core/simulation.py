"""
In-process simulator: plant and controller stepped in lockstep at 1 kHz.

The command computed from the state at t_k acts over [t_k, t_{k+1}] (no delay),
exactly as the ROS suite's lockstep mode does across processes.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from . import fast
from .control.base import rms, TRUE_FRICTION
from .control.registry import DEFAULT
from .params import load_config, task_config_files
from .shaping import Shaping
from .system import build

__all__ = ['rms', 'run', 'run_metrics', 'SimResult', 'simulate', 'simulate_constrained']

STATE_NAMES = ('q_1', 'q_2', 'qd_1', 'qd_2')
APPLIED_NAMES = ('tau_1', 'tau_2')
# the command sent (within the output limits) and the drive's clipping of it (1 = clipped)
COMMAND_NAMES = ('cmd_1', 'cmd_2', 'sat_1', 'sat_2')
REF_NAMES = ('qref_1', 'qref_2', 'qdref_1', 'qdref_2', 'qddref_1', 'qddref_2', 'xref', 'yref')


@dataclass
class SimResult:
    """Every signal of a run, one row per step k (t = k dt), as numpy arrays."""

    t: np.ndarray
    signals: dict
    settings: dict = field(default_factory=dict)
    diverged: bool = False

    def __getitem__(self, name):
        return self.signals[name]

    def error(self):
        """Tracking error y1 = q_d − q of the true q per joint, shape (N, 2)."""
        # q_1 is what the controller measured; the sensor conditions make it differ
        q = 'q_true_{}' if 'q_true_1' in self.signals else 'q_{}'
        return np.stack([self['qref_1'] - self[q.format(1)], self['qref_2'] - self[q.format(2)]],
                        axis=1)


def run(config: dict, duration: float, case: str = 'I', progress=None,
        divergence_limit: float = 1.0) -> SimResult:
    """
    Step plant and controller in lockstep for ``duration`` s and log every signal.

    Row k holds the state at t_k, the plant's true signals at t_k, the reference
    sample at t_k (through controller_node's approach, ``core.shaping``), the
    controller's signals of the command it computed from them, and the torque
    that command (within the output limits) produced over [t_k, t_{k+1}] after
    the deadzone (``cmd_i``: the command sent; ``sat_i``: 1 where the drive's
    torque limit clipped it, ``drive_torque_limit``).
    A run stops early (``diverged``) when |q_d − q| exceeds ``divergence_limit``
    rad or the plant cannot go on (non-finite state, pushed off its workspace).

    Parameters
    ----------
    config : dict
        Validated config, {node: {param: value}}.
    duration : float
        Simulated time (s); ``plant_node.dt`` sets the step.
    case : str, optional
        Case name (config/cases.yaml).
    progress : callable, optional
        Called as progress(k, n) every 100 steps.
    divergence_limit : float, optional
        Tracking error (rad) at which the run stops.

    Returns
    -------
    SimResult
        One row per step k, every signal by name.

    """
    plant, ctrl, ref = build(config, case)
    # the approach and output limits of controller_node (off in config/paper.yaml)
    shaping = Shaping(config['controller_node'])
    dt = config['plant_node']['dt']
    n = int(round(duration / dt))
    rows, diverged = [], False
    true_friction = TRUE_FRICTION in ctrl.needs       # the oracle laws, IDEAL
    for k in range(n + 1):
        q1, q2, v1, v2 = plant.joint_state()
        r = shaping.reference(k * dt, ref.sample(k * dt), (q1, q2), (v1, v2))
        true = plant.true_signals()
        tau_d = shaping.limit(ctrl.update((q1, q2), (v1, v2), r,
                                          plant.friction_torque() if true_friction else None,
                                          plant.applied), dt)
        if k < n:
            try:
                plant.step(tau_d)
            except (FloatingPointError, ValueError):
                diverged = True
        rows.append((q1, q2, v1, v2, *plant.applied, *tau_d, *plant.saturated, *true, *r.q,
                     *r.qd, *r.qdd, *r.xy, *ctrl.signals()))
        if diverged or abs(r.q[0] - q1) > divergence_limit or abs(r.q[1] - q2) > divergence_limit:
            diverged = True
            break
        if progress is not None and k % 100 == 0:
            progress(k, n)
    data = np.asarray(rows, dtype=float)
    names = (STATE_NAMES + APPLIED_NAMES + COMMAND_NAMES + plant.true_signal_names + REF_NAMES
             + ctrl.signal_names)
    settings = {'task': config['plant_node']['task'], 'case': case,
                'controller': config['controller_node']['controller'], 'duration': duration,
                'config': config}
    return SimResult(np.arange(len(rows)) * dt, {nm: data[:, i] for i, nm in enumerate(names)},
                     settings, diverged or not np.all(np.isfinite(data)))


def simulate(case: str = 'I', controller: str = DEFAULT, duration: float = 5.0,
             config: dict | None = None, overrides: dict | None = None,
             progress=None, divergence_limit: float = 1.0) -> SimResult:
    """
    Run one case of the free arm with one controller, in lockstep.

    Parameters
    ----------
    case : str, optional
        Case name (I, II, III_i, ... of config/cases.yaml).
    controller : str, optional
        A controller of ``control.registry`` (the paper's full one by default).
    duration : float, optional
        Simulated time (s).
    config : dict, optional
        A validated config to use instead of config/paper.yaml + ``overrides``.
    overrides : dict, optional
        {node: {param: value}} on top of config/paper.yaml.
    progress : callable, optional
        Called as progress(k, n) every 100 steps.
    divergence_limit : float, optional
        Tracking error (rad) at which the run stops.

    Returns
    -------
    SimResult
        Every signal of the run.

    """
    ov = {k: dict(v) for k, v in (overrides or {}).items()}
    ov.setdefault('controller_node', {})['controller'] = controller
    ov.setdefault('plant_node', {})['case'] = case
    config = load_config(overrides=ov) if config is None else config
    return run(config, duration, case, progress, divergence_limit)


def simulate_constrained(controller: str = DEFAULT, duration: float = 5.0,
                         overrides: dict | None = None, progress=None) -> SimResult:
    """
    Run the constrained task (Section 5.2): config/paper.yaml + config/constrained.yaml.

    Parameters
    ----------
    controller : str, optional
        PD or an RFNN variant (``control.registry.names('constrained')``).
    duration : float, optional
        Simulated time (s).
    overrides : dict, optional
        {node: {param: value}} on top of the two files.
    progress : callable, optional
        Called as progress(k, n) every 100 steps.

    Returns
    -------
    SimResult
        Every signal of the run.

    """
    ov = {k: dict(v) for k, v in (overrides or {}).items()}
    ov.setdefault('controller_node', {})['controller'] = controller
    return run(load_config(task_config_files('constrained'), overrides=ov), duration,
               progress=progress)


def run_metrics(config: dict, duration: float, case: str = 'I', divergence_limit: float = 1.0,
                cases: dict | None = None, defaults: dict | None = None) -> dict:
    """
    Run ``config`` as :func:`run` does and return only its study metrics.

    The compiled loop (core/fast.py) runs it where ``fast.unsupported`` lets it,
    the logged path otherwise; both give the same numbers to the bit.

    Parameters
    ----------
    config : dict
        A validated configuration.
    duration : float
        Simulated seconds.
    case : str, optional
        The case of config/cases.yaml.
    divergence_limit : float, optional
        |q_d − q| (rad) beyond which the run stops as diverged.
    cases : dict, optional
        config/cases.yaml's cases, if already loaded.
    defaults : dict, optional
        config/paper.yaml's configuration (``load_config()``), if already loaded.

    Returns
    -------
    dict
        ``fast.metrics_of``'s metrics, ``diverged`` and ``steps``.

    Raises
    ------
    ValueError
        Where the run raises: an absurd state reaching the controller, an
        unreachable reference point.

    """
    if fast.unsupported(config, load_config() if defaults is None else defaults) is None:
        return fast.run_metrics(config, duration, case, divergence_limit, cases)
    return fast.metrics_of(run(config, duration, case, divergence_limit=divergence_limit))
