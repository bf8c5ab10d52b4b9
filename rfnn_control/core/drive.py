"""
What the drives do when commands stop: the watchdog's stop reaction.

``watchdog_action`` ``torque``, ``hold`` (:func:`hold_command`) or ``brake``
(:func:`brake_command`): docs/reliability.md, section 8.2. Each reaction returns a
torque command τd for :meth:`ArmPlant.step`, so a run under it is deterministic.
"""
from __future__ import annotations

from .deadzone import precompensate
from .dynamics import coriolis, gravity, mass_matrix
from .params import WATCHDOG_ACTIONS


def hold_command(q_hold, q, qd, kp, kd, limit: float):
    """
    Return the drive's position-hold torque τd = Kp (q* − q) − Kd q̇ per joint.

    Parameters
    ----------
    q_hold : sequence of float
        The held position q* (rad): where the watchdog tripped.
    q, qd : sequence of float
        Measured joint angles (rad) and speeds (rad/s).
    kp : sequence of float
        Stiffness per joint (Nm/rad).
    kd : sequence of float
        Damping per joint (Nm s/rad).
    limit : float
        The effort limit (Nm); the command is clipped to it.

    Returns
    -------
    tuple of float
        τd per joint (Nm), before the deadzone (12)-(14).

    """
    return tuple(max(-limit, min(limit, kp[i] * (q_hold[i] - q[i]) - kd[i] * qd[i]))
                 for i in range(2))


def brake_command(plant, brake_torque, stop_time: float | None = None):
    """
    Return the command whose joint torque locks the arm: a holding brake of (1).

    τ_b = M(q)(−q̇ / T) + C(q, q̇) q̇ + G(q) + T_f + T_L from the true state, each
    clipped to ±``brake_torque``, then pre-compensated (28) with the true widths
    (docs/reliability.md, section 8.2).

    Parameters
    ----------
    plant : ArmPlant
        The plant (its arm parameters, true state, friction and load now).
    brake_torque : sequence of float
        Holding torque per joint (Nm).
    stop_time : float, optional
        T (s); the plant's step by default.

    Returns
    -------
    tuple of float
        τd per joint (Nm) for the next step.

    """
    s, arm = plant.state, plant.arm
    T = plant.dt if stop_time is None else stop_time
    m11, m12, m22 = mass_matrix(arm, s.q2)
    c1, c2 = coriolis(arm, s.q2, s.v1, s.v2)
    g1, g2 = gravity(arm, s.q1, s.q2)
    (f1, f2), (l1, l2) = plant.friction_torque(), plant.load_torque()
    a1, a2 = -s.v1 / T, -s.v2 / T
    tau = (m11 * a1 + m12 * a2 + c1 + g1 + f1 + l1, m12 * a1 + m22 * a2 + c2 + g2 + f2 + l2)
    tau = [max(-brake_torque[i], min(brake_torque[i], tau[i])) for i in range(2)]
    limit = plant.effort_limit
    return tuple(max(-limit, min(limit, precompensate(tau[i], plant.d_plus[i],
                                                      plant.d_minus[i])))
                 for i in range(2))


class StopReaction:
    """
    The reaction a tripped watchdog engages, per ``watchdog_action``.

    :meth:`engage` when the watchdog trips (it takes the hold position),
    :meth:`command` for every step while it stays tripped.
    """

    def __init__(self, action: str, safe_command=(0.0, 0.0), hold_kp=(0.0, 0.0),
                 hold_kd=(0.0, 0.0), brake_torque=(0.0, 0.0)):
        if action not in WATCHDOG_ACTIONS:
            choices = ', '.join(WATCHDOG_ACTIONS)
            raise ValueError(f'watchdog_action must be one of {choices}, got {action!r}')
        self.action = action
        self.safe_command = tuple(safe_command)
        self.kp, self.kd = tuple(hold_kp), tuple(hold_kd)
        self.brake_torque = tuple(brake_torque)
        self.q_hold = None

    @classmethod
    def from_params(cls, p: dict) -> StopReaction:
        """
        Build the reaction a ``plant_node`` parameter set asks for.

        Parameters
        ----------
        p : dict
            Plant parameters: ``watchdog_action``, ``safe_command``, ``hold_kp``,
            ``hold_kd``, ``brake_torque`` (absent ones: torque, zeros).

        Returns
        -------
        StopReaction
            The reaction, not engaged.

        """
        return cls(p.get('watchdog_action', 'torque'), p.get('safe_command', (0.0, 0.0)),
                   p.get('hold_kp', (0.0, 0.0)), p.get('hold_kd', (0.0, 0.0)),
                   p.get('brake_torque', (0.0, 0.0)))

    def engage(self, plant):
        """
        Take the position to hold: the measured angles now.

        Parameters
        ----------
        plant : ArmPlant
            The plant at the step the watchdog tripped.

        """
        q1, q2, _, _ = plant.joint_state()
        self.q_hold = (q1, q2)

    def describe(self) -> str:
        """
        Return what the reaction applies, for the watchdog's log line.

        Returns
        -------
        str
            E.g. 'safe_command [0.0, 0.0]' or 'a position hold at q = [...] rad'.

        """
        if self.action == 'torque':
            return f'safe_command {list(self.safe_command)}'
        if self.action == 'brake':
            return f'the joint brakes (brake_torque {list(self.brake_torque)} Nm)'
        q = [round(v, 4) for v in self.q_hold] if self.q_hold is not None else '?'
        return f'a position hold at q = {q} rad (hold_kp {list(self.kp)} Nm/rad)'

    def command(self, plant):
        """
        Return the command for the plant's next step under this reaction.

        Parameters
        ----------
        plant : ArmPlant
            The plant now (engaged before, else the position now is held).

        Returns
        -------
        tuple of float
            τd per joint (Nm).

        """
        if self.action == 'torque':
            return self.safe_command
        if self.action == 'brake':
            return brake_command(plant, self.brake_torque)
        if self.q_hold is None:
            self.engage(plant)
        q1, q2, v1, v2 = plant.joint_state()
        return hold_command(self.q_hold, (q1, q2), (v1, v2), self.kp, self.kd,
                            plant.effort_limit)
