"""Estimators as objects: pure ``predict`` / ``update`` over an immutable :class:`Belief`.

These are thin shells over the numba kernels, for analysis, tests and any
:class:`~vids.model.transition.Dynamics`; the monitor fuses the same kernels into
one call per sample (:mod:`vids.pipeline.kernel`).

Examples
--------
>>> import numpy as np
>>> from vids.model.physics import PhysicsModel
>>> from vids.model.transition import PhysicsDynamics
>>> kf = KalmanEstimator(PhysicsDynamics(PhysicsModel(2.0, 6.0, 0.2)), 1e-3 * np.eye(3), 1e-2 * np.eye(3), dt=0.05)
>>> prior = kf.predict(Belief(np.array([10.0, 0.0, 0.5]), 0.1 * np.eye(3)), 0.3, 0.0, 0.0)
>>> post, inn = kf.update(prior, np.array([10.02, 0.0, 0.45]))
>>> inn.residual.round(4).tolist(), bool(inn.nis > 0)
([-0.005, 0.0, 0.05], True)
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple, Protocol

import numpy as np

from vids.estimate.kf import kf_predict, kf_update
from vids.estimate.sigma import MerwePoints, unscented_transform
from vids.estimate.ukf import N_MATS, N_VEC, ukf_update


class Belief(NamedTuple):
    """Gaussian belief over ``[speed, yaw_rate, accel]``."""

    mean: np.ndarray
    cov: np.ndarray


class Innovation(NamedTuple):
    """What an update saw: ``residual = z - predicted z`` (NaN where absent), its covariance, NIS."""

    residual: np.ndarray
    cov: np.ndarray
    nis: float


class Estimator(Protocol):
    """A recursive estimator that emits its innovation at every update."""

    def predict(self, belief: Belief, throttle: float, brake: float, steer: float) -> Belief: ...

    def update(self, belief: Belief, measurement: np.ndarray) -> tuple[Belief, Innovation]: ...


def _scratch(n):
    return np.empty((N_MATS, n, n)), np.empty(N_VEC)


def _update(kernel, belief: Belief, measurement, *args):
    z = np.asarray(measurement, dtype=float)
    x, P = belief.mean.copy(), belief.cov.copy()
    y, S = np.empty(len(z)), np.empty((len(z), len(z)))
    n = len(x)
    nis = kernel(x, P, z, np.isfinite(z).astype(float), *args, y, S, *_scratch(n))
    return Belief(x, P), Innovation(y, S, float(nis))


@dataclass(frozen=True)
class UnscentedEstimator:
    """UKF over any :class:`Dynamics` (form of :mod:`vids.estimate.ukf`: sigma points re-drawn)."""

    dynamics: object
    process_noise: np.ndarray
    measurement_noise: np.ndarray
    dt: float
    points: MerwePoints = MerwePoints(3)

    def predict(self, belief, throttle, brake, steer):
        sig = self.points.sigma_points(belief.mean, belief.cov)
        sig_f = np.array([self.dynamics.transition(s, throttle, brake, steer, self.dt) for s in sig])
        x, P = np.empty(3), np.empty((3, 3))
        unscented_transform(sig_f, self.points.Wm, self.points.Wc, np.asarray(self.process_noise, float), x, P)
        return Belief(x, P)

    def update(self, belief, measurement):
        return _update(lambda *a: ukf_update(*a[:10], np.empty((7, 3)), *a[10:]), belief, measurement,
                       np.asarray(self.measurement_noise, float), self.points.lam, self.points.Wm, self.points.Wc)


@dataclass(frozen=True)
class KalmanEstimator:
    """Linear KF over :class:`~vids.model.transition.PhysicsDynamics` (Joseph-form update)."""

    dynamics: object
    process_noise: np.ndarray
    measurement_noise: np.ndarray
    dt: float

    def predict(self, belief, throttle, brake, steer):
        F, g = self.dynamics.matrices(throttle, brake, self.dt)
        x, P = belief.mean.copy(), belief.cov.copy()
        kf_predict(x, P, F, g, np.asarray(self.process_noise, float), *_scratch(3))
        return Belief(x, P)

    def update(self, belief, measurement):
        return _update(kf_update, belief, measurement, np.asarray(self.measurement_noise, float))
