"""Small dense linear algebra for the filter kernels (numba): products, SPD solve, symmetrise, bound.

Symbols: ``S`` a symmetric positive definite matrix, ``B`` right-hand sides,
``L``/``T`` scratch matrices (the kernels never allocate in the hot path).  Every matrix is
:data:`~vids.estimate.sigma.STATE_DIM` x ``STATE_DIM`` (a compile-time size: the loops unroll).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from vids.estimate.sigma import STATE_DIM, guarded_cholesky


@njit(cache=True, error_model="numpy")
def matmul(A, B, out):
    """``out = A B`` (square n x n; ``out`` must not alias ``A`` or ``B``)."""
    n = STATE_DIM
    for i in range(n):
        for j in range(n):
            s = 0.0
            for k in range(n):
                s += A[i, k] * B[k, j]
            out[i, j] = s


@njit(cache=True, error_model="numpy")
def matmul_atb(A, B, out):
    """``out = A^T B`` (square n x n; no aliasing)."""
    n = STATE_DIM
    for i in range(n):
        for j in range(n):
            s = 0.0
            for k in range(n):
                s += A[k, i] * B[k, j]
            out[i, j] = s


@njit(cache=True, error_model="numpy")
def solve_lower_mat(L, B, X):
    """Solve ``L L^T X = B`` (``L`` lower Cholesky factor; ``B``, ``X`` square as ``L``)."""
    m = STATE_DIM
    for c in range(STATE_DIM):
        for i in range(m):  # forward: L y = b
            s = B[i, c]
            for j in range(i):
                s -= L[i, j] * X[j, c]
            X[i, c] = s / L[i, i]
    for c in range(STATE_DIM):
        for i in range(m - 1, -1, -1):  # back: L^T x = y
            s = X[i, c]
            for j in range(i + 1, m):
                s -= L[j, i] * X[j, c]
            X[i, c] = s / L[i, i]


@njit(cache=True, error_model="numpy")
def solve_lower_vec(L, b, x):
    """Solve ``L L^T x = b`` for a vector ``b``."""
    m = STATE_DIM
    for i in range(m):
        s = b[i]
        for j in range(i):
            s -= L[i, j] * x[j]
        x[i] = s / L[i, i]
    for i in range(m - 1, -1, -1):
        s = x[i]
        for j in range(i + 1, m):
            s -= L[j, i] * x[j]
        x[i] = s / L[i, i]


@njit(cache=True, error_model="numpy", inline="always")
def condition_covariance(P, floor, ceiling, d):
    """Symmetrise ``P`` in place and keep its diagonal within ``[floor, ceiling]``.

    A diagonal entry outside the band is moved onto it by the congruence
    ``D P D`` (``D`` diagonal, positive), which keeps ``P`` positive semi-definite
    and its correlations unchanged.  Non-finite entries reset ``P`` to
    ``ceiling * I``.  ``d`` is scratch (length n).  Returns True when anything
    beyond symmetrising was done.
    """
    n = STATE_DIM
    finite = True
    for i in range(n):
        for j in range(n):
            if not np.isfinite(P[i, j]):
                finite = False
    if not finite:
        for i in range(n):
            for j in range(n):
                P[i, j] = 0.0
            P[i, i] = ceiling
        return True
    for i in range(n):
        for j in range(i + 1, n):
            a = 0.5 * (P[i, j] + P[j, i])
            P[i, j] = a
            P[j, i] = a
    changed = False
    for i in range(n):
        d[i] = 1.0
        p = P[i, i]
        if p < floor:
            d[i] = np.sqrt(floor / p) if p > 0.0 else 0.0
            changed = True
        elif p > ceiling:
            d[i] = np.sqrt(ceiling / p)
            changed = True
    if changed:
        for i in range(n):
            for j in range(n):
                P[i, j] *= d[i] * d[j]
        for i in range(n):
            if P[i, i] < floor:
                for j in range(n):
                    if j != i:
                        P[i, j] = 0.0
                        P[j, i] = 0.0
                P[i, i] = floor
    return changed
