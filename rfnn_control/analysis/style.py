"""
The one figure style of the package: every figure is made and finished here.

The rules are docs/analysis.md's "Figure rules": log |e| where a quantity spans decades
(:func:`spans_decades`, :func:`plot_error`), a panel of nothing not drawn and its reason named
(:func:`degenerate`), "t (s)" only under the axes with time ticks (:func:`label_time`),
legends above the curves (:func:`finish`). Figures are
:class:`matplotlib.figure.Figure` objects on the Agg canvas (pyplot is never imported:
headless and thread-safe), saved by :func:`save` at one dpi.
"""
from __future__ import annotations

import math
from pathlib import Path

from matplotlib.figure import Figure
import numpy as np

COLORS = ('tab:blue', 'tab:red', 'tab:green', 'tab:orange', 'tab:purple', 'tab:brown',
          'tab:pink', 'tab:gray', 'tab:olive', 'tab:cyan')
EVENT_STYLES = (':', '-.', (0, (5, 2, 1, 2)), (0, (1, 3)))
DPI = 110
LINE_WIDTH = 1.0
TITLE_SIZE = 10
LEGEND_SIZE = 7
SUPTITLE_SIZE = 12
DECADES = 2.0            # a positive quantity spanning more than this many decades: log axis
T_LABEL = 't (s)'


def color(i: int) -> str:
    """
    Return the colour of the ``i``-th run (the same order in every figure).

    Parameters
    ----------
    i : int
        The run's position.

    Returns
    -------
    str
        A matplotlib colour name.

    """
    return COLORS[i % len(COLORS)]


def new_figure(nrows: int = 1, ncols: int = 1, *, width: float = 10.0,
               row_height: float = 2.6, sharex: bool = False, title: str | None = None,
               height_ratios=None):
    """
    Return a figure and its axes (always a 2-D array) in the package's style.

    Parameters
    ----------
    nrows, ncols : int
        The grid.
    width : float
        Inches.
    row_height : float
        Inches per row.
    sharex : bool
        Share the x axis within each column.
    title : str, optional
        The figure's title.
    height_ratios : sequence of float, optional
        Relative row heights.

    Returns
    -------
    tuple
        (matplotlib.figure.Figure, numpy array of Axes of shape (nrows, ncols)).

    """
    fig = Figure(figsize=(width, row_height * nrows + (0.5 if title else 0.2)),
                 layout='constrained')
    axes = fig.subplots(nrows, ncols, sharex=sharex, squeeze=False,
                        gridspec_kw={'height_ratios': height_ratios} if height_ratios else None)
    if title:
        fig.suptitle(title, fontsize=SUPTITLE_SIZE)
    return fig, axes


def finite(y) -> np.ndarray | None:
    """Return ``y`` as a float array if it holds any finite value, else None."""
    if y is None:
        return None
    a = np.asarray(y, dtype=float)
    return a if a.size and np.isfinite(a).any() else None


def degenerate(y, what: str = 'the signal') -> str | None:
    """
    Say why ``y`` is not worth a panel: absent, all NaN, all zero or constant.

    Parameters
    ----------
    y : array-like or None
        The data.
    what : str
        How the reason names it.

    Returns
    -------
    str or None
        The reason, or None when ``y`` varies.

    """
    a = finite(y)
    if a is None:
        return f'{what} is not recorded' if y is None else f'{what} holds no finite value'
    v = a[np.isfinite(a)]
    if not np.any(v):
        return f'{what} is zero throughout'
    if np.ptp(v) <= 1e-12 * max(1.0, float(np.max(np.abs(v)))):
        return f'{what} is constant ({v[0]:.4g}) throughout'
    return None


def spans_decades(*ys, decades: float = DECADES) -> bool:
    """
    Tell whether |y| spans more than ``decades`` decades (its 99th to 20th percentile).

    Parameters
    ----------
    *ys : array-like
        The data (NaN and zeros ignored).
    decades : float
        The threshold.

    Returns
    -------
    bool
        True where a linear axis would show most of the data as zero.

    """
    m = np.concatenate([np.abs(np.asarray(y, dtype=float)).ravel() for y in ys if y is not None]
                       or [np.zeros(0)])
    m = m[np.isfinite(m) & (m > 0)]
    if m.size < 2:
        return False
    lo, hi = np.percentile(m, [20, 99])
    return hi > lo * 10.0 ** decades


def log_limits(*ys) -> tuple | None:
    """Return (bottom, top) for |y| on a log axis: a floor from the data, not from zeros."""
    m = np.concatenate([np.abs(np.asarray(y, dtype=float)).ravel() for y in ys if y is not None]
                       or [np.zeros(0)])
    m = m[np.isfinite(m) & (m > 0)]
    if not m.size:
        return None
    top = float(m.max())
    return max(float(np.percentile(m, 1)), top * 1e-7) / 2, top * 3


