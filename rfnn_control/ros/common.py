"""
Compatibility re-exports of the old ros/common.py (the plant node still imports it).

The shared rclpy glue lives in modules of its own: ``qos`` (profiles from the
contract), ``serialization`` (CdrTemplate, darray), ``throttle``, ``graph``
(wait specs, subscription counts) and ``runtime`` (run_node, signals,
real-time priority, StartupError). Names of the contract come from
``rfnn_control.interfaces``. New code imports those modules directly.
"""
from __future__ import annotations

from .graph import parse_wait_spec, subscriptions_in_graph, subscriptions_seen  # noqa: F401
from .qos import (CLOCK_QOS, DIAG_QOS, latest_qos, reference_qos, STATE_QOS,  # noqa: F401
                  to_profile)
from .runtime import (ACK_TIMEOUT, precise_timers, run_node, set_realtime_priority,  # noqa: F401
                      StartupError)
from .serialization import CdrTemplate, darray, finite  # noqa: F401
from .throttle import Throttle  # noqa: F401
from ..interfaces import (cdr_stamp_ns, CLOCK, COMMANDS, DIAGNOSTICS,  # noqa: F401
                          FREE_COORDINATE, JOINT_NAMES, JOINT_STATES, POINT, set_stamp, SIGNALS,
                          stamp_ns, step_ns, step_of, TRAJECTORY, TRUE_SIGNALS)
