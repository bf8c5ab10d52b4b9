"""Four-layer recurrent fuzzy neural network (33)-(37) with online learning (60)-(73).

Layer 1 (input, recurrent)       O1_i = x_i (1 + w_i O1_i(t−T))           (33) [choose]
Layer 2 (membership, recurrent)  O2_ij = exp(−(O1_i + w_ij O2_ij(t−T) − m_ij)² / s_ij²)  (34)
Layer 3 (rule, product)          Θ_k = Π_i O2_ik                           (35)
Layer 4 (output, sum)            O_o = Σ_k w_ko Θ_k + Σ_i wf_oi x_i        (36)

Learning is gradient descent on V2 with ∂V2/∂O_o = e_o, the (normalised)
second backstepping error, so every parameter p moves as ṗ = −η e ∂O/∂p.
The recurrent gradients use the previous outputs as constants (the usual
truncated real-time recurrent learning of RFNN papers), as (72)-(73) print.
Pure-Python lists: 20 membership functions are too few for numpy to pay.
"""
from __future__ import annotations

import math
import random

N_IN, N_MF, N_OUT = 4, 5, 2
RECURRENT_LIMIT = 0.9   # |w_i|, |w_ij| below 1 keep the recurrences contracting
S_MIN = 0.05            # widths stay positive


class RFNN:
    """The paper's 4-5-5-2 RFNN. Inputs are expected normalised to about ±1."""

    def __init__(self, seed: int, eta: float = 0.5, wf_limit: float = 0.05):
        rng = random.Random(seed)
        self.eta = eta
        self.wf_limit = wf_limit
        centres = [-1.0 + 2.0 * j / (N_MF - 1) for j in range(N_MF)]
        self.m = [[c + rng.uniform(-0.1, 0.1) for c in centres] for _ in range(N_IN)]
        self.s = [[rng.uniform(0.8, 1.2) for _ in range(N_MF)] for _ in range(N_IN)]
        self.w_ij = [[rng.uniform(-0.1, 0.1) for _ in range(N_MF)] for _ in range(N_IN)]
        self.w_i = [rng.uniform(-0.1, 0.1) for _ in range(N_IN)]
        # small output weights: the network starts near zero output, so the
        # first steps are the backstepping feedback's alone
        self.w_ko = [[rng.uniform(-0.01, 0.01) for _ in range(N_MF)] for _ in range(N_OUT)]
        self.w_f = [[0.0] * N_IN for _ in range(N_OUT)]
        self.o1_prev = [0.0] * N_IN
        self.o2_prev = [[0.0] * N_MF for _ in range(N_IN)]
        self._x = [0.0] * N_IN
        self._o1 = [0.0] * N_IN
        self._net = [[0.0] * N_MF for _ in range(N_IN)]
        self._o2 = [[0.0] * N_MF for _ in range(N_IN)]
        self._theta = [0.0] * N_MF

    def forward(self, x):
        """Network output (O_1, O_2) for input x; keeps what learning needs."""
        self._x = list(x)
        o1 = [x[i] * (1.0 + self.w_i[i] * self.o1_prev[i]) for i in range(N_IN)]
        theta = [1.0] * N_MF
        net_all, o2_all = self._net, self._o2
        for i in range(N_IN):
            mi, si, wi, pi, net, o2 = (self.m[i], self.s[i], self.w_ij[i],
                                       self.o2_prev[i], net_all[i], o2_all[i])
            for j in range(N_MF):
                n = o1[i] + wi[j] * pi[j]
                d = (n - mi[j]) / si[j]
                v = math.exp(-d * d)
                net[j], o2[j] = n, v
                theta[j] *= v
        self._o1, self._theta = o1, theta
        return tuple(sum(wk[k] * theta[k] for k in range(N_MF)) +
                     sum(wf[i] * x[i] for i in range(N_IN))
                     for wk, wf in zip(self.w_ko, self.w_f))

    def learn(self, e, dt: float):
        """One gradient step ṗ = −η e_o ∂O_o/∂p over dt, then advance the recurrences."""
        k = self.eta * dt
        x, o1, theta = self._x, self._o1, self._theta
        # ∂V/∂Θ_k, before the output weights change
        dtheta = [sum(e[o] * self.w_ko[o][j] for o in range(N_OUT)) for j in range(N_MF)]
        for o in range(N_OUT):
            wk, wf, eo = self.w_ko[o], self.w_f[o], e[o]
            for j in range(N_MF):
                wk[j] -= k * eo * theta[j]          # (43)
            for i in range(N_IN):
                wf[i] = _clip(wf[i] - k * eo * x[i], self.wf_limit)   # (44), projected
        for i in range(N_IN):
            mi, si, wi, pi = self.m[i], self.s[i], self.w_ij[i], self.o2_prev[i]
            net, o2 = self._net[i], self._o2[i]
            dO1 = 0.0
            for j in range(N_MF):
                # ∂Θ_j/∂O2_ij = product of the other inputs' memberships
                others = 1.0
                for i2 in range(N_IN):
                    if i2 != i:
                        others *= self._o2[i2][j]
                g = dtheta[j] * others * o2[j]      # ∂V/∂O2_ij · O2_ij
                diff, s = net[j] - mi[j], si[j]
                dnet = -2.0 * diff / (s * s)        # ∂ln O2/∂net
                dO1 += g * dnet
                mi[j] -= k * g * (2.0 * diff / (s * s))                   # (70)
                si[j] = max(S_MIN, s - k * g * (2.0 * diff * diff / (s * s * s)))  # (71)
                wi[j] = _clip(wi[j] - k * g * dnet * pi[j], RECURRENT_LIMIT)       # (72)
            self.w_i[i] = _clip(self.w_i[i] - k * dO1 * x[i] * self.o1_prev[i],
                                RECURRENT_LIMIT)                          # (73)
        self.o1_prev = o1
        self.o2_prev = [list(r) for r in self._o2]

    def parameter_vector(self):
        """All learnt parameters, flat (for tests and checksums)."""
        out = list(self.w_i)
        for block in (self.m, self.s, self.w_ij, self.w_ko, self.w_f):
            for row in block:
                out.extend(row)
        return out


def _clip(v, limit):
    return limit if v > limit else (-limit if v < -limit else v)
