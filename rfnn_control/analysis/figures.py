"""
The paper's figures as plain functions of arrays (Figs. 7-10 of Park & Han 2011).

Every function takes a ``data`` dict of signal name -> 1-D array named as in
:class:`rfnn_control.core.simulation.SimResult` (``t``, ``q_1``, ``qref_1``, ``y1_1``,
``sigma0_hat_1``, ``cmd_1`` ...), so a bag (:func:`.metrics.recording_data`) and an
in-process run draw the same panels, by the rules of :mod:`.style`: a panel with nothing
to show is not drawn, its reason appended to the ``skipped`` list the caller passes.
"""
from __future__ import annotations

import math

import numpy as np

from . import style
from .style import color, finish
from ..core.effort import power_spectrum

PANEL_LETTERS = 'abcdefghijkl'
COLORS = style.COLORS
TORQUE_KEY = 'solid: commanded τd, dashed: applied τ (after the deadzone)'


def _get(data: dict, name: str):
    """Return the array for ``name`` if it holds any finite value, else None."""
    return style.finite(data.get(name))


def _time(data: dict):
    """Return the time axis: ``t``, else k · ``dt`` (the recording's or config's period)."""
    t = data.get('t')
    if t is not None:
        return np.asarray(t, dtype=float)
    dt = data.get('dt')
    if dt is None:
        raise ValueError("figures: the data has neither a time axis 't' nor a sample period "
                         "'dt' (s)")
    n = next((len(v) for k, v in data.items() if k != 'dt' and hasattr(v, '__len__')), 0)
    return np.arange(n) * float(dt)


def tracking_error(data: dict, joint: int):
    """y1 = q_d − q of one joint: from q and q_d, else the controller's y1."""
    q, qr = _get(data, f'q_{joint}'), _get(data, f'qref_{joint}')
    if q is not None and qr is not None:
        return qr - q
    return _get(data, f'y1_{joint}')


def commanded(data: dict, joint: int):
    """Return τd of one joint: the published command, else the controller's signal."""
    c = _get(data, f'cmd_{joint}')
    return c if c is not None else _get(data, f'tau_d_{joint}')


def forward_kinematics(L1: float, L2: float, q1, q2):
    """End-effector (x, y), vectorised; the convention of rfnn_control.dynamics."""
    q1, q2 = np.asarray(q1, dtype=float), np.asarray(q2, dtype=float)
    return L1 * np.cos(q1) + L2 * np.cos(q1 + q2), L1 * np.sin(q1) + L2 * np.sin(q1 + q2)


def _joints(drawn) -> str:
    return 'joints 1 and 2' if len(drawn) == 2 else f'joint {drawn[0]}' if drawn else ''


# -- panels (each draws on one Axes) ----------------------------------------------
def panel_tracking(ax, data, joint: int, events=()):
    """Draw q_j against q_dj."""
    t = _time(data)
    q, qr = _get(data, f'q_{joint}'), _get(data, f'qref_{joint}')
    if qr is not None:
        ax.plot(t, qr, '--', color='k', linewidth=1.0, label=f'$q_{{d{joint}}}$')
    if q is not None:
        ax.plot(t, q, color=color(joint - 1), linewidth=1.0, label=f'$q_{joint}$')
    style.events(ax, events)
    finish(ax, f'position tracking, joint {joint}', ylabel='rad')


def panel_errors(ax, data, events=()):
    """Draw y1 of both joints: log |y1| where it spans decades, else signed."""
    t = _time(data)
    es = {j: tracking_error(data, j) for j in (1, 2)}
    es = {j: e for j, e in es.items() if e is not None}
    log = style.spans_decades(*es.values())
    for j, e in es.items():
        style.plot_error(ax, t, e, log, color=color(j - 1), label=f'joint {j}')
    if log:
        style.set_log_limits(ax, *es.values())
    style.events(ax, events)
    finish(ax, ('|position-tracking error| $|q_d - q|$' if log
                else 'position-tracking error $q_d - q$'), ylabel='rad')


