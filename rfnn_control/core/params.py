"""
Parameters: one YAML file in ROS 2 ``ros__parameters`` form, validated once.

The nodes declare exactly the parameters listed in :data:`SCHEMAS` (with the
file's values as defaults) and the in-process simulator reads the same file
through :func:`load_config`, so both run on the same numbers. The schema's format
and how to add a parameter: docs/architecture.md, "The parameter schema".
"""
from __future__ import annotations

import copy
from dataclasses import dataclass, replace
import math
import numbers
import os
from pathlib import Path
import sys
from typing import Callable

import numpy as np
import yaml

from .control import registry

NODES = ('plant_node', 'controller_node', 'trajectory_node')
VELOCITY_ESTIMATES = ('true', 'difference', 'filtered')
FRICTION_MODELS = ('lugre', 'elasto_plastic', 'elasto_plastic_constant_alpha', 'none')
REFERENCES = ('circle', 'line')
CASES = ('I', 'II', 'III_i', 'III_ii')           # config/cases.yaml, Section 5.1
TASKS = ('free', 'constrained')
TIME_BASES = ('stamps', 'clock')                 # docs/nodes.md, "Time base"
STATE_QOS = ('reliable', 'best_effort')
WATCHDOG_ACTIONS = ('torque', 'hold', 'brake')   # core/drive.py


class ParameterError(ValueError):
    """A parameter has a bad value; the message names it, the value and the range."""


def _num(x: float) -> str:
    return 'inf' if x == math.inf else '-inf' if x == -math.inf else f'{x:g}'


@dataclass(frozen=True)
class Spec:
    """
    What one parameter may hold, what it means and when it may change.

    ``kind`` is "float", "int", "bool", "str", "floats" (a list of
    ``length`` numbers, each in the range) or "strs" (a list of ``length``
    distinct non-empty names); ``low``/``high`` bound numbers
    (``low_open``: the value must be > low); ``choices`` lists a string's
    allowed values; ``read_only`` is False only for parameters a running node
    applies (``live``); ``compiled`` is False for those the compiled study loop
    (core/fast.py) does not implement.
    """

    kind: str
    length: int = 0
    low: float = -math.inf
    high: float = math.inf
    low_open: bool = False
    choices: tuple = ()
    unit: str = ''
    description: str = ''
    read_only: bool = True
    compiled: bool = True

    def doc(self, unit: str, description: str, live: bool = False,
            compiled: bool = True) -> Spec:
        """
        Return this spec with its unit, description and liveness.

        Parameters
        ----------
        unit : str
            SI unit of the value ('' for a dimensionless one or a string).
        description : str
            What the parameter is, in the paper's terms.
        live : bool
            True if a running node applies a change (not read-only).
        compiled : bool
            False if the compiled study loop (core/fast.py) does not implement it.

        Returns
        -------
        Spec
            A copy carrying the documentation.

        """
        return replace(self, unit=unit, description=description, read_only=not live,
                       compiled=compiled)

    def range_text(self) -> str:
        """
        Return the allowed values in interval notation, e.g. '(0, inf)'.

        Returns
        -------
        str
            '' for a bool, the choices for a str, the interval for numbers.

        """
        if self.choices:
            return ', '.join(self.choices)
        if self.kind in ('bool', 'str', 'strs'):
            return ''
        lo = '(' if self.low_open or self.low == -math.inf else '['
        hi = ')' if self.high == math.inf else ']'
        fmt = _num if self.kind != 'int' else (lambda x: str(int(x)))
        return f'{lo}{fmt(self.low)}, {fmt(self.high)}{hi}'

    def type_text(self) -> str:
        """
        Return the type as ROS 2 names it, e.g. 'double_array[2]'.

        Returns
        -------
        str
            'double', 'integer', 'bool', 'string' or 'double_array[n]'.

        """
        n = self.length
        return {'float': 'double', 'int': 'integer', 'bool': 'bool', 'str': 'string',
                'floats': f'double_array[{n}]', 'strs': f'string_array[{n}]'}[self.kind]

    def describe(self) -> str:
        """
        Return the allowed values in words, as error messages quote them.

        Returns
        -------
        str
            e.g. 'one of I, II', 'a float in (0, inf)', '2 numbers, each in [0, 1]'.

        """
        if self.choices:
            return 'one of ' + ', '.join(self.choices)
        if self.kind == 'bool':
            return 'true or false'
        if self.kind == 'floats':
            return f'{self.length} numbers, each in {self.range_text()}'
        if self.kind == 'strs':
            return f'{self.length} distinct non-empty names'
        article = 'an integer' if self.kind == 'int' else 'a float'
        return f'{article} in {self.range_text()}'


def _in(low: float, high: float, n: int = 0, kind: str = 'float') -> Spec:
    return Spec('floats' if n else kind, n, low, high)


def _pos(n: int = 0) -> Spec:
    return Spec('floats' if n else 'float', n, 0.0, math.inf, True)


