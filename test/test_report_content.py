"""
What the report pages say, and how their figures and progress lines follow the rules.

Findings are made from the numbers they state (change the numbers, the sentence
changes) and cite docs sections that exist; Table 3's "reduction" is the
paper's; no raw dict or unexplained NaN; figures put errors that span decades
on a log axis, leave out panels with nothing to show and say why; intervals
are seeded and cover what they should; progress in a log is whole lines.
"""
from __future__ import annotations

import io
import os
from pathlib import Path
import re
import subprocess
import sys

from analysis_support import bag, run
from matplotlib.figure import Figure
import numpy as np
import pytest
from rfnn_control.analysis import figures, page, report, report_pages, stats, style
from rfnn_control.analysis.metrics import sim_data
from rfnn_control.bag.reader import read_bag
from rfnn_control.tools import progress
from rfnn_control.tools.experiments import reproduce
from rfnn_control.tools.study import study_report

ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture(scope='module')
def metrics(tmp_path_factory):
    out = tmp_path_factory.mktemp('m')
    return report.analyze_recording(read_bag(bag('I', 'RFNN_WDFO', 0.8)), out, transient=0.3,
                                    draw=False)


def _texts(findings):
    return [f.text for f in findings]


def test_a_finding_states_the_numbers_it_is_made_from(metrics):
    import copy
    e = metrics['tracking']['joint1']
    before = ' '.join(_texts(report_pages.analyze_findings(metrics)))
    assert f"{e['rms']:.3g} rad over the run" in before
    assert f"{e['rms_after_transient']:.3g} rad after t = 0.3 s" in before
    changed = copy.deepcopy(metrics)
    changed['tracking']['joint1']['rms'] = 4.56e-3
    after = ' '.join(_texts(report_pages.analyze_findings(changed)))
    assert '0.00456 rad over the run' in after and f"{e['rms']:.3g} rad over the run" not in after
    # against the paper's Table 3 (RFNN_WDFO, Case I): the factor follows the number
    assert f"{report_pages.factor(1.73e-4 / e['rms'])}× below the paper's 0.000173 rad" in before
    assert "26× above the paper's 0.000173 rad" in after


def test_the_estimate_findings_say_which_stayed_near_their_start(metrics):
    est = metrics['estimates']
    still = [k for k, v in est.items() if 'initial' in v and v['initial']
             and 0 < v['max_excursion'] <= 0.02 * abs(v['initial'])]
    assert still, est
    text = ' '.join(_texts(report_pages.analyze_findings(metrics)))
    assert f'{len(still)} of ' in text and 'stay within 2 % of their start' in text
    for k in still:
        assert report_pages._est_name(k) in text
        assert est[k]['note'].startswith('within ')


def test_every_docs_section_a_report_cites_exists():
    refs = {v for mod in (report_pages, reproduce, study_report) for k, v in vars(mod).items()
            if k.startswith('DOC_') and isinstance(v, str)}
    assert len(refs) >= 8
    for ref in refs:
        assert page.doc_section(ref) is not None, ref


def test_table3_reduction_is_the_papers_share_of_rfnn_error():
    paper = {c: {'rms_rad': list(v)} for c, v in reproduce.PAPER_TABLE3.items()}
    rows = dict(reproduce.table3_rows(paper))
    # MODEL.md, Table 3: link 1 100 / 93 / 12 / 6 %, link 2 100 / 3 / 100 / 1 %
    assert [round(rows[c][0]['paper_percent']) for c in rows] == [100, 93, 12, 6]
    assert [round(rows[c][1]['paper_percent']) for c in rows] == [100, 3, 100, 1]
    assert all(r['ours_percent'] == pytest.approx(r['paper_percent'])
               for links in rows.values() for r in links)
    md = reproduce.table3_markdown(paper)
    assert '% of RFNN' in md and 'reduction' in md
    assert '| RFNN_WFO | 0.0028 | 0.0028 | 93 % |' in md


