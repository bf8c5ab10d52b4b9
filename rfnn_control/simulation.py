"""In-process simulator: plant and controller stepped in lockstep at 1 kHz.

The command computed from the state at t_k acts over [t_k, t_{k+1}] (no delay),
exactly as the ROS suite's lockstep mode does across processes.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .controllers import SIGNAL_NAMES, make_controller
from .params import load_cases, load_config
from .plant import ArmPlant
from .trajectories import make_reference

STATE_NAMES = ("q_1", "q_2", "qd_1", "qd_2", "z_1", "z_2")
TRUE_NAMES = ("tau_1", "tau_2", "Tf_1", "Tf_2", "TL_1", "TL_2")
REF_NAMES = ("qref_1", "qref_2", "qdref_1", "qdref_2", "qddref_1", "qddref_2", "xref", "yref")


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
        """Tracking error y1 = q_d − q per joint, shape (N, 2)."""
        return np.stack([self["qref_1"] - self["q_1"], self["qref_2"] - self["q_2"]], axis=1)


def build(config: dict, case_name: str, cases: dict | None = None):
    """Plant, controller and reference for a validated config and a case name."""
    cases = cases if cases is not None else load_cases()
    if case_name not in cases:
        raise ValueError(f"unknown case {case_name!r}; known: {sorted(cases)}")
    plant = ArmPlant(config["plant_node"], cases[case_name])
    return plant, make_controller(config["controller_node"]), make_reference(config["trajectory_node"])


def simulate(case: str = "I", controller: str = "RFNN_WDFO", duration: float = 5.0,
             config: dict | None = None, overrides: dict | None = None,
             progress=None, divergence_limit: float = 1.0) -> SimResult:
    """Run one case with one controller; ``overrides`` = {node: {param: value}}.

    A run stops early (``diverged``) when |y1| exceeds ``divergence_limit`` rad
    or the state leaves the finite numbers.
    """
    ov = {k: dict(v) for k, v in (overrides or {}).items()}
    ov.setdefault("controller_node", {})["controller"] = controller
    ov.setdefault("plant_node", {})["case"] = case
    config = load_config(overrides=ov) if config is None else config
    plant, ctrl, ref = build(config, case)
    dt = config["plant_node"]["dt"]
    n = int(round(duration / dt))
    rows, diverged = [], False
    for k in range(n + 1):
        s = plant.state
        r = ref.sample(k * dt)
        tf = plant.friction_torque()
        tau_d = ctrl.update((s.q1, s.q2), (s.v1, s.v2), r, tf)
        tl = plant.load_torque()
        if k < n:
            try:
                plant.step(tau_d)
            except FloatingPointError:
                diverged = True
        rows.append((s.q1, s.q2, s.v1, s.v2, s.z1, s.z2, *plant.applied, *tf, *tl,
                     *r.q, *r.qd, *r.qdd, *r.xy, *ctrl.signals()))
        if diverged or abs(r.q[0] - s.q1) > divergence_limit or abs(r.q[1] - s.q2) > divergence_limit:
            diverged = True
            break
        if progress is not None and k % 100 == 0:
            progress(k, n)
    data = np.asarray(rows, dtype=float)
    names = STATE_NAMES + TRUE_NAMES + REF_NAMES + SIGNAL_NAMES
    signals = {name: data[:, i] for i, name in enumerate(names)}
    settings = {"case": case, "controller": controller, "duration": duration, "config": config}
    return SimResult(np.arange(len(rows)) * dt, signals, settings,
                     diverged or not np.all(np.isfinite(data)))


def simulate_constrained(controller: str = "RFNN_WDFO", duration: float = 5.0,
                         overrides: dict | None = None, progress=None,
                         divergence_limit: float = 0.5) -> SimResult:
    """The constrained task (Section 5.2): config/paper.yaml + config/constrained.yaml."""
    from .constrained import SIGNALS as C_SIGNALS, ConstrainedController, ConstrainedPlant
    from .controllers import VARIANTS
    from .params import task_config_files
    ov = {k: dict(v) for k, v in (overrides or {}).items()}
    ov.setdefault("controller_node", {})["controller"] = controller
    config = load_config(task_config_files("constrained"), overrides=ov)
    plant = ConstrainedPlant(config["plant_node"])
    ctrl = ConstrainedController(config["controller_node"], plant.line, VARIANTS)
    ref = make_reference(config["trajectory_node"])
    dt = config["plant_node"]["dt"]
    n = int(round(duration / dt))
    rows, diverged = [], False
    for k in range(n + 1):
        q1, q2, v1, v2 = plant.joint_state()
        r = ref.sample(k * dt)
        ff = plant.contact_force()
        residual = plant.line.residual(q1, q2)
        s_true, v_true, z_true = plant.s, plant.v, plant.z
        tau_d = ctrl.update((q1, q2), (v1, v2), r)
        if k < n:
            try:
                plant.step(tau_d)
            except (FloatingPointError, ValueError):   # non-finite, or pushed off the workspace
                diverged = True
        rows.append((q1, q2, v1, v2, s_true, v_true, z_true, ff, residual, *plant.applied,
                     *r.q, *r.qd, *r.xy, *ctrl.signals()))
        if diverged or abs(ctrl.signals()[4]) > divergence_limit:
            diverged = True
            break
        if progress is not None and k % 100 == 0:
            progress(k, n)
    names = ("q_1", "q_2", "qd_1", "qd_2", "s_true", "sd_true", "z", "Ff", "constraint_residual",
             "tau_1", "tau_2", "qref_1", "qref_2", "qdref_1", "qdref_2", "xref", "yref") + C_SIGNALS
    data = np.asarray(rows, dtype=float)
    signals = {name: data[:, i] for i, name in enumerate(names)}
    settings = {"task": "constrained", "controller": controller, "duration": duration,
                "config": config}
    return SimResult(np.arange(len(rows)) * dt, signals, settings,
                     diverged or not np.all(np.isfinite(data)))


def rms(x) -> float:
    return float(math.sqrt(np.mean(np.square(x))))
