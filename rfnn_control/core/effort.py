"""
What the commanded torque costs and whether it chatters: the effort columns of a study row.

One function computes them from a run's histories, so the compiled loop
(core/fast.py) and the logged path (``fast.metrics_of``) give the same
numbers to the bit, and ``rfnn analyze`` (analysis/metrics.py) uses the same
spectrum. The chatter rule and its measurements: docs/analysis.md, "Chatter".
"""
from __future__ import annotations

import math

import numpy as np

CHATTER_HZ = 50.0       # Hz: commanded-torque power above it is chatter's (docs/analysis.md)
# a run chatters where some joint's commanded torque changes faster than this, RMS over
# the run: smooth runs measured at most 6.1e3 N m/s (encoder noise through the velocity
# filter), the limit-cycling RFNN presets of issue 21 at least 4.3e4 (docs/analysis.md,
# "Chatter"). The share above CHATTER_HZ is reported, not judged: with the torque's
# large mean removed it swings with the record's length (0.26 over 4.5 s, 0.91 over 1.5 s
# for the same smooth run)
CHATTER_RATE = 3.0e4    # N m/s
CHATTER_RULE = (f'an RMS commanded-torque rate above {CHATTER_RATE:.3g} N·m/s on some '
                'joint')
MIN_SAMPLES = 64        # fewer samples give no spectrum worth a share

# the effort columns of a study row, in order (docs/studies.md)
EFFORT_COLUMNS = ('tau_rms_1', 'tau_rms_2', 'tau_peak_1', 'tau_peak_2', 'tau_rate_rms_1',
                  'tau_rate_rms_2', 'hf_share_1', 'hf_share_2', 'energy_mech', 'energy_sq',
                  'saturated_fraction', 'saturated_fraction_1', 'saturated_fraction_2',
                  'chatter')


def power_spectrum(x, dt: float):
    """
    Return the one-sided power spectral density of ``x`` with its mean removed.

    A Hann window; NaN samples are left out (the record is taken as contiguous).

    Parameters
    ----------
    x : array-like
        The signal (e.g. N·m).
    dt : float
        Sample period (s).

    Returns
    -------
    tuple of numpy.ndarray
        (frequencies in Hz, power in x-units² per Hz).

    """
    x = np.asarray(x, dtype=float)
    x = x[np.isfinite(x)]
    w = np.hanning(len(x))
    spec = np.fft.rfft((x - x.mean()) * w)
    p = 2.0 * dt * np.abs(spec) ** 2 / np.sum(w ** 2)
    return np.fft.rfftfreq(len(x), dt), p


def high_frequency_share(x, dt: float, split_hz: float = CHATTER_HZ) -> float:
    """
    Return the share of ``x``'s power (mean removed) above ``split_hz``.

    Parameters
    ----------
    x : array-like
        The signal.
    dt : float
        Sample period (s).
    split_hz : float
        The frequency above which power counts.

    Returns
    -------
    float
        In [0, 1]; NaN for fewer than ``MIN_SAMPLES`` finite samples or a
        constant signal.

    """
    x = np.asarray(x, dtype=float)
    if np.isfinite(x).sum() < MIN_SAMPLES:
        return math.nan
    f, p = power_spectrum(x, dt)
    total = float(p[1:].sum())
    return float(p[f > split_hz].sum() / total) if total > 0 else math.nan


def chatters(rates) -> bool:
    """
    Apply the chatter rule to one run (docs/analysis.md, "Chatter").

    Parameters
    ----------
    rates : sequence of float
        ``tau_rate_rms_i`` per joint (N·m/s; NaN: not known).

    Returns
    -------
    bool
        True if some joint's RMS torque rate exceeds ``CHATTER_RATE``.

    """
    return any(r > CHATTER_RATE for r in rates if r == r)


def _rms(x) -> float:
    return float(np.sqrt(np.mean(np.square(x)))) if len(x) else math.nan


def effort_metrics(cmd, applied, q, saturated, dt: float, k0: int) -> dict:
    """
    Return the effort, energy, saturation and chatter columns of one run.

    Parameters
    ----------
    cmd : sequence of numpy.ndarray
        The commanded torque τd sent per step (N·m), joints 1 and 2.
    applied : sequence of numpy.ndarray
        The torque after the drive limit and the deadzone over each step (N·m).
    q : sequence of numpy.ndarray
        The true joint angles at the start of each step (rad).
    saturated : sequence of numpy.ndarray
        1 where the drive clipped the step's command, else 0, per joint; the
        last row (no step after it) is left out.
    dt : float
        Sample period (s).
    k0 : int
        The first step after the transient (the high-frequency share is of
        the steps from it on).

    Returns
    -------
    dict
        :data:`EFFORT_COLUMNS`: tau_rms_i, tau_peak_i (N·m) and tau_rate_rms_i
        (N·m/s) of the command over the whole run; hf_share_i (share of the
        command's power above ``CHATTER_HZ`` after the transient); energy_mech
        (J, ∫Σ τ q̇ dt of the applied torque: Σ_k τ_k (q_k+1 − q_k), exact for
        a torque constant over each step); energy_sq (N²·m²·s, ∫Σ τd² dt of
        the command); saturated_fraction (share of steps with some joint
        clipped) and per joint; chatter (:func:`chatters`).

    """
    out = {}
    for i, c in ((1, cmd[0]), (2, cmd[1])):
        out[f'tau_rms_{i}'] = _rms(c)
        out[f'tau_peak_{i}'] = float(np.max(np.abs(c))) if len(c) else math.nan
        out[f'tau_rate_rms_{i}'] = _rms(np.diff(c) / dt)
    for i, c in ((1, cmd[0]), (2, cmd[1])):
        out[f'hf_share_{i}'] = high_frequency_share(c[k0:], dt)
    # the work over each step, not τ_k q̇_k dt: a torque that flips every step meets
    # the speed the previous step left, and the left-point sum turns negative
    out['energy_mech'] = float(np.sum(applied[0][:-1] * np.diff(q[0])
                                      + applied[1][:-1] * np.diff(q[1])))
    out['energy_sq'] = float(np.sum(cmd[0] * cmd[0] + cmd[1] * cmd[1]) * dt)
    # the last row took no step of its own (it repeats the step before's flags)
    s1, s2 = np.asarray(saturated[0])[:-1] != 0.0, np.asarray(saturated[1])[:-1] != 0.0
    n = len(s1)
    out['saturated_fraction'] = float(np.count_nonzero(s1 | s2) / n) if n else math.nan
    out['saturated_fraction_1'] = float(np.count_nonzero(s1) / n) if n else math.nan
    out['saturated_fraction_2'] = float(np.count_nonzero(s2) / n) if n else math.nan
    out['chatter'] = chatters((out['tau_rate_rms_1'], out['tau_rate_rms_2']))
    return out
