"""
The RFNN (33)-(37) against the formulas restated, and its learning as gradient descent.

The forward pass is checked against (33)-(36) written out independently below; a learning
step against −η dt Σ_o e_o ∂O_o/∂p, the derivative taken by central differences of that
restated forward pass with the recurrent terms held (the truncated gradient (70)-(73)).
"""
import copy
import math

import numpy as np
import pytest

from rfnn_control.core.rfnn import N_MF, RECURRENT_LIMIT, RFNN, S_MIN

BLOCKS = ('w_i', 'm', 's', 'w_ij', 'w_ko', 'w_f')
ETA, WF_LIMIT = 0.5, 0.05      # config/paper.yaml


def restated_forward(net, x):
    """(33)-(36) over the network's parameters and its previous outputs."""
    o1 = [x[i] * (1.0 + net.w_i[i] * net.o1_prev[i]) for i in range(net.n_in)]          # (33)
    theta = [1.0] * N_MF
    for i in range(net.n_in):
        for j in range(N_MF):
            arg = (o1[i] + net.w_ij[i, j] * net.o2_prev[i, j] - net.m[i, j]) / net.s[i, j]
            theta[j] *= math.exp(-arg * arg)                                        # (34)-(35)
    return [sum(net.w_ko[o, j] * theta[j] for j in range(N_MF))
            + sum(net.w_f[o, i] * x[i] for i in range(net.n_in)) for o in range(net.n_out)]


def excited(seed=3, n_in=4, n_out=2):
    """Return a network with parameters and recurrent state away from their start."""
    rng = np.random.default_rng(seed)
    net = RFNN(seed, ETA, WF_LIMIT, n_in=n_in, n_out=n_out)
    net.w_i[:] = rng.uniform(-0.5, 0.5, n_in)
    net.w_ij[:] = rng.uniform(-0.5, 0.5, (n_in, N_MF))
    net.w_ko[:] = rng.uniform(-1.0, 1.0, (n_out, N_MF))
    net.w_f[:] = rng.uniform(-0.03, 0.03, (n_out, n_in))
    net.m[:] += rng.uniform(-0.2, 0.2, (n_in, N_MF))
    net.s[:] = rng.uniform(0.5, 1.5, (n_in, N_MF))
    net.o1_prev[:] = rng.uniform(-0.8, 0.8, n_in)
    net.o2_prev[:] = rng.uniform(0.1, 0.9, (n_in, N_MF))
    return net, rng.uniform(-0.9, 0.9, n_in)


@pytest.mark.parametrize('shape', [(4, 2), (2, 1)])
def test_forward_pass_is_33_to_36(shape):
    net, x = excited(n_in=shape[0], n_out=shape[1])
    assert net.forward(x) == pytest.approx(restated_forward(net, x), rel=1e-12, abs=1e-15)


@pytest.mark.parametrize('shape', [(4, 2), (2, 1)])
def test_a_learning_step_is_the_truncated_gradient_step(shape):
    net, x = excited(n_in=shape[0], n_out=shape[1])
    e = np.linspace(0.7, -0.4, net.n_out)
    eta_dt = net.eta * 1e-3
    grads = {}
    for name in BLOCKS:
        block = getattr(net, name)
        g = np.zeros(block.shape)
        for idx in np.ndindex(block.shape):
            h = 1e-6
            up, down = copy.deepcopy(net), copy.deepcopy(net)
            getattr(up, name)[idx] += h
            getattr(down, name)[idx] -= h
            du, dd = restated_forward(up, x), restated_forward(down, x)
            g[idx] = sum(e[o] * (du[o] - dd[o]) / (2 * h) for o in range(net.n_out))
        grads[name] = g
    before = {name: getattr(net, name).copy() for name in BLOCKS}
    o1 = [x[i] * (1.0 + net.w_i[i] * net.o1_prev[i]) for i in range(net.n_in)]
    o2 = [[math.exp(-((o1[i] + net.w_ij[i, j] * net.o2_prev[i, j] - net.m[i, j])
                      / net.s[i, j]) ** 2) for j in range(N_MF)] for i in range(net.n_in)]
    net.forward(x)
    net.learn(e, 1e-3)
    for name in BLOCKS:
        step = getattr(net, name) - before[name]
        want = -eta_dt * grads[name]
        assert np.abs(want).max() > 1e-8, name          # every block moves
        assert step == pytest.approx(want, rel=1e-5, abs=1e-12), name
    # the recurrences advance to this step's layer outputs
    assert net.o1_prev == pytest.approx(o1, rel=1e-12)
    assert net.o2_prev == pytest.approx(np.array(o2), rel=1e-12)


