"""
The lockstep system a configuration describes: plant, controller, reference.

The in-process simulator (core/simulation.py), the compiled loop
(core/fast.py), the experiments and plant_node build their parts here, so
that none of them imports another's loop.
"""
from __future__ import annotations

from .constrained import ConstrainedPlant
from .control.base import PLANT_MODEL
from .control.factory import make
from .params import load_cases
from .plant import ArmPlant
from .trajectories import make_reference

# the real-arm conditions at their off values (core/conditions.py)
FREE_ARM_CONDITIONS = {'encoder_counts_per_rev': 0, 'velocity_estimate': 'true',
                       'position_noise_std': 0.0, 'command_delay_steps': 0,
                       'actuator_lag_s': 0.0}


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
        (plant, controller, reference); a controller that needs the plant's
        model (IDEAL) has it bound.

    """
    plant_params = dict(config['plant_node'])
    if case_name is not None:
        plant_params['case'] = case_name
    plant, ctrl = make_plant(plant_params, cases), make(config['controller_node'])
    if PLANT_MODEL in ctrl.needs:        # in-process only: the controller node refuses it
        ctrl.bind_plant(plant)
    return plant, ctrl, make_reference(config['trajectory_node'])
