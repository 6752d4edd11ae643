"""Merwe scaled sigma points, the unscented transform and a guarded Cholesky (numba).

Symbols: ``n`` state dimension, ``x`` mean, ``P`` covariance, ``lam`` the scaling
:math:`\\lambda`, ``Wm``/``Wc`` mean/covariance weights, ``sig`` sigma points
(rows).

Sigma points and weights (Wan & van der Merwe 2000; paper eq. 10):

.. math::
    \\lambda = \\alpha^2 (n + \\kappa) - n, \\quad
    \\chi_0 = \\bar x, \\quad
    \\chi_{i} = \\bar x \\pm \\left(\\sqrt{(n+\\lambda) P}\\right)_i,

    W^{(m)}_0 = \\frac{\\lambda}{n+\\lambda}, \\quad
    W^{(c)}_0 = W^{(m)}_0 + 1 - \\alpha^2 + \\beta, \\quad
    W^{(m)}_i = W^{(c)}_i = \\frac{1}{2(n+\\lambda)}.

``(sqrt(A))_i`` is the i-th column of the lower Cholesky factor (the i-th row of
the upper factor filterpy uses: the same points).  The paper's :math:`\\phi` is
:math:`\\alpha` here.

Defaults :math:`\\alpha = 1, \\beta = 2, \\kappa = 3 - n` (the paper's
:math:`\\kappa`): all weights are then non-negative, so every unscented
covariance is positive semi-definite by construction.

Examples
--------
>>> import numpy as np
>>> pts = MerwePoints(3)
>>> round(float(pts.Wm.sum()), 12), round(float(pts.Wc[0]), 12)
(1.0, 2.0)
>>> sig = pts.sigma_points(np.zeros(3), np.eye(3))
>>> np.allclose(pts.Wm @ sig, 0) and np.allclose((sig.T * pts.Wc) @ sig, np.eye(3))
True
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

#: the dimension of every filter state here, ``[speed, yaw_rate, accel]``: the kernels of this package
#: take it as a compile-time size, so numba unrolls their 3 x 3 loops (docs/performance.md, "Round 13")
STATE_DIM = 3


@dataclass(frozen=True)
class MerwePoints:
    """Merwe scaled sigma points for dimension ``n`` (parameters as the module docstring); the kernels
    are compiled for ``n =`` :data:`STATE_DIM`.

    >>> MerwePoints(2)
    Traceback (most recent call last):
    ...
    ValueError: sigma points: the filters' state has 3 components ([speed, yaw_rate, accel]), got n=2
    """

    n: int
    alpha: float = 1.0
    beta: float = 2.0
    kappa: float | None = None

    def __post_init__(self):
        if self.n != STATE_DIM:
            raise ValueError(f"sigma points: the filters' state has {STATE_DIM} components ([speed, yaw_rate, "
                             f"accel]), got n={self.n}")

    @property
    def kappa_(self) -> float:
        return 3.0 - self.n if self.kappa is None else float(self.kappa)

    @property
    def lam(self) -> float:
        return self.alpha**2 * (self.n + self.kappa_) - self.n

    @property
    def Wm(self) -> np.ndarray:  # noqa: N802 - the literature's name
        w = np.full(2 * self.n + 1, 0.5 / (self.n + self.lam))
        w[0] = self.lam / (self.n + self.lam)
        return w

    @property
    def Wc(self) -> np.ndarray:  # noqa: N802
        w = self.Wm
        w[0] += 1.0 - self.alpha**2 + self.beta
        return w

    def sigma_points(self, mean: np.ndarray, cov: np.ndarray) -> np.ndarray:
        n = self.n
        out = np.empty((2 * n + 1, n))
        sigma_points(np.asarray(mean, float), np.asarray(cov, float), self.lam, out,
                     np.empty((n, n)), np.empty((n, n)), np.empty((n, n)))
        return out


@njit(cache=True, error_model="numpy", inline="always")
def cholesky_lower(A, L):
    """Plain Cholesky ``A = L L^T``; returns False (``L`` undefined) if a pivot is not positive."""
    n = STATE_DIM
    for j in range(n):
        s = A[j, j]
        for k in range(j):
            s -= L[j, k] * L[j, k]
        if not s > 0.0:
            return False
        d = np.sqrt(s)
        L[j, j] = d
        for i in range(j + 1, n):
            s = A[i, j]
            for k in range(j):
                s -= L[i, k] * L[j, k]
            L[i, j] = s / d
        for i in range(j):
            L[i, j] = 0.0
    return True


@njit(cache=True, error_model="numpy")
def guarded_cholesky(A, L, B):
    """Cholesky of ``A``; on failure retry with diagonal jitter growing tenfold (1e-12 ... 1e-3 of
    the largest diagonal), finally the diagonal square roots.  ``B`` is scratch (n x n).
    Returns the number of retries (0 when ``A`` was factorised as is)."""
    if cholesky_lower(A, L):
        return 0
    n = STATE_DIM
    scale = 0.0
    for i in range(n):
        scale = max(scale, abs(A[i, i]))
    if not scale > 0.0 or not np.isfinite(scale):
        scale = 1.0
    for i in range(n):
        for j in range(n):
            B[i, j] = A[i, j]
    jitter = 1e-12 * scale
    for attempt in range(1, 11):
        for i in range(n):
            B[i, i] = A[i, i] + jitter
        if cholesky_lower(B, L):
            return attempt
        jitter *= 10.0
    for i in range(n):
        for j in range(n):
            L[i, j] = 0.0
        L[i, i] = np.sqrt(max(abs(A[i, i]), 1e-12 * scale))
    return 11


@njit(cache=True, error_model="numpy", inline="always")
def sigma_points(x, P, lam, sig, A, L, B):
    """Write the ``2n+1`` Merwe points of ``(x, P)`` into the rows of ``sig``; returns Cholesky retries.

    ``A``, ``L``, ``B`` are n x n scratch (no allocation in the hot path)."""
    n = STATE_DIM
    c = n + lam
    for i in range(n):
        for j in range(n):
            A[i, j] = P[i, j] * c
    retries = guarded_cholesky(A, L, B)
    for i in range(n):
        sig[0, i] = x[i]
    for k in range(n):
        for i in range(n):
            sig[k + 1, i] = x[i] + L[i, k]
            sig[n + k + 1, i] = x[i] - L[i, k]
    return retries


@njit(cache=True, error_model="numpy", inline="always")
def unscented_transform(sig, Wm, Wc, noise, mean, cov):
    """Weighted mean and covariance of the rows of ``sig`` plus ``noise`` (filterpy's
    ``unscented_transform`` with additive noise), into ``mean`` and ``cov``."""
    N, n = 2 * STATE_DIM + 1, STATE_DIM
    for i in range(n):
        s = 0.0
        for k in range(N):
            s += Wm[k] * sig[k, i]
        mean[i] = s
    for i in range(n):
        for j in range(n):
            s = 0.0
            for k in range(N):
                s += Wc[k] * (sig[k, i] - mean[i]) * (sig[k, j] - mean[j])
            cov[i, j] = s + noise[i, j]