def _nonneg(n: int = 0) -> Spec:
    return Spec('floats' if n else 'float', n, 0.0)


def _int(low: int, high: int) -> Spec:
    return Spec('int', 0, low, high)


def _choice(*choices: str) -> Spec:
    return Spec('str', choices=choices)


def _names(n: int) -> Spec:
    return Spec('strs', n)


BOOL = Spec('bool')


def _controllers(names) -> str:
    """Return the registry's one-line summaries of ``names``, for the schema's text."""
    return '; '.join(f'{n}, {registry.REGISTRY[n].summary}'
                     + ('' if registry.REGISTRY[n].in_nodes else ' (in-process only)')
                     for n in names)


_TASK = _choice(*TASKS).doc(
    '', 'Which robot: the free arm (Section 5.1) or the end effector constrained to a line '
        '(Section 5.2); config/constrained.yaml sets constrained.')

# shared by every node (the /** entries of config/paper.yaml)
_COMMON = {
    'L1': _pos().doc('m', 'Length of link 1 (93); Table 1.'),
    'L2': _pos().doc('m', 'Length of link 2 (93); Table 1.'),
    'dt': Spec('float', 0, 0.0, 0.1, True).doc(
        's', 'Sample period: one step of the plant, the controller and the reference '
             '(1 kHz loop).'),
    'line_height': _pos().doc(
        'm', 'Constrained task: height of the line the end effector slides on, '
             'L1 sin q1 + L2 sin(q1 + q2) = line_height (106).'),
    'joints': _names(2).doc(
        '', 'Names of the joints of q1 and q2 (ros2_controllers style): the plant publishes '
            'them, the controller picks them by name from any /joint_states, the reference '
            'names them.'),
}

_TIME_BASE = _choice(*TIME_BASES).doc(
    '', 'stamps: the state stamped k dt is step k and its reference is the point stamped k dt '
        '(the simulation; lockstep equals simulate()); clock: the ROS clock (use_sim_time or '
        'wall), the reference starting at the first state after activation (an arm on its own '
        'clock, e.g. ros2_control).')

