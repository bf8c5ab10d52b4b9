"""
The paper's figures from in-process runs: Figs. 1 (drift), 7, 8, 9, 10, 12, 13.

Drawn by the functions of :mod:`.figures` that draw a recording's report, with the true
values and case events of :mod:`.metrics` as a bag report's, so a bag and an in-process
run look alike; :func:`write_all` writes them and their captions for reproduce's page.
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from . import figures
from . import metrics
from . import style
from ..core import friction as fr
from ..core.control.registry import PD, RFNN, RFNN_WDFO
from ..core.params import load_cases, load_config
from ..core.simulation import rms, simulate

TABLE3 = metrics.PAPER_TABLE3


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


DRIFT_PLANT = {'sigma0': 775.0, 'sigma1': 20.8, 'sigma2': 32.0, 'Ts': 25.1, 'Tc': 20.7,
               'qdot_s': 0.13, 'a': 0.3, 'z_ba_ratio': 0.5}


def drift_runs(seconds: float = 10.0) -> dict:
    """Return {model: (t, x, u, f)}: bias + oscillation below breakaway, per friction model."""
    def torque(t):
        return 3.0 + 5.0 * math.sin(2.0 * math.pi * t)

    return {name: fr.simulate_block(fr.JointFriction(**DRIFT_PLANT, model=model), 1.0, torque,
                                    seconds)
            for name, model in (('LuGre', fr.LUGRE), ('elasto-plastic', fr.ELASTO_PLASTIC))}


def fig1_drift(path, seconds: float = 10.0, runs: dict | None = None) -> Path:
    """Draw Fig. 1: bias + oscillation below breakaway; LuGre creeps, elasto-plastic does not."""
    runs = runs or drift_runs(seconds)
    fig, ax = style.new_figure(2, 2, width=12, row_height=3.8,
                               title='Fig. 1: drift under a bias below breakaway')
    t, _, u, _ = runs['LuGre']
    ax[0, 0].plot(t, u, color='k', linewidth=style.LINE_WIDTH)
    style.finish(ax[0, 0], '(a) applied torque 3 + 5 sin(2πt) N·m', ylabel='N·m')
    for i, name in enumerate(('LuGre', 'elasto-plastic')):
        t, x, u, _ = runs[name]
        ax[0, 1].plot(t, [1e3 * v for v in x], color=style.color(i), label=name,
                      linewidth=style.LINE_WIDTH)
        axis = ax[1, i]
        axis.plot([1e3 * v for v in x], u, color=style.color(i), linewidth=style.LINE_WIDTH)
        style.finish(axis, f"({'cd'[i]}) torque against displacement, {name}",
                     xlabel='displacement (mrad)', ylabel='N·m')
    style.finish(ax[0, 1], '(b) displacement: LuGre drifts, elasto-plastic does not',
                 ylabel='mrad')
    return style.save(fig, path)


def constrained_data(result) -> dict:
    """Return a constrained run in the joint-suffixed names of the figure panels."""
    d = result.signals
    return {'t': result.t, 'q_1': d['s'], 'qref_1': d['sref'],
            'sigma0_hat_1': d['sigma0_hat'], 'sigma3_hat_1': d['sigma3_hat'],
            'sigma4_hat_1': d['sigma4_hat'], 'a_hat_1': d['a_hat'],
            'z_1': d['z'], 'z_hat_1': d['z_hat'], 'Tf_1': d['Ff'], 'Tf_hat_1': d['Ff_hat'],
            'd_plus_hat_1': d['d_plus_hat_1'], 'u_1': d['u_1'], 'tau_d_1': d['tau_d_1'],
            'tau_1': d['tau_1']}


def fig12(result, path) -> Path:
    """Fig. 12 (a-i): the constrained RFNN_WDFO run (one coordinate: the position on the line)."""
    p = load_config()['plant_node']
    s0, s1, s2 = p['contact_sigma0'], p['contact_sigma1'], p['contact_sigma2']
    data = constrained_data(result)
    fig, ax = style.new_figure(3, 3, width=15, row_height=4.0,
                               title='Fig. 12: constrained RFNN_WDFO (end effector on y = 1 m)')
    ax = ax.ravel()
    ax[0].plot(data['t'], data['qref_1'], 'k--', label='$s_d$', linewidth=style.LINE_WIDTH)
    ax[0].plot(data['t'], data['q_1'], color=style.color(0), label='$s$',
               linewidth=style.LINE_WIDTH)
    style.finish(ax[0], 'position along the line', ylabel='m')
    for a, base, label, true, unit, what in (
            (ax[1], 'sigma0_hat', r'$\hat\sigma_0$', s0, 'N/m', 'contact stiffness'),
            (ax[2], 'sigma3_hat', r'$\hat\sigma_3$', s0 * s1, None, r'$\sigma_0\sigma_1$'),
            (ax[3], 'sigma4_hat', r'$\hat\sigma_4$', s1 + s2, 'N·s/m', r'$\sigma_1 + \sigma_2$'),
            (ax[4], 'a_hat', r'$\hat a$', p['contact_a'], None, 'adhesion')):
        figures.panel_estimate(a, data, base, label, (true, None), unit=unit,
                               title=f'{label} ({what}) of the line contact')
    figures.panel_true_vs_hat(ax[5], data, 'z', 'z_hat', r'$\bar z$', unit='m',
                              title=r'bristle state $\bar z$ and its estimate')
    figures.panel_true_vs_hat(ax[6], data, 'Tf', 'Tf_hat', '$F_f$', unit='N',
                              title='contact friction $F_f$ and its estimate')
    figures.panel_estimate(ax[7], data, 'd_plus_hat', r'$\hat d^+$',
                           (p['deadzone_plus'][0], None), unit='N·m',
                           title=r'$\hat d^+$ of joint 1 (deadzone width)')
    figures.panel_u_vs_tau(ax[8], data, 1)
    for a, letter in zip(ax, 'abcdefghi'):
        style.letter(a, letter)
    return style.save(fig, path)


def fig13(runs: dict, path) -> Path:
    """Fig. 13: |s_d − s| of PD, RFNN, RFNN_WDFO with the torque of each joint under it."""
    fig, ax = style.new_figure(3, 1, sharex=True, row_height=2.8,
                               title='Fig. 13: constrained PD, RFNN and RFNN_WDFO')
    ax = ax[:, 0]
    errs = [r['y1'] for r in runs.values()]
    log = style.spans_decades(*errs)
    for i, (name, r) in enumerate(runs.items()):
        c = style.color(i)
        style.plot_error(ax[0], r.t, r['y1'], log, color=c, label=name)
        for j in (1, 2):
            ax[j].plot(r.t, r[f'tau_d_{j}'], color=c, linewidth=0.9, label=name)
            ax[j].plot(r.t, r[f'tau_{j}'], '--', color=c, linewidth=0.9)
    if log:
        style.set_log_limits(ax[0], *errs)
    style.finish(ax[0], '(a) |position-tracking error| $|s_d - s|$' if log
                 else '(a) position-tracking error $s_d - s$', ylabel='m')
    for j in (1, 2):
        style.finish(ax[j], f'({"bc"[j - 1]}) torque of joint {j} ({figures.TORQUE_KEY})',
                     ylabel='N·m')
    style.label_time(ax[:, None])
    return style.save(fig, path)


def _rms2(r) -> list:
    e = r.error()
    return [rms(e[:, i]) if np.all(np.isfinite(e[:, i])) else math.nan for i in range(2)]


def _pair(v) -> str:
    return ' / '.join(f'{x:.3g}' for x in v) + ' rad'


def _torques(r):
    return (r.t, np.stack([r['tau_d_1'], r['tau_d_2']], axis=1),
            np.stack([r['tau_1'], r['tau_2']], axis=1))


def write_all(out: Path, kept: dict, duration: float, progress=None) -> list:
    """
    Write every figure the kept runs allow.

    Parameters
    ----------
    out : pathlib.Path
        The directory.
    kept : dict
        {(case, controller): SimResult}.
    duration : float
        Simulated seconds per run (the oracle run of Fig. 7 is this long).
    progress : callable, optional
        Called with the name of each group of figures when it is done.

    Returns
    -------
    list of dict
        One per figure: ``file``, ``paper_figure`` (its number in the paper),
        ``caption`` (what to look at), ``paper`` (the paper's value or claim),
        ``ours`` (our value), ``skipped`` (panels left out, with the reason).

    """
    out = Path(out)
    written = []
    for fn in FIGURE_GROUPS:
        written += fn(out, kept, duration)
        if progress:
            progress(fn.__name__.strip('_'))
    return written


def _fig1(out, kept, duration):
    runs = drift_runs()
    fig1_drift(out / 'fig1_drift.png', runs=runs)
    drift = {k: 1e3 * abs(v[1][-1] - v[1][0]) for k, v in runs.items()}
    return [{'file': 'fig1_drift.png', 'paper_figure': 'Fig. 1',
             'caption': '**Drift below breakaway.** A bias of 3 N·m plus a 5 N·m oscillation, '
                        'under the breakaway torque: (b) the LuGre displacement creeps on '
                        'while the elasto-plastic one stays bounded; (c, d) the hysteresis '
                        'loops.',
             'paper': 'LuGre drifts, elasto-plastic does not (no number printed)',
             'ours': f"after 10 s: LuGre moved {drift['LuGre']:.3g} mrad, elasto-plastic "
                     f"{drift['elasto-plastic']:.3g} mrad", 'skipped': []}]


def _fig7_of(r, path, title) -> list:
    """Draw Fig. 7's panels of run ``r`` (the configured link lengths); return those skipped."""
    p, skipped = load_config()['plant_node'], []
    figures.fig7({**r.signals, 't': r.t}, path, L1=p['L1'], L2=p['L2'],
                 true_params=run_true_parameters(r), title=title, skipped=skipped)
    return skipped


def _fig7s(out, kept, duration):
    if ('I', RFNN_WDFO) not in kept:
        return []
    r = kept[('I', RFNN_WDFO)]
    sk = _fig7_of(r, out / 'fig7.png', 'Fig. 7: RFNN_WDFO, Case I (measurable y2-driven laws)')
    oracle = simulate('I', RFNN_WDFO, duration,
                      overrides={'controller_node': {'friction_adaptation': 'oracle'}})
    sk_o = _fig7_of(oracle, out / 'fig7_oracle.png',
                    'Fig. 7 with the printed T~f-driven friction laws (simulation-only oracle)')
    s0 = [oracle[f'sigma0_hat_{j}'][-1] for j in (1, 2)]
    return [{'file': 'fig7.png', 'paper_figure': 'Fig. 7 (a)–(l)',
             'caption': '**RFNN_WDFO, Case I.** (a, b) the joints on their references, (c) '
                        '|error| on a log axis: the start-up transient, then bursts where u '
                        'changes sign; (e–h) the friction estimates stay near their start '
                        '(dashed: the true values); (k) d̂1+ rises to the deadzone width; '
                        '(l) u1, the commanded τd1 and the applied τ1.',
             'paper': f'Table 3 RMS {_pair(TABLE3[RFNN_WDFO])}',
             'ours': f'RMS {_pair(_rms2(r))}', 'skipped': sk},
            {'file': 'fig7_oracle.png', 'paper_figure': 'Fig. 7 (e)–(j), the printed laws',
             'caption': "**The paper's T̃f-driven friction laws** (simulation only: they need "
                        'the true friction): with them σ̂0 and σ̂4 move toward their true values.',
             'paper': 'σ̂0 converges toward σ0 (775 / 523 N·m/rad, Table 2)',
             'ours': f'σ̂0 ends at {s0[0]:.4g} / {s0[1]:.4g} N·m/rad; RMS {_pair(_rms2(oracle))}',
             'skipped': sk_o}]


def _fig8(out, kept, duration):
    ctrls = [c for c in TABLE3 if ('I', c) in kept]
    if not ctrls:
        return []
    runs = {c: kept[('I', c)] for c in ctrls}
    sk = []
    figures.fig_errors_overlay({c: (r.t, r.error()) for c, r in runs.items()},
                               out / 'fig8_errors.png', skipped=sk,
                               torques={c: _torques(r) for c, r in runs.items()},
                               title='Fig. 8: tracking errors and torque, four controllers, '
                                     'Case I')
    figures.fig_u_vs_tau({c: (r.t, r['u_1'], r['tau_1']) for c, r in runs.items()},
                         out / 'fig8_u_tau.png', joint=1,
                         title='Fig. 8: u1 against τ1 (after the deadzone), Case I')
    paper = '; '.join(f'{c} {_pair(TABLE3[c])}' for c in ctrls)
    ours = '; '.join(f'{c} {_pair(_rms2(r))}' for c, r in runs.items())
    d1 = {c: r['d_plus_hat_1'][-1] for c, r in runs.items()}
    return [{'file': 'fig8_errors.png', 'paper_figure': 'Fig. 8 (a, b)',
             'caption': '**The four controllers, Case I.** |error| per joint on a log axis — '
                        'the controllers separate after the transient, where a linear axis shows '
                        'zero — then the torque of each joint, commanded (solid) and applied '
                        '(dashed).', 'paper': f'Table 3 RMS: {paper}', 'ours': f'RMS: {ours}',
             'skipped': sk},
            {'file': 'fig8_u_tau.png', 'paper_figure': 'Fig. 8 (c, d)',
             'caption': '**u1 against τ1.** Without a deadzone estimator (RFNN, RFNN_WFO) u1 '
                        'itself carries the offset; with one, the pre-compensation d̂1+ does.',
             'paper': 'd1+ = 60.5 N·m (Table 2): the gap between u1 and τ1 with compensation',
             'ours': 'd̂1+ at the end: ' + ', '.join(f'{c} {v:.3g} N·m' for c, v in d1.items()),
             'skipped': []}]


def _fig9(out, kept, duration):
    if ('II', RFNN_WDFO) not in kept:
        return []
    r = kept[('II', RFNN_WDFO)]
    sk = _fig7_of(r, out / 'fig9.png',
                  'Fig. 9: RFNN_WDFO, Case II (friction and d1+ at 1.5 x nominal)')
    ours = f'RMS {_pair(_rms2(r))}'
    if ('I', RFNN_WDFO) in kept:
        one = _rms2(kept[('I', RFNN_WDFO)])
        ours += ' (' + ' / '.join(f'{a / b:.2g}×' for a, b in zip(_rms2(r), one)) + ' Case I)'
    return [{'file': 'fig9.png', 'paper_figure': 'Fig. 9',
             'caption': '**Case II**: friction and d1+ at 1.5× nominal, the controller not told. '
                        'The dashed true values move up; d̂1+ follows the wider deadzone.',
             'paper': 'tracking as good as Case I (no number printed)', 'ours': ours,
             'skipped': sk}]


def _fig10(out, kept, duration):
    written = []
    for case, name in (('III_i', 'fig10_iii_i'), ('III_ii', 'fig10_iii_ii')):
        runs = {c: kept[(case, c)] for c in (RFNN, RFNN_WDFO) if (case, c) in kept}
        if not runs:
            continue
        events = case_events(case)
        label = case.replace('_', ' ')
        sk = []
        figures.fig_errors_overlay({c: (r.t, r.error()) for c, r in runs.items()},
                                   out / f'{name}_errors.png', events=events, skipped=sk,
                                   torques={c: _torques(r) for c, r in runs.items()},
                                   title=f'Fig. 10: tracking errors and torque, Case {label}')
        sk_r = []
        p = figures.fig_overlay({c: (r.t, np.stack([r['u_r_1'], r['u_r_2']], axis=1))
                                 for c, r in runs.items()}, out / f'{name}_ur.png',
                                ylabels=('robust term $u_{r1}$', 'robust term $u_{r2}$'),
                                unit='N·m', events=events, skipped=sk_r,
                                title=f'Fig. 10: robust control input, Case {label}')
        what = ('a 2500 N·m one-sample impulse on link 2 at 1 s, m2 × 20 from 3 s'
                if case == 'III_i' else 'T_L2 = 10 sin(2.5 t) N·m throughout')
        ours = '; '.join(f'{c} RMS {_pair(_rms2(r))}' for c, r in runs.items())
        written.append({'file': f'{name}_errors.png', 'paper_figure': 'Fig. 10 (a)–(d)',
                        'caption': f'**Case {label}** ({what}; dotted lines: the instants): '
                                   'the error jumps at each disturbance and recovers; the '
                                   'torque shows the loop answering it.',
                        'paper': 'recovers within a fraction of a second (no RMS printed)',
                        'ours': ours, 'skipped': sk})
        if p is not None or sk_r:
            written.append({'file': f'{name}_ur.png' if p is not None else None,
                            'paper_figure': 'Fig. 10 (e, f)',
                            'caption': f'**Robust term u_r, Case {label}**: it answers the '
                                       'disturbance the network has not learnt.',
                            'paper': 'u_r bounded, active at the disturbances', 'ours': '',
                            'skipped': sk_r})
    return written


def _fig12_13(out, kept, duration):
    written = []
    if ('constrained', RFNN_WDFO) in kept:
        r = kept[('constrained', RFNN_WDFO)]
        fig12(r, out / 'fig12.png')
        written.append({'file': 'fig12.png', 'paper_figure': 'Fig. 12 (a)–(i)',
                        'caption': '**Constrained RFNN_WDFO**: the end effector slides on '
                                   'y = 1 m; one coordinate, the position s along the line, '
                                   'and the contact friction estimates (true values dashed).',
                        'paper': 'tracking along the line with the estimates bounded '
                                 '(no number printed)',
                        'ours': f"RMS s_d − s {rms(r['y1']):.3g} m", 'skipped': []})
    runs = {c: kept[('constrained', c)] for c in (PD, RFNN, RFNN_WDFO)
            if ('constrained', c) in kept}
    if runs:
        fig13(runs, out / 'fig13.png')
        written.append({'file': 'fig13.png', 'paper_figure': 'Fig. 13',
                        'caption': '**Constrained PD, RFNN, RFNN_WDFO**: |s_d − s| on a log '
                                   'axis, then the torque of each joint.',
                        'paper': 'RFNN_WDFO tracks best, then RFNN, then PD (no number printed)',
                        'ours': '; '.join(f"{c} {rms(r['y1']):.3g} m" for c, r in runs.items()),
                        'skipped': []})
    return written


FIGURE_GROUPS = (_fig1, _fig7s, _fig8, _fig9, _fig10, _fig12_13)
