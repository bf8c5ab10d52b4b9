"""
The controller's joints by name, as ros2_controllers pick them.

:class:`JointSelector` applies docs/nodes.md's "Joints by name": q1, q2 (and their
velocities and efforts) out of any ``JointState`` by the ``joints`` parameter, the
command in ``command_joints`` order. No rclpy: the node hands it the message's fields.
"""
from __future__ import annotations

import math


class JointError(ValueError):
    """A state the controller cannot read its joints from; the message says why."""


class JointSelector:
    """
    Joint selection by name and the command's joint order.

    Parameters
    ----------
    joints : sequence of str
        The names of the joints of q1 and q2 (parameter ``joints``).
    command_joints : sequence of str, optional
        The command array's joint order (parameter ``command_joints``), a
        permutation of ``joints``; default: ``joints``.

    Raises
    ------
    ValueError
        If ``command_joints`` is not a permutation of ``joints``.

    """

    def __init__(self, joints, command_joints=None):
        self.joints = tuple(joints)
        self.command_joints = tuple(command_joints or joints)
        if sorted(self.command_joints) != sorted(self.joints):
            raise ValueError(f'command_joints {list(self.command_joints)} must name the joints '
                             f'{list(self.joints)} (in any order)')
        # command[i] = tau[perm[i]]
        self.perm = tuple(self.joints.index(j) for j in self.command_joints)
        self._identity = self.perm == tuple(range(len(self.joints)))
        self._names = None          # the last name list seen, and its indices
        self._idx = None

    def indices(self, names) -> tuple:
        """
        Return where q1 and q2 are in a state's arrays.

        Parameters
        ----------
        names : sequence of str
            The state's ``name`` field.

        Returns
        -------
        tuple of int
            The index of each of ``joints`` in ``names``.

        Raises
        ------
        JointError
            Naming the joints the state lacks and the ones it has.

        """
        if names == self._names:     # every state of one publisher has the same names
            return self._idx
        try:
            idx = tuple(list(names).index(j) for j in self.joints)
        except ValueError:
            missing = [j for j in self.joints if j not in names]
            raise JointError(f'joint names {list(names)} lack {missing} (parameter joints = '
                             f'{list(self.joints)}: set it to the joint names of the arm)'
                             ) from None
        self._names, self._idx = list(names), idx
        return idx

    def select(self, names, position, velocity, effort=()):
        """
        Return q, q̇ and the measured effort of the controller's joints.

        Parameters
        ----------
        names, position, velocity, effort : sequence
            The JointState's fields (``effort`` may be empty: it is optional).

        Returns
        -------
        tuple
            (q, q̇, effort or None), each a tuple in ``joints`` order; effort is
            None when the state carries none (or a non-finite one).

        Raises
        ------
        JointError
            A joint missing, or arrays shorter than the names.

        """
        n = len(names)
        if len(position) != n or len(velocity) != n:
            raise JointError(f'{n} names but {len(position)} positions and {len(velocity)} '
                             'velocities (each must have one per name)')
        i, j = self.indices(names)
        q, qd = (position[i], position[j]), (velocity[i], velocity[j])
        eff = None
        if len(effort) == n:
            e = (effort[i], effort[j])
            if math.isfinite(e[0]) and math.isfinite(e[1]):
                eff = e
        return q, qd, eff

    def command(self, tau) -> tuple:
        """
        Return per-joint torques in the command array's order.

        Parameters
        ----------
        tau : sequence of float
            Torques in ``joints`` order.

        Returns
        -------
        tuple of float
            The same torques in ``command_joints`` order.

        """
        if self._identity:
            return tuple(tau)
        return tuple(tau[i] for i in self.perm)
