"""The learned dynamics' inputs: one declaration that everything else follows.

:data:`INPUTS` lists the MLP's inputs in order (paper, "Machine Learning": the unified pedal,
the steering, and the three measured states).  Each :class:`Input` has a *source*:

* a command (``pedal`` = :math:`(T - B + 1)/2`, ``throttle``, ``brake``, ``steer``), taken ``lag``
  samples before the sample the prediction starts from (0: that sample's own commands);
* a state (``speed``, ``yaw_rate``, ``accel``): the filter's sigma point in the kernel, the reading
  in training (lag 0 only).

From it follow the MLP's width (:data:`N_IN`, :mod:`vids.model.mlp`), the normalisation arrays
(:data:`vids.model.transition.NORM_SIZE`), the training pairs
(:func:`vids.model.features.feature_matrix`), the kernel's inputs and command history
(:mod:`vids.pipeline.kernel`; :data:`MAX_LAG` samples of it) and the model file's ``features``
check.  Adding an input is one line here: for example ``Input("pedal_1", "pedal", 1)`` for the
previous sample's pedal.  Models trained with another declaration do not load (their
``features`` differ).  Where fewer than ``lag`` samples precede the input sample (a drive's first
samples, after a reset), the earliest commands stand in, in training and in the kernel alike.

The paper's five come first (by default they are all):

>>> FEATURES[:5], [FEATURES[i] for i in (I_PEDAL, I_STEER, I_SPEED, I_YAW, I_ACCEL)] == list(REQUIRED)
(('pedal', 'steer', 'speed', 'yaw_rate', 'accel'), True)
>>> N_IN == len(FEATURES) == len(CMD_INPUTS) + len(STATE_INPUTS), STATE_COLUMN[:3].tolist()
(True, [0, 1, 2])
>>> command_value(0, 0.6, 0.2, 0.1), command_value(3, 0.6, 0.2, 0.1)
(0.7, 0.1)
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

#: command sources, in code order (codes 0-3)
COMMAND_SOURCES = ("pedal", "throttle", "brake", "steer")
#: state sources, in the filter state's order (codes 4-6)
STATE_SOURCES = ("speed", "yaw_rate", "accel")
#: the paper's five, which every declaration keeps (at lag 0)
REQUIRED = ("pedal", "steer", "speed", "yaw_rate", "accel")


@dataclass(frozen=True)
class Input:
    """One MLP input: ``name`` (the model file's ``features``), ``source`` (module docstring), ``lag``
    (samples, commands only) and ``unit``."""

    name: str
    source: str
    lag: int = 0
    unit: str = "1"


#: the MLP's inputs, in order
INPUTS = (
    Input("pedal", "pedal"),
    Input("steer", "steer"),
    Input("speed", "speed", unit="m/s"),
    Input("yaw_rate", "yaw_rate", unit="rad/s"),
    Input("accel", "accel", unit="m/s^2"),
)


def declaration_problem(inputs) -> str | None:
    """Why a declaration cannot be used, or None.

    >>> declaration_problem((Input("v", "speed", lag=1),))
    "input 'v': a state input has no lag"
    """
    names = [i.name for i in inputs]
    if not inputs or len(set(names)) != len(names):
        return f"inputs must be a non-empty list of distinct names, got {names}"
    for i in inputs:
        if i.source not in COMMAND_SOURCES + STATE_SOURCES:
            return f"input {i.name!r}: unknown source {i.source!r}"
        if isinstance(i.lag, bool) or not isinstance(i.lag, int) or i.lag < 0:
            return f"input {i.name!r}: lag must be an integer >= 0, got {i.lag!r}"
        if i.source in STATE_SOURCES and i.lag:
            return f"input {i.name!r}: a state input has no lag"
    have = {(i.source, i.lag) for i in inputs}
    for source in REQUIRED:
        if (source, 0) not in have:
            return (f"the inputs must include {source!r} at lag 0 (the paper's five: the filter's states, and the "
                    "steering and pedal its yaw and physics fits use)")
    return None


_why = declaration_problem(INPUTS)
if _why is not None:  # pragma: no cover - a broken declaration is caught at import
    raise ImportError(f"vids.model.inputs: {_why}")

FEATURES = tuple(i.name for i in INPUTS)
N_IN = len(INPUTS)
_CODE = {s: c for c, s in enumerate(COMMAND_SOURCES + STATE_SOURCES)}
#: per input: its source's code and its lag (numba reads these as constants)
SOURCE = np.array([_CODE[i.source] for i in INPUTS], dtype=np.int64)
LAG = np.array([i.lag for i in INPUTS], dtype=np.int64)
#: the longest command history an input needs (samples)
MAX_LAG = int(LAG.max())
#: which inputs are commands (shared by every sigma point) and which are states, in declaration order
CMD_INPUTS = np.flatnonzero(SOURCE < len(COMMAND_SOURCES)).astype(np.int64)
STATE_INPUTS = np.flatnonzero(SOURCE >= len(COMMAND_SOURCES)).astype(np.int64)
#: the filter-state column (speed 0, yaw rate 1, accel 2) of each state input
STATE_COLUMN = (SOURCE[STATE_INPUTS] - len(COMMAND_SOURCES)).astype(np.int64)
#: where the paper's five sit among the inputs
I_PEDAL, I_STEER, I_SPEED, I_YAW, I_ACCEL = (
    next(k for k, i in enumerate(INPUTS) if i.source == s and i.lag == 0) for s in REQUIRED)


@njit(cache=True, error_model="numpy", inline="always")
def command_value(code, throttle, brake, steer):
    """The value of command source ``code`` (0 pedal, 1 throttle, 2 brake, 3 steer)."""
    if code == 0:
        return (throttle - brake + 1.0) * 0.5
    if code == 1:
        return throttle
    if code == 2:
        return brake
    return steer
