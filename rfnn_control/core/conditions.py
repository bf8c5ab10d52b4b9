"""
Conditions a real arm has and the paper's simulation does not (docs/model.md, beyond the paper).

Each is a small deterministic object stepped once per 1 ms sample by the plant
(core/plant.py), so the in-process simulator and the plant node apply them
identically and a lockstep node run stays bit-equal to ``simulate()``:

- :class:`JointSensor`: what the controller measures, the encoder's quantized
  position q_m = Δ round((q + n)/Δ) with Δ = 2π/counts and seeded white noise
  n, and a velocity estimate: the true q̇, the backward difference
  (q_m[k] − q_m[k−1])/T, or that difference through a first-order low-pass.
- :class:`CommandDelay`: the command computed from state k acts from step k + d.
- :class:`ActuatorLag`: first-order lag T ṫ + t = τd between the commanded and
  the produced torque, before the deadzone.

All are off at their defaults (0 counts, ``true`` velocity, no noise, no delay,
no lag), and the plant then bypasses them, so the paper's runs do not change.
"""
from __future__ import annotations

from collections import deque
import math
import random

VELOCITY_ESTIMATES = ('true', 'difference', 'filtered')


def quantize(q: float, step: float) -> float:
    """
    Return the encoder reading of an angle: the nearest multiple of ``step``.

    Parameters
    ----------
    q : float
        Angle (rad).
    step : float
        Resolution Δ = 2π/counts (rad); 0 leaves q unchanged.

    Returns
    -------
    float
        Δ · round(q/Δ), halves rounded up (a mid-tread quantizer: zero-mean error).

    """
    if step == 0.0:
        return q
    return step * math.floor(q / step + 0.5)


def lowpass_gain(cutoff_hz: float, dt: float) -> float:
    """
    Return the gain α of the sampled first-order low-pass y += α (x − y).

    Parameters
    ----------
    cutoff_hz : float
        Corner frequency f_c (Hz), below the Nyquist frequency 1/(2 dt).
    dt : float
        Sample period (s).

    Returns
    -------
    float
        α = 1 − exp(−2π f_c dt): the exact step response of 1/(1 + s/(2π f_c))
        to an input held over the sample.

    """
    return 1.0 - math.exp(-2.0 * math.pi * cutoff_hz * dt)


class JointSensor:
    """
    Encoder, measurement noise and velocity estimator for both joints.

    Parameters
    ----------
    counts : int
        Encoder counts per revolution; 0 = an ideal (unquantized) position.
    velocity_estimate : str
        ``true`` (the plant's q̇), ``difference`` or ``filtered``.
    filter_hz : float
        Low-pass corner of ``filtered`` (Hz).
    noise_std : float
        Standard deviation of the white noise on each position (rad).
    seed : int
        Seed of the noise generator (Python's Mersenne Twister, identical on
        every platform).
    dt : float
        Sample period (s).
    qdot0 : sequence of float
        The initial joint speeds (rad/s): the estimate at step 0, where no
        earlier sample exists (the arm starts from a known state).

    """

    def __init__(self, counts, velocity_estimate, filter_hz, noise_std, seed, dt, qdot0):
        if velocity_estimate not in VELOCITY_ESTIMATES:
            raise ValueError(f'velocity_estimate {velocity_estimate!r} is not one of '
                             f"{', '.join(VELOCITY_ESTIMATES)}")
        self.step_rad = 2.0 * math.pi / counts if counts else 0.0
        self.estimate = velocity_estimate
        self.alpha = lowpass_gain(filter_hz, dt) if velocity_estimate == 'filtered' else 1.0
        self.noise_std = float(noise_std)
        self.rng = random.Random(seed)
        self.dt = dt
        self._prev = None                  # last measured positions
        self._v = (float(qdot0[0]), float(qdot0[1]))

    @property
    def ideal(self) -> bool:
        """Return True when the measurement is the true state (the plant skips it)."""
        return self.step_rad == 0.0 and self.noise_std == 0.0 and self.estimate == 'true'

    def measure(self, q1, q2, v1, v2):
        """
        Return the measured state for the true state of the next sample.

        Call once per sample, in order (k = 0, 1, ...): the noise draws and the
        velocity estimators advance with each call.

        Parameters
        ----------
        q1, q2 : float
            True joint angles (rad).
        v1, v2 : float
            True joint speeds (rad/s).

        Returns
        -------
        tuple of float
            (q_m1, q_m2, v̂1, v̂2): quantized noisy angles (rad) and the
            velocity estimate (rad/s).

        """
        if self.noise_std:
            q1 += self.rng.gauss(0.0, self.noise_std)
            q2 += self.rng.gauss(0.0, self.noise_std)
        m = (quantize(q1, self.step_rad), quantize(q2, self.step_rad))
        if self.estimate == 'true':
            v = (v1, v2)
        elif self._prev is None:
            v = self._v
        else:
            d = ((m[0] - self._prev[0]) / self.dt, (m[1] - self._prev[1]) / self.dt)
            a, vp = self.alpha, self._v
            v = d if self.estimate == 'difference' else (vp[0] + a * (d[0] - vp[0]),
                                                         vp[1] + a * (d[1] - vp[1]))
        self._prev, self._v = m, v
        return m[0], m[1], v[0], v[1]

    def pack(self, n: int) -> tuple:
        """
        Return this sensor's numbers for the compiled loop (core/fast.py).

        Parameters
        ----------
        n : int
            How many measurements the loop takes.

        Returns
        -------
        tuple
            ((Δ, noise on, α, dt, the estimate's index in VELOCITY_ESTIMATES),
            the last measured angles or None, the last estimate, the noise
            draws of the next ``n`` measurements in order (pairs; empty without
            noise)). This sensor's generator does not advance.

        """
        rng = random.Random()
        rng.setstate(self.rng.getstate())
        std = self.noise_std
        draws = [(rng.gauss(0.0, std), rng.gauss(0.0, std)) for _ in range(n)] if std else []
        return ((self.step_rad, bool(std), self.alpha, self.dt,
                 VELOCITY_ESTIMATES.index(self.estimate)), self._prev, self._v, draws)