_PLANT = {
    **_COMMON,
    'task': _TASK,
    'case': _choice(*CASES).doc(
        '', 'Simulation case of Section 5.1 (config/cases.yaml): I nominal; II friction and '
            'd1+ 1.5x nominal; III_i impulse and 20x mass on link 2; III_ii T_L2 = 10 sin 2.5t.'),
    'm1': _pos().doc('kg', 'Mass of link 1, a point mass at its end (93); Table 1.'),
    'm2': _pos().doc('kg', 'Mass of link 2, a point mass at its end (93); Table 1.'),
    'g': _nonneg().doc('m/s^2', 'Gravitational acceleration in G(q) (93); Table 1.'),
    'q0': _in(-2 * math.pi, 2 * math.pi, 2).doc(
        'rad', "Initial joint angles q(0) (Section 5.1): the circle's first point by (104)."),
    'qdot0': _in(-100.0, 100.0, 2).doc('rad/s', 'Initial joint velocities dq/dt(0).'),
    'friction_model': _choice(*FRICTION_MODELS).doc(
        '', 'Joint friction of the plant: LuGre (3)-(5), elasto-plastic with the adhesion map '
            '(6)-(9), elasto-plastic with constant alpha = a (docs/model.md), or none.'),
    'sigma0': _pos(2).doc('Nm/rad', 'Bristle stiffness sigma0 per joint (5); Table 2.'),
    'sigma1': _nonneg(2).doc('Nm s/rad', 'Bristle damping sigma1 per joint (5); Table 2.'),
    'sigma2': _nonneg(2).doc('Nm s/rad', 'Viscous friction sigma2 per joint (5); Table 2.'),
    'Ts': _pos(2).doc('Nm', 'Stiction torque Ts per joint, Stribeck curve g (3); Table 2.'),
    'Tc': _pos(2).doc('Nm', 'Coulomb torque Tc per joint, Stribeck curve g (3); Table 2.'),
    'qdot_s': _pos(2).doc('rad/s', 'Stribeck velocity per joint (3); Table 2.'),
    'a': _in(0.0, 1.0, 2).doc(
        '', 'Adhesion value a per joint: the constant alpha of the constant-alpha model '
            '(6); Table 2.'),
    'z_ba_ratio': _in(0.0, 1.0, 2).doc(
        '', 'Breakaway displacement z_ba as a fraction of Tc/sigma0 per joint (adhesion map '
            '(7)-(8) only).'),
    'deadzone_plus': _nonneg(2).doc(
        'Nm', 'Actuator deadzone width d+ per joint (12)-(14); Table 2 (joint 1 only).'),
    'deadzone_minus': _nonneg(2).doc(
        'Nm', 'Actuator deadzone width d- per joint (12)-(14); Table 2 (joint 1 only).'),
    'substeps': _int(1, 1000).doc(
        '', 'Fixed-step RK4 substeps per sample period dt; the torque is constant over each.'),
    # constrained task (Section 5.2, Table 4)
    's0': _in(-10.0, 10.0).doc(
        'm', 'Constrained task: initial position s(0) of the end effector along the line.'),
    'contact_sigma0': _pos().doc(
        'N/m', 'Constrained task: contact bristle stiffness sigma0; Table 4.'),
    'contact_sigma1': _nonneg().doc(
        'N s/m', 'Constrained task: contact bristle damping sigma1; Table 4.'),
    'contact_sigma2': _nonneg().doc(
        'N s/m', 'Constrained task: contact viscous friction sigma2; Table 4.'),
    'contact_Fs': _pos().doc(
        'N', 'Constrained task: contact stiction force Fs (normal force folded in); Table 4.'),
    'contact_Fc': _pos().doc(
        'N', 'Constrained task: contact Coulomb force Fc (normal force folded in); Table 4.'),
    'contact_vs': _pos().doc('m/s', 'Constrained task: contact Stribeck velocity; Table 4.'),
    'contact_a': _in(0.0, 1.0).doc(
        '', 'Constrained task: constant adhesion value a of the contact; Table 4.'),
    # run mode (ROS suite; docs/nodes.md)
    'lockstep': BOOL.doc(
        '', 'true: publish state k, wait for its one command, integrate [t_k, t_k+1] (equals '
            'the in-process run); false: free-running on the wall clock.'),
    'real_time_factor': _in(0.0, 100.0).doc(
        '', 'Pace against the wall clock: 1.0 = real time, 0 = as fast as possible.',
        live=True),
    'command_timeout': _pos().doc(
        's', 'Lockstep: wall seconds the plant waits for the command of a step before it '
             'fails (exit 1).', live=True),
    'watchdog_timeout': _pos().doc(
        's', 'Wall seconds without a command before the plant reports it and applies '
             'safe_command (clears when commands resume).', live=True),
    'hold_timeout': _pos().doc(
        's', 'Free-running: a command applies at most this long (wall) after it arrived, '
             'then safe_command until the next one.', live=True),
    'max_catch_up': _in(1.0, 100.0).doc(
        '', 'Free-running, behind the wall clock: step at most this many times real time '
            'until caught up (1 = never faster: the lag is dropped).', live=True),
    'safe_command': _in(-1e4, 1e4, 2).doc(
        'Nm', 'Joint torques the plant applies when no valid command is in force (watchdog, '
              'hold_timeout).', live=True),
    'watchdog_action': _choice(*WATCHDOG_ACTIONS).doc(
        '', 'Free-running stop reaction once the watchdog trips (core/drive.py): torque '
            '(safe_command), hold (drive-level position hold at the tripped position, '
            'hold_kp/hold_kd) or brake (joints locked up to brake_torque).'),
    'hold_kp': _nonneg(2).doc(
        'Nm/rad', 'Stiffness of the drive-level position hold per joint (watchdog_action '
                  'hold): tau_d = hold_kp (q* - q) - hold_kd dq/dt.'),
    'hold_kd': _nonneg(2).doc(
        'Nm s/rad', 'Damping of the drive-level position hold per joint.'),
    'brake_torque': _nonneg(2).doc(
        'Nm', 'Holding torque of each joint brake (watchdog_action brake); beyond it the '
              'brake slips.'),
    'effort_limit': Spec('float', 0, 0.0, 1e6, True).doc(
        'Nm', 'Commands with some |tau_i| beyond it are rejected as absurd (logged, counted, '
              'never integrated).'),
    'drive_torque_limit': _nonneg(2).doc(
        'Nm', "Each joint drive's peak torque: the command in force is clipped to "
              '|tau_i| <= drive_torque_limit_i before the deadzone (a current-limited '
              'amplifier; 0 = none). Clipped steps are counted (saturated_fraction).'),
    # beyond the paper: the conditions of a real arm (core/conditions.py), off by default
    'encoder_counts_per_rev': _int(0, 2**40).doc(
        'counts', 'Encoder resolution: measured angles are quantized to 2 pi/counts '
                  '(0 = ideal).'),
    'velocity_estimate': _choice(*VELOCITY_ESTIMATES).doc(
        '', 'Velocity on /joint_states: true, difference (backward difference of the '
            'measured angles) or filtered (that difference through a first-order low-pass).'),
    'velocity_filter_hz': _pos().doc(
        'Hz', 'Corner frequency of the filtered velocity estimate; below Nyquist 1/(2 dt).'),
    'position_noise_std': _nonneg().doc(
        'rad', 'Standard deviation of the white noise on each measured angle (seeded).'),
    'noise_seed': _int(0, 2**31 - 1).doc(
        '', 'Seed of the measurement noise (Python random.Random).'),
    'command_delay_steps': _int(0, 1000).doc(
        'steps', 'The command computed from state k acts from step k + d (lockstep and '
                 'in-process; safe_command before the first).'),
    'actuator_lag_s': _nonneg().doc(
        's', 'Time constant of a first-order lag from the commanded to the produced torque, '
             'before the deadzone (0 = none).'),
}

