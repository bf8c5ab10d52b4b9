"""
Controllers behind one interface: state and reference in, commanded torque out.

Backstepping (15)-(23) with y1 = q_d − q and y2 = q̇ − Λ1 y1 − q̇_d, and the law

    u = u_bs + u_rfnn + û_f + u_r,        τd = precompensate(u, d̂±)     (32), (40), (28)

u_bs = M̄ (q̈_d + Λ1 ẏ1 − Λ2 y2 + y1) is the backstepping feedback of (19) with
a constant diagonal inertia M̄ in place of M(q) (no model: docs/model.md says
why it stays explicit); the RFNN learns the rest of u_w (20) online;
û_f = T̂_f (26); u_r = −(r²+1)/(2r²) y2 (45, sign for our y2).

PD is the backstepping feedback alone; the four RFNN variants differ by
which estimators run (``registry.Entry.features``).
"""
from __future__ import annotations

import math

from .base import check, errors, packed, TRUE_FRICTION
from .registry import entry
from ..deadzone import precompensate
from ..delay_compensation import make_predictor
from ..estimators import DeadzoneEstimator, FrictionObserver, TF
from ..rfnn import RFNN
from ...interfaces import CONTROLLER_SIGNALS, SIGNAL_NAMES

SIGNALS = CONTROLLER_SIGNALS   # the signal table (names, units) is the contract's
# pack()'s layout, by name (core/fast.py reads it so): where a pair per joint starts
LAMBDA2, M_BAR, K_R, INPUT_SCALE, OUTPUT_SCALE, Y2_SCALE = 2, 4, 6, 8, 12, 14   # gains
ETA_DT, WF_LIMIT, ORACLE_GAIN, SMOOTHING, DZ_J, DZ_MAX = 16, 17, 18, 19, 20, 22
USE_RFNN, USE_FO, USE_DO, ORACLE, EFFORT_SELECTOR = 0, 1, 2, 3, 4                # flags
D_PLUS, D_MINUS, XI = 0, 2, 4                                                    # state


