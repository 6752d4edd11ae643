"""Unscented Kalman filter update kernels (numba); the estimator object is in :mod:`.filters`.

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
left out of the update (implemented by making :math:`S` block-diagonal with
identity blocks for absent readings, :func:`masked_innovation_cov`, which is
exactly the update with the present readings alone).  Because :math:`h` is the
identity, the unscented measurement transform of re-drawn points is exact:
:math:`\\bar z = \\bar x`, :math:`S = \\bar P + R`, :math:`P_{xz} = \\bar P`.
:func:`identity_update` computes that closed form (one Cholesky fewer per
sample), :func:`ukf_update` the sigma-point form; tests check both against
filterpy 2.0.0 to 1e-9.  The monitor kernel uses :func:`adjugate_update`: the
same closed form with :math:`S^{-1} = \\operatorname{adj}(S) / \\det S` written out for
the 3 x 3 case (one division where the Cholesky solves take 27 in chains;
:math:`P \\leftarrow \\bar P - K P_{xz}^T`, equal to :math:`\\bar P - K S K^T`), which
falls back to :func:`identity_update` where :math:`\\det S` is not safely positive.  NIS is
:math:`y^T S^{-1} y`.  Kernels take preallocated scratch (``work``) so the hot
path never allocates (and never reshapes: numba's reshape costs ~50 ns).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from vids.estimate.linalg import matmul, matmul_atb, solve_lower_mat, solve_lower_vec
from vids.estimate.sigma import STATE_DIM, guarded_cholesky, sigma_points, unscented_transform


#: scratch a :func:`ukf_update` / :func:`kf_update` needs: matrices (n x n) and vector floats
N_MATS, N_VEC = 10, 16


@njit(cache=True, error_model="numpy", inline="always")
def masked_innovation_cov(S, mask):
    """Make ``S`` block-diagonal: identity rows/columns for absent components.

    The update then equals the update with the present components only: the
    inverse is block-diagonal too, and absent residuals and cross covariances are
    set to zero, so their gain columns vanish."""
    m = STATE_DIM
    for a in range(m):
        if mask[a] == 0.0:
            for b in range(m):
                S[a, b] = 0.0
                S[b, a] = 0.0
            S[a, a] = 1.0


@njit(cache=True, error_model="numpy")
def finish_update(x, P, z, mask, zp, S, PxzT, y_out, S_out, M, v, R, joseph):
    """Shared tail of both updates: gain, state, covariance, outputs; returns the NIS.

    ``PxzT`` is the transposed cross covariance (absent rows zero); ``M``
    (>= 5 matrices) and ``v`` (>= 2n floats) are scratch.  With ``joseph`` the
    covariance uses the Joseph form ``(I - K)P(I - K)^T + K R K^T`` (as
    filterpy's KalmanFilter), otherwise ``P - K S K^T`` (as filterpy's UKF).
    Measurement and state dimensions are equal (identity measurement)."""
    n = STATE_DIM
    KT, L, T, A, AP = M[0], M[1], M[2], M[3], M[4]
    yv = v[0:n]
    Siy = v[n:2 * n]
    for a in range(n):
        y_out[a] = np.nan
        for b in range(n):
            S_out[a, b] = S[a, b] if (mask[a] != 0.0 and mask[b] != 0.0) else 0.0
        if mask[a] != 0.0:
            yv[a] = z[a] - zp[a]
            y_out[a] = yv[a]
        else:
            yv[a] = 0.0
    masked_innovation_cov(S, mask)
    guarded_cholesky(S, L, T)
    solve_lower_mat(L, PxzT, KT)  # S K^T = Pxz^T
    solve_lower_vec(L, yv, Siy)
    nis = 0.0
    for a in range(n):
        nis += yv[a] * Siy[a]
    for i in range(n):
        s = 0.0
        for a in range(n):
            s += KT[a, i] * yv[a]
        x[i] += s
    if not joseph:
        matmul(S, KT, A)  # A = S K^T
        matmul_atb(KT, A, AP)  # AP = K S K^T
        for i in range(n):
            for j in range(n):
                P[i, j] -= AP[i, j]
    else:
        for i in range(n):  # A = I - K H
            for j in range(n):
                A[i, j] = (1.0 if i == j else 0.0) - KT[j, i]
        matmul(A, P, AP)  # AP = (I - K H) P
        for i in range(n):
            for j in range(n):
                s = 0.0
                for k in range(n):
                    s += AP[i, k] * A[j, k]
                for a in range(n):
                    ka = KT[a, i]
                    if ka != 0.0:
                        for b in range(n):
                            s += ka * R[a, b] * KT[b, j]
                P[i, j] = s
    return nis


@njit(cache=True, error_model="numpy", inline="always")
def _nothing_present(mask, y_out, S_out):
    """True when no reading is present; then the innovation is NaN and its covariance 0."""
    n = STATE_DIM
    for a in range(n):
        if mask[a] != 0.0:
            return False
    for a in range(n):
        y_out[a] = np.nan
        for b in range(n):
            S_out[a, b] = 0.0
    return True


@njit(cache=True, error_model="numpy")
def identity_update(x, P, z, mask, R, y_out, S_out, M, v, joseph):
    """Update for the identity measurement in closed form: ``S = P + R``, ``Pxz = P``.

    For ``h(x) = x`` the unscented measurement transform of points re-drawn from
    ``(x, P)`` is exact (the points' weighted mean and covariance are ``x`` and ``P``),
    so this equals :func:`ukf_update` to rounding (tests check both, and filterpy);
    the monitor kernel runs it for the KF baseline (Joseph form) and where :func:`adjugate_update`
    falls back.  ``joseph`` picks the covariance form (see :func:`finish_update`)."""
    n = STATE_DIM
    if _nothing_present(mask, y_out, S_out):
        return 0.0
    S, PxzT = M[5], M[6]
    zp = v[2 * n:3 * n]
    for a in range(n):
        zp[a] = x[a]
        for b in range(n):
            S[a, b] = P[a, b] + R[a, b]
        for i in range(n):
            PxzT[a, i] = P[a, i] if mask[a] != 0.0 else 0.0
    return finish_update(x, P, z, mask, zp, S, PxzT, y_out, S_out, M, v, R, joseph)


#: the adjugate inverse is used while det S exceeds this fraction of the product of S's diagonal (S = P + R
#: with the measurement noise R on its diagonal is well conditioned in practice); below, the guarded Cholesky
ADJUGATE_MIN_DET = 1e-9


@njit(cache=True, error_model="numpy", inline="always")
def adjugate_update(x, P, z, mask, R, y_out, S_out, M, v):
    """:func:`identity_update` (``P - K S K^T`` form) with the 3 x 3 inverse in closed form.

    :math:`S^{-1} = \\operatorname{adj}(S)/\\det S`, :math:`K = P_{xz} S^{-1}`, :math:`x \\mathrel{+}= K y`,
    :math:`P \\mathrel{-}= K P_{xz}^T`; absent readings as in :func:`identity_update` (identity rows of
    :math:`S`, zero columns of :math:`P_{xz}`).  Equal to it to rounding (a property test); where
    :math:`\\det S \\le` :data:`ADJUGATE_MIN_DET` times the product of the diagonal (or is not finite) the
    guarded Cholesky form runs instead.  ``M``, ``v`` scratch as :func:`identity_update`'s."""
    if _nothing_present(mask, y_out, S_out):
        return 0.0
    S = M[5]
    for a in range(STATE_DIM):
        for b in range(STATE_DIM):
            S[a, b] = P[a, b] + R[a, b]
            S_out[a, b] = S[a, b] if (mask[a] != 0.0 and mask[b] != 0.0) else 0.0
    masked_innovation_cov(S, mask)
    c00 = S[1, 1] * S[2, 2] - S[1, 2] * S[2, 1]
    c01 = S[0, 2] * S[2, 1] - S[0, 1] * S[2, 2]
    c02 = S[0, 1] * S[1, 2] - S[0, 2] * S[1, 1]
    det = S[0, 0] * c00 + S[1, 0] * c01 + S[2, 0] * c02
    if not det > ADJUGATE_MIN_DET * S[0, 0] * S[1, 1] * S[2, 2] or not np.isfinite(det):
        return identity_update(x, P, z, mask, R, y_out, S_out, M, v, False)  # re-forms S and its outputs
    Si = M[6]
    inv = 1.0 / det
    Si[0, 0] = c00 * inv
    Si[0, 1] = c01 * inv
    Si[0, 2] = c02 * inv
    Si[1, 1] = (S[0, 0] * S[2, 2] - S[0, 2] * S[2, 0]) * inv
    Si[1, 2] = (S[0, 2] * S[1, 0] - S[0, 0] * S[1, 2]) * inv
    Si[2, 2] = (S[0, 0] * S[1, 1] - S[0, 1] * S[1, 0]) * inv
    Si[1, 0] = Si[0, 1]
    Si[2, 0] = Si[0, 2]
    Si[2, 1] = Si[1, 2]
    y = v[0:STATE_DIM]
    w = v[STATE_DIM:2 * STATE_DIM]
    for a in range(STATE_DIM):
        if mask[a] != 0.0:
            y[a] = z[a] - x[a]
            y_out[a] = y[a]
        else:
            y[a] = 0.0
            y_out[a] = np.nan
    nis = 0.0
    for a in range(STATE_DIM):
        s = 0.0
        for b in range(STATE_DIM):
            s += Si[a, b] * y[b]
        w[a] = s
        nis += y[a] * s
    Pxz, K = M[7], M[8]
    for i in range(STATE_DIM):
        for a in range(STATE_DIM):
            Pxz[i, a] = P[i, a] if mask[a] != 0.0 else 0.0
    for i in range(STATE_DIM):
        dx = 0.0
        for a in range(STATE_DIM):
            s = 0.0
            for b in range(STATE_DIM):
                s += Pxz[i, b] * Si[b, a]
            K[i, a] = s
        for a in range(STATE_DIM):  # K y, not P_xz (S^-1 y): an absurd reading stays finite through K <= 1
            dx += K[i, a] * y[a]
        x[i] += dx
    for i in range(STATE_DIM):
        for j in range(STATE_DIM):
            s = 0.0
            for a in range(STATE_DIM):
                s += K[i, a] * Pxz[j, a]
            P[i, j] -= s
    return nis


@njit(cache=True, error_model="numpy")
def ukf_update(x, P, z, mask, R, lam, Wm, Wc, y_out, S_out, sig, M, v):
    """Unscented update of ``(x, P)`` in place with the present components of ``z``.

    ``mask[i] != 0`` marks present readings; ``y_out`` receives the innovation
    (NaN where absent), ``S_out`` its covariance (absent rows/columns zero).
    Scratch: ``sig`` (2n+1, n), ``M`` (:data:`N_MATS`, n, n), ``v``
    (:data:`N_VEC`).  Returns the NIS (0 when nothing is present).
    """
    n = STATE_DIM
    if _nothing_present(mask, y_out, S_out):
        return 0.0
    N = 2 * n + 1
    S, PxzT = M[5], M[6]
    zp = v[2 * n:3 * n]
    sigma_points(x, P, lam, sig, M[7], M[8], M[9])  # re-drawn from the prior (filterpy 2.0.0 form)
    unscented_transform(sig, Wm, Wc, R, zp, S)  # h is the identity: measurement a is state component a
    for a in range(n):
        for i in range(n):
            s = 0.0
            if mask[a] != 0.0:
                for k in range(N):
                    s += Wc[k] * (sig[k, i] - x[i]) * (sig[k, a] - zp[a])
            PxzT[a, i] = s
    return finish_update(x, P, z, mask, zp, S, PxzT, y_out, S_out, M, v, R, False)
