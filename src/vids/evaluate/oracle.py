"""What an attack actually changed: the oracle alarm and its F1 (docs/design.md, "Metrics").

A DoS that zeroes a released pedal, or a reading already near zero, changes
nothing that any detector could see.  A sample is *changed* when

* a command differs from what the plant received by more than ``command_tol``
  (0.05) -- ``|u - applied_u|`` for throttle, brake and steer; or
* a reading differs from its pre-attack value by more than ``sigma_mult`` (5)
  standard deviations of its sensor noise -- ``|y - clean_y| > 5 sigma_y``.

Traces without ``applied_*`` / ``clean_*`` columns (recorded logs) fall back to
the ``attack`` label: every blocked sample counts as changed.

>>> import pandas as pd
>>> tr = pd.DataFrame({"throttle": [0.3, 0.3, 0.0], "applied_throttle": [0.3, 0.0, 0.0],
...                    "attack": [0, 1, 1]})
>>> changed_samples(tr).tolist()
[False, True, False]
"""

from __future__ import annotations

from typing import Mapping

import numpy as np
import pandas as pd

from vids.trace import COMMANDS, MEASUREMENTS

#: a command changed by more than this counts as changed
COMMAND_TOL = 0.05
#: a reading changed by more than this many sensor-noise sigmas counts as changed
SIGMA_MULT = 5.0


def default_sigmas() -> dict[str, float]:
    """Sensor noise sigmas used when the caller gives none: the embedded simulator's
    (:func:`vids.simulate.sensor_sigmas`)."""
    from vids.simulate import sensor_sigmas

    return dict(sensor_sigmas())


def changed_samples(
    trace: pd.DataFrame,
    sigmas: Mapping[str, float] | None = None,
    command_tol: float = COMMAND_TOL,
    sigma_mult: float = SIGMA_MULT,
) -> np.ndarray:
    """Boolean mask of the samples whose plant input or reading the attack changed."""
    n = len(trace)
    changed = np.zeros(n, dtype=bool)
    found = False
    for c in COMMANDS:
        if f"applied_{c}" in trace and c in trace:
            found = True
            changed |= np.abs(trace[c].to_numpy(float) - trace[f"applied_{c}"].to_numpy(float)) > command_tol
    if any(f"clean_{m}" in trace for m in MEASUREMENTS):
        sig = dict(sigmas) if sigmas is not None else default_sigmas()
        for m in MEASUREMENTS:
            if f"clean_{m}" in trace and m in trace:
                found = True
                diff = np.abs(trace[m].to_numpy(float) - trace[f"clean_{m}"].to_numpy(float))
                changed |= np.nan_to_num(diff) > sigma_mult * sig[m]
    if not found:
        return trace["attack"].to_numpy().astype(bool) if "attack" in trace else changed
    if "attack" in trace:  # an attacker can only change what it blocked
        changed &= trace["attack"].to_numpy().astype(bool)
    return changed
