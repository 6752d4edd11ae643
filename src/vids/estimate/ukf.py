"""Unscented Kalman filter kernels (numba) and a numpy-level estimator.

Symbols: ``x`` state mean, ``P`` its covariance, ``Q`` process noise, ``R``
measurement noise, ``z`` measurement, ``y`` innovation (residual), ``S`` its
covariance, ``K`` gain, ``Pxz`` state-measurement cross covariance, ``sig``
sigma points, ``mask`` which measurement components are present.

Predict (paper eq. 11; Wan & van der Merwe 2000, additive noise): draw the Merwe
points of :math:`(x, P)`, push each through the transition :math:`f`, and take

.. math:: \\bar x = \\sum W^{(m)}_i f(\\chi_i), \\qquad
          \\bar P = \\sum W^{(c)}_i (f(\\chi_i)-\\bar x)(\\cdot)^T + Q.

Update (paper eq. 12).  **Form used:** the sigma points are *re-drawn* from
:math:`(\\bar x, \\bar P)` before they pass through :math:`h`, so the innovation
covariance :math:`S` includes :math:`Q`.  This is the textbook form for additive
process noise, and what filterpy 2.0.0 does (``UnscentedKalmanFilter.predict``
recomputes ``sigmas_f`` after the transform); filterpy 1.4.5 reused the
propagated points and so left :math:`Q` out of :math:`S`.

.. math:: S = \\sum W^{(c)}_i (h(\\chi_i) - \\bar z)(\\cdot)^T + R, \\quad
          K = P_{xz} S^{-1}, \\quad y = z - \\bar z, \\quad
          x = \\bar x + K y, \\quad P = \\bar P - K S K^T.

Here :math:`h` is the identity (the three sensors measure the state), applied
to the present components only (``mask``), so a reading that is missing is
left out of the update.  NIS is :math:`y^T S^{-1} y`.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from vids.estimate.linalg import solve_spd
from vids.estimate.sigma import sigma_points


@njit(cache=True)
def ukf_update(x, P, z, mask, R, lam, Wm, Wc, y_out, S_out):
    """Unscented update of ``(x, P)`` in place with the present components of ``z``.

    ``y_out`` (length of ``z``) receives the innovation, NaN where absent;
    ``S_out`` the innovation covariance (rows/columns of absent components
    zero).  Returns the NIS (0 when nothing is present).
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
    N = 2 * n + 1
    sig = np.empty((N, n))
    sigma_points(x, P, lam, sig)
    zp = np.zeros(m)
    for a in range(m):
        for k in range(N):
            zp[a] += Wm[k] * sig[k, idx[a]]
    S = np.empty((m, m))
    for a in range(m):
        for b in range(m):
            s = 0.0
            for k in range(N):
                s += Wc[k] * (sig[k, idx[a]] - zp[a]) * (sig[k, idx[b]] - zp[b])
            S[a, b] = s + R[idx[a], idx[b]]
    PxzT = np.empty((m, n))
    for a in range(m):
        for i in range(n):
            s = 0.0
            for k in range(N):
                s += Wc[k] * (sig[k, i] - x[i]) * (sig[k, idx[a]] - zp[a])
            PxzT[a, i] = s
    KT = np.empty((m, n))
    solve_spd(S, PxzT, KT)  # S K^T = Pxz^T
    y = np.empty((m, 1))
    for a in range(m):
        y[a, 0] = z[idx[a]] - zp[a]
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
    # P -= K S K^T
    SKT = np.empty((m, n))
    for a in range(m):
        for j in range(n):
            s = 0.0
            for b in range(m):
                s += S[a, b] * KT[b, j]
            SKT[a, j] = s
    for i in range(n):
        for j in range(n):
            s = 0.0
            for a in range(m):
                s += KT[a, i] * SKT[a, j]
            P[i, j] -= s
    return nis
