"""
What goes around the control law on a real arm: a smooth approach and output limits.

``Shaping`` holds the ``Approach`` (a quintic Hermite blend from the arm's measured
state) and the ``OutputLimiter`` as the parameters configure them; ``simulation.run``
and controller_node call the same two methods. docs/nodes.md ("Soft start and
limits") gives the rules; off (config/paper.yaml) both return their argument itself.
"""
from __future__ import annotations

import math

from .trajectories import ReferenceSample

# Shaping.pack's layout, by name (core/fast.py reads it so); a pair per joint from its index
STARTED, APPROACH_T, APPROACH_T0, APPROACH_COEF = 0, 1, 2, 3     # coefficients: 3 per joint
EFFORT_LIMIT, RATE_LIMIT, LIMITS_OFF, HAS_PREVIOUS, PREVIOUS = 9, 11, 13, 14, 15


def _blend(x: float) -> tuple:
    """
    Return the quintic Hermite basis at x in [0, 1]: ((H0, H0', H0''), (H1, ..), (H2, ..)).

    H0 takes a unit value, H1 a unit slope, H2 a unit curvature at x = 0 to
    zero value, slope and curvature at x = 1.
    """
    x2, x3 = x * x, x * x * x
    x4, x5 = x3 * x, x3 * x2
    h0 = (1 - 10 * x3 + 15 * x4 - 6 * x5, -30 * x2 + 60 * x3 - 30 * x4,
          -60 * x + 180 * x2 - 120 * x3)
    h1 = (x - 6 * x3 + 8 * x4 - 3 * x5, 1 - 18 * x2 + 32 * x3 - 15 * x4,
          -36 * x + 96 * x2 - 60 * x3)
    h2 = (0.5 * (x2 - 3 * x3 + 3 * x4 - x5), 0.5 * (2 * x - 9 * x2 + 12 * x3 - 5 * x4),
          0.5 * (2 - 18 * x + 36 * x2 - 20 * x3))
    return h0, h1, h2


class Approach:
    """
    From the arm's measured state to the trajectory over ``duration`` seconds.

    Parameters
    ----------
    duration : float
        The approach time T (s); 0 makes :meth:`shape` the identity.

    """

    def __init__(self, duration: float):
        self.duration = duration
        self.t0 = None           # when the approach started (None: not started)
        self._coef = None        # per joint: (deviation, its slope per unit x, curvature)

    def start(self, t: float, q, qd, r: ReferenceSample):
        """
        Start the approach at time ``t`` from the measured q, q̇.

        Parameters
        ----------
        t : float
            The reference time of the first state (s).
        q, qd : sequence of float
            The arm's measured angles (rad) and speeds (rad/s) then.
        r : ReferenceSample
            The trajectory at ``t``.

        """
        T = self.duration
        self.t0 = t
        # d(0) = q - q_d, d'(0)/T = q̇ - q̇_d, d''(0)/T² = -q̈_d (the blend's acceleration 0)
        self._coef = tuple((q[i] - r.q[i], T * (qd[i] - r.qd[i]), -T * T * r.qdd[i])
                           for i in range(2))

    @property
    def active(self) -> bool:
        """Whether a started approach can still change the reference."""
        return self.duration > 0 and self.t0 is not None

    def shape(self, t: float, r: ReferenceSample) -> ReferenceSample:
        """
        Return the reference to track at time ``t``.

        Parameters
        ----------
        t : float
            Reference time (s), not before the start.
        r : ReferenceSample
            The trajectory at ``t``.

        Returns
        -------
        ReferenceSample
            ``r`` itself once the approach is over (or off); else ``r`` plus
            the blended deviation.

        """
        if not self.active:
            return r
        T = self.duration
        x = (t - self.t0) / T
        if x >= 1.0:
            self.t0 = None       # over: from now on the trajectory itself
            return r
        h0, h1, h2 = _blend(max(x, 0.0))
        q, qd, qdd = list(r.q), list(r.qd), list(r.qdd)
        for i, (a0, a1, a2) in enumerate(self._coef):
            q[i] += a0 * h0[0] + a1 * h1[0] + a2 * h2[0]
            qd[i] += (a0 * h0[1] + a1 * h1[1] + a2 * h2[1]) / T
            qdd[i] += (a0 * h0[2] + a1 * h1[2] + a2 * h2[2]) / (T * T)
        return ReferenceSample(tuple(q), tuple(qd), tuple(qdd), r.xy)

    def pack(self) -> tuple:
        """Return (T, t0 (NaN: not started or over), the coefficients per joint (6))."""
        coef = self._coef if self.t0 is not None else ((0.0,) * 3,) * 2
        return (self.duration, math.nan if self.t0 is None else self.t0, *coef[0], *coef[1])


