"""
``rfnn export``: what two independent readers find in the exported bag.

rosbags and the mcap library (with mcap_ros2's decoder) each read the export;
tool0 composed from /tf_static and /tf must be the forward kinematics (102)
of the /joint_states of the same stamp, to 1e-9 m.
"""
import os
from pathlib import Path
import subprocess
import sys

from analysis_support import bag
import numpy as np
import pytest
from rfnn_control.bag.export import export_bag, tool_position
from rfnn_control.bag.reader import open_raw, typestore
from rfnn_control.core import dynamics as D
from rfnn_control.core.params import load_config
from rfnn_control.core.urdf import urdf_from_config, urdf_text
from rfnn_control.interfaces import (CLOCK, COMMANDS, FRAMES, JOINT_STATES, REFERENCE_PATH,
                                     ROBOT_DESCRIPTION, TF, TF_STATIC, TOPICS,
                                     VISUALIZATION_TOPICS)
from rfnn_control.tools.cli import main
import yaml

L1, L2 = 1.0, 0.8


@pytest.fixture(scope='module')
def exported(tmp_path_factory):
    src = bag('I', 'RFNN_WDFO', 0.4)
    out = tmp_path_factory.mktemp('export') / 'arm'
    summary = export_bag(src, out)
    return src, out, summary


def stamp(msg):
    return int(msg.header.stamp.sec) * 1_000_000_000 + int(msg.header.stamp.nanosec)


def check_tool(states, tfs, static, l1=L1, l2=L2):
    """Each /tf message against FK of the /joint_states of its stamp."""
    assert len(tfs) == len(states) > 0
    by_stamp = {stamp(m): m for m in states}
    worst = 0.0
    for tf in tfs:
        js = by_stamp[stamp(tf.transforms[0])]
        q = dict(zip(list(js.name), js.position))
        x, y = D.forward_kinematics(l1, l2, q['joint1'], q['joint2'])
        p = tool_position([tf], static)
        worst = max(worst, float(np.max(np.abs(np.subtract(p, (x, 0.0, y))))))
    assert worst < 1e-9, worst


def test_rosbags_reads_a_moving_arm(exported):
    from rosbags.rosbag2 import Reader
    src, out, summary = exported
    ts = typestore()
    with Reader(out) as r:
        types = {c.topic: c.msgtype for c in r.connections}
        msgs = {}
        for c, _, data in r.messages():
            msgs.setdefault(c.topic, []).append(ts.deserialize_cdr(data, c.msgtype))
    assert types == {**TOPICS, **VISUALIZATION_TOPICS}
    static = msgs[TF_STATIC]
    assert [(t.header.frame_id, t.child_frame_id) for t in static[0].transforms] == [
        ('link2', 'tool0')]
    assert [(t.header.frame_id, t.child_frame_id) for t in msgs[TF][0].transforms] == [
        ('base_link', 'link1'), ('link1', 'link2')]
    check_tool(msgs[JOINT_STATES], msgs[TF], static)
    assert msgs[ROBOT_DESCRIPTION][0].data == urdf_from_config(load_config())
    # the reference path: the circle (103) of radius 1 cm about (0.5, 0.5), in base_link x-z
    marker = msgs[REFERENCE_PATH][0]
    assert marker.header.frame_id == FRAMES[0] and marker.type == marker.LINE_STRIP
    pts = np.array([(p.x, p.y, p.z) for p in marker.points])
    np.testing.assert_allclose(np.hypot(pts[:, 0] - 0.5, pts[:, 2] - 0.5), 0.01, atol=1e-12)
    assert np.all(pts[:, 1] == 0.0) and len(pts) > 100


def test_mcap_reader_agrees(exported):
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    _, out, _ = exported
    msgs = {}
    with open(next(Path(out).glob('*.mcap')), 'rb') as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for _, channel, _, decoded in reader.iter_decoded_messages(
                topics=[JOINT_STATES, TF, TF_STATIC]):
            msgs.setdefault(channel.topic, []).append(decoded)
    check_tool(msgs[JOINT_STATES], msgs[TF], msgs[TF_STATIC])


def test_original_messages_are_copied_unchanged(exported):
    src, out, _ = exported
    before, after = open_raw(src), open_raw(out)
    kept = [m for m in after.messages if m[0] in TOPICS]
    assert kept == before.messages
    assert after.custom['exported_from'] == str(src)
    assert after.custom['case'] == before.custom['case']


