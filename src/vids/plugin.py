"""Registry entries named by path: a test or attack mode in a file of its own is one line in its registry
(:data:`vids.pipeline.alarms.ALARM_TESTS`, :data:`vids.attack.modes.MODES`).

>>> resolve("vids.detect.step:StepTest").name
'step'
"""

from __future__ import annotations

from importlib import import_module


def resolve(path: str):
    """The object ``Name`` of module ``module`` for ``path = "module:Name"``."""
    module, name = path.split(":")
    return getattr(import_module(module), name)
