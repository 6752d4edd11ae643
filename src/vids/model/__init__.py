"""Dynamics models: features, the paper's MLP, yaw and physics fits, online adaptation."""

import vids.model._cache  # noqa: F401  (drop stale cross-module numba caches first)

from vids.model.adapt import AdaptConfig, adapt_rate
from vids.model.features import FEATURES, Normaliser, lead_steps, supervised_pairs, unified_pedal
from vids.model.mlp import MlpConfig, MlpFit, TrainReport, fit_mlp
from vids.model.physics import PhysicsModel
from vids.model.transition import Dynamics, LearnedDynamics, PhysicsDynamics
from vids.model.yaw import YawModel

__all__ = [
    "FEATURES", "AdaptConfig", "Dynamics", "LearnedDynamics", "MlpConfig", "MlpFit", "Normaliser",
    "PhysicsDynamics", "PhysicsModel", "TrainReport", "YawModel", "adapt_rate", "fit_mlp", "lead_steps",
    "supervised_pairs", "unified_pedal",
]