def test_latched_topics_are_offered_transient_local(exported):
    _, out, _ = exported
    info = yaml.safe_load((out / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    qos = {t['topic_metadata']['name']: t['topic_metadata']['offered_qos_profiles']
           for t in info['topics_with_message_count']}
    for topic in (ROBOT_DESCRIPTION, TF_STATIC):
        assert 'transient_local' in str(qos[topic]), qos[topic]


def test_urdf_option_is_the_model_exported(tmp_path):
    """--urdf with other link lengths: /tf follows that model, not the paper's."""
    urdf = tmp_path / 'long.urdf'
    urdf.write_text(urdf_text(D.ArmParameters(L1=1.2, L2=0.5), 100.0))
    assert main(['export', str(bag('I', 'RFNN_WDFO', 0.4)), '--out', str(tmp_path / 'o'),
                 '--urdf', str(urdf)]) == 0
    raw = open_raw(tmp_path / 'o')
    ts = typestore()
    dec = {}
    for topic, mtype, _, data in raw.messages:
        if topic in (JOINT_STATES, TF, TF_STATIC):
            dec.setdefault(topic, []).append(ts.deserialize_cdr(data, mtype))
    check_tool(dec[JOINT_STATES], dec[TF], dec[TF_STATIC], 1.2, 0.5)


def leftovers(parent: Path):
    return sorted(p.name for p in parent.iterdir() if 'partial' in p.name)


def test_bag_without_joint_states(tmp_path, capsys):
    src = bag('I', 'RFNN_WDFO', 0.4, topics=(CLOCK, COMMANDS))
    assert main(['export', str(src), '--out', str(tmp_path / 'o')]) == 2
    err = capsys.readouterr().err
    assert f'no {JOINT_STATES} messages' in err and CLOCK in err
    assert not (tmp_path / 'o').exists() and not leftovers(tmp_path)


def test_urdf_whose_joints_are_not_the_recordings(tmp_path, capsys):
    urdf = tmp_path / 'other.urdf'
    urdf.write_text(urdf_from_config(load_config()).replace('"joint1"', '"shoulder"'))
    assert main(['export', str(bag('I', 'RFNN_WDFO', 0.4)), '--out', str(tmp_path / 'o'),
                 '--urdf', str(urdf)]) == 2
    err = capsys.readouterr().err
    assert "'shoulder'" in err and "['joint1', 'joint2']" in err and str(urdf) in err
    assert not (tmp_path / 'o').exists() and not leftovers(tmp_path)


@pytest.mark.parametrize('content, what', [(None, 'cannot read it'),
                                           ('<robot', 'not valid XML')])
def test_unreadable_urdf(tmp_path, capsys, content, what):
    urdf = tmp_path / 'x.urdf'
    if content is not None:
        urdf.write_text(content)
    assert main(['export', str(bag('I', 'RFNN_WDFO', 0.4)), '--out', str(tmp_path / 'o'),
                 '--urdf', str(urdf)]) == 2
    assert what in capsys.readouterr().err
    assert not (tmp_path / 'o').exists()


def test_existing_output_and_missing_bag_as_a_user_runs_it(tmp_path):
    (tmp_path / 'o').mkdir()
    for argv, what in ((['export', str(bag('I', 'RFNN_WDFO', 0.4)), '--out', str(tmp_path / 'o')],
                        'already exists'),
                       (['export', str(tmp_path / 'nope'), '--out', str(tmp_path / 'p')],
                        'no such file')):
        r = subprocess.run([sys.executable, '-m', 'rfnn_control.tools.cli', *argv],
                           capture_output=True, text=True, timeout=120)
        assert r.returncode == 2 and what in r.stderr and 'Traceback' not in r.stderr, r.stderr
    assert list((tmp_path / 'o').iterdir()) == []


def test_a_killed_recorders_bag_exports_every_message_it_holds(tmp_path):
    """The salvage reader streams the cut file twice (the summary pass, then the copy)."""
    from analysis_support import mcap_of
    killed = tmp_path / 'killed'
    killed.mkdir()
    data = mcap_of(bag('I', 'RFNN_WDFO', 0.4)).read_bytes()
    (killed / 'killed_0.mcap').write_bytes(data[: len(data) * 2 // 3])
    summary = export_bag(killed, tmp_path / 'arm')
    assert summary['status'] == 'truncated'
    before, after = open_raw(killed), open_raw(tmp_path / 'arm')
    kept = [m for m in after.messages if m[0] in TOPICS]
    assert kept == before.messages and len(kept) > 0
    states = [m for m in kept if m[0] == JOINT_STATES]
    assert summary['counts'][TF] == len(states) > 100


def test_export_reports_its_progress_to_the_last_message(tmp_path):
    src = bag('I', 'RFNN_WDFO', 0.4)
    calls = []
    export_bag(src, tmp_path / 'o', progress=lambda n, total: calls.append((n, total)))
    copied = sum(1 for _ in rosbags_messages(src))
    assert calls and calls[-1][0] == copied
    assert [n for n, _ in calls] == sorted(n for n, _ in calls)
    env = dict(os.environ, RFNN_PROGRESS_EVERY='0')
    r = subprocess.run([sys.executable, '-m', 'rfnn_control.tools.cli', 'export', str(src),
                        '--out', str(tmp_path / 'p')], capture_output=True, text=True,
                       timeout=120, env=env)
    assert r.returncode == 0, r.stderr
    lines = [ln for ln in r.stderr.splitlines() if ln.startswith(f'exporting {src.name}:')]
    assert lines and f'{copied}' in lines[-1] and '\r' not in r.stderr, r.stderr


def rosbags_messages(src):
    """Every message of the source bag, read by rosbags (an independent reader)."""
    from rosbags.highlevel import AnyReader
    with AnyReader([Path(src)]) as reader:
        yield from reader.messages()
