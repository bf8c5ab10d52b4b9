"""
What every controller is: the protocol, the state check, the tracking errors.

A controller maps a measured state and a reference sample to the commanded
torque τd of one step and keeps the internal signals of that step. The
simulator (core/simulation.py), the compiled loop (core/fast.py) and
controller_node see every controller only through :class:`Controller`;
``registry`` says which classes exist and ``factory.make`` builds them.
"""
from __future__ import annotations

import math
from typing import NamedTuple, Protocol

import numpy as np

STATE_LIMIT = 1e4   # rad, rad/s, rad/s²: at or beyond this a state or reference is a fault
LAMBDA1 = 0         # Packed.gains: every kind packs Λ1 (a pair) first, for the errors (15), (17)

# what a controller may need from the plant (Controller.needs); only the in-process
# simulator has either, so controller_node refuses a controller that needs one
TRUE_FRICTION = 'true_friction'   # the plant's T_f of each step, passed as update's Tf_true
PLANT_MODEL = 'plant_model'       # the plant itself, handed over once by bind_plant(plant)


class Packed(NamedTuple):
    """
    A controller's numbers for the compiled loop (core/fast.py), one layout per kind.

    Every field has the same type for every kind (numba compiles the loop once);
    a kind leaves the fields it does not use empty, and a law without a network
    packs an empty one (``rfnn.empty_pack``). The layout of ``gains``, ``flags``
    and ``state`` is the packing controller's (its ``pack`` docstring).
    """

    kind: str                  # the registry's compiled kind
    gains: np.ndarray          # float64: gains and constants
    flags: np.ndarray          # int64: switches
    state: np.ndarray          # float64: what the law advances step by step
    net: np.ndarray            # float64: the RFNN's buffer (rfnn.RFNN.pack)
    offsets: np.ndarray        # int64: its block offsets
    n_in: int                  # its inputs
    n_out: int                 # its outputs
    observer: np.ndarray       # float64 (n, 7): the friction observer's state
    observer_params: np.ndarray  # float64 (n, 13): its constants
    model: np.ndarray          # float64 (5,): a nominal model (m1, m2, L1, L2, g)


def packed(kind: str, gains, network, flags=(), state=(), observer=None,
           observer_params=None, model=(0.0,) * 5) -> Packed:
    """
    Return a :class:`Packed` with the unused fields empty, each of its fixed type.

    Parameters
    ----------
    kind : str
        The registry's compiled kind.
    gains, flags, state : array_like
        The law's numbers (``Packed``).
    network : tuple
        (buffer, offsets, n_in, n_out) as ``rfnn.RFNN.pack`` or ``rfnn.empty_pack``
        return them.
    observer, observer_params : array_like, optional
        The friction observer's state and constants; None: none.
    model : array_like, optional
        A nominal model (m1, m2, L1, L2, g).

    Returns
    -------
    Packed

    """
    net, offsets, n_in, n_out = network
    return Packed(kind, np.array(gains, dtype=float), np.array(flags, dtype=np.int64),
                  np.array(state, dtype=float), np.array(net, dtype=float),
                  np.array(offsets, dtype=np.int64), int(n_in), int(n_out),
                  np.zeros((0, 7)) if observer is None else np.array(observer, dtype=float),
                  np.zeros((0, 13)) if observer_params is None
                  else np.array(observer_params, dtype=float),
                  np.array(model, dtype=float))


class Controller(Protocol):
    """
    The interface of every controller (``registry`` lists them).

    ``needs`` names what it takes from the plant beyond the measured state
    (:data:`TRUE_FRICTION`, :data:`PLANT_MODEL`); one needing
    :data:`PLANT_MODEL` also has ``bind_plant(plant)``. ``pack`` gives the
    compiled loop its numbers (only the kinds the registry marks compiled).
    """

    name: str
    signal_names: tuple
    needs: frozenset

    def update(self, q, qd, ref, Tf_true=None, effort=None, learn=True) -> tuple:
        """Return τd for the measured q, q̇ and the reference sample; learn one step."""

    def signals(self) -> tuple:
        """Return the last update's internal signals, in ``signal_names`` order."""

    def pack(self) -> Packed:
        """Return the numbers the compiled loop steps (core/fast.py)."""


def check(q, qd, ref):
    """
    Reject a non-finite or absurd state or reference before it enters any state.

    Chained comparisons: NaN fails them, and they cost far less than ``all()``
    (this runs every step).

    Parameters
    ----------
    q, qd : sequence of float
        Measured joint angles (rad) and speeds (rad/s).
    ref : trajectories.ReferenceSample
        The reference sample.

    Raises
    ------
    ValueError
        If a value is non-finite or not within ±:data:`STATE_LIMIT`.

    """
    L = STATE_LIMIT
    if not (-L < q[0] < L and -L < q[1] < L and -L < qd[0] < L and -L < qd[1] < L):
        raise ValueError(f'controller: non-finite or absurd state q={tuple(q)}, '
                         f'qdot={tuple(qd)} (|value| must stay below {L:g})')
    rq, rqd, rqdd = ref.q, ref.qd, ref.qdd
    if not (-L < rq[0] < L and -L < rq[1] < L and -L < rqd[0] < L and -L < rqd[1] < L
            and -L < rqdd[0] < L and -L < rqdd[1] < L):
        raise ValueError(f'controller: non-finite or absurd reference {tuple(rq)}, '
                         f'{tuple(rqd)}, {tuple(rqdd)}')


def errors(q, qd, ref, Lambda1) -> tuple:
    """
    Return the tracking errors y1 (15), ẏ1 and y2 (17) of both joints.

    Parameters
    ----------
    q, qd : sequence of float
        Joint angles (rad) and speeds (rad/s).
    ref : trajectories.ReferenceSample
        The reference q_d, q̇_d.
    Lambda1 : sequence of float
        The backstepping gain Λ1 per joint (1/s).

    Returns
    -------
    tuple
        (y1, ẏ1, y2), each a pair: y1 = q_d − q, ẏ1 = q̇_d − q̇,
        y2 = q̇ − Λ1 y1 − q̇_d.

    """
    rq, rqd, L1 = ref.q, ref.qd, Lambda1
    y1 = (rq[0] - q[0], rq[1] - q[1])
    y1d = (rqd[0] - qd[0], rqd[1] - qd[1])
    y2 = (qd[0] - L1[0] * y1[0] - rqd[0], qd[1] - L1[1] * y1[1] - rqd[1])
    return y1, y1d, y2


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
