"""
The interface contract of the node suite: the only place its names are spelled.

Topic names and types, their QoS (as plain data; ``rfnn_control.ros.qos``
turns it into rclpy profiles), joint names, the signal tables with their
units, and the step <-> stamp rule. Pure Python with no imports from this
package or from ROS, so every layer may import it: the core (signal names),
the bag reader and writer, the analysis, the nodes and the tools.
docs/interfaces.md is the prose version of this module.
"""
from __future__ import annotations

from dataclasses import dataclass
import struct

JOINT_NAMES = ('joint1', 'joint2')
JOINT_UNITS = {'position': 'rad', 'velocity': 'rad/s', 'effort': 'N m'}
DEFAULT_DT = 1e-3     # s: the sample period of config/paper.yaml


@dataclass(frozen=True)
class Qos:
    """A QoS profile as data: reliability, durability and KEEP_LAST depth."""

    reliability: str      # 'reliable' | 'best_effort'
    durability: str       # 'volatile' | 'transient_local'
    depth: int


# depth 1000 = 1 s at 1 kHz: a reliable KEEP_LAST writer drops what a slow
# reader has not acknowledged within its depth, so this is a subscriber's slack
PER_STEP_QOS = Qos('reliable', 'volatile', 1000)
DIAGNOSTICS_QOS = Qos('reliable', 'volatile', 10)
LATEST_QOS = Qos('best_effort', 'volatile', 1)
LATCHED_QOS = Qos('reliable', 'transient_local', 1)


def reference_qos(depth: int) -> Qos:
    """Qos of the reference topics: published ahead of time and latched."""
    return Qos('reliable', 'transient_local', depth)


@dataclass(frozen=True)
class Topic:
    """One topic of the suite: default name, ROS type, publisher, content."""

    name: str
    msg_type: str
    publisher: str
    content: str


CLOCK = '/clock'
JOINT_STATES = '/joint_states'
COMMANDS = '/effort_controller/commands'
TRAJECTORY = '/reference/joint_trajectory'
POINT = '/reference/point'
SIGNALS = '/rfnn_controller/signals'
DIAGNOSTICS = '/plant/diagnostics'
TRUE_SIGNALS = '/plant/true_signals'
FREE_COORDINATE = '/plant/free_coordinate'
PARAMETER_EVENTS = '/parameter_events'
# time_base clock: the controller's reference time, which the trajectory node keeps ahead of
REFERENCE_TIME = '/rfnn_controller/reference_time'
# the standard aggregate topic (diagnostic_aggregator, rqt_robot_monitor): plant and controller
ROS_DIAGNOSTICS = '/diagnostics'
# global by ROS convention: a node in a namespace still uses these names as they are
GLOBAL_TOPICS = ('/clock', ROS_DIAGNOSTICS, PARAMETER_EVENTS, '/tf', '/tf_static')
# the robot model and its transforms (docs/visualization.md)
ROBOT_DESCRIPTION = '/robot_description'
TF = '/tf'
TF_STATIC = '/tf_static'
REFERENCE_PATH = '/reference/path'
VISUALIZATION_TOPICS = {ROBOT_DESCRIPTION: 'std_msgs/msg/String',
                        TF: 'tf2_msgs/msg/TFMessage',
                        TF_STATIC: 'tf2_msgs/msg/TFMessage',
                        REFERENCE_PATH: 'visualization_msgs/msg/Marker'}
# robot_state_publisher's QoS: the model and the static transforms are latched
VISUALIZATION_QOS = {ROBOT_DESCRIPTION: Qos('reliable', 'transient_local', 1),
                     TF: Qos('reliable', 'volatile', 100),
                     TF_STATIC: Qos('reliable', 'transient_local', 1),
                     REFERENCE_PATH: Qos('reliable', 'transient_local', 1)}
# frames of urdf/rfnn_arm.urdf, base to tool (joint1 moves link1, joint2 link2)
FRAMES = ('base_link', 'link1', 'link2', 'tool0')
BASE_FRAME = FRAMES[0]

# -- the arm's plane (REP 103: x forward, y left, z up; gravity along -z) --------
# The paper's vertical plane (x, y), y up, is base_link's x-z plane: the paper's
# (x, y) is (x, 0, y) in base_link, and the joints turn about -y, the normal of
# that plane (q > 0 turns x towards z). /reference/point, the URDF, the exported
# /reference/path marker and /tf all use this; nothing else restates it.
JOINT_AXIS = (0.0, -1.0, 0.0)
# /reference/point of recordings made before issue 23: (x_d, y_d, 0) in 'world'
LEGACY_POINT_FRAME = 'world'


