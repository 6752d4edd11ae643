"""Online adaptation of the MLP (paper eq. 14), one bounded Adam step per sample.

After each filter update the monitor takes one gradient step on the newest
sample pair (the MLP inputs ``lead`` samples ago, the measured acceleration now)
with the learning rate

.. math:: l = lr \\left(1 - \\frac{1}{1 + e^{-S_{rate} \\|r\\|_2}}\\right)

where :math:`r` is the filter's innovation.  Normal driving (small :math:`r`)
learns at up to :math:`lr/2` (the value at :math:`r = 0`); an attack (large
:math:`r`) all but freezes learning, so the model does not learn the attack.

Optimiser: Adam (the paper's), with its own moments started at zero when a
monitor starts.  Bounded: the gradient's norm is clipped to ``grad_clip`` (in
normalised units) and each parameter moves by at most :math:`l` per step, so
:math:`\\|\\Delta\\theta\\|_\\infty \\le lr/2` per sample whatever the data: the
weights can drift only slowly and never diverge.

Defaults (:class:`AdaptConfig`): the paper's, ``lr = 1e-3`` (its training rate,
Table 2) with its rate rule (eq. 14).  The "robust" profile
(:mod:`vids.pipeline.profiles`) uses ``lr = 1e-4``: single-sample Adam steps at
1e-3 learned the attacks' own dynamics (per-sample F1 of speed-sensor DoS 0.69
frozen, 0.53 adapting) and over-fitted recent driving (the residual *rose* on
one heavier-car drive), while 1e-4 keeps the F1 of the frozen model and still
lowers the residual on a +20 % mass car (tests).  ``S_rate = 10`` per unit
residual norm (the paper gives no value): with normal residual norms ~0.1 the
rate is ~0.1-0.3 lr, at norm 1 it is 5e-5 lr.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

from vids.model.mlp import N_IN, adam_update_corrected, mlp_accumulate_grad
from vids.model.transition import NORM_TARGET, normalise_inputs


@dataclass(frozen=True)
class AdaptConfig:
    """Online-adaptation settings (module docstring)."""

    enabled: bool = True
    learning_rate: float = 1e-3
    s_rate: float = 10.0
    grad_clip: float = 10.0
    beta1: float = 0.9
    beta2: float = 0.999
    eps: float = 1e-8


def adapt_rate(residual_norm, learning_rate: float = 1e-3, s_rate: float = 10.0):
    """Paper eq. 14 times the base rate.

    >>> adapt_rate(0.0, learning_rate=1e-3)
    0.0005
    >>> adapt_rate(1.0, learning_rate=1e-3) < 1e-7
    True
    """
    e = np.exp(-s_rate * np.asarray(residual_norm, float))
    rate = learning_rate * e / (1.0 + e)
    return float(rate) if np.ndim(rate) == 0 else rate


@njit(cache=True, error_model="numpy", inline="always")
def _surely_below(g, limit):
    """True when :math:`\\|g\\|^2` is certainly below ``limit`` (finite): four interleaved partial sums (four
    independent chains, where the plain sum is one long one), with a relative margin of 1e-10 far beyond
    their rounding difference from the plain sum (under 3e-11 for any ``g`` of fewer than 10^5 entries).  So the
    plain sum, and the clipping it decides, is only formed when it may matter: the result is the same."""
    n = g.shape[0]
    q = n - n % 4
    s0 = 0.0
    s1 = 0.0
    s2 = 0.0
    s3 = 0.0
    for p in range(0, q, 4):
        s0 += g[p] * g[p]
        s1 += g[p + 1] * g[p + 1]
        s2 += g[p + 2] * g[p + 2]
        s3 += g[p + 3] * g[p + 3]
    for p in range(q, n):
        s0 += g[p] * g[p]
    return (s0 + s1) + (s2 + s3) < limit * (1.0 - 1e-10)


@njit(cache=True, error_model="numpy", inline="always")
def adapt_step(theta, m, v, beta1_t, beta2_t, past_inputs, accel_now, hidden, norm, residual_norm, lr, s_rate,
               grad_clip, beta1, beta2, eps, work):
    """One bounded Adam step on one pair; returns the learning rate used (0 if skipped).

    ``beta1_t``, ``beta2_t`` are :math:`\\beta_1^t, \\beta_2^t` at this step (the caller keeps the
    running products); ``work`` is scratch of at least ``len(theta) + hidden + N_IN`` floats."""
    e = np.exp(-s_rate * residual_norm)
    rate = lr * e / (1.0 + e)  # = lr (1 - sigmoid(s_rate |r|)), accurate for large |r|
    if not rate > 0.0:
        return 0.0
    P = theta.shape[0]
    g = work[:P]
    pre = work[P:P + hidden]
    z = work[P + hidden:P + hidden + N_IN]
    for p in range(P):
        g[p] = 0.0
    normalise_inputs(past_inputs, norm, z)
    target = (accel_now - norm[NORM_TARGET]) / norm[NORM_TARGET + 1]
    mlp_accumulate_grad(theta, hidden, z, target, 1.0, g, pre)
    if not _surely_below(g, grad_clip * grad_clip):
        gn = 0.0
        for p in range(g.shape[0]):
            gn += g[p] * g[p]
        gn = np.sqrt(gn)
        if not np.isfinite(gn):
            return 0.0
        if gn > grad_clip:
            for p in range(g.shape[0]):
                g[p] *= grad_clip / gn
    adam_update_corrected(theta, g, m, v, rate / (1.0 - beta1_t), 1.0 / np.sqrt(1.0 - beta2_t), beta1, beta2, eps,
                          rate)
    return rate