def test_learning_drives_the_output_to_a_target():
    """With e = O − target (∂V/∂O of V = ½‖O − target‖²) the output settles on the target."""
    net = RFNN(1, ETA, WF_LIMIT)
    x, target = (0.3, -0.2, 0.5, 0.1), np.array([0.4, -0.25])
    for _ in range(3000):
        out = np.array(net.forward(x))
        net.learn(out - target, 1e-2)
    assert np.abs(np.array(net.forward(x)) - target).max() < 1e-3


def test_learning_keeps_the_projections():
    """A huge error drives the weights to their bounds, and the network still computes."""
    net, x = excited()
    for k in range(50):
        net.forward(x * (1 if k % 2 else -1))
        net.learn((1e4, -1e4), 1e-2)
    # the recurrent weights stay below 1 (the recurrences contract), at their limit
    recurrent = max(np.abs(net.w_i).max(), np.abs(net.w_ij).max())
    assert recurrent < 1.0 and recurrent == pytest.approx(RECURRENT_LIMIT)
    assert np.isclose(np.abs(net.w_f).max(), net.wf_limit)
    assert np.abs(net.w_f).max() <= net.wf_limit
    # the widths stay positive, at their floor: the network still computes
    assert net.s.min() > 0.0 and np.isclose(net.s.min(), S_MIN)
    assert np.all(np.isfinite(net.forward(x)))


def test_initial_network_is_seeded_small_and_spread_over_the_inputs():
    """Centres span [−1, 1] (±0.1), widths 0.8-1.2, small weights: the output starts ≈ 0."""
    a, b, c = (RFNN(seed, ETA, WF_LIMIT) for seed in (5, 5, 6))
    assert np.array_equal(a.parameter_vector(), b.parameter_vector())
    assert not np.array_equal(a.parameter_vector(), c.parameter_vector())
    for net in (a, c):
        # the paper's 4-5-5-2 network: 4 inputs, 5 memberships each, 5 rules, 2 outputs
        assert net.m.shape == net.s.shape == net.w_ij.shape == (4, 5)
        assert net.w_ko.shape == (2, 5) and net.w_f.shape == (2, 4) and net.w_i.shape == (4,)
        centres = np.linspace(-1.0, 1.0, N_MF)
        assert np.abs(net.m - centres).max() <= 0.1
        assert 0.8 <= net.s.min() and net.s.max() <= 1.2
        assert np.abs(net.w_ij).max() <= 0.1 and np.abs(net.w_i).max() <= 0.1
        assert np.abs(net.w_ko).max() <= 0.01 and not net.w_f.any()
        assert not net.o1_prev.any() and not net.o2_prev.any()
        assert np.abs(net.forward((0.2, -0.4, 0.6, 0.0))).max() < 0.05
        # the draws use their ranges (not a constant): spread over most of each interval
        assert np.ptp(net.m - centres) > 0.1 and np.ptp(net.s) > 0.2
        assert np.ptp(net.w_ij) > 0.1 and np.ptp(net.w_ko) > 0.01


def test_initial_weights_fill_their_intervals_on_both_sides():
    """Over ten seeds every drawn block reaches both halves of its interval."""
    nets = [RFNN(seed, ETA, WF_LIMIT) for seed in range(10)]
    centres = np.linspace(-1.0, 1.0, N_MF)
    for name, lo, hi in (('w_i', -0.1, 0.1), ('w_ij', -0.1, 0.1), ('w_ko', -0.01, 0.01),
                         ('s', 0.8, 1.2), ('m', -0.1, 0.1)):
        vals = np.concatenate([(getattr(n, name) - (centres if name == 'm' else 0.0)).ravel()
                               for n in nets])
        mid, quarter = (lo + hi) / 2, (hi - lo) / 4
        assert vals.min() < mid - quarter and vals.max() > mid + quarter, name
        assert lo <= vals.min() and vals.max() <= hi, name


def test_the_empty_pack_of_a_controller_without_a_network_has_valid_empty_views():
    """What PD and the baselines hand the compiled loop: every block empty but the rules'."""
    from rfnn_control.core.rfnn import _views, empty_pack
    buf, offs, n_in, n_out = empty_pack()
    assert (n_in, n_out) == (0, 0) and offs.dtype == np.int64
    views = _views(buf, offs, n_in, n_out)
    names = ('w_i', 'm', 's', 'w_ij', 'w_ko', 'w_f', 'o1_prev', 'o2_prev', 'x', 'o1', 'net',
             'o2', 'theta', 'out', 'e')
    shapes = {name: v.shape for name, v in zip(names, views)}
    grid = (0, N_MF)
    assert shapes == {'w_i': (0,), 'm': grid, 's': grid, 'w_ij': grid, 'w_ko': (0, N_MF),
                      'w_f': (0, 0), 'o1_prev': (0,), 'o2_prev': grid, 'x': (0,), 'o1': (0,),
                      'net': grid, 'o2': grid, 'theta': (N_MF,), 'out': (0,), 'e': (0,)}
    assert buf.shape == (N_MF,) and not buf.any()       # the rule block alone, zeroed
