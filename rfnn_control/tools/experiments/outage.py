"""
A loss of commands in-process: how far the arm moves under each stop reaction.

The closed loop runs as in lockstep until ``t_loss``; then no command reaches the plant
for ``length`` seconds, as in a link cut, and the plant's hold, safe command, watchdog
and stop reaction (core/drive.py) act as docs/reliability.md (8.2) says; then the commands
resume and the controller pauses its learning as after any gap (``LearningGate``).
Deterministic: the plant's own step function, no wall clock.

``python -m rfnn_control.tools.experiments.outage`` prints the table of
docs/reliability.md (3 s loss at t = 1 s, each action, with the gains a
free-running suite uses: paper.yaml + realtime.yaml).
"""
from __future__ import annotations

import argparse
import math

import numpy as np

from ...core.command_path import LearningGate
from ...core.drive import StopReaction, WATCHDOG_ACTIONS
from ...core.params import default_config_dir, load_config
from ...core.plant import command_fault
from ...core.system import build


def command_loss(config: dict, action: str, t_loss: float = 1.0, length: float = 3.0,
                 after: float = 2.0) -> dict:
    """
    Run the loop through a loss of commands and measure the arm's excursion.

    Parameters
    ----------
    config : dict
        A validated config (``params.load_config``); its plant timeouts and
        stop-reaction parameters apply.
    action : str
        ``watchdog_action``: torque, hold or brake.
    t_loss, length : float
        Start and length of the loss (s).
    after : float
        Seconds simulated after the commands resume.

    Returns
    -------
    dict
        ``excursion`` (max |q − q(t_loss)| per joint over the loss, rad),
        ``after_trip`` (max |q − q at the trip| from the trip on, rad),
        ``drift_end`` (q at the loss's end − q(t_loss), rad), ``trip_s`` (when
        the watchdog tripped, s after t_loss), ``max_error_after`` (max |e|
        per joint after resumption, rad), ``final_error`` (max |e| over the
        last 0.5 s), ``q`` (the measured angles per step, shape (N, 2)).

    """
    p = dict(config['plant_node'], watchdog_action=action)
    plant, ctrl, ref = build(config, p['case'])
    reaction = StopReaction.from_params(p)
    c = config['controller_node']
    gate = LearningGate(c['learning_max_gap'], c['learning_pause'])
    dt = p['dt']
    k0, k1 = int(round(t_loss / dt)), int(round((t_loss + length) / dt))
    n = k1 + int(round(after / dt))
    n_hold, n_trip = int(math.ceil(p['hold_timeout'] / dt)), int(math.ceil(
        p['watchdog_timeout'] / dt))
    q, err = np.empty((n + 1, 2)), np.empty((n + 1, 2))
    tau, tripped, last, k_trip, rejected = tuple(p['safe_command']), False, 0, None, 0
    for k in range(n + 1):
        q1, q2, v1, v2 = plant.joint_state()
        r = ref.sample(k * dt)
        q[k], err[k] = (q1, q2), (r.q[0] - q1, r.q[1] - q2)
        if k == n:
            break
        cmd = None
        if k < k0 or k >= k1:         # the controller answers this state
            cmd = ctrl.update((q1, q2), (v1, v2), r, None, plant.applied, gate.learn(k))
            if command_fault(cmd, 2, plant.effort_limit) is not None:
                rejected, cmd = rejected + 1, None    # the node's handler drops it
        if cmd is not None:
            tau, tripped, last = cmd, False, k
        elif not tripped and k - last >= n_trip:
            tripped = True
            reaction.engage(plant)
            k_trip = k_trip if k_trip is not None else k
        if cmd is None:
            tau = (reaction.command(plant) if tripped
                   else tau if k - last < n_hold else tuple(p['safe_command']))
        plant.step(tau)
    base = q[k0]
    return {'excursion': np.max(np.abs(q[k0:k1 + 1] - base), axis=0),
            'after_trip': np.max(np.abs(q[k_trip:k1 + 1] - q[k_trip]), axis=0),
            'drift_end': q[k1] - base, 'trip_s': (k_trip - k0) * dt, 'rejected': rejected,
            'max_error_after': np.max(np.abs(err[k1:]), axis=0),
            'final_error': np.max(np.abs(err[-int(round(0.5 / dt)):]), axis=0), 'q': q}


