"""Physics dynamics of the Kalman-filter baseline (paper eqs. 7-8, Table 1).

Longitudinal dynamics (Takahama et al. 2018, paper eq. 7):

.. math:: M \\dot v = M a_f - r_{travel}, \\qquad
          r_{travel} = r_{air} + r_{roll} + r_{grad}

What the baseline assumes, exactly:

* travel resistance is the constant of Table 1, :math:`r_{air} + r_{roll} + r_{grad}
  = 68.9 + 271.6 + 0 = 340.5` N (no slope).  The paper's :math:`r_{accel} = M\\dot v`
  is the inertia already on the left of eq. 7, so it is not counted twice;
* traction, converted to acceleration, is linear in the commands:
  :math:`a_f = k_T\\,T - k_B\\,B` (throttle :math:`T`, brake :math:`B`);
* the acceleration 50 ms ahead is therefore :math:`a = k_T T - k_B B - 340.5/M`,
  no lag and no speed dependence: a linear-in-inputs model, as a linear KF needs;
* :math:`k_T, k_B` and the mass :math:`M` are unknown and fitted together by
  non-negative least squares on attack-free data, as :math:`a = k_T T - k_B B - c`
  with :math:`c = 340.5 / M \\ge 0`;
* speed follows Newton, :math:`v_{k+1} = v_k + \\Delta t\\, a_k`; the paper gives no
  lateral model, so the yaw rate is a random walk, :math:`r_{k+1} = r_k`.

Examples
--------
>>> import numpy as np
>>> rng = np.random.default_rng(0)
>>> T = rng.uniform(0, 1, 300); B = np.where(T < 0.3, rng.uniform(0, 1, 300), 0.0)
>>> a = 3.0 * T - 6.0 * B - 340.5 / 1500.0
>>> p = PhysicsModel.fit(T, B, a)
>>> round(p.throttle_gain, 3), round(p.brake_gain, 3), round(p.mass, 1)
(3.0, 6.0, 1500.0)
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: Table 1 of the paper, N
R_AIR, R_ROLL, R_GRAD = 68.9, 271.6, 0.0
R_TRAVEL = R_AIR + R_ROLL + R_GRAD


@dataclass(frozen=True)
class PhysicsModel:
    """Fitted longitudinal model ``a = throttle_gain*T - brake_gain*B - resistance_accel``.

    ``resistance_accel`` is :math:`r_{travel}/M` in m/s^2; ``mass`` is derived
    (infinite when the fit finds no resistance).
    """

    throttle_gain: float
    brake_gain: float
    resistance_accel: float
    travel_resistance: float = R_TRAVEL

    @property
    def mass(self) -> float:
        return self.travel_resistance / self.resistance_accel if self.resistance_accel > 0 else float("inf")

    @classmethod
    def fit(cls, throttle, brake, accel_next) -> "PhysicsModel":
        """Non-negative least squares of ``accel_next`` on ``[T, -B, -1]``."""
        from scipy.optimize import nnls

        t, b, y = (np.asarray(a, dtype=float) for a in (throttle, brake, accel_next))
        coef, _ = nnls(np.column_stack([t, -b, -np.ones_like(t)]), y)
        return cls(float(coef[0]), float(coef[1]), float(coef[2]))

    def predict_accel(self, throttle, brake):
        return self.throttle_gain * np.asarray(throttle) - self.brake_gain * np.asarray(brake) - self.resistance_accel

    def to_array(self) -> np.ndarray:
        return np.array([self.throttle_gain, self.brake_gain, self.resistance_accel, self.travel_resistance])