def test_the_plants_report_reads_as_words_without_a_dict_or_an_unexplained_nan():
    latency = {'plant_node: loop/latency_run_p50_us': {'last': 230.0, 'max': None, 'mean': None},
               'plant_node: loop/latency_run_max_us': {'last': 32007.4, 'max': 32007.4,
                                                       'mean': 20921.15}}
    status = {'mode': 'lockstep', 'real_time_factor': '0', 'period_jitter_p50_us': 'nan',
              'latency_max_us': 'nan'}
    pd_ = {'count': 4, 'command_latency': latency, 'last_status': {'plant_node: loop': status}}
    text = '\n'.join(report_pages._diagnostics_lines(pd_, 'lockstep'))
    assert '{' not in text and not re.search(r'=\s*nan\b', text, re.I)
    assert 'period_jitter_p50_us = not measured (lockstep paces no period)' in text
    assert 'latency_max_us = not measured yet' in text
    assert 'real_time_factor = 0 (target: unpaced)' in text
    assert 'latency_run_p50 last 230, mean —, max —' in text


def test_fig7_leaves_out_the_panels_of_estimates_a_controller_does_not_adapt(tmp_path):
    skipped = []
    figures.fig7(sim_data(run('I', 'PD', 0.4)), tmp_path / 'pd.png', skipped=skipped)
    text = ' '.join(skipped)
    for letter in 'efgh':
        assert f'({letter})' in text
    assert 'does not adapt it' in text and '(a)' not in text and '(c)' not in text
    full = []
    figures.fig7(sim_data(run('I', 'RFNN_WDFO', 0.4)), tmp_path / 'wdfo.png', skipped=full)
    assert full == []
    from matplotlib.image import imread
    assert imread(tmp_path / 'pd.png').shape[0] < imread(tmp_path / 'wdfo.png').shape[0]


def test_an_overlay_of_zero_series_is_not_drawn_and_says_why(tmp_path):
    t = np.linspace(0, 1, 100)
    skipped = []
    assert figures.fig_overlay({'A': (t, np.zeros((100, 2)))}, tmp_path / 'z.png',
                               skipped=skipped) is None
    assert skipped == ['A: joint 1 is zero throughout; joint 2 is zero throughout']
    assert not (tmp_path / 'z.png').exists()
    skipped = []
    y = np.stack([np.sin(t), np.zeros(100)], axis=1)
    assert figures.fig_overlay({'A': (t, np.zeros((100, 2))), 'B': (t, y)}, tmp_path / 'b.png',
                               skipped=skipped).is_file()
    assert skipped == ['A: joint 1 is zero throughout; joint 2 is zero throughout']


def test_errors_that_span_decades_go_on_a_log_axis_and_t_only_under_the_last_axis():
    t = np.linspace(0, 1, 1000)
    ax = Figure().subplots()
    figures.panel_errors(ax, {'t': t, 'y1_1': 1e-3 * np.exp(-30 * t) + 1e-8 * np.sin(9 * t)})
    assert ax.get_yscale() == 'log'
    lo, hi = ax.get_ylim()
    assert lo > 1e-13 and hi > 1e-3        # the floor is the data's, not a zero's
    ax = Figure().subplots()
    figures.panel_errors(ax, {'t': t, 'y1_1': 1e-3 * np.sin(3 * t) + 2e-3})
    assert ax.get_yscale() == 'linear'
    fig, axes = style.new_figure(3, 1, sharex=True)
    for a in axes[:, 0]:
        style.finish(a, 'x')
    style.label_time(axes)
    assert [a.get_xlabel() for a in axes[:, 0]] == ['', '', 't (s)']


def test_a_legend_sits_above_the_curves():
    ax = Figure().subplots()
    t = np.linspace(0, 1, 50)
    ax.plot(t, t, label='a')
    ax.plot(t, 1 - t, label='b')
    style.finish(ax, 'x')
    assert ax.get_ylim()[1] > 1.1      # head room for one legend row above the data's top


def test_intervals_are_seeded_and_cover_the_statistic():
    rng = np.random.default_rng(1)
    x = rng.lognormal(size=300)
    a, b = stats.median_ci(x), stats.median_ci(x)
    assert (a.value, a.lo, a.hi) == (b.value, b.lo, b.hi)
    assert a.value == pytest.approx(np.median(x)) and a.lo < a.value < a.hi
    w = stats.win_rate_ci(x, x + 1)
    assert (w.value, w.lo, w.hi) == (1.0, 1.0, 1.0) and w.text() == '100 % [100, 100]'
    r, used, left = stats.paired_ratio_ci(2 * x, x)
    assert r.value == pytest.approx(2.0) and used == 300 and left == 0
    both = stats.paired_ratio_ci(np.array([np.inf, 1.0]), np.array([np.inf, 2.0]))
    assert both[0].value == 0.5 and both[2] == 1
    s = stats.share_ci([True] * 10 + [False] * 30)
    assert s.value == 0.25 and s.lo < 0.25 < s.hi


