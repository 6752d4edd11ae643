"""Yaw-rate model of the UKF: steady-state single-track gain with a first-order lag.

The paper's MLP predicts only the acceleration; the UKF state also holds the yaw
rate, so it needs a yaw transition.  The linear single-track ("bicycle") model
gives a steady-state yaw rate (Rajamani 2012, eq. 3.25 form)

.. math:: r_{ss} = \\frac{v\\,\\delta}{L\\,(1 + K v^2)}

with wheelbase :math:`L`, road-wheel angle :math:`\\delta` and understeer
gradient :math:`K`; the yaw rate approaches it with a first-order lag.  In
discrete time, with the steering *command* :math:`s` proportional to
:math:`\\delta`:

.. math:: r_{k+1} = \\alpha\\, r_k + c\\, \\frac{v_k s_k}{1 + K v_k^2}

Three numbers, :math:`\\alpha = e^{-\\Delta t/\\tau}`, :math:`c = (1-\\alpha)/(L\\,i)`
(steering ratio :math:`i` folded in) and :math:`K`, are fitted by least squares to
the same attack-free data as the MLP: for each :math:`K` on a log grid
(0 and 1e-5 ... 1e-1 s^2/m^2) the model is linear in :math:`(\\alpha, c)`; the
grid point with the least squared error wins and is refined by a bounded scalar
search between its grid neighbours.  :math:`\\alpha` is kept in [0, 0.999].  No vehicle parameter is needed.

Examples
--------
>>> import numpy as np
>>> rng = np.random.default_rng(0)
>>> v = rng.uniform(2, 30, 500); s = rng.uniform(-0.5, 0.5, 500); r = rng.normal(0, 0.2, 500)
>>> r_next = 0.8 * r + 0.05 * v * s / (1 + 0.003 * v**2)
>>> m = YawModel.fit(v, s, r, r_next)
>>> round(m.alpha, 3), round(m.gain, 3), round(m.understeer, 4)
(0.8, 0.05, 0.003)
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

K_GRID = np.concatenate([[0.0], np.logspace(-5, -1, 81)])
ALPHA_MAX = 0.999


@njit(cache=True, error_model="numpy", inline="always")
def yaw_transition(yaw_rate, speed, steer, alpha, gain, understeer):
    """One step of the lagged single-track yaw model."""
    return alpha * yaw_rate + gain * speed * steer / (1.0 + understeer * speed * speed)


@dataclass(frozen=True)
class YawModel:
    """Fitted yaw transition; ``alpha`` lag pole, ``gain`` input gain, ``understeer`` K (s^2/m^2)."""

    alpha: float
    gain: float
    understeer: float

    @classmethod
    def fit(cls, speed, steer, yaw_rate, yaw_rate_next) -> "YawModel":
        """Least squares over the K grid (see the module docstring)."""
        from scipy.optimize import minimize_scalar

        v, s, r, rn = (np.asarray(a, dtype=float) for a in (speed, steer, yaw_rate, yaw_rate_next))
        if len(v) < 3:
            return cls(ALPHA_MAX, 0.0, 0.0)
        fits = [_fit_at(k, v, s, r, rn) for k in K_GRID]
        i = int(np.argmin([f[0] for f in fits]))
        best = fits[i] + (K_GRID[i],)
        lo, hi = K_GRID[max(i - 1, 0)], K_GRID[min(i + 1, len(K_GRID) - 1)]
        if hi > lo:
            res = minimize_scalar(lambda k: _fit_at(k, v, s, r, rn)[0], bounds=(lo, hi), method="bounded",
                                  options={"xatol": 1e-7})
            if res.fun < best[0]:
                best = _fit_at(res.x, v, s, r, rn) + (float(res.x),)
        return cls(float(best[1]), float(best[2]), float(best[3]))

    def predict(self, yaw_rate, speed, steer):
        return yaw_transition(np.asarray(yaw_rate, float), np.asarray(speed, float), np.asarray(steer, float),
                              self.alpha, self.gain, self.understeer)

    def to_array(self) -> np.ndarray:
        return np.array([self.alpha, self.gain, self.understeer])


def _fit_at(k, v, s, r, rn) -> tuple[float, float, float]:
    """(sse, alpha, gain) of the least-squares fit at understeer ``k``."""
    u = v * s / (1.0 + k * v * v)
    a, c = _ls2(r, u, rn)
    if not 0.0 <= a <= ALPHA_MAX:
        a = min(max(a, 0.0), ALPHA_MAX)
        uu = float(u @ u)
        c = float(u @ (rn - a * r)) / uu if uu > 0 else 0.0
    return float(np.sum((rn - a * r - c * u) ** 2)), a, c


def _ls2(r: np.ndarray, u: np.ndarray, y: np.ndarray) -> tuple[float, float]:
    a = np.column_stack([r, u])
    coef, *_ = np.linalg.lstsq(a, y, rcond=None)
    return float(coef[0]), float(coef[1])
