"""
``rfnn animate BAG --out arm.gif|arm.mp4``: the recorded arm moving, for a person to look at.

The arm, the reference and end-effector paths with an inset on the tool, and the
tracking errors below; GIF through Pillow, MP4 through ffmpeg (on PATH, else the
``imageio-ffmpeg`` wheel's). docs/visualization.md (``rfnn animate``).
"""
from __future__ import annotations

import math
import os
from pathlib import Path
import shutil
import subprocess
import sys
import tempfile

import numpy as np

from .progress import Progress
from ..analysis import style

FORMATS = ('.gif', '.mp4')
DEFAULT_FPS = 12
DEFAULT_DPI = 72


class AnimateError(Exception):
    """A user error; the message names the option, file or topic at fault."""


def add_arguments(name: str, parser) -> None:
    parser.add_argument('bag', help='rosbag2 directory (metadata.yaml + .mcap) or a bare .mcap')
    parser.add_argument('--out', required=True,
                        help='arm.gif or arm.mp4 (mp4: ffmpeg on PATH or imageio-ffmpeg)')
    parser.add_argument('--speed', type=float, default=1.0,
                        help='simulated seconds per second of video (default 1: real time)')
    parser.add_argument('--fps', type=int, default=DEFAULT_FPS,
                        help=f'frames per second (default {DEFAULT_FPS})')
    parser.add_argument('--dpi', type=int, default=DEFAULT_DPI,
                        help=f'resolution; the frame is 6.4 x 7.2 in (default {DEFAULT_DPI})')
    parser.add_argument('--no-progress', action='store_true', help='no progress bar or lines')


def ffmpeg() -> str | None:
    """Return the ffmpeg executable MP4s are written with: PATH's, else imageio-ffmpeg's."""
    exe = shutil.which('ffmpeg')
    if exe is None:
        try:
            import imageio_ffmpeg
            exe = imageio_ffmpeg.get_ffmpeg_exe()
        except (ImportError, RuntimeError):   # not installed, or no binary for this platform
            return None
    return exe


def _check_options(out: Path, speed: float, fps: int, dpi: int) -> None:
    if out.suffix.lower() not in FORMATS:
        raise AnimateError(f"--out {out}: unknown extension {out.suffix or '(none)'!r}; "
                           f"use {' or '.join(FORMATS)}")
    if out.suffix.lower() == '.mp4' and ffmpeg() is None:
        raise AnimateError(f'--out {out}: writing MP4 needs ffmpeg, which is neither on PATH '
                           'nor installed as imageio-ffmpeg (pip install imageio-ffmpeg, '
                           'apt-get install ffmpeg, or write a .gif)')
    if not (math.isfinite(speed) and speed > 0):
        raise AnimateError(f'--speed {speed}: must be a positive number')
    if not 1 <= fps <= 60:
        raise AnimateError(f'--fps {fps}: must be in [1, 60]')
    if not 10 <= dpi <= 600:
        raise AnimateError(f'--dpi {dpi}: must be in [10, 600]')
    if not out.parent.is_dir():
        raise AnimateError(f'--out {out}: directory {out.parent} does not exist')


def _arm_lengths(rec) -> tuple:
    """Return (L1, L2) of the recorded config, else of config/paper.yaml."""
    plant = (rec.metadata.get('config') or {}).get('plant_node') or {}
    try:
        return float(plant['L1']), float(plant['L2'])
    except (KeyError, TypeError, ValueError):
        from ..core.params import load_config
        p = load_config()['plant_node']
        return p['L1'], p['L2']


def load_motion(bag) -> dict:
    """
    Return what the animation draws, from a recording.

    Parameters
    ----------
    bag : str or Path
        A recording (rosbag2 directory or .mcap).

    Returns
    -------
    dict
        ``t`` (s), ``elbow`` and ``tool`` (n x 2, m, forward kinematics (102)),
        ``ref`` (n x 2, m; NaN where unknown), ``e`` (n x 2, rad, q - q_d;
        NaN where unknown), ``L1``, ``L2``.

    Raises
    ------
    AnimateError
        If the bag cannot be read or has no /joint_states.

    """
    from ..bag.reader import BagError, JOINT_STATES, read_bag
    try:
        rec = read_bag(bag)
    except BagError as exc:
        raise AnimateError(str(exc)) from None
    if not rec.has('q_1', 'q_2'):
        topics = ', '.join(sorted(rec.topic_types)) or 'none'
        raise AnimateError(f'{bag}: no {JOINT_STATES} messages, so there is no arm to draw '
                           f'(the bag has: {topics})')
    d = rec.data
    L1, L2 = _arm_lengths(rec)
    q1, q2 = d['q_1'], d['q_2']
    elbow = np.column_stack([L1 * np.cos(q1), L1 * np.sin(q1)])
    tool = elbow + np.column_stack([L2 * np.cos(q1 + q2), L2 * np.sin(q1 + q2)])
    n = len(q1)
    nan2 = np.full((n, 2), np.nan)
    ref = np.column_stack([d['xref'], d['yref']]) if rec.has('xref', 'yref') else nan2
    e = (np.column_stack([q1 - d['qref_1'], q2 - d['qref_2']])
         if rec.has('qref_1', 'qref_2') else nan2)
    return {'t': np.asarray(d['t'], dtype=float), 'elbow': elbow, 'tool': tool, 'ref': ref,
            'e': e, 'L1': L1, 'L2': L2}


