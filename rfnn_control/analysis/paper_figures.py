"""
The paper's figures from in-process runs: Figs. 1 (drift), 7, 8, 9, 10, 12, 13.

Panels are drawn by :mod:`rfnn_control.analysis.figures`, the same functions
that draw a recording's report, and the true values and case events come from
:mod:`rfnn_control.analysis.metrics` as a bag report's do, so a bag and an
in-process run look alike.
"""
from __future__ import annotations

import math
from pathlib import Path

from matplotlib.figure import Figure

from . import figures
from . import metrics
from ..core import friction as fr
from ..core.params import load_cases, load_config
from ..core.simulation import simulate


def run_data(result) -> dict:
    """Return a SimResult as the name -> array dict the figure functions take."""
    return {**result.signals, 't': result.t}


def run_true_parameters(result) -> dict:
    """
    Return the true values of the estimated parameters of an in-process run.

    The one source bag reports use too, ``metrics.true_parameters``, on the
    run's own config and case.

    Parameters
    ----------
    result : core.simulation.SimResult
        A run of the free arm.

    Returns
    -------
    dict
        {signal base: (joint 1, joint 2) or None}, for the dashed lines.

    """
    case = result.settings['case']
    return metrics.true_parameters(result.settings['config'], load_cases()[case])[0]


def case_events(case: str) -> list:
    """Return [(t, label)] of a case's step events (``metrics.case_events``)."""
    return metrics.case_events(load_cases()[case])


def fig1_drift(path, seconds: float = 10.0) -> Path:
    """Draw Fig. 1: bias + oscillation below breakaway; LuGre creeps, elasto-plastic does not."""
    base = {'sigma0': 775.0, 'sigma1': 20.8, 'sigma2': 32.0, 'Ts': 25.1, 'Tc': 20.7,
            'qdot_s': 0.13, 'a': 0.3, 'z_ba_ratio': 0.5}

    def torque(t):
        return 3.0 + 5.0 * math.sin(2.0 * math.pi * t)

    runs = {name: fr.simulate_block(fr.JointFriction(**base, model=model), 1.0, torque, seconds)
            for name, model in (('LuGre', fr.LUGRE), ('elasto-plastic', fr.ELASTO_PLASTIC))}
    fig = Figure(figsize=(12, 8))
    ax = fig.subplots(2, 2)
    t, _, u, _ = runs['LuGre']
    ax[0, 0].plot(t, u, color='k')
    ax[0, 0].set(title='(a) applied torque 3 + 5 sin(2πt) Nm', xlabel='t (s)', ylabel='Nm')
    for name, color in (('LuGre', 'tab:red'), ('elasto-plastic', 'tab:blue')):
        t, x, u, f = runs[name]
        ax[0, 1].plot(t, [1e3 * v for v in x], color=color, label=name)
        axis = ax[1, 0] if name == 'LuGre' else ax[1, 1]
        axis.plot([1e3 * v for v in x], u, color=color)
        axis.set(title=f"({'c' if name == 'LuGre' else 'd'}) torque against displacement, {name}",
                 xlabel='displacement (mrad)', ylabel='Nm')
    ax[0, 1].set(title='(b) displacement: LuGre drifts, elasto-plastic does not',
                 xlabel='t (s)', ylabel='mrad')
    ax[0, 1].legend()
    for a in ax.ravel():
        a.grid(alpha=0.3)
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=100)
    return path


def constrained_data(result) -> dict:
    """Return a constrained run in the joint-suffixed names of the figure panels."""
    d = result.signals
    return {'t': result.t, 'q_1': d['s'], 'qref_1': d['sref'],
            'sigma0_hat_1': d['sigma0_hat'], 'sigma3_hat_1': d['sigma3_hat'],
            'sigma4_hat_1': d['sigma4_hat'], 'a_hat_1': d['a_hat'],
            'z_1': d['z'], 'z_hat_1': d['z_hat'], 'Tf_1': d['Ff'], 'Tf_hat_1': d['Ff_hat'],
            'd_plus_hat_1': d['d_plus_hat_1'], 'u_1': d['u_1'], 'tau_1': d['tau_1']}


def fig12(result, path) -> Path:
    """Fig. 12 (a-i): the constrained RFNN_WDFO run."""
    p = load_config()['plant_node']
    s0, s1, s2 = p['contact_sigma0'], p['contact_sigma1'], p['contact_sigma2']
    data = constrained_data(result)
    fig = Figure(figsize=(15, 13))
    ax = fig.subplots(3, 3).ravel()
    ax[0].plot(data['t'], data['qref_1'], 'k--', label='$s_d$')
    ax[0].plot(data['t'], data['q_1'], color='tab:blue', label='$s$')
    ax[0].set(title='position tracking along the line', xlabel='t (s)', ylabel='m')
    ax[0].legend()
    ax[0].grid(alpha=0.3)
    for a, base, label, true, unit in (
            (ax[1], 'sigma0_hat', r'$\hat\sigma_0$', s0, 'N/m'),
            (ax[2], 'sigma3_hat', r'$\hat\sigma_3$', s0 * s1, None),
            (ax[3], 'sigma4_hat', r'$\hat\sigma_4$', s1 + s2, 'N s/m'),
            (ax[4], 'a_hat', r'$\hat a$', p['contact_a'], None)):
        figures.panel_estimate(a, data, base, label, (true, None), unit=unit)
    figures.panel_true_vs_hat(ax[5], data, 'z', 'z_hat', r'$\bar z$', unit='m')
    figures.panel_true_vs_hat(ax[6], data, 'Tf', 'Tf_hat', '$F_f$', unit='N')
    figures.panel_estimate(ax[7], data, 'd_plus_hat', r'$\hat d^+$',
                           (p['deadzone_plus'][0], None), unit='Nm')
    figures.panel_u_vs_tau(ax[8], data, 1)
    for a, letter in zip(ax, 'abcdefghi'):
        a.set_title(f'({letter}) ' + a.get_title(), fontsize=10)
    fig.suptitle('Fig. 12: constrained RFNN_WDFO (end effector on y = 1 m)', fontsize=13)
    fig.tight_layout(rect=(0, 0, 1, 0.97))
    path = Path(path)
    fig.savefig(path, dpi=100)
    return path


