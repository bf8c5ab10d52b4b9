"""``rfnn animate``: the GIF a user gets, and the errors they get instead of a traceback."""
from pathlib import Path
import subprocess
import sys

from analysis_support import bag
import numpy as np
from PIL import Image
import pytest
from rfnn_control.core import dynamics as D
from rfnn_control.tools import animate as A
from rfnn_control.tools.cli import main


def frames_of(path: Path):
    im = Image.open(path)
    out = []
    for i in range(im.n_frames):
        im.seek(i)
        out.append(np.asarray(im.convert('RGB'), dtype=np.int16))
    return im, out


def test_gif_of_a_recording(tmp_path, capsys):
    out = tmp_path / 'arm.gif'
    assert main(['animate', str(bag('I', 'RFNN_WDFO', 0.4)), '--out', str(out),
                 '--speed', '0.4', '--fps', '10', '--dpi', '30']) == 0
    assert 'animation:' in capsys.readouterr().out
    im, frames = frames_of(out)
    assert im.format == 'GIF' and im.info['duration'] == 100      # ms per frame at 10 fps
    assert len(frames) == 11                                      # 0.4 s at 0.04 s per frame
    assert im.size == (round(6.4 * 30), round(7.2 * 30))
    changed = [np.abs(b - a).sum() > 0 for a, b in zip(frames, frames[1:])]
    assert all(changed), 'every frame must show the run one step further'
    assert [p.name for p in tmp_path.iterdir()] == ['arm.gif']


def test_motion_is_the_recorded_forward_kinematics():
    m = A.load_motion(bag('I', 'RFNN_WDFO', 0.4))
    from rfnn_control.bag.reader import read_bag
    d = read_bag(bag('I', 'RFNN_WDFO', 0.4)).data
    for k in (0, 123, len(m['t']) - 1):
        x, y = D.forward_kinematics(m['L1'], m['L2'], d['q_1'][k], d['q_2'][k])
        np.testing.assert_allclose(m['tool'][k], (x, y), rtol=0, atol=1e-12)
    np.testing.assert_allclose(m['e'][:, 0], d['q_1'] - d['qref_1'])
    # the reference point and the tool stay within a few mm on the paper's 1 cm circle
    assert np.nanmax(np.hypot(*(m['tool'] - m['ref']).T)) < 5e-3


def test_speed_sets_the_frame_count():
    t = np.arange(5001) * 1e-3
    assert len(A._frame_rows(t, 1.0, 12)) == 61
    assert len(A._frame_rows(t, 2.0, 12)) == 31
    assert A._frame_rows(t, 1.0, 10)[-1] == 5000


@pytest.mark.parametrize('argv, what', [
    (['--out', 'arm.avi'], "unknown extension '.avi'"),
    (['--out', 'arm.gif', '--speed', '0'], '--speed 0.0: must be a positive number'),
    (['--out', 'nodir/arm.gif'], 'does not exist'),
])
def test_bad_options(tmp_path, capsys, argv, what):
    argv = [a if not a.startswith('arm') and not a.startswith('nodir') else str(tmp_path / a)
            for a in argv]
    assert main(['animate', str(bag('I', 'RFNN_WDFO', 0.4)), *argv]) == 2
    assert what in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []


def test_mp4_of_a_recording_as_ffmpeg_reads_it_back(tmp_path, capsys):
    iio = pytest.importorskip('imageio_ffmpeg')
    out = tmp_path / 'arm.mp4'
    assert main(['animate', str(bag('I', 'RFNN_WDFO', 0.4)), '--out', str(out),
                 '--speed', '0.4', '--fps', '10', '--dpi', '30']) == 0
    assert 'animation:' in capsys.readouterr().out
    reader = iio.read_frames(str(out))
    meta = next(reader)
    frames = [np.frombuffer(f, dtype=np.uint8).astype(np.int16) for f in reader]
    w, h = round(6.4 * 30), round(7.2 * 30)
    assert tuple(meta['size']) == (w + w % 2, h + h % 2)         # padded to even for yuv420p
    assert meta['fps'] == 10 and len(frames) == 11              # 0.4 s at 0.04 s per frame
    changed = [np.abs(b - a).sum() > 0 for a, b in zip(frames, frames[1:])]
    assert all(changed), 'every frame must show the run one step further'
    assert [p.name for p in tmp_path.iterdir()] == ['arm.mp4']


def test_mp4_without_ffmpeg_says_so(tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(A.shutil, 'which', lambda name: None)
    monkeypatch.setitem(sys.modules, 'imageio_ffmpeg', None)     # not installed
    assert A.ffmpeg() is None
    src = bag('I', 'RFNN_WDFO', 0.4)
    assert main(['animate', str(src), '--out', str(tmp_path / 'a.mp4')]) == 2
    assert 'needs ffmpeg' in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []


def test_bag_without_joint_states_as_a_user_runs_it(tmp_path):
    from rfnn_control.interfaces import CLOCK, COMMANDS
    src = bag('I', 'RFNN_WDFO', 0.4, topics=(CLOCK, COMMANDS))
    r = subprocess.run([sys.executable, '-m', 'rfnn_control.tools.cli', 'animate', str(src),
                        '--out', str(tmp_path / 'arm.gif')], capture_output=True, text=True,
                       timeout=120)
    assert r.returncode == 2 and 'no /joint_states messages' in r.stderr, r.stderr
    assert 'Traceback' not in r.stderr
    assert list(tmp_path.iterdir()) == []


def test_an_ffmpeg_that_fails_is_named_and_nothing_is_left(tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(A, 'ffmpeg', lambda: '/bin/false')
    assert main(['animate', str(bag('I', 'RFNN_WDFO', 0.4)), '--out', str(tmp_path / 'a.mp4'),
                 '--fps', '5', '--dpi', '20']) == 2
    err = capsys.readouterr().err
    assert 'ffmpeg (/bin/false) could not write it' in err and str(tmp_path / 'a.mp4') in err
    assert list(tmp_path.iterdir()) == []