def panel_cartesian(ax, data, L1: float = 1.0, L2: float = 0.8):
    """Draw the end effector's path h(q) against the reference (x_d, y_d)."""
    xr, yr = _get(data, 'xref'), _get(data, 'yref')
    if xr is None:
        qr1, qr2 = _get(data, 'qref_1'), _get(data, 'qref_2')
        if qr1 is not None and qr2 is not None:
            xr, yr = forward_kinematics(L1, L2, qr1, qr2)
    q1, q2 = _get(data, 'q_1'), _get(data, 'q_2')
    if xr is not None:
        ax.plot(xr, yr, '--', color='k', linewidth=1.0, label='reference $(x_d, y_d)$')
    if q1 is not None and q2 is not None:
        x, y = forward_kinematics(L1, L2, q1, q2)
        ax.plot(x, y, color=color(0), linewidth=1.0, label='end effector h(q)')
        ax.plot(x[np.isfinite(x)][:1], y[np.isfinite(y)][:1], 'o', color=color(0), markersize=4,
                label='start')
    ax.set_aspect('equal', adjustable='datalim')
    finish(ax, f'Cartesian path (L1={L1:g} m, L2={L2:g} m)', xlabel='x (m)', ylabel='y (m)',
           legend='best')


def panel_estimate(ax, data, base: str, label: str, true=None, events=(), unit=None,
                   title=None):
    """``base``_1 and ``base``_2 over time; ``true`` = (v1, v2) drawn dashed, same colour."""
    t = _time(data)
    drawn = []
    for j in (1, 2):
        v = _get(data, f'{base}_{j}')
        if v is None:
            continue
        drawn.append(j)
        who = f'joint {j}' if title is None else 'estimate'
        ax.plot(t, v, color=color(j - 1), linewidth=1.0, label=who)
        tv = None if true is None else true[j - 1]
        if tv is not None and np.isfinite(tv):
            ax.axhline(tv, color=color(j - 1), linestyle='--', linewidth=0.8,
                       label=f"true{'' if title else f', joint {j}'}: {tv:.4g}")
    style.events(ax, events)
    finish(ax, title or f'{label}, {_joints(drawn)}', ylabel=unit)


def panel_true_vs_hat(ax, data, true_base: str, hat_base: str, label: str, events=(), unit=None,
                      title=None):
    """Draw the true ``true_base``_j against the estimate ``hat_base``_j (z vs ẑ, T_f vs T̂_f)."""
    t = _time(data)
    drawn = []
    for j in (1, 2):
        v, h = _get(data, f'{true_base}_{j}'), _get(data, f'{hat_base}_{j}')
        who = '' if title else f', joint {j}'
        if v is not None:
            ax.plot(t, v, color=color(j - 1), linewidth=1.2, label=f'true{who}')
        if h is not None:
            ax.plot(t, h, '--', color=color(j + 1), linewidth=1.0, label=f'estimate{who}')
        if v is not None or h is not None:
            drawn.append(j)
    if drawn and _get(data, f'{true_base}_{drawn[0]}') is None:
        ax.text(0.02, 0.02, f'true {true_base} not recorded', transform=ax.transAxes,
                fontsize=7, color='0.4')
    style.events(ax, events)
    finish(ax, title or f'{label} and its estimate, {_joints(drawn)}', ylabel=unit)


def panel_u_vs_tau(ax, data, joint: int = 1, events=(), label_prefix=''):
    """u_j (the controller's output), τd_j (commanded) and τ_j (what reached the joint)."""
    t = _time(data)
    u, cmd, tau = _get(data, f'u_{joint}'), commanded(data, joint), _get(data, f'tau_{joint}')
    if u is not None:
        ax.plot(t, u, color=color(0), linewidth=1.0, label=f'{label_prefix}$u_{joint}$')
    if cmd is not None and (u is None or not np.allclose(cmd, u, equal_nan=True)):
        ax.plot(t, cmd, color=color(2), linewidth=0.8,
                label=f'{label_prefix}commanded $\\tau_{{d{joint}}}$')
    if tau is not None:
        ax.plot(t, tau, '--', color=color(1), linewidth=1.0,
                label=f'{label_prefix}applied $\\tau_{joint}$')
    style.events(ax, events)
    finish(ax, f'torque, joint {joint}', ylabel='N·m')


