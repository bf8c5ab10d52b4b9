"""
Command-delay compensation: predict the state over the command's age.

:class:`StatePredictor` is a Smith predictor with the controller's own model,
:class:`IdentifiedPredictor` chooses the age online; a free-running setting only
(config/realtime_paper.yaml). docs/performance.md ("Holding the paper's gains
free-running") gives the model, the choice of the age and the measurements.
"""
from __future__ import annotations

import math

from .trajectories import ReferenceSample


def flight_segments(age: float, dt: float, start: float, end: float):
    """
    Return which earlier command acts over which part of [t_k + start, t_k + end].

    The command from state j acts over [t_j + age, t_j+1 + age]; the one from
    state k - m therefore over [age - m T, age - (m - 1) T] relative to t_k.

    Parameters
    ----------
    age : float
        Command age δ (s), >= 0.
    dt : float
        Sample period T (s), > 0.
    start, end : float
        The interval, relative to t_k (s), start <= end <= age.

    Returns
    -------
    list of (int, float)
        (m, overlap length in s), oldest command first; the lengths sum to
        ``end - start``.

    """
    out = []
    m = int(math.floor((age - start) / dt - 1e-9)) + 1
    while m >= 1:
        length = min(end, age - (m - 1) * dt) - max(start, age - m * dt)
        if length > 1e-12:
            out.append((m, length))
        m -= 1
    return out


class StatePredictor:
    """
    Predict the joint state over the command age from the commands in flight.

    Each command's acceleration u_bs / M̄ (19), plus the disturbance of the last
    step (:meth:`disturbance`, low-passed by ``beta``).

    Parameters
    ----------
    dt : float
        Sample period T (s).
    age : float
        Command age δ (s): from the state's stamp t_k until the command from
        it starts to act on the plant.
    M_bar : sequence of float
        The diagonal inertia M̄ of the backstepping feedback (19), per joint.

    """

    def __init__(self, dt: float, age: float, M_bar, beta: float = 0.1):
        if not (dt > 0 and age >= 0):
            raise ValueError(f'StatePredictor: need dt > 0 and age >= 0, got dt={dt}, '
                             f'age={age}')
        self.dt, self.age = dt, age
        self.inv_M = tuple(1.0 / m if m > 0 else 0.0 for m in M_bar)
        self.ahead = flight_segments(age, dt, 0.0, age)      # [t_k, t_k + δ]
        self.last_step = flight_segments(age, dt, -dt, 0.0)  # [t_k-1, t_k]
        depth = max(m for m, _ in self.ahead + self.last_step)
        self.accel = [(0.0, 0.0)] * depth      # u_bs / M̄ of state k - m at [depth - m]
        self.prev_qd = None
        self.beta, self.d = beta, (0.0, 0.0)

    def _commanded(self, m):
        return self.accel[len(self.accel) - m]

    def reset(self):
        """Forget the commands in flight and the last step (after a transport gap)."""
        self.accel = [(0.0, 0.0)] * len(self.accel)
        self.prev_qd, self.d = None, (0.0, 0.0)

    def disturbance(self, qd):
        """
        Return the acceleration the commands did not explain over the last step.

        Parameters
        ----------
        qd : sequence of float
            Measured q̇ (rad/s) at t_k.

        Returns
        -------
        tuple of float
            (q̇_k - q̇_k-1) / T minus the mean commanded acceleration (rad/s²);
            zero at the first state.

        """
        if self.prev_qd is None:
            return 0.0, 0.0
        c1 = c2 = 0.0
        for m, h in self.last_step:
            a = self._commanded(m)
            c1 += a[0] * h
            c2 += a[1] * h
        dt = self.dt
        return ((qd[0] - self.prev_qd[0] - c1) / dt, (qd[1] - self.prev_qd[1] - c2) / dt)

    def predict(self, q, qd, ref):
        """
        Return the state and reference at t_k + δ for the law to act on.

        Parameters
        ----------
        q, qd : sequence of float
            Measured q (rad), q̇ (rad/s) at t_k.
        ref : trajectories.ReferenceSample
            The reference at t_k.

        Returns
        -------
        tuple
            (q̂, q̇̂, reference) at t_k + δ.

        """
        self.observe(qd)
        return self.extrapolate(q, qd, ref)

    def observe(self, qd):
        """
        Take the state's velocity: update the filtered disturbance.

        Parameters
        ----------
        qd : sequence of float
            Measured q̇ (rad/s) at t_k.

        Returns
        -------
        tuple of float
            This step's unfiltered disturbance (:meth:`disturbance`).

        """
        m = self.disturbance(qd)
        b = self.beta
        self.d = (self.d[0] + b * (m[0] - self.d[0]), self.d[1] + b * (m[1] - self.d[1]))
        self.prev_qd = (qd[0], qd[1])
        return m

    def extrapolate(self, q, qd, ref):
        """
        Return (q̂, q̇̂, reference) at t_k + δ with the disturbance already observed.

        Parameters
        ----------
        q, qd : sequence of float
            Measured q (rad), q̇ (rad/s) at t_k.
        ref : trajectories.ReferenceSample
            The reference at t_k.

        Returns
        -------
        tuple
            (q̂, q̇̂, reference) at t_k + δ.

        """
        d1, d2 = self.d
        q1, q2 = q[0], q[1]
        v1, v2 = qd[0], qd[1]
        for m, h in self.ahead:
            a = self._commanded(m)
            a1, a2 = a[0] + d1, a[1] + d2
            q1 += v1 * h + 0.5 * a1 * h * h
            q2 += v2 * h + 0.5 * a2 * h * h
            v1 += a1 * h
            v2 += a2 * h
        return (q1, q2), (v1, v2), advance(ref, self.age)

    def record(self, u_bs):
        """
        Remember the acceleration the newest command asks for, u_bs / M̄ (19).

        Parameters
        ----------
        u_bs : sequence of float
            The backstepping feedback of the command just computed (Nm).

        """
        self.accel.pop(0)
        self.accel.append((u_bs[0] * self.inv_M[0], u_bs[1] * self.inv_M[1]))


