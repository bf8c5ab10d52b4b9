"""
The paper's figures as plain functions of arrays (Figs.

7-10 of Park & Han 2011).

Every function takes a ``data`` dict of signal name -> 1-D array in the naming
of :class:`rfnn_control.simulation.SimResult` (``t``, ``q_1``, ``qref_1``,
``y1_1``, ``sigma0_hat_1``, ``z_1``, ``z_hat_1``, ``Tf_1``, ``Tf_hat_1``,
``d_plus_hat_1``, ``u_1``, ``tau_1``, ``xref``, ``yref`` ...), so a bag
(:func:`rfnn_control.analysis.report.recording_data`) and an in-process run
(``SimResult.signals`` plus ``t``) draw the same panels. A signal that is
absent or all-NaN leaves its panel with a "not recorded" note instead of
failing. Figures are drawn on :class:`matplotlib.figure.Figure` objects (the
Agg canvas; pyplot is never imported), so this works headless and in threads.
"""
from __future__ import annotations

from pathlib import Path

from matplotlib.figure import Figure
import numpy as np

PANEL_LETTERS = 'abcdefghijkl'
COLORS = ('tab:blue', 'tab:red', 'tab:green', 'tab:orange', 'tab:purple', 'tab:brown',
          'tab:pink', 'tab:gray', 'tab:olive', 'tab:cyan')


def _get(data: dict, name: str):
    """Return the array for ``name`` if it holds any finite value, else None."""
    a = data.get(name)
    if a is None:
        return None
    a = np.asarray(a, dtype=float)
    return a if a.size and np.isfinite(a).any() else None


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


def forward_kinematics(L1: float, L2: float, q1, q2):
    """End-effector (x, y), vectorised; the convention of rfnn_control.dynamics."""
    q1, q2 = np.asarray(q1, dtype=float), np.asarray(q2, dtype=float)
    return L1 * np.cos(q1) + L2 * np.cos(q1 + q2), L1 * np.sin(q1) + L2 * np.sin(q1 + q2)


def _missing(ax, what: str):
    ax.text(0.5, 0.5, f'not recorded:\n{what}', ha='center', va='center',
            transform=ax.transAxes, color='0.4', fontsize=9)


EVENT_STYLES = (':', '-.', (0, (5, 2, 1, 2)), (0, (1, 3)))


def _events(ax, events):
    """Vertical lines at event instants [(t, label)]."""
    for i, (t, label) in enumerate(events or ()):
        ax.axvline(t, color='k', linestyle=EVENT_STYLES[i % len(EVENT_STYLES)], linewidth=1.0,
                   label=label if label else None)


def _finish(ax, title, xlabel='t (s)', ylabel=None, legend=True):
    ax.set_title(title, fontsize=10)
    if xlabel:
        ax.set_xlabel(xlabel)
    if ylabel:
        ax.set_ylabel(ylabel)
    ax.grid(True, alpha=0.3)
    if legend and ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize=7, loc='best')


# -- panels (each draws on one Axes) ----------------------------------------------
def panel_tracking(ax, data, joint: int, events=()):
    t = _time(data)
    q, qr = _get(data, f'q_{joint}'), _get(data, f'qref_{joint}')
    if q is None and qr is None:
        _missing(ax, f'q_{joint}, qref_{joint}')
    if qr is not None:
        ax.plot(t, qr, '--', color='k', linewidth=1.0, label=f'$q_{{d{joint}}}$')
    if q is not None:
        ax.plot(t, q, color=COLORS[joint - 1], linewidth=1.0, label=f'$q_{joint}$')
    _events(ax, events)
    _finish(ax, f'position tracking, joint {joint}', ylabel='rad')


def panel_errors(ax, data, events=()):
    t = _time(data)
    drawn = False
    for j in (1, 2):
        e = tracking_error(data, j)
        if e is not None:
            ax.plot(t, e, color=COLORS[j - 1], linewidth=1.0,
                    label=f'$y_{{1,{j}}} = q_{{d{j}}} - q_{j}$')
            drawn = True
    if not drawn:
        _missing(ax, 'q, qref (or y1)')
    _events(ax, events)
    _finish(ax, 'position-tracking errors', ylabel='rad')


