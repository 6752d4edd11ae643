r"""What the command-response model confirms: the Page test's acceleration input (:mod:`vids.detect.page`).

The filter's MLP sees neither the gear nor the commands' history, so a launch in first gear (the converter
multiplying the torque) leaves it under-predicting the acceleration by 0.5-1 m/s^2 for seconds, and the Page
sum climbs as it would under a blocked pedal, while the command-response model (:mod:`vids.model.response`),
which sees the commands of the last second, predicts that acceleration (docs/results.md, "Round 19").  An
attack on the pedals or the accelerometer moves the acceleration away from *both* models' predictions.  With
``explain_tau`` > 0 the acceleration input is the part of the innovation :math:`r` that the response model's
residual :math:`e` (m/s^2) shares:

.. math::
    ar e_k = ar e_{k-1} + lpha_e (e_k - ar e_{k-1}), \qquad
    r'_k = \mathrm{sign}(r_k) \minig(|r_k|, \max(0, \mathrm{sign}(r_k)\, ar e_k)ig)

(:math:`lpha_e = \Delta t / 	au_e`; a non-finite :math:`e_k`, where the response test pauses, leaves
:math:`ar e` as it was; it restarts at 0 with the Page sums).  Where the model has no command-response test,
:math:`r' = r`.

Examples
--------
The input where the response model shares half of a deficit, and none of a surplus:

>>> r = np.zeros((4, 3)); r[:, 2] = [-0.8, -0.8, 0.6, 0.6]
>>> e = np.array([-0.4, -0.4, 0.0, 0.0])
>>> explained(r, e, np.zeros(4, bool), 0.05, 0.05)[:, 2].tolist()
[-0.4, -0.4, 0.0, 0.0]
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True, error_model="numpy")
def explain_step(st, r, e, alpha, reset):
    r""":math:`r'_k` of an acceleration innovation ``r`` and the response residual ``e`` (module docstring);
    ``st = [e_bar]`` (mutated), restarted by ``reset``; ``alpha`` :math:`lpha_e`."""
    if reset:
        st[0] = 0.0
    if np.isfinite(e):
        st[0] += alpha * (e - st[0])
    if not np.isfinite(r):
        return r
    if r >= 0.0:
        return min(r, max(0.0, st[0]))
    return -min(-r, max(0.0, -st[0]))


@njit(cache=True, error_model="numpy", nogil=True)
def explain_run(st, r, e, alpha, resets, out):
    """:func:`explain_step` over whole arrays into ``out``."""
    for k in range(r.shape[0]):
        out[k] = explain_step(st, r[k], e[k], alpha, resets[k])


def explained(residuals, response, resets, tau: float, dt: float) -> np.ndarray:
    r"""``residuals`` ``(n, 3)`` with the acceleration column replaced by the share the response residuals
    ``response`` (m/s^2) confirm (:func:`explain_step`, :math:`	au_e` = ``tau``); a copy."""
    r = np.array(residuals, dtype=np.float64)
    out = np.empty(len(r))
    explain_run(np.zeros(1), np.ascontiguousarray(r[:, 2]), np.ascontiguousarray(response, dtype=np.float64),
                min(dt / tau, 1.0), np.ascontiguousarray(resets, dtype=np.bool_), out)
    r[:, 2] = out
    return r
