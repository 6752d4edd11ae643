"""Noise covariances identified from attack-free data (no sensor datasheet needed).

Measurement noise ``R`` (diagonal): for a smooth signal plus white noise of
variance :math:`\\sigma^2`, the second difference
:math:`x_{k+1} - 2x_k + x_{k-1}` has variance :math:`6\\sigma^2` plus a small
curvature term, so :math:`\\hat\\sigma^2 = (1.4826\\,\\mathrm{MAD})^2 / 6`
(robust to manoeuvres and spikes).  Computed within contiguous segments.

Process noise ``Q`` (diagonal): the one-step model error measured on data,
:math:`e = y_{k+1} - f(y_k)`, also contains sensor noise:
:math:`\\mathrm{var}(e) \\approx Q + R + J^2 R` with :math:`J` the model's
sensitivity to its own state.  Speed (:math:`J = 1`, plus :math:`\\Delta t^2 R_a`
through Newton) and yaw (:math:`J = \\alpha`) have known :math:`J`; for the
acceleration it is unknown, and only :math:`R_a` is subtracted (conservative).
Every entry is floored at 5 % of :math:`\\mathrm{var}(e)`.

Examples
--------
>>> import numpy as np
>>> rng = np.random.default_rng(0)
>>> x = np.sin(np.arange(20000) / 200.0) + rng.normal(0, 0.1, 20000)
>>> round(float(np.sqrt(sensor_variance([x]))), 2)
0.1
"""

from __future__ import annotations

from typing import Iterable

import numpy as np

#: smallest variances (speed m^2/s^2, yaw rad^2/s^2, accel m^2/s^4)
R_FLOOR = np.array([1e-6, 1e-8, 1e-6])
Q_FRACTION_FLOOR = 0.05


def sensor_variance(pieces: Iterable[np.ndarray]) -> float:
    """Robust white-noise variance of one signal from its second differences."""
    d2 = [np.diff(np.asarray(p, float), 2) for p in pieces if len(p) >= 3]
    d2 = np.concatenate(d2) if d2 else np.zeros(0)
    d2 = d2[np.isfinite(d2)]
    if len(d2) == 0:
        return 0.0
    mad = float(np.median(np.abs(d2 - np.median(d2))))
    return (1.4826 * mad) ** 2 / 6.0


def measurement_covariance(pieces_by_signal: list[list[np.ndarray]]) -> np.ndarray:
    """Diagonal ``R`` over ``[speed, yaw_rate, accel]``; each entry floored at :data:`R_FLOOR`."""
    var = np.array([sensor_variance(p) for p in pieces_by_signal])
    return np.diag(np.maximum(var, R_FLOOR))


def process_covariance(errors: np.ndarray, R: np.ndarray, dt: float, yaw_alpha: float,
                       accel_sensitivity: float = 0.0) -> np.ndarray:
    """Diagonal ``Q`` from one-step model errors ``errors`` (n x 3) and ``R`` (module docstring)."""
    e = np.asarray(errors, float)
    var = np.mean(e**2, axis=0) if len(e) else np.zeros(3)
    r = np.diag(R)
    noise = np.array([
        2.0 * r[0] + dt**2 * r[2],
        (1.0 + yaw_alpha**2) * r[1],
        (1.0 + accel_sensitivity**2) * r[2],
    ])
    q = np.maximum(var - noise, Q_FRACTION_FLOOR * var)
    return np.diag(np.maximum(q, R_FLOOR * 1e-2))