_CONTROLLER = {
    **_COMMON,
    'task': _TASK,
    'controller': _choice(*registry.NAMES).doc(
        '', 'Controller (core/control/registry.py). Section 5.1: '
            f'{_controllers(registry.PAPER)}; beyond the paper (docs/model.md): '
            f'{_controllers(registry.BASELINES)}.'),
    'seed': _int(0, 2**31 - 1).doc(
        '', 'Seed of the RFNN random initialisation (Python random.Random).'),
    'Lambda1': _pos(2).doc(
        '1/s', 'Backstepping gain Lambda1 per joint, a1 = -Lambda1 y1 - dq_d/dt (16); '
               'Section 5.1.'),
    'Lambda2': _pos(2).doc(
        '1/s', 'Backstepping gain Lambda2 per joint (19)-(23); not given in the paper '
               '[choose].'),
    'M_bar': _nonneg(2).doc(
        'kg m^2', 'Diagonal inertia-order gains of the explicit backstepping feedback '
                  'M_bar (ddq_d + Lambda1 dy1 - Lambda2 y2 + y1) (19) [choose].'),
    'r': _pos(2).doc('', 'Robust term gain per joint: u_r = -(r^2 + 1)/(2 r^2) y2 (45).'),
    'eta': _in(0.0, 1e3).doc(
        '', 'RFNN learning rate eta_o = eta_f = eta_m = eta_s = eta_ij = eta_i of (43), (44), '
            '(70)-(73); Section 5.1.'),
    'wf_limit': _nonneg().doc(
        '', 'Projection bound |w_f| <= wf_limit of the RFNN linear weights (36), (44).'),
    'input_scale': _pos(4).doc(
        'rad, rad/s, rad, rad/s', 'Scales of the RFNN inputs y1_1, dy1_1, y1_2, dy1_2 (33): '
                                  'each is divided by its scale and squashed with tanh.'),
    'output_scale': _nonneg(2).doc('Nm', 'Torque per unit RFNN output (36), per joint.'),
    'y2_scale': _pos(2).doc(
        'rad/s', 'Normalisation of the RFNN learning error e = y2 / y2_scale (60), per joint.'),
    'Ts_n': _pos(2).doc(
        'Nm', "Stiction torque of the friction observer's Stribeck curve (24)-(26), per "
              'joint.'),
    'Tc_n': _pos(2).doc(
        'Nm', "Coulomb torque of the friction observer's Stribeck curve (24)-(26), per joint."),
    'qdot_s_n': _pos(2).doc(
        'rad/s', 'Stribeck velocity of the friction observer (24)-(26), per joint.'),
    'sigma0_hat0': _pos(2).doc(
        'Nm/rad', 'Initial estimate of sigma0 in the friction observer (26), per joint.'),
    'sigma3_hat0': _pos(2).doc(
        'Nm^2 s/rad^2', 'Initial estimate of sigma3 = sigma0 sigma1 (10), (26), per joint.'),
    'sigma4_hat0': _pos(2).doc(
        'Nm s/rad', 'Initial estimate of sigma4 = sigma1 + sigma2 (10), (26), per joint.'),
    'a_hat0': _in(0.0, 1.0, 2).doc(
        '', 'Initial estimate of the adhesion value a (26), per joint.'),
    'eta_sigma0': _nonneg().doc('', 'Adaptation gain of sigma0_hat (47), y2-driven form.'),
    'eta_sigma3': _nonneg().doc('', 'Adaptation gain of sigma3_hat (48), y2-driven form.'),
    'eta_sigma4': _nonneg().doc('', 'Adaptation gain of sigma4_hat (49), y2-driven form.'),
    'eta_a': _nonneg().doc('', 'Adaptation gain of a_hat (50), y2-driven form.'),
    'estimate_bounds': _pos(2).doc(
        '', 'Projection of each sigma_hat onto [low, high] x its initial value.'),
    'friction_adaptation': _choice('y2', 'oracle').doc(
        '', 'y2: the measurable Lyapunov-derived laws; oracle: the printed T~f-driven '
            '(47)-(50) with the true friction, in-process only (Fig. 7e-h).'),
    'oracle_gain': _nonneg().doc(
        'rad/s/Nm', 'Oracle mode only: scales T~f to the units of y2.'),
    'J_deadzone': _nonneg().doc('', 'Adaptation gain J of the deadzone width estimator (46).'),
    'd_hat0': _nonneg(2).doc(
        'Nm', 'Initial deadzone width estimates d+_hat = d-_hat (46), per joint.'),
    'd_max': _nonneg(2).doc(
        'Nm', 'Projection bound of the deadzone width estimates [0, d_max] (46), per joint.'),
    'deadzone_selector': _choice('command', 'effort').doc(
        '', 'Which width (46) learns: the sign of the previous command (lockstep) or of the '
            'measured joint torque of the last step (/joint_states effort).'),
    'learning_max_gap': _int(1, 10**6).doc(
        'steps', 'A gap of more than this many states between answered states pauses '
                 'learning (never in lockstep).'),
    'learning_pause': _int(0, 10**6).doc(
        'steps', 'States the RFNN and the deadzone widths pause for after such a gap.'),
    'delay_compensation': _choice('none', 'fixed', 'identified').doc(
        '', 'Free-running only: evaluate the law at the state predicted over the command '
            'age (core/delay_compensation.py): fixed = command_age, identified = chosen '
            'online among 0, T/2, .. command_age; none = the paper.', compiled=False),
    'command_age': _in(0.0, 0.01).doc(
        's', 'The command age of fixed delay compensation, the largest candidate of '
             'identified.', compiled=False),
    'precomp_smoothing': _nonneg().doc(
        'Nm', 'Blend the pre-compensator (28) offset linearly over |u| < this; 0 = the '
              "paper's switch at u = 0."),
    # constrained task: gains and estimators of the free coordinate s (Section 5.2)
    'c_Lambda1': _pos().doc('1/s', 'Constrained task: backstepping gain Lambda1 on s (16).'),
    'c_Lambda2': _pos().doc(
        '1/s', 'Constrained task: backstepping gain Lambda2 on s (19); garbled in the paper.'),
    'c_M_bar': _nonneg().doc(
        'kg', 'Constrained task: feedback gain, the reduced inertia J1^T M J1 at s0 '
              '[choose].'),
    'c_r': _pos().doc('', 'Constrained task: robust term gain r on s (45).'),
    'c_input_scale': _pos(2).doc(
        'm, m/s', 'Constrained task: scales of the RFNN inputs y1, dy1 (33).'),
    'c_output_scale': _nonneg().doc(
        'N', 'Constrained task: force per unit RFNN output (36).'),
    'c_y2_scale': _pos().doc(
        'm/s', 'Constrained task: normalisation of the RFNN learning error (60).'),
    'c_Fs_n': _pos().doc(
        'N', "Constrained task: stiction force of the observer's Stribeck curve."),
    'c_Fc_n': _pos().doc(
        'N', "Constrained task: Coulomb force of the observer's Stribeck curve."),
    'c_vs_n': _pos().doc(
        'm/s', 'Constrained task: Stribeck velocity of the friction observer.'),
    'c_sigma0_hat0': _pos().doc('N/m', 'Constrained task: initial estimate of sigma0 (26).'),
    'c_sigma3_hat0': _pos().doc(
        'N^2 s/m^2', 'Constrained task: initial estimate of sigma3 = sigma0 sigma1 (26).'),
    'c_sigma4_hat0': _pos().doc(
        'N s/m', 'Constrained task: initial estimate of sigma4 = sigma1 + sigma2 (26).'),
    'c_a_hat0': _in(0.0, 1.0).doc(
        '', 'Constrained task: initial estimate of the adhesion value a (26).'),
    'c_eta_sigma0': _nonneg().doc('', 'Constrained task: adaptation gain of sigma0_hat (47).'),
    'c_eta_sigma3': _nonneg().doc('', 'Constrained task: adaptation gain of sigma3_hat (48).'),
    'c_eta_sigma4': _nonneg().doc('', 'Constrained task: adaptation gain of sigma4_hat (49).'),
    'c_eta_a': _nonneg().doc('', 'Constrained task: adaptation gain of a_hat (50).'),
    # beyond the paper: the nominal model of the baselines CT_LuGre and PID_FF
    'm1_n': _pos().doc('kg', 'Baselines: nominal mass of link 1 in M, C, G (93).'),
    'm2_n': _pos().doc('kg', 'Baselines: nominal mass of link 2 in M, C, G (93).'),
    'g_n': _nonneg().doc('m/s^2', 'Baselines: nominal gravitational acceleration in G (93).'),
    'sigma0_n': _pos(2).doc(
        'Nm/rad', 'CT_LuGre: nominal bristle stiffness sigma0 of the LuGre observer (5).'),
    'sigma1_n': _nonneg(2).doc(
        'Nm s/rad', 'CT_LuGre: nominal bristle damping sigma1 of the LuGre observer (5).'),
    'sigma2_n': _nonneg(2).doc(
        'Nm s/rad', 'CT_LuGre: nominal viscous friction sigma2 of the LuGre observer (5).'),
    'a_n': _in(0.0, 1.0, 2).doc(
        '', 'CT_LuGre: nominal adhesion value alpha of the observer (6); 1 = pure LuGre.'),
    'lugre_k': _nonneg(2).doc(
        '', 'CT_LuGre: observer gain k, dz_hat/dt = dq/dt - a sigma0 h z_hat - k y2 '
            '(Canudas de Wit et al. 1995).'),
    'deadzone_plus_n': _nonneg(2).doc(
        'Nm', 'CT_LuGre, PID_FF: nominal deadzone width d+ of the inverse (28).'),
    'deadzone_minus_n': _nonneg(2).doc(
        'Nm', 'CT_LuGre, PID_FF: nominal deadzone width d- of the inverse (28).'),
    'pid_omega': _pos(2).doc(
        'rad/s', 'PID_FF: closed-loop pole omega per joint, J (s + omega)^3 on the nominal '
                 'inertia J = M_ii(q_d).'),
    'pid_integral_limit': _nonneg(2).doc(
        'Nm', 'PID_FF: anti-windup clamp of the integral torque |K_i int y1| per joint.'),
    # driving an arm on ros2_control's topics (docs/nodes.md): time base, limits, faults
    'time_base': _TIME_BASE,
    'command_joints': _names(2).doc(
        '', 'Joint order of the command array: the joints parameter of the '
            'JointGroupEffortController the commands go to, a permutation of joints.'),
    'state_qos': _choice(*STATE_QOS).doc(
        '', 'Reliability of the /joint_states subscription: reliable, or best_effort (also '
            'takes best-effort publishers; lockstep needs reliable).'),
    'effort_limits': _nonneg(2).doc(
        'Nm', 'Output limit |tau_d_i| <= effort_limits_i of the command, per joint (0 = '
              'none); saturated commands are counted in /diagnostics.'),
    'effort_rate_limits': _nonneg(2).doc(
        'Nm/s', 'Torque-rate limit of the command: |tau_d - tau_d_prev| <= limit x the time '
                'between the two states, per joint (0 = none).'),
    'approach_time': _nonneg().doc(
        's', 'Smooth approach: for this long after the reference starts, the tracked '
             "reference blends from the arm's measured state to the trajectory (quintic, "
             'zero acceleration at the start; 0 = none).'),
    'safe_command': _in(-1e4, 1e4, 2).doc(
        'Nm', 'Joint torques (joints order) sent on a fault before the controller goes '
              'inactive: the effort controller holds the last command it got.'),
    'state_timeout': _nonneg().doc(
        's', 'time_base clock: no valid state for this long (ROS time) after activation or '
             'since the last one is a fault (0 = no check).'),
    'reference_timeout': _nonneg().doc(
        's', 'A state waiting this long (ROS time) for its reference: time_base clock faults, '
             'stamps reports it (0 = no check).'),
    'stamp_tolerance': _pos().doc(
        's', 'time_base clock: a state stamped further than this from the controller clock '
             'is rejected (another clock; use_sim_time?).'),
    'period_tolerance': _nonneg().doc(
        '', 'The median or the mean period of the last received states must lie within '
            'dt / (1 + this) .. dt x (1 + this), else the controller faults (0 = no check).'),
    'position_min': _in(-1e3, 1e3, 2).doc(
        'rad', 'A measured q_i below this is a fault (state out of range).'),
    'position_max': _in(-1e3, 1e3, 2).doc(
        'rad', 'A measured q_i above this is a fault (state out of range).'),
    'velocity_limits': _nonneg(2).doc(
        'rad/s', 'A measured |dq_i/dt| above this is a fault (0 = none).'),
    'max_tracking_error': _nonneg().doc(
        'rad', 'A tracking error |y1_i| = |q_d - q| above this on a joint is a fault (0 = '
               'none).'),
}

