"""
Every controller by name: the only place a controller's name is spelled.

An :class:`Entry` says what a controller is: its class per task (the free arm,
the constrained one), whether controller_node runs it or only the in-process
simulator can (it needs the plant's truth), its kind in the compiled loop
(core/fast.py; None: the logged path runs it), which estimators the paper's
law switches on, and its **tunable parameters**: each a controller_node
parameter of the schema (core/params.py) with a search range inside the
schema's bounds, a scale (log or linear) and whether an array is searched per
joint or as one shared value. A tuner reads :attr:`Entry.tunables`; the test
suite checks every range against the schema.

Not tunable here: ``plant_node.velocity_filter_hz``, the corner of the velocity
estimate, belongs to the arm's sensing (a plant condition, core/conditions.py),
not to a controller; a tuner holds it with the plant it tunes on.

Everything else reads the names from here: the parameter schema's choices, the
command-line choices, reproduce, the studies, the node, the analysis. This
module imports nothing (``core.params`` reads it at start-up).
"""
from __future__ import annotations

from dataclasses import dataclass, field

# the names (the paper's, Section 5.1, and the baselines', docs/model.md)
PD, RFNN, RFNN_WFO, RFNN_WDO, RFNN_WDFO = 'PD', 'RFNN', 'RFNN_WFO', 'RFNN_WDO', 'RFNN_WDFO'
CT_LUGRE, PID_FF, IDEAL = 'CT_LuGre', 'PID_FF', 'IDEAL'
DEFAULT = RFNN_WDFO            # the paper's full controller

# what the backstepping law switches on (Entry.features)
NETWORK, FRICTION_OBSERVER, DEADZONE_ESTIMATOR = 'rfnn', 'friction_observer', 'deadzone'

FREE, CONSTRAINED = 'free', 'constrained'      # the tasks (params.TASKS)
_PKG = 'rfnn_control.core'


@dataclass(frozen=True)
class Tunable:
    """
    One controller_node parameter a tuner may search.

    ``name`` is its name in the parameter schema; the search interval
    [``low``, ``high``] lies inside the schema's range; ``log``: search the
    logarithm (gains spanning decades); ``per_joint``: an array parameter is
    searched element by element (False: one value for every element; always
    False for a scalar).
    """

    name: str
    low: float
    high: float
    log: bool = True
    per_joint: bool = True


@dataclass(frozen=True)
class Entry:
    """
    One controller: what it is, where it runs, what a tuner may change.

    ``classes`` maps each task it supports to its class ('module:Class');
    ``in_nodes`` False: in-process only (it needs the plant's truth);
    ``compiled``: its kind in core/fast.py's loop, None for the logged path
    only; ``paper``: one of the paper's controllers (Section 5.1);
    ``features``: the estimators of the backstepping law it runs;
    ``tunables``: per task, the parameters a tuner may search.
    """

    name: str
    summary: str
    classes: dict
    in_nodes: bool = True
    compiled: str | None = None
    paper: bool = True
    features: frozenset = frozenset()
    tunables: dict = field(default_factory=dict)

    @property
    def tasks(self) -> tuple:
        """Return the tasks this controller runs on."""
        return tuple(self.classes)

    @property
    def switches(self) -> tuple:
        """Return (RFNN, friction observer, deadzone estimator) on or off, as the law reads it."""
        f = self.features
        return NETWORK in f, FRICTION_OBSERVER in f, DEADZONE_ESTIMATOR in f


def _t(name, low, high, log=True) -> Tunable:
    """Return an array parameter searched per joint (per element)."""
    return Tunable(name, low, high, log, True)


def _s(name, low, high, log=True) -> Tunable:
    """Return a scalar parameter, or an array searched as one shared value."""
    return Tunable(name, low, high, log, False)


# -- what a tuner may search, by part of the law ------------------------------------------
_FEEDBACK = (_t('Lambda1', 10.0, 5000.0), _t('Lambda2', 10.0, 5000.0))      # (16), (19)
_BACKSTEPPING = _FEEDBACK + (_t('M_bar', 0.01, 50.0),)                      # (19)
_NETWORK = (_t('r', 0.05, 10.0), _s('eta', 1e-3, 10.0),                      # (45), (43)
            _t('input_scale', 1e-5, 1.0), _t('output_scale', 1.0, 1000.0),  # (33), (36)
            _t('y2_scale', 1e-5, 0.1))                                      # (60)
_OBSERVER = (_s('eta_sigma0', 1e4, 1e10), _s('eta_sigma3', 1e6, 1e12),      # (47)-(50)
             _s('eta_sigma4', 1e2, 1e8), _s('eta_a', 1e-5, 10.0))