def panel_cartesian(ax, data, L1: float = 1.0, L2: float = 0.8):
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
        ax.plot(x, y, color=COLORS[0], linewidth=1.0, label='end effector h(q)')
        ax.plot(x[np.isfinite(x)][:1], y[np.isfinite(y)][:1], 'o', color=COLORS[0], markersize=4,
                label='start')
    if xr is None and q1 is None:
        _missing(ax, 'xref/yref and q')
    ax.set_aspect('equal', adjustable='datalim')
    _finish(ax, f'Cartesian path (L1={L1:g} m, L2={L2:g} m)', xlabel='x (m)', ylabel='y (m)')


def panel_estimate(ax, data, base: str, label: str, true=None, events=(), unit=None):
    """``base``_1 and ``base``_2 over time; ``true`` = (v1, v2) drawn dashed."""
    t = _time(data)
    drawn = False
    for j in (1, 2):
        v = _get(data, f'{base}_{j}')
        if v is not None:
            ax.plot(t, v, color=COLORS[j - 1], linewidth=1.0, label=f'{label}$_{j}$')
            drawn = True
        tv = None if true is None else true[j - 1]
        if tv is not None and np.isfinite(tv):
            ax.axhline(tv, color=COLORS[j - 1], linestyle='--', linewidth=0.8,
                       label=f'true {label}$_{j}$ = {tv:.4g}')
    if not drawn:
        _missing(ax, f'{base}_1, {base}_2')
    _events(ax, events)
    _finish(ax, f'{label}$_1$ and {label}$_2$', ylabel=unit)


def panel_true_vs_hat(ax, data, true_base: str, hat_base: str, label: str, events=(), unit=None):
    """Draw the true ``true_base``_j against the estimate ``hat_base``_j (z vs ẑ, T_f vs T̂_f)."""
    t = _time(data)
    drawn = False
    for j in (1, 2):
        v, h = _get(data, f'{true_base}_{j}'), _get(data, f'{hat_base}_{j}')
        if v is not None:
            ax.plot(t, v, color=COLORS[j - 1], linewidth=1.2, label=f'{label}$_{j}$')
            drawn = True
        if h is not None:
            ax.plot(t, h, '--', color=COLORS[j + 1], linewidth=1.0,
                    label=f'estimate {label}$_{j}$')
            drawn = True
    if not drawn:
        _missing(ax, f'{true_base}, {hat_base}')
    elif _get(data, f'{true_base}_1') is None:
        ax.text(0.02, 0.02, f'true {true_base} not recorded', transform=ax.transAxes,
                fontsize=7, color='0.4')
    _events(ax, events)
    _finish(ax, f'{label} and its estimate', ylabel=unit)


def panel_u_vs_tau(ax, data, joint: int = 1, events=(), label_prefix=''):
    """u_j (the controller's desired torque) against τ_j (what reached the joint)."""
    t = _time(data)
    u, tau = _get(data, f'u_{joint}'), _get(data, f'tau_{joint}')
    if u is not None:
        ax.plot(t, u, color=COLORS[0], linewidth=1.0, label=f'{label_prefix}$u_{joint}$')
    if tau is not None:
        ax.plot(t, tau, '--', color=COLORS[1], linewidth=1.0,
                label=f'{label_prefix}$\\tau_{joint}$')
    if u is None and tau is None:
        _missing(ax, f'u_{joint}, tau_{joint}')
    _events(ax, events)
    _finish(ax, f'$u_{joint}$ and $\\tau_{joint}$', ylabel='Nm')