_TRAJECTORY = {
    **_COMMON,
    'reference': _choice(*REFERENCES).doc(
        '', 'Reference path of the end effector: the circle (103) or the line (Section 5.2).'),
    'circle_center': _in(-10.0, 10.0, 2).doc(
        'm', 'Centre (x_c, y_c) of the reference circle (103).'),
    'circle_radius': _pos().doc('m', 'Radius R of the reference circle (103).'),
    'circle_omega': _nonneg().doc('rad/s', 'Angular speed omega of the reference circle (103).'),
    'line_start': _in(-10.0, 10.0, 2).doc('m', 'Start (x, y) of the line reference.'),
    'line_end': _in(-10.0, 10.0, 2).doc('m', 'End (x, y) of the line reference.'),
    'line_period': _pos().doc('s', 'Period of one back-and-forth along the line.'),
    'line_phase': _in(-2 * math.pi, 2 * math.pi).doc(
        'rad', 'Phase: p = start + (end - start)(1 - cos(2 pi t/period + phase))/2.'),
    'horizon': _int(1, 100000).doc(
        'points', 'Points (dt apart) per published trajectory message.'),
    'time_base': _TIME_BASE,
}

SCHEMAS = {'plant_node': _PLANT, 'controller_node': _CONTROLLER, 'trajectory_node': _TRAJECTORY}