def test_progress_in_a_log_is_whole_lines_and_a_short_job_writes_none():
    buf = io.StringIO()
    with progress.Progress(3, 'job', 'runs', stream=buf, every=0) as p:
        for i in range(3):
            p.update(1, note=f'#{i}')
    lines = buf.getvalue().splitlines()
    assert '\r' not in buf.getvalue() and len(lines) == 4
    assert lines[0].startswith('job: 1/3 runs (33 %),') and lines[0].endswith('last: #0')
    assert re.match(r'job: 3 runs done in \d+ s$', lines[-1])
    quiet = io.StringIO()
    with progress.Progress(3, 'job', 'runs', stream=quiet, every=60) as p:
        p.update(3)
    assert quiet.getvalue() == ''


def test_rfnn_animate_writes_progress_lines_into_a_pipe(tmp_path):
    env = dict(os.environ, RFNN_PROGRESS_EVERY='0')
    proc = subprocess.run([sys.executable, '-m', 'rfnn_control.tools.cli', 'animate',
                           str(bag('I', 'RFNN_WDFO', 0.8)), '--out', str(tmp_path / 'a.gif'),
                           '--fps', '10', '--dpi', '20'], capture_output=True, text=True,
                          timeout=300, env=env)
    assert proc.returncode == 0, proc.stderr
    assert '\r' not in proc.stderr
    lines = [ln for ln in proc.stderr.splitlines() if ln.startswith('animate a.gif:')]
    assert len(lines) >= 3 and lines[-1].startswith('animate a.gif: 9 frames done in')


def test_a_spec_naming_a_pair_of_unknown_controllers_is_refused(tmp_path):
    from rfnn_control.tools.study.study_spec import load_spec, resolve, SpecError
    spec = tmp_path / 's.yaml'
    spec.write_text('name: s\nduration: 0.5\ncases: [I]\ncontrollers: [PD, RFNN]\n'
                    'report:\n  - {kind: win_rate, pairs: [[PD, RFNN_WDFO]]}\n')
    with pytest.raises(SpecError, match=r"pairs entry \['PD', 'RFNN_WDFO'\] must be two of"):
        resolve(load_spec(spec))


def test_installing_gives_no_unknown_option_warning():
    proc = subprocess.run([sys.executable, 'setup.py', '--name'], cwd=ROOT, capture_output=True,
                          text=True, timeout=120)
    assert proc.returncode == 0 and proc.stdout.strip().endswith('rfnn_control')
    assert 'Unknown distribution option' not in proc.stderr, proc.stderr


def test_make_demo_starts_from_an_empty_folder_and_ends_with_the_pages():
    # --no-print-directory: under `make test` (MAKELEVEL 1) make adds 'Entering directory' lines
    proc = subprocess.run(['make', '--no-print-directory', '-n', 'demo', 'OUT=runs/x'], cwd=ROOT,
                          capture_output=True, text=True, timeout=60)
    if proc.returncode != 0:
        pytest.skip(f'make -n demo: {proc.stderr.strip()[:200]}')
    cmds = [c for c in proc.stdout.splitlines() if 'rfnn ' in c or c.startswith('rm ')]
    assert cmds[0] == 'rm -rf -- "runs/x"'
    assert proc.stdout.rstrip().endswith('runs/x/reproduce/report.html"')


def test_every_figure_is_saved_through_the_one_style_module():
    offenders = []
    for path in (ROOT / 'rfnn_control').rglob('*.py'):
        if path.name == 'style.py':
            continue
        text = path.read_text(encoding='utf-8')
        if re.search(r'\.savefig\(|import matplotlib\.pyplot|from matplotlib import pyplot', text):
            offenders.append(str(path.relative_to(ROOT)))
    assert offenders == []