def _u_tau_missing(data, joint):
    if all(x is None for x in (_get(data, f'u_{joint}'), commanded(data, joint),
                               _get(data, f'tau_{joint}'))):
        return f'u_{joint}, τd_{joint} and τ_{joint} are not recorded'
    return None


# -- Fig. 7 --------------------------------------------------------------------------
def _fig7_panels(data, tp, L1, L2):
    """(letter, reason it is skipped or None, draw(ax, events)) for the 12 panels."""
    def est(base, label, unit):
        return (lambda ax, ev: panel_estimate(ax, data, base, label, tp.get(base), ev, unit),
                _skip_estimate(data, base, label))

    def pair(true_base, hat_base, label, unit):
        why = None
        if all(_get(data, f'{b}_{j}') is None for b in (true_base, hat_base) for j in (1, 2)):
            why = f'{label}: neither it nor its estimate is recorded'
        return (lambda ax, ev: panel_true_vs_hat(ax, data, true_base, hat_base, label, ev, unit),
                why)

    def track(j):
        why = (f'q_{j} and q_d{j} are not recorded'
               if _get(data, f'q_{j}') is None and _get(data, f'qref_{j}') is None else None)
        return lambda ax, ev: panel_tracking(ax, data, j, ev), why

    no_e = all(tracking_error(data, j) is None for j in (1, 2))
    no_path = _get(data, 'q_1') is None or _get(data, 'q_2') is None
    specs = [track(1), track(2),
             (lambda ax, ev: panel_errors(ax, data, ev),
              'the tracking error: neither q and q_d nor y1 is recorded' if no_e else None),
             (lambda ax, ev: panel_cartesian(ax, data, L1, L2),
              'the Cartesian path: q is not recorded' if no_path else None),
             est('sigma0_hat', r'$\hat\sigma_0$', 'N·m/rad'),
             est('sigma3_hat', r'$\hat\sigma_3$', None),
             est('sigma4_hat', r'$\hat\sigma_4$', 'N·m·s/rad'),
             est('a_hat', r'$\hat a$', None),
             pair('z', 'z_hat', '$z$', 'rad'),
             pair('Tf', 'Tf_hat', '$T_f$', 'N·m'),
             est('d_plus_hat', r'$\hat d^+$', 'N·m'),
             (lambda ax, ev: panel_u_vs_tau(ax, data, 1, ev), _u_tau_missing(data, 1))]
    return [(letter, why, draw) for letter, (draw, why) in zip(PANEL_LETTERS, specs)]


def _skip_estimate(data, base, label):
    """Why the panel of an estimate is not drawn: not recorded, or never moved from zero/start."""
    plain = label.replace('$', '').replace('\\hat\\', '').replace('\\hat ', '')
    reasons = [style.degenerate(data.get(f'{base}_{j}'), f'{plain} of joint {j}') for j in (1, 2)]
    if all(r is not None for r in reasons):
        return '; '.join(reasons) + ' (this controller does not adapt it)'
    return None


