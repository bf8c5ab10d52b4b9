"""
``make(params)``: the one way to build a controller from its parameters.

The registry names each controller's class per task; this module imports the
classes (numba and all), which is why it is apart from the light registry.
"""
from __future__ import annotations

from .backstepping import BacksteppingController
from .baselines import CTLuGreController, IdealController, PIDFFController
from .registry import entry, names
from ..constrained import ConstrainedController

_CLASSES = {f'{c.__module__}:{c.__qualname__}': c
            for c in (BacksteppingController, CTLuGreController, PIDFFController,
                      IdealController, ConstrainedController)}


def controller_class(name: str, task: str):
    """
    Return the class the registry names for a controller on a task.

    Parameters
    ----------
    name : str
        A controller name (``controller_node.controller``).
    task : str
        'free' or 'constrained' (``controller_node.task``).

    Returns
    -------
    type
        The controller's class.

    Raises
    ------
    ValueError
        For an unknown name, or a controller that does not run on ``task``;
        the message names the parameter, its value and what would do.

    """
    e = entry(name)
    if task not in e.classes:
        raise ValueError(f"controller_node: parameter 'controller' = {name!r} runs on the "
                         f"{' and '.join(e.tasks)} task only (task {task}: "
                         f"{', '.join(names(task=task))})")
    return _CLASSES[e.classes[task]]


def make(params: dict):
    """
    Build the controller a ``controller_node`` parameter set describes, for its task.

    Parameters
    ----------
    params : dict
        Validated ``controller_node`` parameters (``controller``, ``task`` and
        the controller's own).

    Returns
    -------
    base.Controller
        A new controller in its initial state.

    Raises
    ------
    ValueError
        As :func:`controller_class`.

    """
    return controller_class(params['controller'], params['task'])(params)