class OutputLimiter:
    """
    Effort and torque-rate limits on the command, per joint, with saturation counts.

    Parameters
    ----------
    effort_limits : sequence of float
        |τd_i| <= effort_limits[i] (Nm); 0 = no limit.
    rate_limits : sequence of float
        |τd_i - τd_i,prev| <= rate_limits[i] · elapsed (Nm/s); 0 = no limit.

    """

    def __init__(self, effort_limits, rate_limits):
        self.effort_limits = tuple(float(x) for x in effort_limits)
        self.rate_limits = tuple(float(x) for x in rate_limits)
        self.off = not any(self.effort_limits) and not any(self.rate_limits)
        self.n_effort = [0, 0]       # commands clamped to the effort limit, per joint
        self.n_rate = [0, 0]         # commands held back by the rate limit, per joint
        self.prev = None             # the last command sent (None: no rate limit yet)

    def reset(self, tau=None):
        """Forget the last command (the next one is rate limited from ``tau``, if given)."""
        self.prev = None if tau is None else tuple(tau)

    @property
    def saturated(self) -> int:
        """Return how many joint commands were limited so far."""
        return sum(self.n_effort) + sum(self.n_rate)

    def apply(self, tau, elapsed: float) -> tuple:
        """
        Return the command within the limits.

        Parameters
        ----------
        tau : sequence of float
            The law's τd per joint (Nm).
        elapsed : float
            Time since the previous command's state (s), for the rate limit.

        Returns
        -------
        tuple of float
            ``tau`` itself when no limit is set; else each component limited
            (a value within its limits is returned unchanged, to the bit).

        """
        if self.off:
            return tau
        out = list(tau)
        prev = self.prev
        for i in range(2):
            x = out[i]
            rate = self.rate_limits[i]
            if rate and prev is not None:
                step = rate * max(elapsed, 0.0)
                if x > prev[i] + step:
                    x, self.n_rate[i] = prev[i] + step, self.n_rate[i] + 1
                elif x < prev[i] - step:
                    x, self.n_rate[i] = prev[i] - step, self.n_rate[i] + 1
            lim = self.effort_limits[i]
            if lim and not -lim <= x <= lim:
                # NaN fails the comparison: the law never returns one (update checks)
                x, self.n_effort[i] = (lim if x > 0 else -lim), self.n_effort[i] + 1
            out[i] = x
        self.prev = (out[0], out[1])
        return self.prev

    def pack(self) -> tuple:
        """Return (effort limits (2), rate limits (2), off, a previous command, its torques)."""
        prev = self.prev
        return (*self.effort_limits, *self.rate_limits, float(self.off), float(prev is not None),
                *(prev or (0.0, 0.0)))


class Shaping:
    """
    The approach and the output limits of one controller_node parameter set.

    Parameters
    ----------
    params : dict
        Validated ``controller_node`` parameters (``approach_time``,
        ``effort_limits``, ``effort_rate_limits``).

    """

    def __init__(self, params: dict):
        self.approach = Approach(params['approach_time'])
        self.limiter = OutputLimiter(params['effort_limits'], params['effort_rate_limits'])
        self._started = False

    def restart(self):
        """
        Start over: the next reference starts a new approach.

        The rate limit goes on from the last command sent (an effort controller
        holds it, so the next command ramps from there, not from zero).
        """
        self._started = False
        self.approach.t0 = None

    def reference(self, t: float, r: ReferenceSample, q, qd) -> ReferenceSample:
        """
        Return the reference to track at ``t`` (the first call starts the approach).

        Parameters
        ----------
        t : float
            Reference time (s).
        r : ReferenceSample
            The trajectory at ``t``.
        q, qd : sequence of float
            The measured state at ``t``.

        Returns
        -------
        ReferenceSample

        """
        if not self._started:
            self._started = True
            if self.approach.duration > 0:
                self.approach.start(t, q, qd, r)
        return self.approach.shape(t, r)

    def limit(self, tau, elapsed: float):
        """Return the command within the output limits (``OutputLimiter.apply``)."""
        return self.limiter.apply(tau, elapsed)

    def pack(self) -> tuple:
        """
        Return the approach and the limits for the compiled loop (core/fast.py), as of now.

        Returns
        -------
        tuple of float
            (started, T, t0 (NaN: none), the approach's coefficients per joint
            (6), effort limits (2), rate limits (2), limits off, a previous
            command, its two torques).

        """
        return (float(self._started), *self.approach.pack(), *self.limiter.pack())