def fig7(data: dict, path, *, L1: float = 1.0, L2: float = 0.8, true_params: dict | None = None,
         events=(), title: str | None = None, skipped: list | None = None):
    """
    Fig. 7 (a-l) for one run; panels with nothing to show are left out.

    Panels: (a, b) tracking, (c) errors (log |e| where they span decades), (d)
    the Cartesian path, (e-h) σ̂0, σ̂3, σ̂4, â, (i) z vs ẑ, (j) T_f vs T̂_f, (k)
    d̂+, (l) u1, commanded τd1 and applied τ1. The letters stay the paper's when
    a panel is left out.

    Parameters
    ----------
    data : dict
        Signal name -> array (module docstring).
    path : str or pathlib.Path
        The PNG to write.
    L1, L2 : float
        Link lengths (m), for the Cartesian path.
    true_params : dict, optional
        {"sigma0_hat": (v1, v2), ...}: true values drawn dashed (None entries skipped).
    events : sequence of (float, str)
        Instants marked by vertical lines (Case III).
    title : str, optional
        The figure's title.
    skipped : list, optional
        Gets one "(letter) reason" per panel left out.

    Returns
    -------
    pathlib.Path
        ``path``.

    """
    panels = _fig7_panels(data, true_params or {}, L1, L2)
    shown = [(letter, draw) for letter, why, draw in panels if why is None]
    if skipped is not None:
        skipped += [f'({letter}) {why}' for letter, why, _ in panels if why is not None]
    rows = max(1, math.ceil(len(shown) / 3))
    fig, axes = style.new_figure(rows, 3, width=15, row_height=4.1, title=title)
    for ax, (letter, draw) in zip(axes.ravel(), shown):
        draw(ax, events)
        style.letter(ax, letter)
    style.hide_unused(axes, len(shown))
    return style.save(fig, path)


def fig_cartesian(data: dict, path, *, L1: float = 1.0, L2: float = 0.8, title=None):
    """Fig. 7d alone: the end effector's path against the reference circle."""
    fig, axes = style.new_figure(1, 1, width=6, row_height=5.8)
    panel_cartesian(axes[0, 0], data, L1, L2)
    if title:
        axes[0, 0].set_title(title, fontsize=style.TITLE_SIZE)
    return style.save(fig, path)


# -- overlays of several runs -----------------------------------------------------------
def fig_overlay(runs: dict, path, *, ylabels=('joint 1', 'joint 2'), unit='rad',
                title=None, events=(), skipped: list | None = None):
    """
    Two stacked panels, one curve per run: ``runs`` = {label: (t, Y)}, Y of shape (N, 2).

    A run whose column is absent, zero or constant is left out of that panel (its
    reason goes to ``skipped``); a figure with nothing to draw is not written.

    Returns
    -------
    pathlib.Path or None
        ``path``, or None when no run had anything to show.

    """
    keep = {}
    for label, (t, y) in runs.items():
        y = np.asarray(y, dtype=float).reshape(len(t), -1)
        why = [style.degenerate(y[:, j] if y.shape[1] > j else None, f'joint {j + 1}')
               for j in (0, 1)]
        if all(why):
            if skipped is not None:
                skipped.append(f'{label}: ' + '; '.join(why))
            continue
        keep[label] = (t, y, why)
    if not keep:
        return None
    fig, axes = style.new_figure(2, 1, sharex=True, row_height=3.2, title=title)
    for j, ax in enumerate(axes[:, 0]):
        for i, (label, (t, y, why)) in enumerate(keep.items()):
            if why[j] is None:
                ax.plot(t, y[:, j], color=color(i), linewidth=1.0, label=label)
        style.events(ax, events)
        finish(ax, ylabels[j], ylabel=unit)
    style.label_time(axes)
    return style.save(fig, path)


def _torque_rows(torques):
    """{label: (t, cmd (N, 2) or None, applied (N, 2) or None)} -> whether joint j has any."""
    return [any(style.finite(None if a is None else np.asarray(a)[:, j]) is not None
                for _, c, ap in torques.values() for a in (c, ap)) for j in (0, 1)]


