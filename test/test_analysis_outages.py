"""`rfnn analyze` lists every outage of a run: the plant's reports and the silences in the bag."""
import json
from pathlib import Path

from analysis_support import bag, run
import numpy as np
import pytest

from rfnn_control.analysis.report import analyze_recording
from rfnn_control.bag.reader import open_raw, read_bag, TOPICS, typestore
from rfnn_control.bag.writer import Messages, write_bag
from rfnn_control.interfaces import COMMANDS, DIAGNOSTICS

DT_NS = 1_000_000          # the cached runs' step (config/paper.yaml dt = 1 ms)
GAPS = ((100, 160), (250, 350))    # steps whose commands the bag lacks (61 and 101 ms silences)
OUTAGE_1 = ('0.061 s without commands (tripped at k=150), '
            'the arm moved at most 1.25 mrad from there')
OUTAGE_2 = ('0.101 s without commands (tripped at k=300), '
            'the arm moved at most 3.50 mrad from there')


def _diagnostics(trips_at):
    """Return /plant/diagnostics messages every 50 steps: {k: (watchdog_trips, last_outage)}."""
    mk = Messages()
    trips, last, out = 0, 'none', []
    for k in range(0, 400, 50):
        trips, last = trips_at.get(k, (trips, last))
        msg = mk.diagnostics(k * DT_NS, 'plant_node', {
            'mode': 'free-running', 'watchdog_trips': trips, 'last_outage': last})
        out.append((k * DT_NS + 7000, 'diagnostic_msgs/msg/DiagnosticArray', msg))
    return out


def _outage_bag(tmp_path, trips_at, gaps=GAPS) -> Path:
    """Write the cached run with these diagnostics, then drop the commands of ``gaps``."""
    full = write_bag(run(), tmp_path / 'full', topics=set(TOPICS) - {DIAGNOSTICS},
                     extra_topics={DIAGNOSTICS: _diagnostics(trips_at)})
    from mcap.writer import Writer
    raw, ts = open_raw(full), typestore()
    dst = tmp_path / 'outages.mcap'
    with open(dst, 'wb') as f:
        w = Writer(f)
        w.start(profile='ros2', library='rfnn tests')
        ch = {}
        for topic, mtype in raw.topic_types.items():
            sid = w.register_schema(mtype, 'ros2msg',
                                    ts.generate_msgdef(mtype, ros_version=2)[0].encode())
            ch[topic] = w.register_channel(topic, 'cdr', sid)
        for topic, _, t, data in raw.messages:
            if topic == COMMANDS and any(a * DT_NS <= t < b * DT_NS for a, b in gaps):
                continue
            w.add_message(ch[topic], t, data, t)
        w.finish()
    return dst


def _analyze(path, tmp_path):
    out = tmp_path / 'report'
    analyze_recording(read_bag(path), out, draw=False)
    metrics = json.loads((out / 'metrics.json').read_text())
    return metrics['timing']['outages'], (out / 'report.md').read_text()


def test_two_outages_listed_from_diagnostics_and_bag(tmp_path):
    og, md = _analyze(_outage_bag(tmp_path, {200: (1, OUTAGE_1), 350: (2, OUTAGE_2)}), tmp_path)
    rows = og['diagnostics']['rows']
    assert og['count'] == 2 and og['diagnostics']['trips'] == 2
    assert og['diagnostics']['missed'] == 0
    assert [(r['tripped_at_k'], r['length_s'], r['max_excursion_mrad']) for r in rows] == [
        (150, 0.061, 1.25), (300, 0.101, 3.5)]
    assert rows[0]['tripped_at_t_s'] == pytest.approx(0.150)
    assert [r['reported_at_s'] for r in rows] == pytest.approx([0.2, 0.35])
    # the bag: the commands fall silent after k = a-1 and come back at k = b
    gaps = og['command_gaps']
    assert [(g['last_command_k'], g['resumed_at_k']) for g in gaps] == [(99, 160), (249, 350)]
    assert [g['length_s'] for g in gaps] == pytest.approx([0.061, 0.101])
    q = run().signals
    for g, (a, b) in zip(gaps, GAPS):
        for i, name in enumerate(('q_1', 'q_2')):
            want = np.max(np.abs(q[name][a - 1:b + 1] - q[name][a - 1])) * 1e3
            assert g['max_excursion_mrad'][i] == pytest.approx(want, rel=1e-9)
    # the plant's rows joined with the bag's view of the same silence
    assert [r['resumed_at_k'] for r in rows] == [160, 350]
    assert [r['resumed_at_t_s'] for r in rows] == pytest.approx([0.16, 0.35])
    assert [r['excursion_per_joint_mrad'] for r in rows] == [g['max_excursion_mrad'] for g in gaps]
    assert '### Outages (2)' in md
    assert '| 1 | 0.150 / 150 | 0.061 | 1.25 | ' in md
    assert ' | 0.350 / 350 | 0.350 |' in md and ' | 0.160 / 160 | 0.200 |' in md
    assert '| 2 | 249 | 0.101 |' in md and 'not described' not in md


def test_outages_between_diagnostics_are_said_missed(tmp_path):
    og, md = _analyze(_outage_bag(tmp_path, {350: (2, OUTAGE_2)}), tmp_path)
    assert og['diagnostics']['missed'] == 1 and len(og['diagnostics']['rows']) == 1
    assert og['count'] == 2
    assert '1 outage(s) counted by `watchdog_trips` are not described' in md


def test_run_without_outage_says_none(tmp_path):
    out = tmp_path / 'report'
    m = analyze_recording(read_bag(bag()), out, draw=False)
    og = m['timing']['outages']
    assert og['count'] == 0 and og['command_gaps'] == [] and og['diagnostics']['rows'] == []
    assert '### Outages (0)' in (out / 'report.md').read_text()
    assert 'None: watchdog_trips not reported, no silence of the commands over 50 ms.' in (
        out / 'report.md').read_text()


def test_parses_the_plant_own_outage_text(tmp_path):
    # the text as the free-running stepper writes it (ros/plant/stepping.py), not a copy
    from types import SimpleNamespace

    from rfnn_control.ros.plant.stats import LoopStats
    from rfnn_control.ros.plant.stepping import FreeRunningStepper
    from ros_support import FakeClock
    clock = FakeClock(100.0)
    fake = SimpleNamespace(_outage=[1651, 98.5, 5.27e-3], stats=LoopStats(), clock=clock)
    FreeRunningStepper._outage_end(fake)
    text = fake.stats.last_outage
    og, md = _analyze(_outage_bag(tmp_path, {200: (1, text)}, gaps=()), tmp_path)
    (row,) = og['diagnostics']['rows']
    assert row['tripped_at_k'] == 1651 and row['max_excursion_mrad'] == 5.27
    assert row['length_s'] == 1.5 and og['command_gaps'] == [] and og['count'] == 1
    assert 'resumed_at_k' not in row and 'unparsed' not in md
