"""
Four-layer recurrent fuzzy neural network (33)-(37) with online learning (60)-(73).

Layer 1 (input, recurrent)       O1_i = x_i (1 + w_i O1_i(t−T))           (33) [choose]
Layer 2 (membership, recurrent)  O2_ij = exp(−(O1_i + w_ij O2_ij(t−T) − m_ij)² / s_ij²)  (34)
Layer 3 (rule, product)          Θ_k = Π_i O2_ik                           (35)
Layer 4 (output, sum)            O_o = Σ_k w_ko Θ_k + Σ_i wf_oi x_i        (36)

Learning is gradient descent on V2 with ∂V2/∂O_o = e_o, the (normalised)
second backstepping error, so every parameter p moves as ṗ = −η e ∂O/∂p.
The recurrent gradients use the previous outputs as constants (the usual
truncated real-time recurrent learning of RFNN papers), as (72)-(73) print.

Rule k takes the k-th membership of every input, so ∂Θ_k/∂O2_ik · O2_ik = Θ_k
and each membership's gradient needs only its own rule's Θ. Forward pass and
learning step are numba-compiled loops over the 4×5 memberships, because they
run at 1 kHz (docs/performance.md has the measurements).
"""
from __future__ import annotations

import math
import random

from numba import njit
import numpy as np

N_IN, N_MF, N_OUT = 4, 5, 2
RECURRENT_LIMIT = 0.9   # |w_i|, |w_ij| below 1 keep the recurrences contracting
S_MIN = 0.05            # widths stay positive


class RFNN:
    """
    The paper's 4-5-5-2 RFNN (2-5-5-1 for the constrained arm's one free coordinate).

    Inputs are expected normalised to about ±1.
    """

    def __init__(self, seed: int, eta: float, wf_limit: float, n_in: int = N_IN,
                 n_out: int = N_OUT):
        rng = random.Random(seed)
        self.eta = eta
        self.wf_limit = wf_limit
        centres = [-1.0 + 2.0 * j / (N_MF - 1) for j in range(N_MF)]
        self.m = np.array([[c + rng.uniform(-0.1, 0.1) for c in centres] for _ in range(n_in)])
        self.s = np.array([[rng.uniform(0.8, 1.2) for _ in range(N_MF)] for _ in range(n_in)])
        self.w_ij = np.array([[rng.uniform(-0.1, 0.1) for _ in range(N_MF)] for _ in range(n_in)])
        self.w_i = np.array([rng.uniform(-0.1, 0.1) for _ in range(n_in)])
        # small output weights: the network starts near zero output, so the
        # first steps are the backstepping feedback's alone
        self.w_ko = np.array([[rng.uniform(-0.01, 0.01) for _ in range(N_MF)]
                              for _ in range(n_out)])
        self.w_f = np.zeros((n_out, n_in))
        self.n_in, self.n_out = n_in, n_out
        # one buffer, attributes as its views: numba's per-argument call cost (docs/performance.md)
        init = [self.w_i, self.m, self.s, self.w_ij, self.w_ko, self.w_f]
        self._offs = _offsets(n_in, n_out)
        self._buf = np.zeros(self._offs[-1])
        (self.w_i, self.m, self.s, self.w_ij, self.w_ko, self.w_f, self.o1_prev, self.o2_prev,
         self._x, self._o1, self._net, self._o2, self._theta, self._out,
         self._e) = _views(self._buf, self._offs, n_in, n_out)
        for view, value in zip((self.w_i, self.m, self.s, self.w_ij, self.w_ko, self.w_f), init):
            view[...] = value

    def forward(self, x):
        """
        Return the network outputs (36) for input x, keeping what learning needs.

        Parameters
        ----------
        x : sequence of float
            The n_in inputs u_I, normalised to about ±1.

        Returns
        -------
        tuple of float
            (O_1^IV, ..., O_n_out^IV).

        """
        self._x[:] = x
        _forward(self._buf, self._offs, self.n_in, self.n_out)
        return tuple(self._out.tolist())

    def learn(self, e, dt: float):
        """
        Take one gradient step (43), (44), (70)-(73), then advance the recurrences.

        Every parameter p moves as ṗ = −η e_o ∂O_o/∂p over dt, about the last
        ``forward``.

        Parameters
        ----------
        e : sequence of float
            ∂V2/∂O_o per output (60): the normalised second error y2.
        dt : float
            Sample period (s).

        """
        self._e[:] = e
        _learn(self._buf, self._offs, self.n_in, self.n_out, self.eta * dt, self.wf_limit)

    def pack(self) -> tuple:
        """
        Return the network's numbers for the compiled loop (core/fast.py).

        Returns
        -------
        tuple
            (a copy of the buffer, its block offsets as an int64 array, n_in,
            n_out): the arguments of ``_views``.

        """
        return self._buf.copy(), np.array(self._offs, dtype=np.int64), self.n_in, self.n_out

    def parameter_vector(self):
        """Return all learnt parameters, flat (for tests and checksums)."""
        return np.concatenate([a.ravel() for a in
                               (self.w_i, self.m, self.s, self.w_ij, self.w_ko, self.w_f)])