def _frame_rows(t: np.ndarray, speed: float, fps: int) -> np.ndarray:
    """Return the sample index shown in each frame: t advances speed/fps s per frame."""
    ok = np.isfinite(t)
    t0, t1 = t[ok][0], t[ok][-1]
    n = max(1, int(math.floor((t1 - t0) * fps / speed)) + 1)
    return np.searchsorted(t, t0 + np.arange(n) * speed / fps, side='left').clip(0, len(t) - 1)


class _Scene:
    """The figure and the artists each frame updates."""

    def __init__(self, m: dict, dpi: int):
        from matplotlib.figure import Figure
        self.m = m
        self.fig = Figure(figsize=(6.4, 7.2), dpi=dpi, layout='constrained')
        ax, ae = self.fig.subplots(2, 1, height_ratios=(3, 1.2))
        self._arm_axes(ax)
        self.inset = ax.inset_axes((0.03, 0.55, 0.4, 0.4))
        self._inset_axes(self.inset)
        ax.indicate_inset_zoom(self.inset, edgecolor='0.5')
        self._error_axes(ae)

    def _arm_axes(self, ax):
        m = self.m
        pts = np.vstack([m['elbow'], m['tool'], [[0.0, 0.0]]])
        pts = pts[np.isfinite(pts).all(axis=1)]
        lo, hi = pts.min(axis=0) - 0.15, pts.max(axis=0) + 0.15
        ax.set(xlim=(lo[0], hi[0]), ylim=(lo[1], hi[1]), aspect='equal', xlabel='x (m)',
               ylabel='y (m)', title='two-link arm, vertical plane')
        ax.plot(m['ref'][:, 0], m['ref'][:, 1], color='tab:green', lw=1.0, label='reference')
        ax.plot([0], [0], 's', color='0.3', ms=9)
        (self.arm,) = ax.plot([], [], '-o', color='tab:blue', lw=4, ms=7, mfc='k', mec='k')
        (self.path,) = ax.plot([], [], color='tab:red', lw=1.0, label='end effector')
        self.clock = ax.text(0.98, 0.97, '', transform=ax.transAxes, ha='right', va='top')
        ax.legend(loc='lower left', fontsize='small')

    def _inset_axes(self, ai):
        m = self.m
        box = m['ref'] if np.isfinite(m['ref']).any() else m['tool']
        centre = np.nanmean(box, axis=0)
        half = max(float(np.nanmax(np.abs(box - centre))) * 1.6, 1e-3)
        (cx, cy) = centre
        ai.set(xlim=(cx - half, cx + half), ylim=(cy - half, cy + half), aspect='equal',
               xticks=[], yticks=[])
        ai.plot(m['ref'][:, 0], m['ref'][:, 1], color='tab:green', lw=1.2)
        (self.ipath,) = ai.plot([], [], color='tab:red', lw=1.0)
        (self.itool,) = ai.plot([], [], 'o', color='k', ms=4)
        bar = _nice_length(half)
        x0, y0 = centre[0] - 0.9 * half, centre[1] - 0.85 * half
        ai.plot([x0, x0 + bar], [y0, y0], color='k', lw=2)
        ai.text(x0 + bar / 2, y0 + 0.05 * half, f'{bar * 1e3:g} mm', ha='center', va='bottom',
                fontsize='small')
        ai.set_title(f"tool, zoom x{(self.m['L1'] + self.m['L2']) / (2 * half):.0f}",
                     fontsize='small')

    def _error_axes(self, ae):
        m = self.m
        # |e| on a log scale: the start-up transient is 10^3 x the steady error
        mag = np.abs(m['e'])
        mag[mag == 0] = np.nan
        self.mag = mag
        ae.set(xlim=(m['t'][0], m['t'][-1]), xlabel=style.T_LABEL, ylabel='|e| (rad)',
               yscale='log')
        if np.isfinite(mag).any():
            style.set_log_limits(ae, mag)
        else:
            ae.text(0.5, 0.5, 'no reference in the bag: error unknown', transform=ae.transAxes,
                    ha='center')
        self.err = [ae.plot([], [], lw=0.8, color=style.color(i),
                            label=f'|e{i + 1}| = |q{i + 1} - q{i + 1},d|')[0] for i in range(2)]
        ae.legend(loc='upper right', fontsize='small', ncol=2)
        ae.grid(alpha=0.3)

    def show(self, k: int):
        """Draw the state of sample k (the path and errors up to it)."""
        m = self.m
        self.arm.set_data([0.0, m['elbow'][k, 0], m['tool'][k, 0]],
                          [0.0, m['elbow'][k, 1], m['tool'][k, 1]])
        self.path.set_data(m['tool'][:k + 1, 0], m['tool'][:k + 1, 1])
        self.ipath.set_data(m['tool'][:k + 1, 0], m['tool'][:k + 1, 1])
        self.itool.set_data([m['tool'][k, 0]], [m['tool'][k, 1]])
        for i, line in enumerate(self.err):
            line.set_data(m['t'][:k + 1], self.mag[:k + 1, i])
        self.clock.set_text(f"t = {m['t'][k]:.2f} s")


