"""Linear Kalman filter kernels (numba), the paper's baseline estimator.

Symbols: ``x`` state mean, ``P`` covariance, ``F`` transition, ``g`` the known
input term (``B u``), ``Q`` process noise, ``R`` measurement noise, ``z``
measurement, ``y`` innovation, ``S`` its covariance, ``K`` gain, ``mask``
present measurement components.  The measurement matrix is the identity
restricted to the present components.

.. math::
    \\bar x = F x + g, \\qquad \\bar P = F P F^T + Q,

    y = z - H\\bar x, \\quad S = H \\bar P H^T + R, \\quad K = \\bar P H^T S^{-1},

    x = \\bar x + K y, \\quad P = (I - KH)\\bar P(I - KH)^T + K R K^T

(Joseph form, as ``filterpy.kalman.KalmanFilter.update``).  NIS is
:math:`y^T S^{-1} y`.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from vids.estimate.linalg import solve_spd


@njit(cache=True)
def kf_predict(x, P, F, g, Q):
    """``x <- F x + g``, ``P <- F P F^T + Q`` in place."""
    n = x.shape[0]
    xn = np.empty(n)
    for i in range(n):
        s = g[i]
        for j in range(n):
            s += F[i, j] * x[j]
        xn[i] = s
    FP = np.empty((n, n))
    for i in range(n):
        for j in range(n):
            s = 0.0
            for k in range(n):
                s += F[i, k] * P[k, j]
            FP[i, j] = s
    for i in range(n):
        x[i] = xn[i]
        for j in range(n):
            s = 0.0
            for k in range(n):
                s += FP[i, k] * F[j, k]
            P[i, j] = s + Q[i, j]


@njit(cache=True)
def kf_update(x, P, z, mask, R, y_out, S_out):
    """Kalman update in place with the present components of ``z`` (identity measurement).

    Outputs as :func:`vids.estimate.ukf.ukf_update`; returns the NIS.
    """
    n = x.shape[0]
    nz = z.shape[0]
    idx = np.empty(nz, dtype=np.int64)
    m = 0
    for i in range(nz):
        y_out[i] = np.nan
        for j in range(nz):
            S_out[i, j] = 0.0
        if mask[i]:
            idx[m] = i
            m += 1
    if m == 0:
        return 0.0
    S = np.empty((m, m))
    PHt_T = np.empty((m, n))  # (P H^T)^T = H P
    for a in range(m):
        for i in range(n):
            PHt_T[a, i] = P[idx[a], i]
        for b in range(m):
            S[a, b] = P[idx[a], idx[b]] + R[idx[a], idx[b]]
    KT = np.empty((m, n))
    solve_spd(S, PHt_T, KT)
    y = np.empty((m, 1))
    for a in range(m):
        y[a, 0] = z[idx[a]] - x[idx[a]]
    Siy = np.empty((m, 1))
    solve_spd(S, y, Siy)
    nis = 0.0
    for a in range(m):
        nis += y[a, 0] * Siy[a, 0]
        y_out[idx[a]] = y[a, 0]
        for b in range(m):
            S_out[idx[a], idx[b]] = S[a, b]
    for i in range(n):
        for a in range(m):
            x[i] += KT[a, i] * y[a, 0]
    # Joseph form: A = I - K H;  P = A P A^T + K R K^T
    A = np.eye(n)
    for a in range(m):
        for i in range(n):
            A[i, idx[a]] -= KT[a, i]
    AP = np.empty((n, n))
    for i in range(n):
        for j in range(n):
            s = 0.0
            for k in range(n):
                s += A[i, k] * P[k, j]
            AP[i, j] = s
    for i in range(n):
        for j in range(n):
            s = 0.0
            for k in range(n):
                s += AP[i, k] * A[j, k]
            for a in range(m):
                for b in range(m):
                    s += KT[a, i] * R[idx[a], idx[b]] * KT[b, j]
            P[i, j] = s
    return nis
