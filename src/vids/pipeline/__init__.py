"""Train, save, load, detect, monitor: the public face of the detection core.

>>> import vids
>>> callable(vids.train) and callable(vids.load_model)
True
"""

import vids.model._cache  # noqa: F401  (drop stale cross-module numba caches first)

from vids.pipeline.model import DetectorConfig, MethodFit, Model
from vids.pipeline.monitor import Monitor, Residual, Verdict
from vids.pipeline.profiles import DEFAULT_PROFILE, PROFILES
from vids.pipeline.registry import METHODS, get_method

__all__ = ["DEFAULT_PROFILE", "METHODS", "PROFILES", "DetectorConfig", "MethodFit", "Model", "Monitor", "Residual", "Verdict", "get_method",
           "load_model", "train"]


def __getattr__(name):
    if name == "train":
        from vids.pipeline.training import train

        return train
    if name == "load_model":
        from vids.pipeline.modelfile import load_model

        return load_model
    raise AttributeError(name)