def plot_error(ax, t, y, log: bool, **kw):
    """
    Plot an error against ``t``: |y| on a log axis (exact zeros left out), or y itself.

    Parameters
    ----------
    ax : matplotlib.axes.Axes
        Where.
    t, y : array-like
        The data.
    log : bool
        |y| on a log axis (:func:`spans_decades`), else y on a linear one.
    **kw
        Passed to ``ax.plot``.

    Returns
    -------
    list
        The lines drawn.

    """
    kw.setdefault('linewidth', LINE_WIDTH)
    if not log:
        return ax.plot(t, y, **kw)
    mag = np.abs(np.asarray(y, dtype=float))
    mag = np.where(mag > 0, mag, np.nan)
    ax.set_yscale('log')
    return ax.plot(t, mag, **kw)


def set_log_limits(ax, *ys) -> None:
    """Set a log axis's limits from the data (:func:`log_limits`)."""
    lim = log_limits(*ys)
    if lim:
        ax.set_ylim(*lim)


def events(ax, evs) -> None:
    """
    Draw vertical lines at event instants.

    Parameters
    ----------
    ax : matplotlib.axes.Axes
        Where.
    evs : sequence of (float, str)
        (t, label) pairs.

    """
    for i, (t, label) in enumerate(evs or ()):
        ax.axvline(t, color='k', linestyle=EVENT_STYLES[i % len(EVENT_STYLES)],
                   linewidth=LINE_WIDTH, label=label or None)


def _headroom(ax, rows: int) -> None:
    """Raise the top of the y axis so ``rows`` legend rows sit above the curves."""
    share = min(0.45, 0.13 * rows)       # of the axis height, per legend row of 7 pt text
    lo, hi = ax.get_ylim()
    if ax.get_yscale() == 'log' and lo > 0:
        span = math.log10(hi / lo)
        ax.set_ylim(lo, hi * 10 ** (span * share / (1 - share)))
    else:
        ax.set_ylim(lo, hi + (hi - lo) * share / (1 - share))


def finish(ax, title: str | None = None, *, xlabel: str | None = T_LABEL,
           ylabel: str | None = None, legend: str | None = 'top', ncol: int | None = None):
    """
    Title, labels, grid and legend of one panel, by the package's rules.

    Parameters
    ----------
    ax : matplotlib.axes.Axes
        The panel.
    title : str, optional
        Its title.
    xlabel, ylabel : str, optional
        Axis labels (the x label is dropped where the axis shows no tick labels;
        see :func:`label_time`).
    legend : {'top', 'best', None}
        'top': in a band of head room above the curves (never over them);
        'best': matplotlib's choice (an x-y path); None: no legend.
    ncol : int, optional
        Legend columns (default: up to 3).

    """
    if title:
        ax.set_title(title, fontsize=TITLE_SIZE)
    if xlabel:
        ax.set_xlabel(xlabel)
    if ylabel:
        ax.set_ylabel(ylabel)
    ax.grid(True, alpha=0.3)
    handles, labels = ax.get_legend_handles_labels()
    if not (legend and handles):
        return
    ncol = ncol or (2 if len(handles) == 4 else min(3, len(handles)))   # 4: pairs in columns
    if legend == 'top':
        _headroom(ax, math.ceil(len(handles) / ncol))
        ax.legend(fontsize=LEGEND_SIZE, loc='upper center', ncol=ncol, framealpha=0.85)
    else:
        ax.legend(fontsize=LEGEND_SIZE, loc='best', ncol=ncol, framealpha=0.85)


def label_time(axes) -> None:
    """Keep "t (s)" only under the axes of each column that show x tick labels."""
    grid = np.atleast_2d(axes)
    for col in grid.T:
        shown = [a for a in col if a.get_visible()]
        for a in shown[:-1]:
            if a.get_shared_x_axes().joined(a, shown[-1]):
                a.set_xlabel('')
                a.tick_params(labelbottom=False)
        if shown:
            shown[-1].tick_params(labelbottom=True)


def letter(ax, tag: str) -> None:
    """Prefix a panel's title with its letter, ``(tag)``."""
    ax.set_title(f'({tag}) ' + ax.get_title(), fontsize=TITLE_SIZE)


def hide_unused(axes, used: int) -> None:
    """Hide the grid cells after the first ``used`` (a panel skipped leaves no empty frame)."""
    for a in np.ravel(axes)[used:]:
        a.set_visible(False)


def save(fig: Figure, path) -> Path:
    """
    Save a figure as PNG at the package's dpi.

    Parameters
    ----------
    fig : matplotlib.figure.Figure
        The figure.
    path : str or pathlib.Path
        Where (the directory is created).

    Returns
    -------
    pathlib.Path
        ``path``.

    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=DPI)
    return path