def live_parameters(node: str) -> tuple:
    """
    Return the names a running ``node`` applies when changed (not read-only).

    Parameters
    ----------
    node : str
        One of :data:`NODES`.

    Returns
    -------
    tuple of str
        In schema order; empty for a node whose parameters are all start-up only.

    """
    return tuple(name for name, spec in SCHEMAS[node].items() if not spec.read_only)


def logged_only_parameters(node: str) -> tuple:
    """
    Return the names the compiled study loop (core/fast.py) does not implement.

    Parameters
    ----------
    node : str
        One of :data:`NODES`.

    Returns
    -------
    tuple of str
        In schema order: a run setting one away from config/paper.yaml's
        value takes the logged path.

    """
    return tuple(name for name, spec in SCHEMAS[node].items() if not spec.compiled)


@dataclass(frozen=True)
class CrossCheck:
    """
    A rule between parameters of one node, checked after each is in range.

    ``names[0]`` is the parameter the message blames; ``rule`` says the rule in
    words (docs and ROS descriptors quote it); ``holds(params)`` is True when
    the validated ``params`` satisfy it.
    """

    node: str
    names: tuple
    rule: str
    holds: Callable[[dict], bool]


CROSS_CHECKS = (
    CrossCheck('plant_node', ('safe_command', 'effort_limit'),
               'each |safe_command_i| <= effort_limit',
               lambda p: all(abs(v) <= p['effort_limit'] for v in p['safe_command'])),
    CrossCheck('plant_node', ('Tc', 'Ts'), 'Coulomb level Tc_i <= stiction Ts_i',
               lambda p: all(c <= s for c, s in zip(p['Tc'], p['Ts']))),
    CrossCheck('plant_node', ('contact_Fc', 'contact_Fs'),
               'Coulomb level contact_Fc <= stiction contact_Fs',
               lambda p: p['contact_Fc'] <= p['contact_Fs']),
    CrossCheck('plant_node', ('velocity_filter_hz', 'dt'),
               'velocity_filter_hz < the Nyquist frequency 1/(2 dt)',
               lambda p: p['velocity_filter_hz'] < 0.5 / p['dt']),
    CrossCheck('controller_node', ('command_joints', 'joints'),
               'command_joints holds the names of joints, in any order',
               lambda p: sorted(p['command_joints']) == sorted(p['joints'])),
    CrossCheck('controller_node', ('safe_command', 'effort_limits'),
               'each |safe_command_i| <= effort_limits_i (where a limit is set)',
               lambda p: all(lim == 0.0 or abs(v) <= lim
                             for v, lim in zip(p['safe_command'], p['effort_limits']))),
    CrossCheck('controller_node', ('position_min', 'position_max'),
               'position_min_i < position_max_i',
               lambda p: all(a < b for a, b in zip(p['position_min'], p['position_max']))),
)