_DEADZONE = (_s('J_deadzone', 1e2, 1e8),)                                    # (46)
# the constrained task's law acts on the free coordinate s (Section 5.2)
_C_BACKSTEPPING = (_s('c_Lambda1', 10.0, 5000.0), _s('c_Lambda2', 1.0, 5000.0),
                   _s('c_M_bar', 0.01, 50.0))
_C_NETWORK = (_s('c_r', 0.05, 10.0), _s('eta', 1e-3, 10.0), _t('c_input_scale', 1e-5, 1.0),
              _s('c_output_scale', 1.0, 1000.0), _s('c_y2_scale', 1e-5, 0.1))
_C_OBSERVER = (_s('c_eta_sigma0', 1e4, 1e10), _s('c_eta_sigma3', 1e6, 1e12),
               _s('c_eta_sigma4', 1e2, 1e8), _s('c_eta_a', 1e-5, 10.0))


def _variant(name, summary, *features) -> Entry:
    """Return the entry of PD or an RFNN variant: the law (19) with these parts on."""
    free, con = list(_BACKSTEPPING), list(_C_BACKSTEPPING)
    parts = ((NETWORK, _NETWORK, _C_NETWORK), (DEADZONE_ESTIMATOR, _DEADZONE, _DEADZONE),
             (FRICTION_OBSERVER, _OBSERVER, _C_OBSERVER))
    for part, f, c in parts:
        if part in features:
            free += f
            con += c
    return Entry(name, summary,
                 {FREE: f'{_PKG}.control.backstepping:BacksteppingController',
                  CONSTRAINED: f'{_PKG}.constrained:ConstrainedController'},
                 compiled='backstepping', features=frozenset(features),
                 tunables={FREE: tuple(free), CONSTRAINED: tuple(con)})


def _baseline(name, summary, cls, compiled, tunables, in_nodes=True) -> Entry:
    return Entry(name, summary, {FREE: f'{_PKG}.control.baselines:{cls}'}, in_nodes, compiled,
                 paper=False, tunables={FREE: tunables})


REGISTRY = {e.name: e for e in (
    _variant(PD, 'the backstepping feedback (19) alone'),
    _variant(RFNN, 'backstepping + RFNN (32)', NETWORK),
    _variant(RFNN_WFO, 'RFNN with the friction observer (26)', NETWORK, FRICTION_OBSERVER),
    _variant(RFNN_WDO, 'RFNN with the deadzone estimator (46)', NETWORK, DEADZONE_ESTIMATOR),
    _variant(RFNN_WDFO, 'RFNN with both estimators', NETWORK, FRICTION_OBSERVER,
             DEADZONE_ESTIMATOR),
    _baseline(CT_LUGRE, 'computed torque + LuGre observer compensation + deadzone inverse',
              'CTLuGreController', 'ct_lugre', _FEEDBACK + (_t('lugre_k', 0.01, 100.0),)),
    _baseline(PID_FF, 'independent-joint PID + nominal feedforward, clamped integrator',
              'PIDFFController', 'pid_ff',
              (_t('pid_omega', 10.0, 5000.0), _t('pid_integral_limit', 1.0, 1000.0))),
    _baseline(IDEAL, "the law (19) with the plant's true model, friction and deadzone",
              'IdealController', 'ideal', _FEEDBACK, in_nodes=False),
)}

NAMES = tuple(REGISTRY)
PAPER = tuple(n for n, e in REGISTRY.items() if e.paper)                  # Section 5.1
RFNN_VARIANTS = tuple(n for n, e in REGISTRY.items() if NETWORK in e.features)
BASELINES = tuple(n for n, e in REGISTRY.items() if not e.paper)         # docs/model.md


def entry(name: str) -> Entry:
    """
    Return the registry entry of a controller.

    Parameters
    ----------
    name : str
        A controller name (``controller_node.controller``).

    Returns
    -------
    Entry

    Raises
    ------
    ValueError
        For a name not in the registry, listing the known ones.

    """
    try:
        return REGISTRY[name]
    except (KeyError, TypeError):
        raise ValueError(f"unknown controller {name!r}; known: {', '.join(NAMES)}") from None


def names(task: str | None = None, in_nodes: bool | None = None) -> tuple:
    """
    Return the controller names that run on ``task`` and/or (not) in the nodes.

    Parameters
    ----------
    task : str, optional
        'free' or 'constrained'; None: any.
    in_nodes : bool, optional
        True: controller_node runs them; False: in-process only; None: either.

    Returns
    -------
    tuple of str
        In registry order.

    """
    return tuple(n for n, e in REGISTRY.items()
                 if (task is None or task in e.classes)
                 and (in_nodes is None or e.in_nodes == in_nodes))
