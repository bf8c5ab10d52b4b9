"""Four-layer recurrent fuzzy neural network (33)-(37) with online learning (60)-(73).

Layer 1 (input, recurrent)       O1_i = x_i (1 + w_i O1_i(t−T))           (33) [choose]
Layer 2 (membership, recurrent)  O2_ij = exp(−(O1_i + w_ij O2_ij(t−T) − m_ij)² / s_ij²)  (34)
Layer 3 (rule, product)          Θ_k = Π_i O2_ik                           (35)
Layer 4 (output, sum)            O_o = Σ_k w_ko Θ_k + Σ_i wf_oi x_i        (36)

Learning is gradient descent on V2 with ∂V2/∂O_o = e_o, the (normalised)
second backstepping error, so every parameter p moves as ṗ = −η e ∂O/∂p.
The recurrent gradients use the previous outputs as constants (the usual
truncated real-time recurrent learning of RFNN papers), as (72)-(73) print.

Rule k takes the k-th membership of every input, so ∂Θ_k/∂O2_ik · O2_ik = Θ_k
and each membership's gradient needs only its own rule's Θ. The 20 memberships
are kept in flat lists indexed n = i·N_MF + j: pure Python, because on vectors
this small numpy's per-call overhead costs more than the arithmetic.
"""
from __future__ import annotations

import math
import random

N_IN, N_MF, N_OUT = 4, 5, 2
N_M = N_IN * N_MF
RECURRENT_LIMIT = 0.9   # |w_i|, |w_ij| below 1 keep the recurrences contracting
S_MIN = 0.05            # widths stay positive
_INPUT = [n // N_MF for n in range(N_M)]   # input i of membership n
_RULE = [n % N_MF for n in range(N_M)]     # rule j of membership n


class RFNN:
    """The paper's 4-5-5-2 RFNN. Inputs are expected normalised to about ±1."""

    def __init__(self, seed: int, eta: float = 0.5, wf_limit: float = 0.05):
        rng = random.Random(seed)
        self.eta = eta
        self.wf_limit = wf_limit
        centres = [-1.0 + 2.0 * j / (N_MF - 1) for j in range(N_MF)]
        self.m = [centres[_RULE[n]] + rng.uniform(-0.1, 0.1) for n in range(N_M)]
        self.s = [rng.uniform(0.8, 1.2) for _ in range(N_M)]
        self.w_ij = [rng.uniform(-0.1, 0.1) for _ in range(N_M)]
        self.w_i = [rng.uniform(-0.1, 0.1) for _ in range(N_IN)]
        # small output weights: the network starts near zero output, so the
        # first steps are the backstepping feedback's alone
        self.w_ko = [[rng.uniform(-0.01, 0.01) for _ in range(N_MF)] for _ in range(N_OUT)]
        self.w_f = [[0.0] * N_IN for _ in range(N_OUT)]
        self.o1_prev = [0.0] * N_IN
        self.o2_prev = [0.0] * N_M
        self._x = self._o1 = [0.0] * N_IN
        self._net = self._o2 = [0.0] * N_M
        self._theta = [0.0] * N_MF

    def forward(self, x):
        """Network output (O_1, O_2) for input x; keeps what learning needs."""
        o1 = [xi * (1.0 + wi * pi) for xi, wi, pi in zip(x, self.w_i, self.o1_prev)]
        net = [o1[i] + w * p for i, w, p in zip(_INPUT, self.w_ij, self.o2_prev)]
        exp = math.exp
        o2 = [exp(-((n - m) / s) ** 2) for n, m, s in zip(net, self.m, self.s)]
        theta = [o2[j] * o2[j + N_MF] * o2[j + 2 * N_MF] * o2[j + 3 * N_MF] for j in range(N_MF)]
        self._x, self._o1, self._net, self._o2, self._theta = x, o1, net, o2, theta
        return tuple(sum(w * t for w, t in zip(wk, theta)) + sum(w * xi for w, xi in zip(wf, x))
                     for wk, wf in zip(self.w_ko, self.w_f))

    def learn(self, e, dt: float):
        """One gradient step ṗ = −η e_o ∂O_o/∂p over dt, then advance the recurrences."""
        k = self.eta * dt
        x, theta = self._x, self._theta
        e1, e2 = e
        wk1, wk2 = self.w_ko
        # ∂V/∂Θ_j · Θ_j, before the output weights change
        g_rule = [(e1 * a + e2 * b) * t for a, b, t in zip(wk1, wk2, theta)]
        self.w_ko = [[w - k * eo * t for w, t in zip(wk, theta)]                    # (43)
                     for wk, eo in zip(self.w_ko, e)]
        lim = self.wf_limit
        self.w_f = [[min(lim, max(-lim, w - k * eo * xi)) for w, xi in zip(wf, x)]  # (44), projected
                    for wf, eo in zip(self.w_f, e)]
        L = RECURRENT_LIMIT
        gd = [k * g_rule[j] * -2.0 * (n - m) / (s * s)        # η dt ∂V/∂net_n
              for j, n, m, s in zip(_RULE, self._net, self.m, self.s)]
        diff = [n - m for n, m in zip(self._net, self.m)]
        self.m = [m + a for m, a in zip(self.m, gd)]                              # (70)
        self.s = [max(S_MIN, s + a * d / s) for s, a, d in zip(self.s, gd, diff)]   # (71)
        self.w_ij = [min(L, max(-L, w - a * p))                                   # (72)
                     for w, a, p in zip(self.w_ij, gd, self.o2_prev)]
        dO1 = [sum(gd[i * N_MF:(i + 1) * N_MF]) for i in range(N_IN)]
        self.w_i = [min(L, max(-L, w - d * xi * p))                               # (73)
                    for w, d, xi, p in zip(self.w_i, dO1, x, self.o1_prev)]
        self.o1_prev = self._o1
        self.o2_prev = self._o2

    def parameter_vector(self):
        """All learnt parameters, flat (for tests and checksums)."""
        out = list(self.w_i) + self.m + self.s + self.w_ij
        for row in self.w_ko + self.w_f:
            out.extend(row)
        return out


def _clip(v, limit):
    return limit if v > limit else (-limit if v < -limit else v)
