"""The numba MLP: gradients, Adam, determinism, early stopping (references: finite differences, numpy Adam)."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from vids.model.inputs import N_IN
from vids.model.mlp import (
    MlpConfig, adam_update, fit_mlp, init_params, mlp_accumulate_grad, mlp_forward, mse, n_params, predict,
)


def _data(n=600, seed=0):
    rng = np.random.default_rng(seed)
    z = rng.normal(size=(n, N_IN))
    y = np.tanh(z[:, 0]) - 0.3 * z[:, 1] * z[:, 2] + 0.5 * z[:, 4] + 0.05 * rng.normal(size=n)
    return z, y


def test_forward_matches_numpy():
    rng = np.random.default_rng(1)
    theta = init_params(20, rng)
    z = rng.normal(size=(50, N_IN))
    ref = predict(theta, 20, z)
    got = np.array([mlp_forward(theta, 20, row) for row in z])
    np.testing.assert_allclose(got, ref, rtol=1e-13, atol=1e-13)
    assert len(theta) == n_params(20) == (N_IN + 2) * 20 + 1  # 141 for the paper's five inputs


def test_gradient_matches_finite_differences():
    rng = np.random.default_rng(2)
    theta = init_params(7, rng)
    z, target = rng.normal(size=N_IN), 0.3
    g = np.zeros_like(theta)
    mlp_accumulate_grad(theta, 7, z, target, 1.0, g, np.empty(7))
    num = np.empty_like(theta)
    h = 1e-6
    for p in range(len(theta)):
        tp, tm = theta.copy(), theta.copy()
        tp[p] += h
        tm[p] -= h
        num[p] = ((mlp_forward(tp, 7, z) - target) ** 2 - (mlp_forward(tm, 7, z) - target) ** 2) / (2 * h)
    np.testing.assert_allclose(g, num, rtol=1e-5, atol=1e-8)


def test_adam_matches_reference_formula():
    """PyTorch's Adam (bias-corrected moments) written out in numpy."""
    rng = np.random.default_rng(3)
    theta, m, v = rng.normal(size=10), np.zeros(10), np.zeros(10)
    ref_t, ref_m, ref_v = theta.copy(), m.copy(), v.copy()
    for step in range(1, 6):
        g = rng.normal(size=10)
        adam_update(theta, g, m, v, step, 1e-3, 0.9, 0.999, 1e-8, np.inf)
        ref_m = 0.9 * ref_m + 0.1 * g
        ref_v = 0.999 * ref_v + 0.001 * g * g
        ref_t -= 1e-3 * (ref_m / (1 - 0.9**step)) / (np.sqrt(ref_v / (1 - 0.999**step)) + 1e-8)
    np.testing.assert_allclose(theta, ref_t, rtol=0, atol=1e-15)


def test_adam_step_is_bounded():
    theta, m, v = np.zeros(4), np.zeros(4), np.zeros(4)
    adam_update(theta, np.array([1e9, -1e9, 1e-9, 0.0]), m, v, 1, 0.5, 0.9, 0.999, 1e-8, 0.01)
    assert np.all(np.abs(theta) <= 0.01 + 1e-15)


def test_training_is_deterministic_and_seeded():
    z, y = _data()
    cfg = MlpConfig(max_epochs=15)
    a = fit_mlp(z[:480], y[:480], z[480:], y[480:], np.random.default_rng(5), cfg)
    b = fit_mlp(z[:480], y[:480], z[480:], y[480:], np.random.default_rng(5), cfg)
    c = fit_mlp(z[:480], y[:480], z[480:], y[480:], np.random.default_rng(6), cfg)
    assert np.array_equal(a.theta, b.theta)
    assert not np.array_equal(a.theta, c.theta)


def test_training_learns_and_stops_early():
    z, y = _data(1500)
    fit = fit_mlp(z[:1200], y[:1200], z[1200:], y[1200:], np.random.default_rng(0),
                  MlpConfig(max_epochs=1000, patience=5, min_improvement=1e-2))
    rep = fit.report
    assert rep.stopped_early and rep.epochs_run < 1000
    assert rep.epochs_run - rep.best_epoch == 5
    assert rep.val_loss == pytest.approx(mse(fit.theta, 20, z[1200:], y[1200:]), rel=1e-12)
    assert rep.val_loss < 0.1 * np.var(y[1200:])


def test_epoch_cap_is_reported():
    z, y = _data(200)
    rep = fit_mlp(z[:160], y[:160], z[160:], y[160:], np.random.default_rng(0), MlpConfig(max_epochs=3)).report
    assert rep.epochs_run == 3 and not rep.stopped_early


@settings(max_examples=30, deadline=None)
@given(st.integers(1, 40), st.integers(1, 48), st.integers(0, 2**31 - 1))
def test_input_major_forward_equals_the_row_major_one_bit_for_bit(n_in, hidden, seed):
    """The response test's networks run input-major (vectorised over the hidden units): the same sums in the
    same order, so the same output to the last bit, negative units (ReLU) included."""
    from vids.model.net import init_net, input_major, net_forward, net_forward_t

    rng = np.random.default_rng(seed)
    theta = init_net(n_in, hidden, rng)
    theta_t = input_major(theta, n_in, hidden)
    pre = np.empty(hidden)
    for z in rng.normal(size=(20, n_in)) * 3.0:
        assert net_forward_t(theta_t, n_in, hidden, z, pre) == net_forward(theta, n_in, hidden, z)
    ref = np.maximum(theta[n_in * hidden:n_in * hidden + hidden] + theta[:n_in * hidden].reshape(hidden, n_in) @ z, 0)
    np.testing.assert_allclose(net_forward_t(theta_t, n_in, hidden, z, pre),
                               ref @ theta[n_in * hidden + hidden:-1] + theta[-1], rtol=1e-12, atol=1e-12)


@settings(max_examples=200, deadline=None)
@given(st.integers(1, 600), st.floats(-300, 300), st.floats(1e-6, 1e6), st.integers(0, 2**31 - 1))
def test_the_quick_norm_test_never_skips_a_clip_the_plain_sum_would_make(n, log_scale, clip, seed):
    """The adaptation skips the plain gradient norm only when four partial sums say it is below the clip:
    whenever they say so, the plain sum agrees (so the same steps are clipped as before)."""
    from vids.model.adapt import _surely_below

    rng = np.random.default_rng(seed)
    g = rng.standard_normal(n) * 2.0 ** (log_scale / 10)
    for limit in (clip, float(g @ g), float(np.sum(g * g)) * (1 + 1e-12), float(np.sum(g * g)) * (1 + 1e-9)):
        plain = 0.0
        for v in g:
            plain += v * v
        if _surely_below(g, limit):
            assert plain < limit
    assert _surely_below(g, float(np.sum(g * g)) * (1 + 1e-9)) or not np.isfinite(np.sum(g * g))
