"""
In-process simulator: plant and controller stepped in lockstep at 1 kHz.

The command computed from the state at t_k acts over [t_k, t_{k+1}] (no delay),
exactly as the ROS suite's lockstep mode does across processes.
"""
from __future__ import annotations

from dataclasses import dataclass, field
import math

import numpy as np

from .controllers import make_controller
from .params import load_cases, load_config
from .plant import ArmPlant
from .shaping import Shaping
from .trajectories import make_reference

STATE_NAMES = ('q_1', 'q_2', 'qd_1', 'qd_2')
APPLIED_NAMES = ('tau_1', 'tau_2')
# the real-arm conditions at their off values (core/conditions.py)
FREE_ARM_CONDITIONS = {'encoder_counts_per_rev': 0, 'velocity_estimate': 'true',
                       'position_noise_std': 0.0, 'command_delay_steps': 0,
                       'actuator_lag_s': 0.0}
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


def make_plant(plant_params: dict, cases: dict | None = None):
    """
    Build the plant a ``plant_node`` parameter set describes.

    Parameters
    ----------
    plant_params : dict
        Validated ``plant_node`` parameters.
    cases : dict, optional
        The cases (config/cases.yaml, loaded when None).

    Returns
    -------
    plant.ArmPlant or constrained.ConstrainedPlant
        The free arm in its ``case``, or the constrained arm when ``task`` is
        "constrained".

    Raises
    ------
    ValueError
        If ``case`` is not one of ``cases``.

    """
    if plant_params['task'] == 'constrained':
        from .constrained import ConstrainedPlant
        for name, off in FREE_ARM_CONDITIONS.items():
            if plant_params.get(name, off) != off:
                raise ValueError(f"plant_node: parameter '{name}' = {plant_params[name]!r}: "
                                 'the real-arm conditions apply to the free arm only '
                                 f'(task constrained needs {off!r})')
        return ConstrainedPlant(plant_params)
    cases = cases if cases is not None else load_cases()
    case = plant_params['case']
    if case not in cases:
        raise ValueError(f'unknown case {case!r}; known: {sorted(cases)}')
    return ArmPlant(plant_params, cases[case])


def make_task_controller(controller_params: dict):
    """
    Build the controller a ``controller_node`` parameter set describes, for its task.

    Parameters
    ----------
    controller_params : dict
        Validated ``controller_node`` parameters.

    Returns
    -------
    controllers.BacksteppingController or constrained.ConstrainedController
        The controller for the free arm or for the constrained task.

    """
    if controller_params['task'] == 'constrained':
        from .baselines import BASELINES
        if controller_params['controller'] in BASELINES:
            raise ValueError(f"controller_node: parameter 'controller' = "
                             f"{controller_params['controller']!r}: the baselines run on the "
                             'free arm only (task constrained: PD or an RFNN variant)')
        from .constrained import ConstrainedController, LineConstraint
        from .controllers import VARIANTS
        p = controller_params
        line = LineConstraint(p['L1'], p['L2'], p['line_height'])
        return ConstrainedController(p, line, VARIANTS)
    return make_controller(controller_params)


def build(config: dict, case_name: str | None = None, cases: dict | None = None):
    """
    Build the plant, controller and reference of a validated config.

    Parameters
    ----------
    config : dict
        {node: {param: value}} as ``params.load_config`` returns it.
    case_name : str, optional
        Overrides ``plant_node.case``.
    cases : dict, optional
        The cases (config/cases.yaml, loaded when None).

    Returns
    -------
    tuple
        (plant, controller, reference).

    """
    plant_params = dict(config['plant_node'])
    if case_name is not None:
        plant_params['case'] = case_name
    plant, ctrl = make_plant(plant_params, cases), make_task_controller(config['controller_node'])
    if hasattr(ctrl, 'bind_plant'):       # IDEAL: the plant's true model, in-process only
        ctrl.bind_plant(plant)
    return plant, ctrl, make_reference(config['trajectory_node'])


def run(config: dict, duration: float, case: str = 'I', progress=None,
        divergence_limit: float = 1.0) -> SimResult:
    """
    Step plant and controller in lockstep for ``duration`` s and log every signal.

    Row k holds the state at t_k, the plant's true signals at t_k, the reference
    sample at t_k (through controller_node's approach, ``core.shaping``), the
    controller's signals of the command it computed from them, and the torque
    that command (within the output limits) produced over [t_k, t_{k+1}] after
    the deadzone.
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
    for k in range(n + 1):
        q1, q2, v1, v2 = plant.joint_state()
        r = shaping.reference(k * dt, ref.sample(k * dt), (q1, q2), (v1, v2))
        true = plant.true_signals()
        tau_d = shaping.limit(ctrl.update((q1, q2), (v1, v2), r,
                                          plant.friction_torque() if ctrl.needs_true_friction
                                          else None, plant.applied), dt)
        if k < n:
            try:
                plant.step(tau_d)
            except (FloatingPointError, ValueError):
                diverged = True
        rows.append((q1, q2, v1, v2, *plant.applied, *true, *r.q, *r.qd, *r.qdd, *r.xy,
                     *ctrl.signals()))
        if diverged or abs(r.q[0] - q1) > divergence_limit or abs(r.q[1] - q2) > divergence_limit:
            diverged = True
            break
        if progress is not None and k % 100 == 0:
            progress(k, n)
    data = np.asarray(rows, dtype=float)
    names = STATE_NAMES + APPLIED_NAMES + plant.true_signal_names + REF_NAMES + ctrl.signal_names
    settings = {'task': config['plant_node']['task'], 'case': case,
                'controller': config['controller_node']['controller'], 'duration': duration,
                'config': config}
    return SimResult(np.arange(len(rows)) * dt, {nm: data[:, i] for i, nm in enumerate(names)},
                     settings, diverged or not np.all(np.isfinite(data)))


def simulate(case: str = 'I', controller: str = 'RFNN_WDFO', duration: float = 5.0,
             config: dict | None = None, overrides: dict | None = None,
             progress=None, divergence_limit: float = 1.0) -> SimResult:
    """
    Run one case of the free arm with one controller, in lockstep.

    Parameters
    ----------
    case : str, optional
        Case name (I, II, III_i, ... of config/cases.yaml).
    controller : str, optional
        PD, RFNN, RFNN_WFO, RFNN_WDO or RFNN_WDFO.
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


def simulate_constrained(controller: str = 'RFNN_WDFO', duration: float = 5.0,
                         overrides: dict | None = None, progress=None) -> SimResult:
    """
    Run the constrained task (Section 5.2): config/paper.yaml + config/constrained.yaml.

    Parameters
    ----------
    controller : str, optional
        PD, RFNN, RFNN_WFO, RFNN_WDO or RFNN_WDFO.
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
    from .params import task_config_files
    ov = {k: dict(v) for k, v in (overrides or {}).items()}
    ov.setdefault('controller_node', {})['controller'] = controller
    return run(load_config(task_config_files('constrained'), overrides=ov), duration,
               progress=progress)


def rms(x) -> float:
    """
    Return the root mean square of ``x`` (Table 3's measure).

    Parameters
    ----------
    x : array_like
        Samples, e.g. one joint's tracking error y1.

    Returns
    -------
    float
        sqrt(mean(x²)).

    """
    return float(math.sqrt(np.mean(np.square(x))))