class IdentifiedPredictor:
    """
    A StatePredictor whose command age is identified online among candidates.

    A candidate's score is the torque-weighted square of the step-to-step change
    of its disturbance (:meth:`StatePredictor.disturbance`), averaged over
    ~``window`` steps; the prediction uses the lowest (docs/performance.md).

    Parameters
    ----------
    dt : float
        Sample period T (s).
    max_age : float
        Largest candidate age (s); candidates 0, T/2, T, ... up to it (a plant
        with two RK4 substeps per step applies a command from the next half
        step).
    M_bar : sequence of float
        The diagonal inertia M̄ of (19), per joint.
    window : float
        Steps the scores average over (exponential).

    """

    def __init__(self, dt: float, max_age: float, M_bar, window: float = 50.0):
        n = int(math.floor(max_age / (dt / 2) + 1e-9))
        self.ages = tuple(i * dt / 2 for i in range(n + 1))
        self.predictors = [StatePredictor(dt, a, M_bar) for a in self.ages]
        self.weight = (M_bar[0] * M_bar[0], M_bar[1] * M_bar[1])
        self.keep = 1.0 - 1.0 / window
        self.scores = [0.0] * len(self.ages)
        self.prev = [None] * len(self.ages)
        self.choice = len(self.ages) // 2
        self.age = self.ages[self.choice]

    def predict(self, q, qd, ref):
        """
        Score every candidate on the last step; predict with the best one.

        Parameters
        ----------
        q, qd : sequence of float
            Measured q (rad), q̇ (rad/s) at t_k.
        ref : trajectories.ReferenceSample
            The reference at t_k.

        Returns
        -------
        tuple
            (q̂, q̇̂, reference) at t_k + δ of the chosen candidate.

        """
        w1, w2, keep = self.weight[0], self.weight[1], self.keep
        for i, p in enumerate(self.predictors):
            d = p.observe(qd)
            prev = self.prev[i]
            if prev is not None:
                e1, e2 = d[0] - prev[0], d[1] - prev[1]
                self.scores[i] = keep * self.scores[i] + (1.0 - keep) * (
                    w1 * e1 * e1 + w2 * e2 * e2)
            self.prev[i] = d
        if any(self.scores):          # all zero: no step scored yet, the middle one stays
            self.choice = min(range(len(self.scores)), key=self.scores.__getitem__)
            self.age = self.ages[self.choice]
        return self.predictors[self.choice].extrapolate(q, qd, ref)

    def reset(self):
        """Forget every candidate's commands in flight and last step; keep the scores."""
        for p in self.predictors:
            p.reset()
        self.prev = [None] * len(self.ages)

    def record(self, u_bs):
        """
        Remember the newest command's u_bs / M̄ in every candidate.

        Parameters
        ----------
        u_bs : sequence of float
            The backstepping feedback of the command just computed (Nm).

        """
        for p in self.predictors:
            p.record(u_bs)


def make_predictor(params: dict):
    """
    Return the predictor a ``controller_node`` parameter set asks for, or None.

    Parameters
    ----------
    params : dict
        Validated parameters: ``dt``, ``M_bar``, ``delay_compensation``
        ('none', 'fixed' or 'identified') and ``command_age`` (s).

    Returns
    -------
    StatePredictor, IdentifiedPredictor or None
        None when ``delay_compensation`` is 'none' (the paper's law, unchanged).

    """
    kind = {'fixed': StatePredictor, 'identified': IdentifiedPredictor}.get(
        params['delay_compensation'])
    return None if kind is None else kind(params['dt'], params['command_age'], params['M_bar'])


def advance(ref: ReferenceSample, h: float) -> ReferenceSample:
    """
    Return the reference h seconds later, from its own derivatives.

    Parameters
    ----------
    ref : trajectories.ReferenceSample
        The reference q_d, q̇_d, q̈_d at t.
    h : float
        How far ahead (s).

    Returns
    -------
    trajectories.ReferenceSample
        q_d + q̇_d h + q̈_d h² / 2, q̇_d + q̈_d h, q̈_d (the same Cartesian point).

    """
    if h == 0:
        return ref
    q, qd, qdd = ref.q, ref.qd, ref.qdd
    return ReferenceSample(
        (q[0] + qd[0] * h + 0.5 * qdd[0] * h * h, q[1] + qd[1] * h + 0.5 * qdd[1] * h * h),
        (qd[0] + qdd[0] * h, qd[1] + qdd[1] * h), qdd, ref.xy)
