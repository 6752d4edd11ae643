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

from vids.estimate.linalg import matmul
from vids.estimate.sigma import STATE_DIM
from vids.estimate.ukf import identity_update


@njit(cache=True, error_model="numpy")
def kf_predict(x, P, F, g, Q, M, v):
    """``x <- F x + g``, ``P <- F P F^T + Q`` in place (scratch: ``M`` >= 1 matrix, ``v`` >= n floats)."""
    n = STATE_DIM
    xn = v[:n]
    FP = M[0]
    for i in range(n):
        s = g[i]
        for j in range(n):
            s += F[i, j] * x[j]
        xn[i] = s
    matmul(F, P, FP)
    for i in range(n):
        x[i] = xn[i]
        for j in range(n):
            s = 0.0
            for k in range(n):
                s += FP[i, k] * F[j, k]
            P[i, j] = s + Q[i, j]


@njit(cache=True, error_model="numpy")
def kf_update(x, P, z, mask, R, y_out, S_out, M, v):
    """Kalman update in place with the present components of ``z`` (identity measurement,
    Joseph form).  Arguments and outputs as :func:`vids.estimate.ukf.ukf_update`; returns the NIS.
    """
    return identity_update(x, P, z, mask, R, y_out, S_out, M, v, True)