def cross_checks(node: str, name: str | None = None) -> tuple:
    """
    Return the cross-parameter rules of ``node`` (those involving ``name``).

    Parameters
    ----------
    node : str
        One of :data:`NODES`.
    name : str, optional
        Keep only the rules that involve this parameter.

    Returns
    -------
    tuple of CrossCheck

    """
    return tuple(c for c in CROSS_CHECKS
                 if c.node == node and (name is None or name in c.names))


def check(node: str, name: str, value):
    """
    Return ``value`` coerced to the spec's kind, or raise ParameterError.

    Parameters
    ----------
    node : str
        One of :data:`NODES`.
    name : str
        A parameter of ``SCHEMAS[node]``.
    value : object
        The value as YAML or rclpy gives it (an int is accepted for a float).

    Returns
    -------
    float, int, bool, str or list of float
        The value in the spec's kind.

    Raises
    ------
    ParameterError
        Naming the node, the parameter, the value and what is allowed.

    """
    spec = SCHEMAS[node][name]

    def bad(why):
        return ParameterError(
            f"{node}: parameter '{name}' = {value!r} is invalid ({why}); "
            f'allowed: {spec.describe()}')

    if spec.kind == 'str':
        if not isinstance(value, str) or (spec.choices and value not in spec.choices):
            raise bad('not an allowed choice')
        return value
    if spec.kind == 'bool':
        if not _is_bool(value):
            raise bad('not a boolean')
        return bool(value)
    if spec.kind == 'strs':
        if isinstance(value, (str, bytes)) or not hasattr(value, '__len__') or not all(
                isinstance(v, str) and v for v in value):
            raise bad('not a list of non-empty names')
        if len(value) != spec.length:
            raise bad(f'length {len(value)}, expected {spec.length}')
        if len(set(value)) != len(value):
            raise bad('a name repeats')
        return list(value)
    if spec.kind == 'floats':
        if isinstance(value, (str, bytes)) or not hasattr(value, '__len__'):
            raise bad('not a list of numbers')
        if len(value) != spec.length:
            raise bad(f'length {len(value)}, expected {spec.length}')
        return [_check_number(v, spec, bad) for v in value]
    if spec.kind == 'int':
        if _is_bool(value) or not isinstance(value, numbers.Integral):
            raise bad('not an integer')
        _check_number(value, spec, bad)
        return int(value)
    return _check_number(value, spec, bad)


def _is_bool(v) -> bool:
    # numpy's np.True_ is no bool (nor an int); a study's or a test's arrays give them
    return isinstance(v, (bool, np.bool_))