class CommandDelay:
    """
    FIFO of d samples: what goes in at step k comes out at step k + d.

    Parameters
    ----------
    steps : int
        The delay d in samples (≥ 0); 0 passes every item through.
    fill : object
        What comes out over the first d steps (the drive's command before any
        arrives: the plant's safe command).

    """

    def __init__(self, steps: int, fill):
        if isinstance(steps, bool) or not isinstance(steps, int) or steps < 0:
            raise ValueError(f'command_delay_steps {steps!r} is not an integer >= 0')
        self.steps = steps
        self._fifo = deque([fill] * steps)

    def step(self, item):
        """
        Push this step's item and return the one in force.

        Parameters
        ----------
        item : object
            The command computed from the current state.

        Returns
        -------
        object
            The command pushed ``steps`` calls ago (``item`` itself when d = 0).

        """
        if not self.steps:
            return item
        self._fifo.append(item)
        return self._fifo.popleft()

    def pack(self) -> tuple:
        """
        Return the queued items for the compiled loop (core/fast.py), oldest first.

        Returns
        -------
        tuple
            The ``steps`` items in the FIFO (the next one to come out first).

        """
        return tuple(self._fifo)


class ActuatorLag:
    """
    First-order lag T ṫ + t = τd per joint, advanced exactly over held inputs.

    Parameters
    ----------
    time_constant : float
        T (s); 0 = no lag.
    initial : sequence of float
        The produced torques at t = 0 (Nm).

    """

    def __init__(self, time_constant: float, initial=(0.0, 0.0)):
        self.T = float(time_constant)
        self.state = (float(initial[0]), float(initial[1]))

    def advance(self, cmd, h: float):
        """
        Hold ``cmd`` over ``h`` seconds; return the mean produced torque over it.

        Parameters
        ----------
        cmd : sequence of float
            Commanded torques τd (Nm), constant over the interval.
        h : float
            Interval length (s).

        Returns
        -------
        tuple of float
            Mean of t(s) = τd + (t0 − τd) exp(−s/T) over [0, h] per joint
            (the state moves to its value at h). Without lag, ``cmd``.

        """
        if self.T == 0.0:
            return (cmd[0], cmd[1])
        e = math.exp(-h / self.T)
        w = self.T / h * (1.0 - e)         # mean of exp(−s/T) over [0, h]
        s0, s1 = self.state
        self.state = (cmd[0] + (s0 - cmd[0]) * e, cmd[1] + (s1 - cmd[1]) * e)
        return (cmd[0] + (s0 - cmd[0]) * w, cmd[1] + (s1 - cmd[1]) * w)

    def pack(self, h: float) -> tuple:
        """
        Return the lag's numbers for the compiled loop (core/fast.py).

        Parameters
        ----------
        h : float
            The interval each ``advance`` holds a command over (s).

        Returns
        -------
        tuple
            (T, e, w, state): ``advance``'s constants over ``h``, computed as
            it computes them (both 0 without lag), and the produced torques now.

        """
        if self.T == 0.0:
            return self.T, 0.0, 0.0, self.state
        e = math.exp(-h / self.T)
        return self.T, e, self.T / h * (1.0 - e), self.state
