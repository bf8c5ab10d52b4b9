"""
Intervals for numbers that are samples: bootstrap CIs of medians, paired ratios, win rates.

Percentile bootstrap (numpy, seeded: a report is the same each time it is written); a run
that diverged or failed counts as +inf (it lost). docs/studies.md ("Intervals") says how
each interval treats it and how to read them.
"""
from __future__ import annotations

import numpy as np

from .page import Interval

N_BOOT = 2000
LEVEL = 0.95
SEED = 2011


def _ci(samples: np.ndarray, level: float):
    s = samples[~np.isnan(samples)]
    if not s.size:
        return None, None
    lo, hi = np.quantile(s, [(1 - level) / 2, (1 + level) / 2])
    return float(lo), float(hi)


def _indices(n: int, n_boot: int, seed) -> np.ndarray:
    return np.random.default_rng(SEED if seed is None else seed).integers(0, n, size=(n_boot, n))


def median_ci(x, *, n_boot: int = N_BOOT, level: float = LEVEL, seed=None) -> Interval:
    """
    Return the median of ``x`` with its bootstrap confidence interval.

    Parameters
    ----------
    x : array-like
        The samples (+inf for a diverged run; NaN left out).
    n_boot : int
        Bootstrap resamples.
    level : float
        Confidence level.
    seed : int, optional
        The resampling seed (default :data:`SEED`).

    Returns
    -------
    page.Interval
        value, lo, hi (None for no samples).

    """
    x = np.asarray(x, dtype=float)
    x = x[~np.isnan(x)]
    if not x.size:
        return Interval(None, None, None)
    boots = np.median(x[_indices(x.size, n_boot, seed)], axis=1)
    return Interval(float(np.median(x)), *_ci(boots, level))


def paired_ratio_ci(a, b, *, n_boot: int = N_BOOT, level: float = LEVEL, seed=None):
    """
    Return the median of the paired ratios a_i / b_i with its bootstrap interval.

    Parameters
    ----------
    a, b : array-like
        The same pairs' metrics (+inf: diverged).
    n_boot, level, seed
        As :func:`median_ci`.

    Returns
    -------
    tuple
        (page.Interval, pairs used, pairs left out because both diverged or a value is 0/NaN).

    """
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    ok = ~(np.isnan(a) | np.isnan(b)) & ~(np.isinf(a) & np.isinf(b)) & (b != 0)
    r = a[ok] / b[ok]
    return median_ci(r, n_boot=n_boot, level=level, seed=seed), int(ok.sum()), int((~ok).sum())


def win_rate_ci(a, b, *, n_boot: int = N_BOOT, level: float = LEVEL, seed=None) -> Interval:
    """
    Return the share of pairs where ``a`` < ``b`` (ties half) with its bootstrap interval.

    Parameters
    ----------
    a, b : array-like
        The same pairs' metrics (+inf: diverged; both +inf is a tie).
    n_boot, level, seed
        As :func:`median_ci`.

    Returns
    -------
    page.Interval
        A share in [0, 1] (``percent`` set, so it prints as %).

    """
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    ok = ~(np.isnan(a) | np.isnan(b))
    w = np.where(a[ok] < b[ok], 1.0, np.where(a[ok] == b[ok], 0.5, 0.0))
    return share_ci(w, n_boot=n_boot, level=level, seed=seed)


def share_ci(flags, *, n_boot: int = N_BOOT, level: float = LEVEL, seed=None) -> Interval:
    """
    Return the share of true ``flags`` with its bootstrap interval (e.g. a divergence rate).

    Parameters
    ----------
    flags : array-like of bool
        One per run.
    n_boot, level, seed
        As :func:`median_ci`.

    Returns
    -------
    page.Interval
        A share in [0, 1] (``percent`` set).

    """
    f = np.asarray(flags, dtype=float)
    if not f.size:
        return Interval(None, None, None, percent=True)
    boots = f[_indices(f.size, n_boot, seed)].mean(axis=1)
    return Interval(float(f.mean()), *_ci(boots, level), percent=True)
