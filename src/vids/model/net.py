"""A ReLU MLP of any input width, with hand-written forward, backward and Adam in numba.

The paper's 5-20-1 network (:mod:`vids.model.mlp`) fixes its input width at
compile time; this one reads it from the parameter vector, for models whose
inputs follow a feature declaration (:mod:`vids.model.response`).

Symbols (kernels only): ``d`` inputs, ``H`` hidden units, ``theta`` laid out as
``W1`` (H x d, row-major), ``b1`` (H), ``w2`` (H), ``b2`` (1), so
``len(theta) == (d + 2) H + 1``; ``z`` a normalised input row.

.. math:: \\hat y = w_2^T \\max(0, W_1 z + b_1) + b_2

trained on the mean squared error with Adam (Kingma & Ba 2014) in minibatches
drawn from a fresh permutation each epoch, early stopping on a validation set.
Initialisation as PyTorch's ``nn.Linear``. All randomness comes from the
``numpy.random.Generator`` passed in.

Examples
--------
>>> rng = np.random.default_rng(0)
>>> z = rng.normal(size=(600, 8)); y = np.maximum(z[:, 0], 0) - 0.5 * z[:, 7]
>>> fit = fit_net(z[:480], y[:480], z[480:], y[480:], 16, np.random.default_rng(1), max_epochs=200)
>>> float(np.mean((net_predict(fit.theta, 8, 16, z[480:]) - y[480:]) ** 2)) < 0.1 * float(np.var(y))
True
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
from numba import njit


def net_size(n_in: int, hidden: int) -> int:
    """Length of the flat parameter vector, ``(d + 2) H + 1``."""
    return (n_in + 2) * hidden + 1


def init_net(n_in: int, hidden: int, rng: np.random.Generator) -> np.ndarray:
    """PyTorch ``nn.Linear`` default initialisation, flat."""
    b_in, b_hid = 1.0 / np.sqrt(n_in), 1.0 / np.sqrt(hidden)
    return np.concatenate([rng.uniform(-b_in, b_in, hidden * n_in), rng.uniform(-b_in, b_in, hidden),
                           rng.uniform(-b_hid, b_hid, hidden), rng.uniform(-b_hid, b_hid, 1)])


@njit(cache=True, error_model="numpy")
def net_forward(theta, n_in, hidden, z):
    """Output for one normalised row ``z`` (length ``n_in``)."""
    o1 = n_in * hidden
    o2 = o1 + hidden
    out = theta[o2 + hidden]
    for j in range(hidden):
        a = theta[o1 + j]
        base = j * n_in
        for i in range(n_in):
            a += theta[base + i] * z[i]
        if a > 0.0:
            out += theta[o2 + j] * a
    return out


@njit(cache=True, error_model="numpy")
def _grad(theta, n_in, hidden, z, target, scale, g, pre):
    o1 = n_in * hidden
    o2 = o1 + hidden
    out = theta[o2 + hidden]
    for j in range(hidden):
        a = theta[o1 + j]
        base = j * n_in
        for i in range(n_in):
            a += theta[base + i] * z[i]
        pre[j] = a
        if a > 0.0:
            out += theta[o2 + j] * a
    err = out - target
    d = 2.0 * err * scale
    g[o2 + hidden] += d
    for j in range(hidden):
        if pre[j] > 0.0:
            g[o2 + j] += d * pre[j]
            dh = d * theta[o2 + j]
            g[o1 + j] += dh
            base = j * n_in
            for i in range(n_in):
                g[base + i] += dh * z[i]
    return err


@njit(cache=True, error_model="numpy")
def _epoch(theta, n_in, hidden, m, v, step0, x, y, perm, lr, batch, beta1, beta2, eps):
    n = perm.shape[0]
    g = np.zeros(theta.shape[0])
    pre = np.empty(hidden)
    total = 0.0
    step = step0
    start = 0
    while start < n:
        stop = min(start + batch, n)
        g[:] = 0.0
        scale = 1.0 / (stop - start)
        for b in range(start, stop):
            k = perm[b]
            err = _grad(theta, n_in, hidden, x[k], y[k], scale, g, pre)
            total += err * err
        step += 1
        c1 = lr / (1.0 - beta1 ** step)
        c2 = 1.0 / np.sqrt(1.0 - beta2 ** step)
        for p in range(theta.shape[0]):
            m[p] = beta1 * m[p] + (1.0 - beta1) * g[p]
            v[p] = beta2 * v[p] + (1.0 - beta2) * g[p] * g[p]
            if abs(m[p]) < 1e-150:
                m[p] = 0.0
            if v[p] < 1e-300:
                v[p] = 0.0
            theta[p] -= c1 * m[p] / (np.sqrt(v[p]) * c2 + eps)
        start = stop
    return total / max(n, 1)


def input_major(theta: np.ndarray, n_in: int, hidden: int) -> np.ndarray:
    """``theta`` with ``W1`` stored input-major (``d x H``, row-major), the layout :func:`net_forward_t` reads.

    >>> th = np.arange(net_size(2, 3), dtype=float)
    >>> input_major(th, 2, 3)[:6].tolist()
    [0.0, 2.0, 4.0, 1.0, 3.0, 5.0]
    """
    theta = np.asarray(theta, dtype=np.float64)
    o1 = n_in * hidden
    return np.ascontiguousarray(np.concatenate([theta[:o1].reshape(hidden, n_in).T.ravel(), theta[o1:]]))


@njit(cache=True, error_model="numpy")
def net_forward_t(theta_t, n_in, hidden, z, pre):
    """:func:`net_forward` of the same network with ``W1`` input-major (:func:`input_major`); ``pre`` is
    scratch of ``hidden`` floats.

    Each unit's sum runs over the inputs in the same order as :func:`net_forward`'s, so the output is the
    same to the last bit; the units are summed side by side, which the compiler vectorises."""
    o1 = n_in * hidden
    o2 = o1 + hidden
    for j in range(hidden):
        pre[j] = theta_t[o1 + j]
    for i in range(n_in):
        zi = z[i]
        base = i * hidden
        for j in range(hidden):
            pre[j] += theta_t[base + j] * zi
    out = theta_t[o2 + hidden]
    for j in range(hidden):
        a = pre[j]
        if a > 0.0:
            out += theta_t[o2 + j] * a
    return out


@njit(cache=True, error_model="numpy")
def net_run(theta, n_in, hidden, x, out):
    """:func:`net_forward` over every row of ``x`` into ``out``."""
    for k in range(x.shape[0]):
        out[k] = net_forward(theta, n_in, hidden, x[k])


def net_predict(theta: np.ndarray, n_in: int, hidden: int, x: np.ndarray) -> np.ndarray:
    """Outputs for the normalised rows of ``x``."""
    x = np.ascontiguousarray(x, dtype=np.float64)
    out = np.empty(len(x))
    net_run(np.ascontiguousarray(theta, dtype=np.float64), int(n_in), int(hidden), x, out)
    return out


@dataclass(frozen=True)
class NetFit:
    """Best weights (lowest validation loss) and how training went."""

    theta: np.ndarray
    n_in: int
    hidden: int
    epochs_run: int
    best_epoch: int
    val_loss: float
    seconds: float


def fit_net(x, y, xv, yv, hidden: int, rng: np.random.Generator, max_epochs: int = 300, patience: int = 20,
            learning_rate: float = 1e-3, batch_size: int = 64, min_improvement: float = 1e-4) -> NetFit:
    """Train on normalised rows ``x`` -> ``y`` with early stopping on ``xv`` -> ``yv``."""
    t0 = time.perf_counter()
    x, y, xv, yv = (np.ascontiguousarray(a, dtype=np.float64) for a in (x, y, xv, yv))
    if len(x) == 0:
        raise ValueError("no training samples")
    if len(xv) == 0:
        xv, yv = x, y
    n_in = x.shape[1]
    theta = init_net(n_in, hidden, rng)
    m, v = np.zeros_like(theta), np.zeros_like(theta)
    best, best_val, best_epoch = theta.copy(), np.inf, 0
    pred = np.empty(len(xv))
    steps, per_epoch, epoch = 0, -(-len(x) // batch_size), 0
    for epoch in range(1, max_epochs + 1):
        _epoch(theta, n_in, hidden, m, v, steps, x, y, rng.permutation(len(x)), learning_rate, batch_size,
               0.9, 0.999, 1e-8)
        steps += per_epoch
        net_run(theta, n_in, hidden, xv, pred)
        val = float(np.mean((pred - yv) ** 2))
        if not np.isfinite(val):
            break
        if val < best_val * (1.0 - min_improvement):
            best_val, best_epoch = val, epoch
            best[:] = theta
        elif epoch - best_epoch >= patience:
            break
    return NetFit(best, n_in, hidden, epoch, best_epoch, float(best_val), time.perf_counter() - t0)
