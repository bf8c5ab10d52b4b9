"""
Check rfnn analyze / compare on bags written from in-process runs.

The same numbers as in-process, and two independent readers agree.
"""
import json
import re

from analysis_support import bag, mcap_of, rewrite_mcap, run
import numpy as np
import pytest
from rfnn_control.analysis import figures, report as analysis
from rfnn_control.bag.reader import open_raw, read_bag, TOPICS, typestore
from rfnn_control.core.control.backstepping import SIGNAL_NAMES
from rfnn_control.core.simulation import rms
from rfnn_control.tools.cli import main


def test_bag_arrays_are_the_in_process_signals_bit_for_bit():
    res, rec = run(), read_bag(bag())
    assert rec.status == 'complete' and not rec.missing and not rec.notes
    assert np.array_equal(rec.k, np.arange(len(res.t)))
    assert np.array_equal(rec.t, res.t)
    for name in ('q_1', 'q_2', 'qd_1', 'qd_2', 'qref_1', 'qref_2', 'qdref_2', 'qddref_1',
                 'xref', 'yref', 'z_1', 'z_2', 'Tf_1', 'Tf_2', 'TL_2', *SIGNAL_NAMES):
        assert np.array_equal(rec.data[name], res[name]), name
    # /joint_states effort at k is the torque over step k-1 -> k: shifted back onto row k-1
    for j in (1, 2):
        assert np.array_equal(rec.data[f'tau_{j}'][:-1], res[f'tau_{j}'][:-1])
        assert np.isnan(rec.data[f'tau_{j}'][-1])
        assert np.array_equal(rec.data[f'cmd_{j}'], res[f'tau_d_{j}'])
    assert rec.metadata['case'] == 'I' and rec.metadata['controller'] == 'RFNN_WDFO'


def test_metrics_from_the_bag_equal_the_in_process_numbers_exactly():
    res, rec = run(), read_bag(bag())
    kw = {'transient': 0.1,
          'true_params': analysis.true_parameters(res.settings['config'], {})[0],
          'controller': 'RFNN_WDFO'}
    from_bag = analysis.compute_metrics(analysis.recording_data(rec), **kw)
    in_process = analysis.compute_metrics(analysis.sim_data(res), **kw)
    assert from_bag == in_process
    e = res.error()
    for j in (1, 2):
        m = from_bag['tracking'][f'joint{j}']
        assert m['rms'] == rms(e[:, j - 1])
        assert m['max_abs'] == float(np.max(np.abs(e[:, j - 1])))
        assert m['rms_after_transient'] == rms(e[100:, j - 1])
    peak = float(np.max(np.abs(res['tau_d_1'])))
    assert from_bag['effort']['commanded']['joint1']['peak'] == peak
    assert from_bag['effort']['applied']['joint1']['rms'] == rms(res['tau_1'][:-1])
    assert from_bag['estimates']['sigma0_hat_1']['true'] == 775.0
    assert from_bag['estimates']['d_plus_hat_1']['true'] == 60.5
    assert from_bag['estimates']['z_hat_1']['rms_error'] == rms(res['z_hat_1'] - res['z_1'])


def _plain(x):
    """Return rosbags dataclasses and mcap_ros2 namespaces as comparable plain values."""
    if isinstance(x, (str, bytes, bool, int, float)) or x is None:
        return x
    if isinstance(x, np.ndarray):
        return [_plain(v) for v in x.tolist()]
    if isinstance(x, (list, tuple)):
        return [_plain(v) for v in x]
    if isinstance(x, np.generic):
        return x.item()
    fields = getattr(x, '__dataclass_fields__', None)
    names = list(fields) if fields else list(getattr(x, '__slots__', None) or vars(x))
    return {n: _plain(getattr(x, n)) for n in names
            # skip rosbags' constants (OK, WARN ...)
            if not n.startswith('_') and not n.isupper()}