# -- figures ---------------------------------------------------------------------
def _save(fig: Figure, path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    return path


def fig7(data: dict, path, *, L1: float = 1.0, L2: float = 0.8, true_params: dict | None = None,
         events=(), title: str | None = None) -> Path:
    """
    Fig.

    7 (a-l) for one run: tracking, errors, Cartesian path, σ̂0, σ̂3, σ̂4, â, z vs ẑ, T_f vs T̂_f,
    d̂1+, u1 vs τ1.

    ``true_params`` = {"sigma0_hat": (v1, v2), "sigma3_hat": ..., "sigma4_hat": ...,
    "a_hat": ..., "d_plus_hat": ...} draws the true values dashed (None entries
    are skipped); ``events`` = [(t, label)] marks instants (Case III).
    """
    tp = true_params or {}
    fig = Figure(figsize=(15, 17))
    axes = fig.subplots(4, 3).ravel()
    panel_tracking(axes[0], data, 1, events)
    panel_tracking(axes[1], data, 2, events)
    panel_errors(axes[2], data, events)
    panel_cartesian(axes[3], data, L1, L2)
    panel_estimate(axes[4], data, 'sigma0_hat', r'$\hat\sigma_0$', tp.get('sigma0_hat'), events,
                   'Nm/rad')
    panel_estimate(axes[5], data, 'sigma3_hat', r'$\hat\sigma_3$', tp.get('sigma3_hat'), events)
    panel_estimate(axes[6], data, 'sigma4_hat', r'$\hat\sigma_4$', tp.get('sigma4_hat'), events,
                   'Nm s/rad')
    panel_estimate(axes[7], data, 'a_hat', r'$\hat a$', tp.get('a_hat'), events)
    panel_true_vs_hat(axes[8], data, 'z', 'z_hat', '$z$', events, 'rad')
    panel_true_vs_hat(axes[9], data, 'Tf', 'Tf_hat', '$T_f$', events, 'Nm')
    dp = tp.get('d_plus_hat')
    panel_estimate(axes[10], data, 'd_plus_hat', r'$\hat d^+$', dp, events, 'Nm')
    panel_u_vs_tau(axes[11], data, 1, events)
    for ax, letter in zip(axes, PANEL_LETTERS):
        ax.set_title(f'({letter}) ' + ax.get_title(), fontsize=10)
    if title:
        fig.suptitle(title, fontsize=13)
    # fixed spacing: tight_layout would double the (text-bound) drawing time
    fig.subplots_adjust(left=0.06, right=0.985, bottom=0.04, top=0.95 if title else 0.97,
                        hspace=0.32, wspace=0.28)
    return _save(fig, path)


def fig_cartesian(data: dict, path, *, L1: float = 1.0, L2: float = 0.8, title=None) -> Path:
    """Fig. 7d alone: the end effector's path against the reference circle."""
    fig = Figure(figsize=(6, 6))
    ax = fig.subplots()
    panel_cartesian(ax, data, L1, L2)
    if title:
        ax.set_title(title)
    fig.tight_layout()
    return _save(fig, path)


def fig_overlay(runs: dict, path, *, ylabels=('joint 1', 'joint 2'), unit='rad',
                title=None, events=()) -> Path:
    """Two stacked panels, one curve per run: ``runs`` = {label: (t, Y)} with Y of shape (N, 2)."""
    fig = Figure(figsize=(10, 7))
    axes = fig.subplots(2, 1, sharex=True)
    for j, ax in enumerate(axes):
        for i, (label, (t, y)) in enumerate(runs.items()):
            y = np.asarray(y, dtype=float)
            if y.ndim == 2 and y.shape[1] > j:
                ax.plot(t, y[:, j], color=COLORS[i % len(COLORS)], linewidth=1.0, label=label)
        _events(ax, events)
        _finish(ax, ylabels[j], xlabel='t (s)' if j == 1 else None, ylabel=unit)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    return _save(fig, path)


def fig_errors_overlay(runs: dict, path, *, title='Position-tracking errors', events=()) -> Path:
    """Fig. 8a-b / 9 / 10a-d style: ``runs`` = {label: (t, err)}, err of shape (N, 2)."""
    return fig_overlay(runs, path, ylabels=('(a) tracking error of joint 1, $q_{d1} - q_1$',
                                            '(b) tracking error of joint 2, $q_{d2} - q_2$'),
                       unit='rad', title=title, events=events)


def fig_u_vs_tau(runs: dict, path, *, joint: int = 1, title=None, events=()) -> Path:
    """Fig. 8c-d style: one panel per run with u_j and τ_j; ``runs`` = {label: (t, u, tau)}."""
    n = max(1, len(runs))
    fig = Figure(figsize=(10, 2.6 * n + 0.6))
    axes = np.atleast_1d(fig.subplots(n, 1, sharex=True))
    for ax, (label, (t, u, tau)) in zip(axes, runs.items()):
        panel_u_vs_tau(ax, {'t': t, f'u_{joint}': u, f'tau_{joint}': tau}, joint, events)
        ax.set_title(f'{label}: ' + ax.get_title(), fontsize=10)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    return _save(fig, path)


__all__ = ['fig7', 'fig_cartesian', 'fig_errors_overlay', 'fig_overlay', 'fig_u_vs_tau',
           'forward_kinematics', 'tracking_error', 'panel_tracking', 'panel_errors',
           'panel_cartesian', 'panel_estimate', 'panel_true_vs_hat', 'panel_u_vs_tau']