def fig_errors_overlay(runs: dict, path, *, title='Position-tracking errors', events=(),
                       torques: dict | None = None, letters: str = 'abcd',
                       skipped: list | None = None):
    """
    Fig. 8a-b / 9 / 10a-d style errors, with the torque of each joint under them.

    Parameters
    ----------
    runs : dict
        {label: (t, err)}, err of shape (N, 2) (rad).
    path : str or pathlib.Path
        The PNG.
    title : str
        The figure's title.
    events : sequence of (float, str)
        Instants marked by vertical lines.
    torques : dict, optional
        {label: (t, commanded (N, 2) or None, applied (N, 2) or None)} (N·m): drawn
        under the errors (commanded solid, applied dashed, the run's colour).
    letters : str
        The panel letters.
    skipped : list, optional
        Gets the reason a torque panel is left out.

    Returns
    -------
    pathlib.Path
        ``path``.

    """
    errs = [np.asarray(e, dtype=float) for _, e in runs.values()]
    log = style.spans_decades(*errs)
    has = _torque_rows(torques) if torques else [False, False]
    if torques is not None and skipped is not None:
        skipped += [f'torque of joint {j + 1}: not recorded in any run'
                    for j in (0, 1) if not has[j]]
    n = 2 + sum(has)
    fig, axes = style.new_figure(n, 1, sharex=True, row_height=2.7, title=title)
    axes = axes[:, 0]
    one = len(runs) == 1        # one run: its name is in the title, no legend
    for j in (0, 1):
        ax = axes[j]
        for i, (label, (t, e)) in enumerate(runs.items()):
            e = np.asarray(e, dtype=float)
            style.plot_error(ax, t, e[:, j], log, color=color(i), label=None if one else label)
        if log:
            style.set_log_limits(ax, *(e[:, j] for e in errs))
        style.events(ax, events)
        what = f'|q_{{d{j + 1}}} - q_{j + 1}|' if log else f'q_{{d{j + 1}}} - q_{j + 1}'
        finish(ax, f'({letters[j]}) tracking error of joint {j + 1}, ${what}$', ylabel='rad')
    row = 2
    for j in (0, 1):
        if has[j]:
            _torque_panel(axes[row], torques, j, events,
                          f'({letters[row]}) torque of joint {j + 1} ({TORQUE_KEY})')
            row += 1
    style.label_time(axes[:, None])
    return style.save(fig, path)


def _torque_panel(ax, torques, j, events, title):
    one = len(torques) == 1
    for i, (label, (t, cmd, applied)) in enumerate(torques.items()):
        label = None if one else label
        if cmd is not None:
            ax.plot(t, np.asarray(cmd)[:, j], color=color(i), linewidth=0.9, label=label)
        if applied is not None:
            ax.plot(t, np.asarray(applied)[:, j], '--', color=color(i), linewidth=0.9,
                    label=None if cmd is not None else label)
    style.events(ax, events)
    finish(ax, title, ylabel='N·m')


def fig_u_vs_tau(runs: dict, path, *, joint: int = 1, title=None, events=()):
    """Fig. 8c-d style: one panel per run with u_j and τ_j; ``runs`` = {label: (t, u, tau)}."""
    n = max(1, len(runs))
    fig, axes = style.new_figure(n, 1, sharex=True, row_height=2.5, title=title)
    for ax, (label, (t, u, tau)) in zip(axes[:, 0], runs.items()):
        panel_u_vs_tau(ax, {'t': t, f'u_{joint}': u, f'tau_{joint}': tau}, joint, events)
        ax.set_title(f'{label}: ' + ax.get_title(), fontsize=style.TITLE_SIZE)
    style.label_time(axes)
    return style.save(fig, path)