def fig13(runs: dict, path) -> Path:
    """Fig. 13: tracking error of the free coordinate and u1 for PD, RFNN, RFNN_WDFO."""
    fig = Figure(figsize=(10, 7))
    ax = fig.subplots(2, 1, sharex=True)
    for i, (name, r) in enumerate(runs.items()):
        color = figures.COLORS[i % len(figures.COLORS)]
        ax[0].plot(r.t, r['y1'], color=color, linewidth=1.0, label=name)
        ax[1].plot(r.t, r['u_1'], color=color, linewidth=1.0, label=name)
    ax[0].set(title='(a) position-tracking error $s_d - s$', ylabel='m')
    ax[1].set(title='(b) joint-1 control $u_1$', ylabel='Nm', xlabel='t (s)')
    for a in ax:
        a.legend()
        a.grid(alpha=0.3)
    fig.suptitle('Fig. 13: constrained PD, RFNN and RFNN_WDFO')
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=100)
    return path


def write_all(out: Path, kept: dict, duration: float) -> list[str]:
    """Write every figure the kept runs allow; returns the file names."""
    out = Path(out)
    written = [fig1_drift(out / 'fig1_drift.png').name]
    l1, l2 = load_config()['plant_node']['L1'], load_config()['plant_node']['L2']
    if ('I', 'RFNN_WDFO') in kept:
        figures.fig7(run_data(kept[('I', 'RFNN_WDFO')]), out / 'fig7.png', L1=l1, L2=l2,
                     true_params=run_true_parameters(kept[('I', 'RFNN_WDFO')]),
                     title='Fig. 7: RFNN_WDFO, Case I (measurable y2-driven laws)')
        written.append('fig7.png')
        oracle = simulate('I', 'RFNN_WDFO', duration,
                          overrides={'controller_node': {'friction_adaptation': 'oracle'}})
        figures.fig7(run_data(oracle), out / 'fig7_oracle.png', L1=l1, L2=l2,
                     true_params=run_true_parameters(oracle),
                     title='Fig. 7 with the printed T~f-driven friction laws '
                           '(simulation-only oracle)')
        written.append('fig7_oracle.png')
    controllers = [c for c in ('RFNN', 'RFNN_WFO', 'RFNN_WDO', 'RFNN_WDFO') if ('I', c) in kept]
    if controllers:
        errs = {c: (kept[('I', c)].t, kept[('I', c)].error()) for c in controllers}
        figures.fig_errors_overlay(errs, out / 'fig8_errors.png',
                                   title='Fig. 8: tracking errors of the four controllers, Case I')
        us = {c: (kept[('I', c)].t, kept[('I', c)]['u_1'], kept[('I', c)]['tau_1'])
              for c in controllers}
        figures.fig_u_vs_tau(us, out / 'fig8_u_tau.png', joint=1,
                             title='Fig. 8: u1 against τ1 (after the deadzone), Case I')
        written += ['fig8_errors.png', 'fig8_u_tau.png']
    if ('II', 'RFNN_WDFO') in kept:
        figures.fig7(run_data(kept[('II', 'RFNN_WDFO')]), out / 'fig9.png', L1=l1, L2=l2,
                     true_params=run_true_parameters(kept[('II', 'RFNN_WDFO')]),
                     title='Fig. 9: RFNN_WDFO, Case II (friction and d1+ at 1.5 x nominal)')
        written.append('fig9.png')
    for case, name in (('III_i', 'fig10_iii_i'), ('III_ii', 'fig10_iii_ii')):
        runs = {c: kept[(case, c)] for c in ('RFNN', 'RFNN_WDFO') if (case, c) in kept}
        if not runs:
            continue
        events = case_events(case)
        figures.fig_errors_overlay({c: (r.t, r.error()) for c, r in runs.items()},
                                   out / f'{name}_errors.png', events=events,
                                   title='Fig. 10: tracking errors, Case '
                                         f"{case.replace('_', ' ')}")
        figures.fig_overlay({c: (r.t, [[a, b] for a, b in zip(r['u_r_1'], r['u_r_2'])])
                             for c, r in runs.items()}, out / f'{name}_ur.png',
                            ylabels=('robust term u_r, joint 1', 'robust term u_r, joint 2'),
                            unit='Nm', events=events,
                            title=f"Fig. 10: robust control input, Case {case.replace('_', ' ')}")
        written += [f'{name}_errors.png', f'{name}_ur.png']
    if ('constrained', 'RFNN_WDFO') in kept:
        fig12(kept[('constrained', 'RFNN_WDFO')], out / 'fig12.png')
        written.append('fig12.png')
    runs = {c: kept[('constrained', c)] for c in ('PD', 'RFNN', 'RFNN_WDFO')
            if ('constrained', c) in kept}
    if runs:
        fig13(runs, out / 'fig13.png')
        written.append('fig13.png')
    return written