def free_running_config() -> dict:
    """
    Return the config a free-running suite runs (paper.yaml + realtime.yaml).

    Returns
    -------
    dict
        Validated ``{node: {param: value}}``; the watchdog acts only free-running.

    """
    d = default_config_dir()
    return load_config([d / 'paper.yaml', d / 'realtime.yaml'])


def table(config: dict, t_loss: float = 1.0, length: float = 3.0) -> str:
    """
    Return the markdown table of :func:`command_loss` for every action.

    Parameters
    ----------
    config : dict
        A validated config.
    t_loss, length : float
        Start and length of the loss (s).

    Returns
    -------
    str
        One row per ``watchdog_action``.

    """
    rows = ['| watchdog_action | max excursion joint 1 / 2 (mrad) | after the trip (mrad) | '
            'max \\|e\\| after resuming (mrad) | max \\|e\\| last 0.5 s (mrad) |',
            '|---|---|---|---|---|']
    for action in WATCHDOG_ACTIONS:
        r = command_loss(config, action, t_loss, length)
        f = '{:.3g} / {:.3g}'.format
        rows.append(f"| {action} | {f(*r['excursion'] * 1e3)} | {f(*r['after_trip'] * 1e3)} | "
                    f"{f(*r['max_error_after'] * 1e3)} | {f(*r['final_error'] * 1e3)} |")
    return '\n'.join(rows)


def plot(config: dict, path, t_loss: float = 1.0, length: float = 3.0):
    """
    Save q − q(t_loss) per joint under each action over the loss, as an image.

    Parameters
    ----------
    config : dict
        A validated config.
    path : str or pathlib.Path
        The image file (PNG by its suffix).
    t_loss, length : float
        Start and length of the loss (s).

    """
    from ...analysis import style
    dt = config['plant_node']['dt']
    fig, axes = style.new_figure(
        1, 2, width=9, row_height=3.2,
        title=f'{length:g} s without commands (shaded), watchdog trips after '
              f"{config['plant_node']['watchdog_timeout'] * 1e3:g} ms")
    axes = axes[0]
    k0 = int(round(t_loss / dt))
    for i, action in enumerate(WATCHDOG_ACTIONS):
        q = command_loss(config, action, t_loss, length, after=0.5)['q']
        t = np.arange(len(q)) * dt - t_loss
        for j, ax in enumerate(axes):
            ax.plot(t[k0 - 200:], (q[k0 - 200:, j] - q[k0, j]) * 1e3, label=action,
                    color=style.color(i), linewidth=style.LINE_WIDTH)
    for j, ax in enumerate(axes):
        ax.axvspan(0.0, length, color='0.9', zorder=0)
        style.finish(ax, f'joint {j + 1}', xlabel='time since the last command (s)',
                     ylabel='q - q(loss) (mrad)', legend='top' if j == 0 else None)
    style.save(fig, path)


def main(argv=None) -> int:
    """
    Print the excursion table (``python -m rfnn_control.tools.experiments.outage``).

    Parameters
    ----------
    argv : list of str, optional
        Command-line arguments (default: sys.argv).

    Returns
    -------
    int
        0.

    """
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    ap.add_argument('--t-loss', type=float, default=1.0, help='start of the loss (s)')
    ap.add_argument('--length', type=float, default=3.0, help='length of the loss (s)')
    ap.add_argument('--plot', default=None, metavar='PNG', help='also save the figure here')
    args = ap.parse_args(argv)
    cfg = free_running_config()
    print(table(cfg, args.t_loss, args.length))
    if args.plot:
        plot(cfg, args.plot, args.t_loss, args.length)
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