class BacksteppingController:
    """PD or backstepping + RFNN with optional friction and deadzone estimators."""

    signal_names = SIGNAL_NAMES

    def __init__(self, params: dict):
        p = params
        self.name = p['controller']
        self.use_rfnn, self.use_fo, self.use_do = entry(self.name).switches
        self.dt = p['dt']
        self.Lambda1, self.Lambda2, self.M_bar = p['Lambda1'], p['Lambda2'], p['M_bar']
        self.k_r = [(r * r + 1.0) / (2.0 * r * r) for r in p['r']]
        self.input_scale, self.output_scale = p['input_scale'], p['output_scale']
        self.y2_scale = p['y2_scale']
        self.rfnn = RFNN(p['seed'], p['eta'], p['wf_limit'])
        self.observer = FrictionObserver(p['Ts_n'], p['Tc_n'], p['qdot_s_n'], p['sigma0_hat0'],
                                         p['sigma3_hat0'], p['sigma4_hat0'], p['a_hat0'],
                                         p['eta_sigma0'], p['eta_sigma3'], p['eta_sigma4'],
                                         p['eta_a'], p['estimate_bounds'])
        self.deadzones = [DeadzoneEstimator(p['J_deadzone'], p['d_max'][i], p['d_hat0'][i],
                                            p['d_hat0'][i]) for i in range(2)]
        self.smoothing = p['precomp_smoothing']
        # free-running: evaluate the law at the state when the command will act
        self.predictor = make_predictor(p)
        self._learning = True
        self.effort_selector = p['deadzone_selector'] == 'effort'
        self.oracle = p['friction_adaptation'] == 'oracle'
        # the printed laws driven by the true friction: in-process only
        self.needs = frozenset((TRUE_FRICTION,) if self.oracle and self.use_fo else ())
        self.oracle_gain = p['oracle_gain']
        self._signals = (0.0,) * len(SIGNAL_NAMES)

    def update(self, q, qd, ref, Tf_true=None, effort=None, learn=True):
        """
        Return the command τd of (32), (40), (28) for a measured state; learn one step.

        Parameters
        ----------
        q, qd : sequence of float
            Measured joint angles q (rad) and speeds q̇ (rad/s) at t_k.
        ref : trajectories.ReferenceSample
            The reference q_d, q̇_d, q̈_d at t_k.
        Tf_true : sequence of float, optional
            The plant's true friction T_f (simulation only), used when
            ``friction_adaptation`` is "oracle": the printed laws driven by T̃_f.
        effort : sequence of float, optional
            The measured joint torques over the last step; they select the
            deadzone width to learn when ``deadzone_selector`` is "effort".
        learn : bool, optional
            False: the RFNN and the deadzone widths do not adapt on this step
            (the friction observer still runs); see command_path.LearningGate.

        Returns
        -------
        tuple of float
            Commanded torques τd per joint (Nm), to act over [t_k, t_k+1].

        Raises
        ------
        ValueError
            If the state or reference is non-finite or not below ``STATE_LIMIT`` in size.

        """
        L1, L2, Mb = self.Lambda1, self.Lambda2, self.M_bar
        check(q, qd, ref)      # before anything learns: a NaN must never enter the estimators
        if self.predictor is not None:
            if not learn and self._learning:     # the first state after a transport gap
                self.predictor.reset()
            self._learning = learn
            q, qd, ref = self.predictor.predict(q, qd, ref)
        y1, y1d, y2 = errors(q, qd, ref, L1)                                 # (15), (17)
        ff = (ref.qdd[0], ref.qdd[1]) if self.use_rfnn else (0.0, 0.0)
        u_bs = (Mb[0] * (ff[0] + L1[0] * y1d[0] - L2[0] * y2[0] + y1[0]),      # (19)
                Mb[1] * (ff[1] + L1[1] * y1d[1] - L2[1] * y2[1] + y1[1]))
        u_rfnn = u_f = u_r = (0.0, 0.0)
        if self.use_rfnn:
            s = self.input_scale
            # tanh squashing keeps the inputs in (-1, 1), where the membership
            # functions live and the input recurrence (33) is contracting
            out = self.rfnn.forward((math.tanh(y1[0] / s[0]), math.tanh(y1d[0] / s[1]),
                                     math.tanh(y1[1] / s[2]), math.tanh(y1d[1] / s[3])))
            u_rfnn = (self.output_scale[0] * out[0], self.output_scale[1] * out[1])
            u_r = (-self.k_r[0] * y2[0], -self.k_r[1] * y2[1])                # (45)
        if self.use_fo:
            u_f = self.observer.estimate(qd)                                  # (26)
        u = (u_bs[0] + u_rfnn[0] + u_f[0] + u_r[0], u_bs[1] + u_rfnn[1] + u_f[1] + u_r[1])
        if self.use_do:                                                        # (28)
            d1, d2 = self.deadzones
            tau_d = (precompensate(u[0], d1.d_plus_hat, d1.d_minus_hat, self.smoothing),
                     precompensate(u[1], d2.d_plus_hat, d2.d_minus_hat, self.smoothing))
        else:
            tau_d = u
        self._record(y1, y2, u_bs, u_rfnn, u_f, u_r, u, tau_d)
        if self.predictor is not None:
            self.predictor.record(u_bs)
        self._learn(qd, y2, u, Tf_true, effort if self.effort_selector else None, learn)
        return tau_d

    def _learn(self, qd, y2, u, Tf_true, effort=None, learn=True):
        dt = self.dt
        if self.use_rfnn and learn:
            self.rfnn.learn((y2[0] / self.y2_scale[0], y2[1] / self.y2_scale[1]), dt)
        if self.use_fo:
            if self.oracle:
                if Tf_true is None:
                    raise ValueError("friction_adaptation 'oracle' needs the true friction "
                                     'torque (simulation only)')
                tf_hat = self.observer.column(TF)
                drive = (-self.oracle_gain * (Tf_true[0] - tf_hat[0]),
                         -self.oracle_gain * (Tf_true[1] - tf_hat[1]))
            else:
                drive = y2
            self.observer.update(drive, dt)
        if self.use_do:
            for i, d in enumerate(self.deadzones):
                d.update(u[i], y2[i], dt if learn else 0.0, None if effort is None else effort[i])

    def _record(self, y1, y2, u_bs, u_rfnn, u_f, u_r, u, tau_d):
        ((z1, a01, a31, a41, a1, _, tf1),
         (z2, a02, a32, a42, a2, _, tf2)) = self.observer.state.tolist()
        dz = self.deadzones
        self._signals = (
            *y1, *y2, *u_bs, *u_rfnn, *u_f, *u_r, *u, *tau_d,
            a01, a02, a31, a32, a41, a42, a1, a2, z1, z2, tf1, tf2,
            dz[0].d_plus_hat, dz[1].d_plus_hat, dz[0].d_minus_hat, dz[1].d_minus_hat)

    def signals(self):
        """
        Return the internal signals of the last update, in SIGNAL_NAMES order.

        The estimates are those before that step's learning, i.e. the ones
        the command used.
        """
        return self._signals

    def pack(self):
        """
        Return the numbers core/fast.py's loop steps, as of now (``base.Packed``).

        gains: Λ1 (0, 1), Λ2 (2, 3), M̄ (4, 5), k_r of (45) (6, 7), the input
        scales (8-11), the output scales (12, 13), y2_scale (14, 15), η dt (16),
        wf_limit (17), oracle_gain (18), precomp_smoothing (19), and per joint
        the deadzone estimator's J (20, 21) and d_max (22, 23); flags: RFNN,
        friction observer, deadzone estimator, oracle, effort selector; state:
        d̂+ (0, 1), d̂− (2, 3) and the selector ξ of the last command per joint
        (4, 5: 1 u ≥ 0, 0 u < 0, NaN none yet); the network: ``RFNN.pack``;
        observer, observer_params: the friction observer's state and constants.

        Returns
        -------
        base.Packed
            Copies: stepping them leaves this controller as it is.

        """
        s1, s2 = self.deadzones[0].pack(), self.deadzones[1].pack()
        return packed('backstepping',
                      (*self.Lambda1, *self.Lambda2, *self.M_bar, *self.k_r, *self.input_scale,
                       *self.output_scale, *self.y2_scale, self.rfnn.eta * self.dt,
                       self.rfnn.wf_limit, self.oracle_gain, self.smoothing, s1[0], s2[0],
                       s1[1], s2[1]), self.rfnn.pack(),
                      (self.use_rfnn, self.use_fo, self.use_do, self.oracle,
                       self.effort_selector),
                      (s1[2], s2[2], s1[3], s2[3], _selector(s1[4]), _selector(s2[4])),
                      self.observer.state, self.observer.params)


def _selector(xi) -> float:
    """Return ξ as the compiled loop holds it: 1.0 / 0.0, NaN for none yet."""
    return math.nan if xi is None else float(xi)