def _nice_length(half: float) -> float:
    """Return a 1-2-5 length near half of ``half`` (m), for the inset's scale bar."""
    target = half * 0.5
    p = 10.0 ** math.floor(math.log10(target))
    return max(f * p for f in (1, 2, 5) if f * p <= target)


def animate(bag, out, speed: float = 1.0, fps: int = DEFAULT_FPS, dpi: int = DEFAULT_DPI,
            progress: bool = True) -> dict:
    """
    Write the animation of a recording.

    Parameters
    ----------
    bag : str or Path
        The recording.
    out : str or Path
        The .gif or .mp4 to write (replaced only when the new one is complete).
    speed : float
        Simulated seconds per second of video.
    fps : int
        Frames per second.
    dpi : int
        Resolution of the 6.4 x 7.2 in frame.
    progress : bool
        Show the frames written (a bar on a terminal, a line every few seconds in a log).

    Returns
    -------
    dict
        ``out``, ``frames``, ``seconds`` (of video), ``bytes``.

    Raises
    ------
    AnimateError
        For a user error (extension, missing ffmpeg, bad option, bag).

    """
    import matplotlib
    from matplotlib import animation
    out = Path(out)
    _check_options(out, speed, fps, dpi)
    m = load_motion(bag)
    rows = _frame_rows(m['t'], speed, fps)
    scene = _Scene(m, dpi)
    if out.suffix.lower() == '.gif':
        writer = animation.PillowWriter(fps=fps)
    else:   # yuv420p (even frame sizes): what every player decodes
        writer = animation.FFMpegWriter(fps=fps, codec='libx264',
                                        extra_args=['-pix_fmt', 'yuv420p', '-vf',
                                                    'pad=ceil(iw/2)*2:ceil(ih/2)*2'])
    fd, tmp = tempfile.mkstemp(prefix=f'.{out.stem}.partial-', suffix=out.suffix, dir=out.parent)
    os.close(fd)
    try:
        exe = ffmpeg() or 'ffmpeg'
        with matplotlib.rc_context({'animation.ffmpeg_path': exe}), \
                writer.saving(scene.fig, tmp, dpi), \
                Progress(len(rows), f'animate {out.name}', 'frames', enabled=progress) as bar:
            for k in rows:
                scene.show(int(k))
                writer.grab_frame()
                bar.update(1)
        os.replace(tmp, out)
    except (OSError, subprocess.CalledProcessError) as exc:
        via = f'ffmpeg ({exe})' if out.suffix.lower() == '.mp4' else 'Pillow'
        raise AnimateError(f'--out {out}: {via} could not write it ({exc})') from None
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
    return {'out': str(out), 'frames': len(rows), 'seconds': len(rows) / fps,
            'bytes': out.stat().st_size}


def run(name: str, args) -> int:
    try:
        s = animate(args.bag, args.out, args.speed, args.fps, args.dpi,
                    progress=not getattr(args, 'no_progress', False))
    except AnimateError as exc:
        print(f'rfnn animate: {exc}', file=sys.stderr)
        return 2
    print(f"animation: {s['out']}  ({s['frames']} frames, {s['seconds']:.1f} s, "
          f"{s['bytes'] / 1e6:.2f} MB)")
    return 0