def fig_torque_spectrum(runs: dict, path, *, dt: float, transient: float = 0.5,
                        split_hz: float = 50.0, title=None, skipped: list | None = None):
    """
    Chatter: the power spectrum of each run's commanded torque after the transient.

    Parameters
    ----------
    runs : dict
        {label: (t, commanded (N, 2))} (N·m).
    path : str or pathlib.Path
        The PNG.
    dt : float
        Sample period (s).
    transient : float
        Seconds left out at the start.
    split_hz : float
        The frequency above which power counts as chatter (a vertical line;
        each legend entry gives the share of power above it).
    title : str, optional
        The figure's title.
    skipped : list, optional
        Gets the runs left out and why.

    Returns
    -------
    pathlib.Path or None
        ``path``, or None when no run has a torque record long enough.

    """
    spectra = {}
    for label, (t, cmd) in runs.items():
        keep = np.asarray(t, dtype=float) >= transient
        c = np.asarray(cmd, dtype=float)[keep]
        per = [power_spectrum(c[:, j], dt) if len(c) >= 64 else None for j in (0, 1)]
        if all(p is None for p in per):
            if skipped is not None:
                skipped.append(f'{label}: fewer than 64 samples after {transient:g} s')
            continue
        spectra[label] = per
    if not spectra:
        return None
    fig, axes = style.new_figure(1, 2, width=12, row_height=3.8, title=title)
    for j, ax in enumerate(axes[0]):
        for i, (label, per) in enumerate(spectra.items()):
            if per[j] is None:
                continue
            f, p = per[j]
            share = float(p[f > split_hz].sum() / p.sum()) if p.sum() > 0 else math.nan
            ax.loglog(f[1:], np.where(p[1:] > 0, p[1:], np.nan), color=color(i),
                      linewidth=0.8, label=f'{label} ({100 * share:.2g} % above {split_hz:g} Hz)')
        ax.axvline(split_hz, color='k', linestyle=':', linewidth=1.0)
        finish(ax, f'commanded torque τd, joint {j + 1}, t ≥ {transient:g} s',
               xlabel='frequency (Hz)', ylabel='power (N²·m²/Hz)', ncol=1)
    return style.save(fig, path)


def fig_saturation(t, cmd, limits, path, *, saturated=None, title=None,
                   skipped: list | None = None):
    """
    Saturation: each joint's commanded torque against its drive limit, the clipped steps marked.

    Parameters
    ----------
    t : numpy.ndarray
        Time (s).
    cmd : numpy.ndarray
        Commanded torque τd (N, 2) (N·m).
    limits : sequence of float
        ``drive_torque_limit`` per joint (N·m; 0 = none).
    path : str or pathlib.Path
        The PNG.
    saturated : numpy.ndarray, optional
        The plant's clipping flags (N, 2), 1 = clipped (an in-process run);
        without them a step is marked where |τd| exceeds the limit.
    title : str, optional
        The figure's title.
    skipped : list, optional
        Gets why the figure was not drawn.

    Returns
    -------
    pathlib.Path or None
        ``path``, or None without a limit in force.

    """
    lim = [float(x) if x else math.inf for x in limits]
    if all(x == math.inf for x in lim):
        if skipped is not None:
            skipped.append('no drive torque limit in force (drive_torque_limit 0)')
        return None
    t, cmd = np.asarray(t, dtype=float), np.asarray(cmd, dtype=float)
    fig, axes = style.new_figure(2, 1, sharex=True, row_height=2.6, title=title)
    for j, ax in enumerate(axes[:, 0]):
        c = cmd[:, j]
        clipped = (np.asarray(saturated, dtype=float)[:, j] != 0.0 if saturated is not None
                   else np.abs(c) > lim[j])
        ax.plot(t, c, color=color(0), linewidth=0.7, label='commanded τd')
        if lim[j] < math.inf:
            for sign in (1, -1):
                ax.axhline(sign * lim[j], color='k', linestyle='--', linewidth=0.9,
                           label='drive limit' if sign > 0 else None)
        if clipped.any():
            ax.plot(t[clipped], np.clip(c[clipped], -lim[j], lim[j]), '|', color=color(3),
                    markersize=4, label=f'clipped ({100 * clipped.mean():.3g} % of the steps)')
        finish(ax, f'joint {j + 1}' + ('' if lim[j] < math.inf else ': no limit'),
               ylabel='N·m')
    style.label_time(axes)
    return style.save(fig, path)


__all__ = ['commanded', 'fig7', 'fig_cartesian', 'fig_errors_overlay', 'fig_overlay',
           'fig_saturation', 'fig_torque_spectrum', 'fig_u_vs_tau', 'forward_kinematics',
           'tracking_error',
           'panel_tracking', 'panel_errors', 'panel_cartesian', 'panel_estimate',
           'panel_true_vs_hat', 'panel_u_vs_tau']
