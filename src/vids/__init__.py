"""vids: vehicle intrusion detection from the vehicle's own physics.

The pipeline, one subpackage a stage::

    simulate -> attack -> model -> estimate -> detect -> evaluate -> report

Implements and extends Bian, Farsi, Azad & Hobbs, *Data-Driven Intrusion
Detection in Vehicles: Integrating UKF with Machine Learning*, ICINCO 2024.
"""

from __future__ import annotations

__version__ = "0.1.0"

from vids.errors import InputError, ModelFileError, SpecError, VidsError
from vids.trace import read_trace, validate_trace, write_trace

__all__ = [
    "InputError",
    "ModelFileError",
    "SpecError",
    "VidsError",
    "__version__",
    "read_trace",
    "validate_trace",
    "write_trace",
]


def __getattr__(name: str):  # lazy: keep `import vids` fast (numba compiles on demand)
    # (vids.simulate and vids.evaluate are subpackages: ``from vids.simulate import simulate``)
    lazy = {
        "train": ("vids.pipeline", "train"),
        "load_model": ("vids.pipeline", "load_model"),
        "Model": ("vids.pipeline", "Model"),
        "parse_attack": ("vids.attack", "parse_attack"),
    }
    if name in lazy:
        import importlib

        module, attr = lazy[name]
        value = getattr(importlib.import_module(module), attr)
        globals()[name] = value  # later lookups skip __getattr__
        return value
    raise AttributeError(f"module 'vids' has no attribute {name!r}")
