"""State estimation: UKF over the learned dynamics, linear KF baseline; both emit innovations.

Kernels (numba) live in :mod:`~vids.estimate.sigma`, :mod:`~vids.estimate.ukf`,
:mod:`~vids.estimate.kf`; :mod:`~vids.estimate.filters` wraps them as
:class:`Estimator` objects with named results.
"""

import vids.model._cache  # noqa: F401  (drop stale cross-module numba caches first)

from vids.estimate.filters import Belief, Estimator, Innovation, KalmanEstimator, UnscentedEstimator
from vids.estimate.noise import measurement_covariance, process_covariance, sensor_variance
from vids.estimate.sigma import MerwePoints

__all__ = [
    "Belief", "Estimator", "Innovation", "KalmanEstimator", "MerwePoints", "UnscentedEstimator",
    "measurement_covariance", "process_covariance", "sensor_variance",
]