def _check_number(v, spec, bad):
    # numbers.Real: numpy's float32, int64 ... too (a draw of a study), never a boolean
    if _is_bool(v) or not isinstance(v, numbers.Real):
        raise bad('not a number')
    v = float(v)
    if not math.isfinite(v):
        raise bad('not finite')
    if v < spec.low or v > spec.high or (spec.low_open and v <= spec.low):
        raise bad('out of range')
    return v


def validate(node: str, params: dict) -> dict:
    """
    Validate every parameter of ``node``, then the rules between them.

    Parameters
    ----------
    node : str
        One of :data:`NODES`.
    params : dict
        ``{name: value}`` holding exactly the names of ``SCHEMAS[node]``.

    Returns
    -------
    dict
        ``{name: value}`` with every value coerced by :func:`check`.

    Raises
    ------
    ParameterError
        For an unknown or missing name, a value out of its range, or a broken
        :data:`CROSS_CHECKS` rule (the message names both parameters and values).

    """
    schema = SCHEMAS[node]
    unknown = sorted(set(params) - set(schema))
    if unknown:
        raise ParameterError(f'{node}: unknown parameter(s) {unknown}')
    missing = sorted(set(schema) - set(params))
    if missing:
        raise ParameterError(f'{node}: missing parameter(s) {missing}')
    out = {name: check(node, name, params[name]) for name in schema}
    for rule in cross_checks(node):
        if not rule.holds(out):
            first, other = rule.names[0], rule.names[1]
            raise ParameterError(
                f"{node}: parameter '{first}' = {out[first]!r} is invalid with "
                f"'{other}' = {out[other]!r}: must satisfy {rule.rule}")
    return out


def default_config_dir() -> Path:
    """
    Return where config/*.yaml lives: $RFNN_CONFIG_DIR, the source tree, or share/.

    Returns
    -------
    pathlib.Path
        The first of these folders that holds paper.yaml.

    """
    env = os.environ.get('RFNN_CONFIG_DIR')
    candidates = [Path(env)] if env else []
    candidates += [Path(__file__).resolve().parents[2] / 'config',
                   Path(sys.prefix) / 'share' / 'rfnn_control' / 'config']
    for c in candidates:
        if (c / 'paper.yaml').is_file():
            return c
    raise FileNotFoundError(f"no config/paper.yaml in {', '.join(map(str, candidates))}")


# each file's text parsed once: a study builds a plant per run, and PyYAML's pure-Python
# parser is slow (docs/performance.md, "The parameter files parsed once")
_PARSED = {}


def load_yaml(path) -> dict:
    """
    Return the mapping of one YAML file ({} for an empty file).

    Parameters
    ----------
    path : str or pathlib.Path
        The file.

    Returns
    -------
    dict

    """
    with open(path, encoding='utf-8') as f:
        key = (str(path), f.read())
        if key not in _PARSED:
            if len(_PARSED) >= 64:
                _PARSED.clear()
            f.seek(0)
            _PARSED[key] = yaml.safe_load(f) or {}      # from the file: errors name it
    return copy.deepcopy(_PARSED[key])


def load_config(path=None, overrides: dict | None = None) -> dict:
    """
    Return ``{node: {param: value}}`` from ros__parameters files, validated.

    ``/**`` entries apply to every node that has such a parameter, as in ROS 2.

    Parameters
    ----------
    path : str, pathlib.Path or list, optional
        One file or a list applied in order (later files override, as repeated
        ``--params-file`` do); the default is config/paper.yaml.
    overrides : dict, optional
        ``{node: {param: value}}`` applied last (as ``--ros-args -p`` would).

    Returns
    -------
    dict
        For each of :data:`NODES`, the result of :func:`validate`.

    """
    paths = [default_config_dir() / 'paper.yaml'] if path is None else (
        [Path(p) for p in path] if isinstance(path, (list, tuple)) else [Path(path)])
    raw_files = [load_yaml(p) for p in paths]
    config = {}
    for node in NODES:
        params = {}
        for raw in raw_files:
            # shared entries apply where the node has such a parameter
            shared = (raw.get('/**') or {}).get('ros__parameters', {})
            params.update({k: v for k, v in shared.items() if k in SCHEMAS[node]})
            params.update((raw.get(node) or {}).get('ros__parameters', {}))
        params.update((overrides or {}).get(node, {}))
        config[node] = validate(node, params)
    return config


def task_config_files(task: str) -> list:
    """
    Return the parameter files of a task: paper.yaml, plus constrained.yaml on top.

    Parameters
    ----------
    task : str
        'free' or 'constrained'.

    Returns
    -------
    list of pathlib.Path

    """
    base = default_config_dir()
    return [base / 'paper.yaml'] + ([base / 'constrained.yaml'] if task == 'constrained' else [])


def load_cases(path=None) -> dict:
    """
    Return the simulation cases of Section 5.1, as data (config/cases.yaml).

    Parameters
    ----------
    path : str or pathlib.Path, optional
        Another cases file.

    Returns
    -------
    dict
        ``{case: {...}}``.

    """
    path = Path(path) if path else default_config_dir() / 'cases.yaml'
    return load_yaml(path)['cases']
