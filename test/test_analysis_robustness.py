"""
Bags that are truncated, empty, foreign or missing topics.

Each gives clear messages, and what can be computed is.
"""
import json
import shutil

from analysis_support import bag, mcap_of, rewrite_mcap, run
import numpy as np
import pytest
from rfnn_control.analysis import metrics
from rfnn_control.bag.reader import BagError, read_bag, typestore
from rfnn_control.core.simulation import rms
from rfnn_control.tools.cli import main


def analyze(capsys, path, out, *extra, figures=False):
    rc = main(['analyze', str(path), '--out', str(out), *extra,
               *([] if figures else ['--no-figures'])])
    cap = capsys.readouterr()
    return rc, cap.out, cap.err


def assert_prefix_of_the_full_run(rec, names=('q_1', 'q_2', 'qref_1', 'y1_1', 'z_hat_1', 'Tf_1')):
    res = run()
    n = len(rec.k)
    assert 0 < n < len(res.t) and rec.k[0] == 0
    for name in names:
        a = rec.data[name]
        ok = np.isfinite(a)
        assert ok.sum() > 0.8 * n, name
        assert np.array_equal(a[ok], res[name][:n][ok]), name


def test_recorder_killed_no_metadata_yaml_and_the_mcap_cut_in_the_middle(tmp_path, capsys):
    killed = tmp_path / 'killed'
    killed.mkdir()
    data = mcap_of(bag()).read_bytes()
    (killed / 'killed_0.mcap').write_bytes(data[: len(data) // 2])
    rec = read_bag(killed)
    assert rec.status == 'truncated'
    assert any('no metadata.yaml' in n for n in rec.notes)
    assert any('truncated' in n and 'messages recovered' in n for n in rec.notes)
    assert_prefix_of_the_full_run(rec)
    rc, out, err = analyze(capsys, killed, tmp_path / 'a', figures=True)
    assert rc == 0
    assert 'truncated' in err and 'no metadata.yaml' in err
    m = json.loads((tmp_path / 'a' / 'metrics.json').read_text())
    assert m['status'] == 'truncated' and m['tracking']['joint1']['rms'] > 0
    assert 'truncated' in (tmp_path / 'a' / 'report.md').read_text()


@pytest.mark.parametrize('compression', ['', 'zstd', 'lz4'])
def test_truncated_bare_mcap_keeps_the_complete_chunks(tmp_path, capsys, compression):
    """
    Cut an MCAP writer's chunks (as a recorder built on mcap would write them).

    Every complete chunk is read; of the chunk cut in the middle, what its
    compression lets us decode.
    """
    full = rewrite_mcap(bag(), tmp_path / 'full.mcap', chunk_size=32 * 1024,
                        compression=compression,
                        metadata={'case': 'I', 'controller': 'RFNN_WDFO'})
    assert read_bag(full).status == 'complete'
    data = full.read_bytes()
    cut = tmp_path / 'cut.mcap'
    # 61 %: inside a chunk (60 % fell between two records once /plant/true_signals grew)
    cut.write_bytes(data[: int(len(data) * 0.61)])
    rec = read_bag(cut)
    assert rec.status == 'truncated'
    cut_chunk = [n for n in rec.notes if 'the chunk being written' in n]
    assert cut_chunk
    if compression == '':
        assert 'complete messages were kept' in cut_chunk[0]
    # a metadata record written first survives
    assert rec.metadata['controller'] == 'RFNN_WDFO'
    assert_prefix_of_the_full_run(rec)
    rc, out, err = analyze(capsys, cut, tmp_path / 'a')
    assert rc == 0 and 'truncated' in err


def test_a_file_cut_before_any_message_says_so_and_fails(tmp_path, capsys):
    cut = tmp_path / 'cut.mcap'
    cut.write_bytes(mcap_of(bag()).read_bytes()[:200])
    rc, out, err = analyze(capsys, cut, tmp_path / 'a')
    assert rc == 1
    assert 'truncated' in err and '0 messages recovered' in err
    assert 'nothing could be computed' in err


def test_empty_inputs(tmp_path, capsys):
    empty = tmp_path / 'empty.mcap'
    empty.write_bytes(b'')
    rc, _, err = analyze(capsys, empty, tmp_path / 'a')
    assert rc == 1 and 'empty (0 bytes)' in err
    d = tmp_path / 'dir'
    d.mkdir()
    rc, _, err = analyze(capsys, d, tmp_path / 'a')
    assert rc == 1 and 'no .mcap file' in err
    rc, _, err = analyze(capsys, tmp_path / 'nope', tmp_path / 'a')
    assert rc == 1 and 'no such file' in err
    # a bag the recorder closed without ever receiving a message
    from rosbags.rosbag2 import StoragePlugin, Writer
    with Writer(tmp_path / 'nomsg', version=9, storage_plugin=StoragePlugin.MCAP) as w:
        w.add_connection('/joint_states', 'sensor_msgs/msg/JointState', typestore=typestore())
    rc, _, err = analyze(capsys, tmp_path / 'nomsg', tmp_path / 'a')
    assert rc == 1 and 'empty' in err and 'no messages' in err


def test_a_bag_from_another_program(tmp_path, capsys):
    from rosbags.rosbag2 import StoragePlugin, Writer
    ts = typestore()
    S = ts.types['std_msgs/msg/String']
    with Writer(tmp_path / 'other', version=9, storage_plugin=StoragePlugin.MCAP) as w:
        c = w.add_connection('/chatter', 'std_msgs/msg/String', typestore=ts)
        for i in range(5):
            w.write(c, i * 1000, ts.serialize_cdr(S(data=f'hello {i}'), 'std_msgs/msg/String'))
    rc, _, err = analyze(capsys, tmp_path / 'other', tmp_path / 'a')
    assert rc == 1
    assert "none of the suite's topics" in err and '/chatter (std_msgs/msg/String)' in err
    m = json.loads((tmp_path / 'a' / 'metrics.json').read_text())
    assert m['timing']['messages_per_topic'] == {'/chatter': 5}


def test_missing_topics_are_named_and_the_rest_is_computed(tmp_path, capsys):
    path = bag(topics=('/joint_states', '/effort_controller/commands',
                       '/reference/joint_trajectory'))
    rc, out, err = analyze(capsys, path, tmp_path / 'a')
    assert rc == 0
    for t in ('/plant/true_signals', '/rfnn_controller/signals', '/reference/point',
              '/plant/diagnostics'):
        assert f'missing topic {t}' in err
    m = json.loads((tmp_path / 'a' / 'metrics.json').read_text())
    assert set(m['missing_topics']) == {'/clock', '/reference/point', '/rfnn_controller/signals',
                                        '/plant/diagnostics', '/plant/true_signals'}
    assert 'estimates' in m['not_computed'] and 'Cartesian error' in m['not_computed']
    assert m['tracking']['joint1']['rms'] == rms(run().error()[:, 0])
    assert m['effort']['commanded']['joint2']['rms'] == rms(run()['tau_d_2'])
    report = (tmp_path / 'a' / 'report.md').read_text()
    assert 'missing topic `/plant/true_signals`' in report


def test_without_joint_states_the_error_comes_from_the_controller_signals(tmp_path):
    rec = read_bag(bag(topics=('/rfnn_controller/signals',)))
    m = metrics.compute_metrics(metrics.recording_data(rec))
    assert "controller's signals" in m['tracking']['source']
    assert m['tracking']['joint2']['rms'] == rms(run().error()[:, 1])
    assert '/joint_states' in rec.missing


def test_remapped_topics(tmp_path, capsys):
    src = rewrite_mcap(bag(), tmp_path / 'arm.mcap', rename={'/joint_states': '/arm/joint_states'})
    rc, _, err = analyze(capsys, src, tmp_path / 'a')
    assert rc == 0 and 'missing topic /joint_states' in err
    assert '--remap /joint_states:=/arm/joint_states' in err
    rc, _, err = analyze(capsys, src, tmp_path / 'b', '--remap',
                         '/joint_states:=/arm/joint_states')
    assert rc == 0 and 'missing topic' not in err
    m = json.loads((tmp_path / 'b' / 'metrics.json').read_text())
    assert m['tracking']['joint1']['rms'] == rms(run().error()[:, 0])


def test_a_contract_topic_with_the_wrong_type_is_ignored_with_a_message(tmp_path):
    from rfnn_control.bag.writer import write_bag
    ts = typestore()
    S = ts.types['std_msgs/msg/String']
    path = write_bag(run(), tmp_path / 'wt',
                     topics=('/joint_states', '/reference/joint_trajectory'),
                     extra_topics={'/plant/true_signals': [
                         (0, 'std_msgs/msg/String', S(data='x'))]})
    rec = read_bag(path)
    assert any('/plant/true_signals has type std_msgs/msg/String' in n for n in rec.notes)
    assert '/plant/true_signals' in rec.missing


def test_compare_skips_unreadable_bags_with_a_message(tmp_path, capsys):
    empty = tmp_path / 'e.mcap'
    empty.write_bytes(b'')
    rc = main(['compare', str(bag()), str(empty), '--out', str(tmp_path / 'c')])
    err = capsys.readouterr().err
    assert rc == 0 and 'empty' in err
    res = json.loads((tmp_path / 'c' / 'compare.json').read_text())
    assert len(res['table3']) == 1
    assert main(['compare', str(empty), '--out', str(tmp_path / 'd')]) == 1


def test_read_bag_raises_a_clear_error_for_a_non_bag(tmp_path):
    p = tmp_path / 'x.mcap'
    p.write_bytes(b'this is not an mcap file at all')
    with pytest.raises(BagError, match='not an MCAP file'):
        read_bag(p)
    shutil.copy(p, tmp_path / 'x.txt')
    with pytest.raises(BagError, match='not a rosbag2 directory'):
        read_bag(tmp_path / 'x.txt')


def test_metadata_yaml_present_but_the_mcap_truncated(tmp_path):
    d = tmp_path / 'b'
    shutil.copytree(bag(), d)
    m = mcap_of(d)
    data = m.read_bytes()
    m.write_bytes(data[: len(data) // 2])
    rec = read_bag(d)
    assert rec.status == 'truncated'
    assert any('rosbags could not open the bag' in n for n in rec.notes)
    assert rec.metadata['controller'] == 'RFNN_WDFO'      # still from metadata.yaml
    assert_prefix_of_the_full_run(rec)


def test_a_damaged_chunk_in_a_complete_bag_is_skipped_and_the_rest_read(tmp_path):
    """
    Read a complete bag with one damaged chunk: rosbags opens it, then fails while streaming.

    read_bag then reads the bag as the salvage path does: every other chunk,
    the damaged one counted and its steps marked as a gap.
    """
    from mcap.reader import make_reader
    d = tmp_path / 'b'
    d.mkdir()
    shutil.copy(bag() / 'metadata.yaml', d)
    src = rewrite_mcap(bag(), d / mcap_of(bag()).name, chunk_size=32 * 1024,
                       metadata={'case': 'I', 'controller': 'RFNN_WDFO'})
    with open(src, 'rb') as f:
        chunks = make_reader(f).get_summary().chunk_indexes
    assert len(chunks) >= 4
    mid = chunks[len(chunks) // 2]
    data = bytearray(src.read_bytes())
    records_at = mid.chunk_start_offset + 9 + 8 + 8 + 8 + 4 + 4 + len(mid.compression) + 8
    data[records_at:records_at + 4] = b'XXXX'           # the zstd frame's magic number
    src.write_bytes(bytes(data))
    from rfnn_control.bag.reader import open_raw
    assert open_raw(d, lazy=True).reader.startswith('rosbags')   # it opens: the summary is intact
    rec = read_bag(d)
    assert any('rosbags could not open the bag' in n for n in rec.notes), rec.notes
    assert any('1 chunk(s) could not be decoded and were skipped' in n for n in rec.notes)
    res = run()
    ok = np.isfinite(rec.data['q_1'])
    assert 0.5 * len(res.t) < ok.sum() < len(res.t)
    assert np.array_equal(rec.data['q_1'][ok], res['q_1'][rec.k[ok]])
    missing = len(res.t) - int(ok.sum())         # the states the damaged chunk held
    assert any(g[0] == '/joint_states' and f'{missing} steps missing' in g[4]
               for g in rec.gaps), rec.gaps


def test_read_bag_reports_its_progress_against_the_bags_own_count(monkeypatch):
    from rfnn_control.bag import reader
    monkeypatch.setattr(reader, 'PROGRESS_EVERY', 500)
    calls = []
    rec = read_bag(bag(), progress=lambda n, total: calls.append((n, total)))
    n = sum(rec.counts.values())
    assert calls[-1] == (n, n) and len(calls) == n // 500 + 1
    assert [c[0] for c in calls[:-1]] == [500 * (i + 1) for i in range(len(calls) - 1)]
    assert all(total == n for _, total in calls)     # the summary's count, known up front


def _on_a_terminal(argv):
    """Run argv with a 100-column pseudo-terminal as its stdout and stderr; return the text."""
    import fcntl
    import os
    import pty
    import struct
    import termios
    pid, fd = pty.fork()
    if pid == 0:   # the child: size the terminal (tqdm draws nothing 0 columns wide), exec
        fcntl.ioctl(0, termios.TIOCSWINSZ, struct.pack('HHHH', 40, 100, 0, 0))
        os.execv(argv[0], argv)
    out = b''
    while True:
        try:
            chunk = os.read(fd, 4096)
        except OSError:          # the child closed the terminal
            break
        if not chunk:
            break
        out += chunk
    _, status = os.waitpid(pid, 0)
    return os.waitstatus_to_exitcode(status), out.decode(errors='replace')


def test_analyze_shows_a_reading_bar_on_a_terminal_and_none_in_a_log(tmp_path, monkeypatch):
    import subprocess
    import sys
    from pathlib import Path
    import os
    import pty
    try:
        master, slave = pty.openpty()
    except OSError as exc:
        pytest.skip(f'no pseudo-terminal here ({exc})')
    os.close(master)
    os.close(slave)
    src = shutil.copytree(bag('I', 'RFNN_WDFO', 4.0), tmp_path / 'long')   # 24k messages
    rfnn = str(Path(sys.executable).with_name('rfnn'))
    code, text = _on_a_terminal([rfnn, 'analyze', str(src), '--out', str(tmp_path / 'a'),
                                 '--no-figures'])
    assert code == 0 and 'reading long:' in text and '20.0k/' in text, text[-500:]
    logged = subprocess.run([rfnn, 'analyze', str(src), '--out', str(tmp_path / 'b'),
                             '--no-figures'], capture_output=True, text=True, timeout=120)
    assert logged.returncode == 0 and 'reading long' not in logged.stderr + logged.stdout
