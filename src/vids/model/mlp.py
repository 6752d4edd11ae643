"""The 5-20-1 ReLU MLP of the paper, with hand-written forward, backward and Adam in numba.

Symbols (kernels only): ``H`` hidden units, ``theta`` the flat parameter vector
laid out as ``W1`` (H x 5, row-major), ``b1`` (H), ``w2`` (H), ``b2`` (1), so
``len(theta) == 7 H + 1``; ``z`` a normalised input row, ``g`` a gradient,
``m``/``v`` Adam's first/second moments.

The network is :math:`\\hat y = w_2^T \\max(0, W_1 z + b_1) + b_2`, trained on the
mean squared error of the normalised target with Adam (Kingma & Ba 2014;
PyTorch's defaults :math:`\\beta = (0.9, 0.999)`, :math:`\\epsilon = 10^{-8}`),
minibatches of 64 drawn from a fresh permutation per epoch, the last batch
smaller (PyTorch ``DataLoader(shuffle=True, drop_last=False)``). Initialisation
is PyTorch's ``nn.Linear`` default, uniform in :math:`\\pm 1/\\sqrt{\\text{fan-in}}`.
All randomness comes from the ``numpy.random.Generator`` passed in, so a seed
fixes the result bit for bit.

Examples
--------
>>> import numpy as np
>>> rng = np.random.default_rng(0)
>>> z = rng.normal(size=(400, N_IN)); y = np.tanh(z[:, 0]) + 0.5 * z[:, 4]
>>> fit = fit_mlp(z[:320], y[:320], z[320:], y[320:], np.random.default_rng(1), MlpConfig(max_epochs=100))
>>> fit.report.val_loss < 0.1 * float(np.var(y[320:]))
True
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

from vids.model.inputs import N_IN as _N_IN

#: the inputs' count, from their declaration (:mod:`vids.model.inputs`; the paper's 5)
N_IN = _N_IN


def n_params(hidden: int) -> int:
    """Length of the flat parameter vector: ``(N_IN + 2) H + 1`` (``7 H + 1`` for the paper's inputs)."""
    return (N_IN + 2) * hidden + 1


@dataclass(frozen=True)
class MlpConfig:
    """Training settings; defaults are the paper's Table 2 plus early stopping.

    Parameters
    ----------
    hidden : int
        Hidden units (paper: 20).
    learning_rate : float
        Adam step size (paper: 0.001).
    batch_size : int
        Minibatch size (paper: 64).
    max_epochs : int
        Epoch cap (paper: 1000).
    patience : int
        Stop after this many epochs without a validation improvement; the best
        weights are kept.
    min_improvement : float
        Relative decrease of the validation loss that counts as an improvement.
    """

    hidden: int = 20
    learning_rate: float = 1e-3
    batch_size: int = 64
    max_epochs: int = 1000
    patience: int = 20
    min_improvement: float = 1e-4
    beta1: float = 0.9
    beta2: float = 0.999
    eps: float = 1e-8


@dataclass(frozen=True)
class TrainReport:
    """How training went: ``epochs_run`` epochs, the best at ``best_epoch`` (1-based)."""

    epochs_run: int
    best_epoch: int
    stopped_early: bool
    train_loss: float
    val_loss: float
    seconds: float


@dataclass(frozen=True)
class MlpFit:
    theta: np.ndarray
    hidden: int
    report: TrainReport


def init_params(hidden: int, rng: np.random.Generator) -> np.ndarray:
    """PyTorch ``nn.Linear`` default initialisation, flat (layout in the module docstring)."""
    b_in, b_hid = 1.0 / np.sqrt(N_IN), 1.0 / np.sqrt(hidden)
    w1 = rng.uniform(-b_in, b_in, size=(hidden, N_IN))
    b1 = rng.uniform(-b_in, b_in, size=hidden)
    w2 = rng.uniform(-b_hid, b_hid, size=hidden)
    b2 = rng.uniform(-b_hid, b_hid, size=1)
    return np.concatenate([w1.ravel(), b1, w2, b2])


@njit(cache=True, error_model="numpy")
def mlp_forward(theta, hidden, z):
    """Network output for one normalised input row ``z`` (length 5)."""
    o1 = N_IN * hidden
    o2 = o1 + hidden
    out = theta[o2 + hidden]
    for j in range(hidden):
        a = theta[o1 + j]
        for i in range(N_IN):
            a += theta[j * N_IN + i] * z[i]
        if a > 0.0:
            out += theta[o2 + j] * a
    return out


@njit(cache=True, error_model="numpy", inline="always")
def mlp_accumulate_grad(theta, hidden, z, target, scale, g, pre):
    """Add ``scale * d(err^2)/d theta`` for one row to ``g``; return ``err = y_hat - target``.

    ``pre`` is scratch of length ``hidden``."""
    o1 = N_IN * hidden
    o2 = o1 + hidden
    out = theta[o2 + hidden]
    for j in range(hidden):
        a = theta[o1 + j]
        for i in range(N_IN):
            a += theta[j * N_IN + i] * z[i]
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
            for i in range(N_IN):
                g[j * N_IN + i] += dh * z[i]
    return err


@njit(cache=True, error_model="numpy")
def adam_update(theta, g, m, v, step, lr, beta1, beta2, eps, max_step):
    """One Adam step (PyTorch form) at 1-based ``step``; each element moves at most ``max_step``.

    As ``torch.optim.Adam``: ``step_size = lr / (1 - beta1^t)``,
    ``denom = sqrt(v) / sqrt(1 - beta2^t) + eps``, ``theta -= step_size * m / denom``."""
    adam_update_corrected(theta, g, m, v, lr / (1.0 - beta1 ** step), 1.0 / np.sqrt(1.0 - beta2 ** step),
                          beta1, beta2, eps, max_step)


@njit(cache=True, error_model="numpy", inline="always")
def adam_update_corrected(theta, g, m, v, step_size, inv_sqrt_c2, beta1, beta2, eps, max_step):
    """:func:`adam_update` with the bias corrections given (``lr / (1 - beta1^t)``,
    ``1 / sqrt(1 - beta2^t)``).  Moments below 1e-150 (m) and 1e-300 (v) are flushed to zero:
    a dead unit's decaying moments would otherwise sit in the denormal range, where every
    floating-point operation is ~100 times slower."""
    b1c = 1.0 - beta1
    b2c = 1.0 - beta2
    for p in range(theta.shape[0]):
        gp = g[p]
        mp = beta1 * m[p] + b1c * gp
        vp = beta2 * v[p] + b2c * gp * gp
        if abs(mp) < 1e-150:
            mp = 0.0
        if vp < 1e-300:
            vp = 0.0
        m[p] = mp
        v[p] = vp
        delta = step_size * mp / (np.sqrt(vp) * inv_sqrt_c2 + eps)
        if delta > max_step:
            delta = max_step
        elif delta < -max_step:
            delta = -max_step
        theta[p] -= delta


@njit(cache=True, error_model="numpy")
def train_epoch(theta, hidden, m, v, step0, inputs, targets, perm, lr, batch, beta1, beta2, eps):
    """One epoch of minibatch Adam over ``perm``; returns the mean training loss."""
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
            err = mlp_accumulate_grad(theta, hidden, inputs[k], targets[k], scale, g, pre)
            total += err * err
        step += 1
        adam_update(theta, g, m, v, step, lr, beta1, beta2, eps, np.inf)
        start = stop
    return total / n


@njit(cache=True, error_model="numpy")
def mse(theta, hidden, inputs, targets):
    """Mean squared error of the network over rows of ``inputs``."""
    total = 0.0
    for k in range(inputs.shape[0]):
        e = mlp_forward(theta, hidden, inputs[k]) - targets[k]
        total += e * e
    return total / max(inputs.shape[0], 1)


def predict(theta: np.ndarray, hidden: int, inputs: np.ndarray) -> np.ndarray:
    """Network output for each normalised row (numpy; for tests and analysis)."""
    o1 = N_IN * hidden
    o2 = o1 + hidden
    w1 = theta[:o1].reshape(hidden, N_IN)
    h = np.maximum(inputs @ w1.T + theta[o1:o2], 0.0)
    return h @ theta[o2:o2 + hidden] + theta[o2 + hidden]


def fit_mlp(train_inputs, train_targets, val_inputs, val_targets, rng: np.random.Generator,
            config: MlpConfig = MlpConfig()) -> MlpFit:
    """Train on normalised data with early stopping on the validation loss.

    Parameters
    ----------
    train_inputs, val_inputs : ndarray, shape (n, 5)
        Normalised inputs.
    train_targets, val_targets : ndarray, shape (n,)
        Normalised targets.
    rng : numpy.random.Generator
        Source of the initial weights and of every epoch's permutation.

    Returns
    -------
    MlpFit
        The best weights (lowest validation loss) and a :class:`TrainReport`.
    """
    import time

    t0 = time.perf_counter()
    x = np.ascontiguousarray(train_inputs, dtype=np.float64)
    y = np.ascontiguousarray(train_targets, dtype=np.float64)
    xv = np.ascontiguousarray(val_inputs, dtype=np.float64)
    yv = np.ascontiguousarray(val_targets, dtype=np.float64)
    if len(x) == 0:
        raise ValueError("no training samples")
    if len(xv) == 0:
        xv, yv = x, y
    theta = init_params(config.hidden, rng)
    m = np.zeros_like(theta)
    v = np.zeros_like(theta)
    best = theta.copy()
    best_val, best_epoch, train_loss = np.inf, 0, np.nan
    best_train = np.nan
    steps = 0
    per_epoch = -(-len(x) // config.batch_size)
    epoch = 0
    stopped = False
    for epoch in range(1, config.max_epochs + 1):
        perm = rng.permutation(len(x))
        train_loss = train_epoch(theta, config.hidden, m, v, steps, x, y, perm, config.learning_rate,
                                 config.batch_size, config.beta1, config.beta2, config.eps)
        steps += per_epoch
        val = mse(theta, config.hidden, xv, yv)
        if not np.isfinite(val):
            stopped = True
            break
        if val < best_val * (1.0 - config.min_improvement):
            best_val, best_epoch, best_train = val, epoch, train_loss
            best[:] = theta
        elif epoch - best_epoch >= config.patience:
            stopped = True
            break
    report = TrainReport(epoch, best_epoch, stopped, float(best_train), float(best_val), time.perf_counter() - t0)
    return MlpFit(best, config.hidden, report)
