"""
QoS profiles of the nodes, made from the contract's QoS data (rfnn_control.interfaces).

The contract spells each topic's QoS as plain data (``interfaces.Qos``);
``to_profile`` turns one into an rclpy ``QoSProfile``. The module-level
profiles are the ones every node uses.
"""
from __future__ import annotations

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from .. import interfaces


def to_profile(spec: interfaces.Qos) -> QoSProfile:
    """
    Return the rclpy QoSProfile of a contract Qos.

    Parameters
    ----------
    spec : rfnn_control.interfaces.Qos
        The contract's QoS of a topic.

    Returns
    -------
    rclpy.qos.QoSProfile
        KEEP_LAST ``spec.depth`` with the reliability and durability of ``spec``.

    """
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=spec.depth,
                      reliability=(ReliabilityPolicy.RELIABLE if spec.reliability == 'reliable'
                                   else ReliabilityPolicy.BEST_EFFORT),
                      durability=(DurabilityPolicy.TRANSIENT_LOCAL
                                  if spec.durability == 'transient_local'
                                  else DurabilityPolicy.VOLATILE))


STATE_QOS = to_profile(interfaces.PER_STEP_QOS)
CLOCK_QOS = to_profile(interfaces.QOS[interfaces.CLOCK])
DIAG_QOS = to_profile(interfaces.DIAGNOSTICS_QOS)
LATCHED_QOS = to_profile(interfaces.LATCHED_QOS)
LATEST_QOS = to_profile(interfaces.LATEST_QOS)    # a reader of the newest sample only


def state_qos(reliability: str) -> QoSProfile:
    """
    Return the profile of a /joint_states subscription (parameter ``state_qos``).

    Parameters
    ----------
    reliability : str
        'reliable' (the contract's per-step QoS; lockstep needs it) or
        'best_effort' (matches best-effort publishers as well as reliable ones).

    Returns
    -------
    rclpy.qos.QoSProfile

    """
    spec = interfaces.PER_STEP_QOS
    return to_profile(interfaces.Qos(reliability, spec.durability, spec.depth))


def reference_qos(depth: int) -> QoSProfile:
    """
    Return the profile of the reference topics: latched, ``depth`` deep.

    Parameters
    ----------
    depth : int
        Messages kept for subscribers that join late.

    Returns
    -------
    rclpy.qos.QoSProfile

    """
    return to_profile(interfaces.reference_qos(depth))