def empty_pack() -> tuple:
    """
    Return a network with no inputs or outputs in :meth:`RFNN.pack`'s form.

    What a controller without a network hands the compiled loop
    (core/fast.py): its views are valid and empty.

    Returns
    -------
    tuple
        (buffer, offsets, n_in, n_out).

    """
    offs = _offsets(0, 0)
    return np.zeros(offs[-1]), np.array(offs, dtype=np.int64), 0, 0


def _offsets(n_in, n_out):
    """Start of each block in the buffer, in _views' order, and the total size."""
    sizes = (n_in, n_in * N_MF, n_in * N_MF, n_in * N_MF, n_out * N_MF, n_out * n_in,  # parameters
             n_in, n_in * N_MF,                                                     # recurrences
             n_in, n_in, n_in * N_MF, n_in * N_MF, N_MF, n_out, n_out)              # work
    offs = [0]
    for size in sizes:
        offs.append(offs[-1] + size)
    return tuple(offs)


@njit(cache=True)
def _views(buf, o, n_in, n_out):
    """
    Return the blocks of the buffer as views; no allocation.

    In order: w_i, m, s, w_ij, w_ko, w_f, o1_prev, o2_prev, x, o1, net, o2,
    theta, out, e.
    """
    grid = (n_in, N_MF)
    return (buf[o[0]:o[1]], buf[o[1]:o[2]].reshape(grid), buf[o[2]:o[3]].reshape(grid),
            buf[o[3]:o[4]].reshape(grid), buf[o[4]:o[5]].reshape((n_out, N_MF)),
            buf[o[5]:o[6]].reshape((n_out, n_in)), buf[o[6]:o[7]], buf[o[7]:o[8]].reshape(grid),
            buf[o[8]:o[9]], buf[o[9]:o[10]], buf[o[10]:o[11]].reshape(grid),
            buf[o[11]:o[12]].reshape(grid), buf[o[12]:o[13]], buf[o[13]:o[14]],
            buf[o[14]:o[15]])


@njit(cache=True)
def _forward(buf, offs, n_in, n_out):
    (w_i, m, s, w_ij, w_ko, w_f, o1p, o2p, x, o1, net, o2, theta, out,
     _) = _views(buf, offs, n_in, n_out)
    _forward_pass(x, w_i, o1p, w_ij, o2p, m, s, w_ko, w_f, o1, net, o2, theta, out)


@njit(cache=True)
def _learn(buf, offs, n_in, n_out, k, wf_limit):
    (w_i, m, s, w_ij, w_ko, w_f, o1p, o2p, x, o1, net, o2, theta, _,
     e) = _views(buf, offs, n_in, n_out)
    _learn_step(e, k, wf_limit, x, o1, net, o2, theta, w_i, o1p, w_ij, o2p, m, s, w_ko, w_f)


@njit(cache=True)
def _forward_pass(x, w_i, o1p, w_ij, o2p, m, s, w_ko, w_f, o1, net, o2, theta, out):
    n_in, n_out = m.shape[0], w_ko.shape[0]
    for j in range(N_MF):
        theta[j] = 1.0
    for i in range(n_in):
        o1[i] = x[i] * (1.0 + w_i[i] * o1p[i])                        # (33)
        for j in range(N_MF):
            n = o1[i] + w_ij[i, j] * o2p[i, j]
            d = (n - m[i, j]) / s[i, j]
            v = math.exp(-d * d)                                        # (34)
            net[i, j] = n
            o2[i, j] = v
            theta[j] *= v                                               # (35)
    for o in range(n_out):
        acc = 0.0
        for j in range(N_MF):
            acc += w_ko[o, j] * theta[j]
        for i in range(n_in):
            acc += w_f[o, i] * x[i]
        out[o] = acc                                                    # (36)


@njit(cache=True)
def _learn_step(e, k, wf_limit, x, o1, net, o2, theta, w_i, o1p, w_ij, o2p, m, s, w_ko, w_f):
    L = RECURRENT_LIMIT
    n_in, n_out = m.shape[0], w_ko.shape[0]
    g_rule = np.empty(N_MF)
    for j in range(N_MF):          # η dt ∂V/∂Θ_j · Θ_j, before the output weights change
        acc = 0.0
        for o in range(n_out):
            acc += e[o] * w_ko[o, j]
        g_rule[j] = k * acc * theta[j]
    for o in range(n_out):
        for j in range(N_MF):
            w_ko[o, j] -= k * e[o] * theta[j]                           # (43)
        for i in range(n_in):
            w = w_f[o, i] - k * e[o] * x[i]                             # (44), projected
            w_f[o, i] = min(wf_limit, max(-wf_limit, w))
    for i in range(n_in):
        d_o1 = 0.0
        for j in range(N_MF):
            sn = s[i, j]
            diff = net[i, j] - m[i, j]
            gd = g_rule[j] * -2.0 * diff / (sn * sn)                    # η dt ∂V/∂net_ij
            d_o1 += gd
            m[i, j] += gd                                               # (70)
            s[i, j] = max(S_MIN, sn + gd * diff / sn)                   # (71)
            w_ij[i, j] = min(L, max(-L, w_ij[i, j] - gd * o2p[i, j]))   # (72)
        w_i[i] = min(L, max(-L, w_i[i] - d_o1 * x[i] * o1p[i]))         # (73)
    for i in range(n_in):          # advance the recurrences
        o1p[i] = o1[i]
        for j in range(N_MF):
            o2p[i, j] = o2[i, j]
