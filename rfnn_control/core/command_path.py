"""
The command path of a free-running plant: the rules the plant and controller nodes apply.

``substep_commands`` is the rule the plant node applies on every free-running
step (which command is in force on each substep, and the hold limit);
``step_arguments`` turns its result into ``ArmPlant.step`` arguments;
``LearningGate`` pauses the controller's learning after skipped states.
``rfnn_control.tools.experiments.transport`` closes the loop in-process through the same
rules to study them. docs/performance.md has the measurements behind them.
"""
from __future__ import annotations


def substep_commands(step_start, substep_len, substeps, arrivals, prev, prev_arrival,
                     hold_timeout, safe):
    """
    Return the command in force on each substep of one free-running plant step.

    Substep j (starting at ``step_start + j * substep_len``) gets the freshest
    command that arrived before it started (causal: never before its arrival),
    or ``safe`` when that command is older than ``hold_timeout`` (or there
    never was one). Times in any one unit.

    Parameters
    ----------
    step_start, substep_len : float
        Start of the step and length of one substep.
    substeps : int
        RK4 substeps per step.
    arrivals : list of (float, tuple)
        (arrival time, τd) of the commands that arrived since the previous
        step, in arrival order.
    prev, prev_arrival : tuple or None, float or None
        The freshest earlier command and its arrival time (None: never one).
    hold_timeout : float
        Oldest command age that is still applied.
    safe : tuple
        The safe command applied instead of a stale one.

    Returns
    -------
    tuple
        (per-substep commands, how many of them are ``safe``, the freshest
        command, its arrival time).

    """
    cmds, n_safe = [], 0
    for j in range(substeps):
        start = step_start + j * substep_len
        cmd, arr = prev, prev_arrival
        for a, tau in arrivals:
            if a <= start:
                cmd, arr = tau, a
        if arr is None or start - arr > hold_timeout:
            cmd = safe
            n_safe += 1
        cmds.append(cmd)
    if arrivals:
        prev_arrival, prev = arrivals[-1]
    return cmds, n_safe, prev, prev_arrival


def step_arguments(cmds):
    """
    Return ``ArmPlant.step``'s arguments for per-substep commands.

    The last command is in force from the first substep it holds; exact for a
    sequence [a, .., a, b, .., b] (any one step with two substeps).

    Parameters
    ----------
    cmds : list of tuple
        The command of each substep (``substep_commands``' first result).

    Returns
    -------
    tuple
        (tau_d, tau_d_prev or None, switch_substep).

    """
    last = cmds[-1]
    if all(c == last for c in cmds):
        return last, None, 0
    switch = len(cmds) - 1
    while switch > 0 and cmds[switch - 1] == last:
        switch -= 1
    return last, cmds[0], switch


class LearningGate:
    """
    Pauses the learning laws after the controller skipped states.

    After a gap of more than ``max_gap`` steps between two answered states the RFNN
    and the deadzone widths do not adapt for ``pause_steps`` answered states
    (docs/model.md section 4, "Learning pause after skipped states").
    """

    def __init__(self, max_gap: int, pause_steps: int):
        self.max_gap, self.pause_steps = max_gap, pause_steps
        self.last_k, self.paused_until = None, -1
        self.n_paused = 0

    def learn(self, k: int) -> bool:
        """
        Say whether the controller's update for state k may learn.

        Parameters
        ----------
        k : int
            Step index of the state being answered.

        Returns
        -------
        bool
            False within ``pause_steps`` answered states after a gap.

        """
        if self.last_k is not None and k - self.last_k > self.max_gap:
            self.paused_until = k + self.pause_steps
        self.last_k = k
        if k < self.paused_until:
            self.n_paused += 1
            return False
        return True