@pytest.mark.parametrize('which', ['rosbags_writer', 'mcap_writer'])
def test_an_independent_reader_sees_the_same_messages(tmp_path, which):
    """Compare mcap + mcap_ros2 (their own CDR decoder) with rosbags' reader and typestore."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    path = (mcap_of(bag()) if which == 'rosbags_writer'
            else rewrite_mcap(bag(), tmp_path / 'b.mcap'))
    raw = open_raw(path)
    ts = typestore()
    ours = [(t, lt, _plain(ts.deserialize_cdr(d, ty))) for t, ty, lt, d in raw.messages]
    with open(path, 'rb') as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        theirs = [(c.topic, m.log_time, _plain(dec))
                  for _, c, m, dec in reader.iter_decoded_messages()]
    assert len(ours) == len(theirs) > 0
    key = lambda x: (x[1], x[0])   # noqa: E731 - same log time on one topic never happens here
    ours.sort(key=key)
    theirs.sort(key=key)
    counts = {}
    for a, b in zip(ours, theirs):
        assert a[:2] == b[:2]
        assert a[2] == b[2], a[0]
        counts[a[0]] = counts.get(a[0], 0) + 1
    assert counts == read_bag(path).counts
    assert set(counts) == set(TOPICS)


def test_analyze_cli_writes_metrics_and_a_report_with_existing_figures(tmp_path, capsys):
    out = tmp_path / 'out'
    assert main(['analyze', str(bag()), '--out', str(out), '--transient', '0.1',
                 '--check-sim']) == 0
    printed = capsys.readouterr().out
    assert str(out / 'report.md') in printed
    m = json.loads((out / 'metrics.json').read_text(), parse_constant=lambda c: pytest.fail(c))
    e = run().error()
    assert m['tracking']['joint1']['rms'] == rms(e[:, 0])        # through JSON, still exact
    assert m['tracking']['joint2']['max_abs'] == float(np.max(np.abs(e[:, 1])))
    assert m['check_sim']['identical'] is True
    assert m['run']['controller'] == 'RFNN_WDFO' and m['run']['case'] == 'I'
    assert m['timing']['joint_states']['missing_steps'] == 0
    assert m['timing']['joint_states']['rate_sim_hz'] == pytest.approx(1000.0)
    assert m['timing']['messages_per_topic']['/joint_states'] == len(e)
    assert m['estimates']['sigma3_hat_1']['true'] == pytest.approx(775.0 * 20.8)
    report = (out / 'report.md').read_text()
    images = re.findall(r'!\[[^\]]*\]\(([^)]+)\)', report)
    assert {'fig7.png', 'cartesian.png', 'errors.png'} <= set(images)
    for img in images:
        assert (out / img).stat().st_size > 10_000
    assert 'RFNN_WDFO' in report and 'identical' in report


def test_case_iii_instants_come_from_the_recording_and_are_marked(tmp_path):
    out = tmp_path / 'out'
    assert main(['analyze', str(bag('III_i', 'RFNN_WDFO', 1.05)), '--out', str(out)]) == 0
    m = json.loads((out / 'metrics.json').read_text())
    # the impulse; 3 s is past the end
    assert [e['t'] for e in m['run']['events']] == [1.0]
    assert any('t = 3 s' in n and 'outside the recording' in n for n in m['notes'])
    report = (out / 'report.md').read_text()
    assert 'disturbance instants' in report and 'impulse' in report


def test_case_given_on_the_command_line_when_the_bag_does_not_record_it(tmp_path):
    rec = read_bag(bag(metadata=False))
    assert rec.metadata == {}
    m = analysis.analyze_recording(rec, tmp_path / 'a', case='III_i', draw=False)
    assert m['run']['case'] == 'III_i' and '--case' in m['run']['case_source']
    # no parameters in the bag
    assert m['estimates']['sigma0_hat_1']['true'].startswith('unknown')
    assert m['run']['geometry']['source'].startswith('assumed')


def test_true_values_from_parameter_events(tmp_path):
    from rfnn_control.bag.writer import write_bag
    ts = typestore()
    T = ts.types
    config = run().settings['config']['plant_node']
    params = []
    for name in ('sigma0', 'sigma1', 'sigma2', 'a', 'deadzone_plus', 'deadzone_minus'):
        value = T['rcl_interfaces/msg/ParameterValue'](
            type=8, bool_value=False, integer_value=0, double_value=0.0, string_value='',
            byte_array_value=np.zeros(0, np.uint8), bool_array_value=np.zeros(0, bool),
            integer_array_value=np.zeros(0, np.int64),
            double_array_value=np.array(config[name], dtype=float), string_array_value=[])
        params.append(T['rcl_interfaces/msg/Parameter'](name=name, value=value))
    ev = T['rcl_interfaces/msg/ParameterEvent'](
        stamp=T['builtin_interfaces/msg/Time'](sec=0, nanosec=0), node='/plant_node',
        new_parameters=params, changed_parameters=[], deleted_parameters=[])
    path = write_bag(run(), tmp_path / 'pe', metadata=False,
                     extra_topics={'/parameter_events': [
                         (0, 'rcl_interfaces/msg/ParameterEvent', ev)]})
    rec = read_bag(path)
    assert rec.parameters['plant_node']['sigma0'] == [775.0, 523.0]
    m = analysis.analyze_recording(rec, tmp_path / 'a', draw=False)
    assert m['estimates']['sigma4_hat_2']['true'] == 12.0 + 5.0
    assert '/parameter_events' in m['run']['config_source']


def test_table3_reduction_rates_are_relative_to_the_first_run():
    rows = [{'rms_link1': 3.0e-3, 'rms_link2': 2.62e-4},
            {'rms_link1': 2.8e-3, 'rms_link2': 8.97e-6},
            {'rms_link1': 3.72e-4, 'rms_link2': 2.62e-4},
            {'rms_link1': 1.73e-4, 'rms_link2': 2.93e-6}]
    t = analysis.table3(rows)
    # the paper's row
    assert [round(r['reduction_link1_percent']) for r in t] == [100, 93, 12, 6]
    assert [round(r['reduction_link2_percent']) for r in t] == [100, 3, 100, 1]


def test_compare_cli_gives_table3_from_bags(tmp_path, capsys):
    bags = [bag('I', 'RFNN', 0.3), bag('I', 'RFNN_WDFO', 0.3), bag('I', 'RFNN_WDO', 0.3)]
    out = tmp_path / 'cmp'
    assert main(['compare', *map(str, bags), '--out', str(out), '--transient', '0.1']) == 0
    res = json.loads((out / 'compare.json').read_text())
    rows = res['table3']
    assert [r['label'] for r in rows] == ['RFNN', 'RFNN_WDFO', 'RFNN_WDO']
    for r, (c) in zip(rows, ('RFNN', 'RFNN_WDFO', 'RFNN_WDO')):
        e = run('I', c, 0.3).error()
        assert r['rms_link1'] == rms(e[:, 0]) and r['rms_link2'] == rms(e[:, 1])
        assert r['reduction_link1_percent'] == 100.0 * rms(e[:, 0]) / rows[0]['rms_link1']
    assert rows[0]['reduction_link1_percent'] == rows[0]['reduction_link2_percent'] == 100.0
    assert 'paper_table3' in res
    md = (out / 'compare.md').read_text()
    assert '| RFNN_WDFO | RFNN_WDFO | I |' in md
    for img in re.findall(r'!\[[^\]]*\]\(([^)]+)\)', md):
        assert (out / img).is_file()
    assert {'errors', 'u1_tau1', 'u_r'} <= set(res['figures'])


def test_compare_labels_cases_when_the_controller_is_the_same(tmp_path):
    recs = [read_bag(bag('I', 'RFNN_WDFO', 0.3)), read_bag(bag('III_ii', 'RFNN_WDFO', 0.3))]
    res = analysis.compare_recordings(recs, tmp_path / 'c')
    assert [r['label'] for r in res['table3']] == ['Case I', 'Case III_ii']
    assert 'paper_table3' not in res


def test_figures_take_in_process_data_and_tolerate_missing_signals(tmp_path):
    res = run()
    assert figures.fig7({**res.signals, 't': res.t}, tmp_path / 'a.png').stat().st_size > 10_000
    # only the state: every other panel says "not recorded" instead of failing
    assert figures.fig7({'t': res.t, 'q_1': res['q_1'], 'q_2': res['q_2']},
                        tmp_path / 'b.png').is_file()
    assert figures.fig_errors_overlay({'x': (res.t, res.error())}, tmp_path / 'c.png').is_file()
    assert figures.fig_u_vs_tau({'x': (res.t, res['u_1'], res['tau_1'])},
                                tmp_path / 'd.png').is_file()


def test_a_time_axis_comes_from_the_data_s_own_sample_period():
    from matplotlib.figure import Figure
    n, dt = 51, 2e-3
    q = np.linspace(0.0, 1.0, n)
    ax = Figure().subplots()
    figures.panel_tracking(ax, {'dt': dt, 'q_1': q, 'qref_1': q + 1e-3}, 1)
    assert all(line.get_xdata()[-1] == pytest.approx((n - 1) * dt) for line in ax.get_lines())
    with pytest.raises(ValueError, match="neither a time axis 't' nor a sample period 'dt'"):
        figures.panel_tracking(Figure().subplots(), {'q_1': q, 'qref_1': q}, 1)


@pytest.mark.parametrize('model', ['lugre', 'elasto_plastic_constant_alpha'])
def test_in_process_figures_and_bag_reports_draw_the_same_true_values(tmp_path, model):
    from rfnn_control.analysis import paper_figures
    from rfnn_control.bag.writer import write_bag
    from rfnn_control.core.simulation import simulate
    res = simulate('II', 'RFNN_WDFO', 0.01, overrides={'plant_node': {'friction_model': model}})
    in_process = paper_figures.run_true_parameters(res)
    rec = read_bag(write_bag(res, tmp_path / 'bag'))
    _, definition, _ = analysis.run_case(rec)
    assert in_process == analysis.true_parameters(analysis.run_config(rec)[0], definition)[0]
    p = res.settings['config']['plant_node']
    assert in_process['d_minus_hat'] == tuple(p['deadzone_minus'])
    assert in_process['sigma0_hat'] == tuple(1.5 * s for s in p['sigma0'])     # Case II
    # LuGre's α is 1 whatever the table says; the constant-α plant uses 1.5 a (Case II)
    expected_a = (1.0, 1.0) if model == 'lugre' else tuple(min(1.5 * a, 1.0) for a in p['a'])
    assert in_process['a_hat'] == expected_a