def plane_point(x: float, y: float) -> tuple:
    """Return the paper's plane point (x, y) in base_link: (x, 0, y) in m."""
    return (float(x), 0.0, float(y))


def plane_xy(x: float, y: float, z: float, frame_id: str = BASE_FRAME) -> tuple:
    """
    Return the paper's (x, y) of a point in ``frame_id``: base_link's (x, z).

    A point in :data:`LEGACY_POINT_FRAME` (older recordings) is (x, y, 0).
    """
    return (float(x), float(y)) if frame_id == LEGACY_POINT_FRAME else (float(x), float(z))


SUITE_TOPICS = (
    Topic(CLOCK, 'rosgraph_msgs/msg/Clock', 'plant_node', 'the sim clock t_k'),
    Topic(JOINT_STATES, 'sensor_msgs/msg/JointState', 'plant_node',
          'q, q̇ and the applied torque of the step that ended at t_k'),
    Topic(COMMANDS, 'std_msgs/msg/Float64MultiArray', 'controller_node',
          'commanded torque τd [joint1, joint2] (N m), one per state'),
    Topic(TRAJECTORY, 'trajectory_msgs/msg/JointTrajectory', 'trajectory_node',
          'q_d, q̇_d, q̈_d in chunks of horizon points, 1 ms apart'),
    Topic(POINT, 'geometry_msgs/msg/PointStamped', 'trajectory_node',
          'the Cartesian reference (x_d, 0, y_d) in base_link, m (plane_point)'),
    Topic(SIGNALS, 'sensor_msgs/msg/JointState', 'controller_node',
          "the controller's internal signals, stamped with the state's t_k"),
    Topic(DIAGNOSTICS, 'diagnostic_msgs/msg/DiagnosticArray', 'plant_node',
          'mode, step, watchdog, command latency statistics (1 Hz wall)'),
    Topic(TRUE_SIGNALS, 'sensor_msgs/msg/JointState', 'plant_node',
          'the true z, T_f and T_L the estimates are judged against'),
)
# every topic a recording of the free task carries: name -> type
TOPICS = {t.name: t.msg_type for t in SUITE_TOPICS}
OPTIONAL_TOPICS = {PARAMETER_EVENTS: 'rcl_interfaces/msg/ParameterEvent',
                   FREE_COORDINATE: 'sensor_msgs/msg/JointState',
                   # the controller's faults and counters (and the plant's status)
                   ROS_DIAGNOSTICS: 'diagnostic_msgs/msg/DiagnosticArray'}
QOS = {REFERENCE_TIME: LATCHED_QOS, ROS_DIAGNOSTICS: DIAGNOSTICS_QOS,
       CLOCK: PER_STEP_QOS, JOINT_STATES: PER_STEP_QOS, COMMANDS: PER_STEP_QOS,
       SIGNALS: PER_STEP_QOS, TRUE_SIGNALS: PER_STEP_QOS, FREE_COORDINATE: PER_STEP_QOS,
       DIAGNOSTICS: DIAGNOSTICS_QOS}
PLANT_TOPICS = (JOINT_STATES, CLOCK, TRUE_SIGNALS)
# the topics whose header stamp is the sim time t_k (/clock: its clock field); a
# recording's log time is that stamp, every other message's is the sim clock when
# it arrived (docs/interfaces.md, "Recordings: the log time")
SIM_STAMPED = (CLOCK, JOINT_STATES, TRUE_SIGNALS, FREE_COORDINATE, SIGNALS, TRAJECTORY, POINT,
               DIAGNOSTICS)
CONTROLLER_TOPICS = (SIGNALS, COMMANDS)

# -- signal tables: name -> unit -----------------------------------------------
CONTROLLER_SIGNAL_UNITS = {
    'y1': 'rad', 'y2': 'rad/s', 'u_bs': 'N m', 'u_rfnn': 'N m', 'u_f': 'N m',
    'u_r': 'N m', 'u': 'N m', 'tau_d': 'N m', 'sigma0_hat': 'N m/rad',
    'sigma3_hat': 'N m/rad', 'sigma4_hat': 'N m s/rad', 'a_hat': '1', 'z_hat': 'rad',
    'Tf_hat': 'N m', 'd_plus_hat': 'N m', 'd_minus_hat': 'N m',
}
CONTROLLER_SIGNALS = tuple(CONTROLLER_SIGNAL_UNITS)
# /rfnn_controller/signals of the free task: every signal per joint
SIGNAL_NAMES = tuple(f'{s}_{i}' for s in CONTROLLER_SIGNALS for i in (1, 2))
# ... and with time_base clock one more, last: the answered state's reference time (s),
# its stamp minus the stamp the reference started at (a recording's time base: docs/analysis.md)
REFERENCE_TIME_SIGNAL = 't_ref'

TRUE_SIGNAL_UNITS = {'z_1': 'rad', 'z_2': 'rad', 'Tf_1': 'N m', 'Tf_2': 'N m',
                     'TL_1': 'N m', 'TL_2': 'N m',
                     # the true state: /joint_states carries the measured one when
                     # the plant's sensor conditions are on (core/conditions.py)
                     'q_true_1': 'rad', 'q_true_2': 'rad',
                     'qd_true_1': 'rad/s', 'qd_true_2': 'rad/s'}
TRUE_SIGNAL_NAMES = tuple(TRUE_SIGNAL_UNITS)

# constrained task (Section 5.2): the free coordinate s along the line, in m
CONSTRAINED_SIGNAL_UNITS = {
    's': 'm', 'sd': 'm/s', 'sref': 'm', 'sdref': 'm/s', 'y1': 'm', 'y2': 'm/s',
    'u_bs': 'N', 'u_rfnn': 'N', 'u_f': 'N', 'u_r': 'N', 'u': 'N', 'u_1': 'N m',
    'u_2': 'N m', 'tau_d_1': 'N m', 'tau_d_2': 'N m', 'sigma0_hat': 'N/m',
    'sigma3_hat': 'N/m', 'sigma4_hat': 'N s/m', 'a_hat': '1', 'z_hat': 'm', 'Ff_hat': 'N',
    'd_plus_hat_1': 'N m', 'd_minus_hat_1': 'N m', 'd_plus_hat_2': 'N m',
    'd_minus_hat_2': 'N m',
}
CONSTRAINED_SIGNAL_NAMES = tuple(CONSTRAINED_SIGNAL_UNITS)
CONSTRAINED_TRUE_SIGNAL_UNITS = {'s_true': 'm', 'sd_true': 'm/s', 'z': 'm', 'Ff': 'N',
                                 'constraint_residual': 'm'}
CONSTRAINED_TRUE_SIGNAL_NAMES = tuple(CONSTRAINED_TRUE_SIGNAL_UNITS)
FREE_COORDINATE_NAME = 'line_x'


def relative(topic: str) -> str:
    """
    Return the name a node uses for a contract topic: relative, so ``-r __ns:=/arm`` moves it.

    The contract spells the names as they resolve in the root namespace (as a
    recording lists them); the global ones (``GLOBAL_TOPICS``) stay absolute.
    """
    return topic if topic in GLOBAL_TOPICS else topic.lstrip('/')


# -- time: step index <-> stamp ------------------------------------------------


def step_ns(dt: float) -> int:
    """Return the sample period in integer nanoseconds (1 ms -> 1_000_000)."""
    return int(round(dt * 1e9))


def stamp_of(k: int, dt_ns: int) -> tuple:
    """Return (sec, nanosec) of t_k = k * dt."""
    return divmod(k * dt_ns, 1_000_000_000)


def set_stamp(stamp, k: int, dt_ns: int) -> None:
    """Write t_k = k * dt into a builtin_interfaces/Time in place."""
    stamp.sec, stamp.nanosec = stamp_of(k, dt_ns)


def stamp_ns(stamp) -> int:
    """Return a builtin_interfaces/Time as integer nanoseconds."""
    return stamp.sec * 1_000_000_000 + stamp.nanosec


def step_of(stamp, dt_ns: int) -> int:
    """Return k = round(stamp_ns / dt_ns): every consumer recovers the step this way."""
    return int(round(stamp_ns(stamp) / dt_ns))


def step_of_ns(sec: int, nanosec: int, dt_ns: int) -> int:
    """Return k of a stamp given as its two fields (``step_of``, for raw readers)."""
    return int(round((sec * 1_000_000_000 + nanosec) / dt_ns))


def steps_of_ns(ns, dt_ns: int):
    """Return k of many stamps in ns at once (``step_of`` on a numpy array, for readers)."""
    import numpy as np
    return np.round(np.asarray(ns, dtype=np.int64) / dt_ns).astype(np.int64)


_STAMP_LE, _STAMP_BE = struct.Struct('<iI'), struct.Struct('>iI')


def cdr_stamp_ns(cdr: bytes) -> int:
    """
    Return the header stamp of a serialized stamped message, not deserialising it.

    CDR: 2 bytes encapsulation kind, 2 bytes options, then int32 sec and
    uint32 nanosec.
    """
    sec, nsec = (_STAMP_LE if cdr[1] & 1 else _STAMP_BE).unpack_from(cdr, 4)
    return sec * 1_000_000_000 + nsec
