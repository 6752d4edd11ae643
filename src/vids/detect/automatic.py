r"""Automatic drive: the pedal is not in command (cruise control, adaptive cruise).

The tests that predict the car from the driver's pedals (the window and Page tests on
the learned model's innovations, the command-response test) assume the pedals command
the drivetrain.  Under cruise control they do not: the pedal rests at 0 while the
motor keeps the speed.  A log that has the drivetrain's own torque shows it -- a
*positive* (driving) torque while the accelerator is released cannot come from the
pedal, which at rest asks for coasting or regeneration:

.. math::
    \mathrm{auto}_k = \big[\, T_k \le u_{rest} \;\wedge\; \tau_k > \tau_{min} \,\big]
    \text{, held } H \text{ s after it ends}

(:math:`T` the throttle, :math:`\tau` the motor torque, :math:`\tau_{min}` a small share
of the training drives' driving torque, :func:`automatic_torque`).  While it holds,
the tests on the learned model's innovations (window and Page) abstain and the Page sums
restart, instead of accumulating evidence against a command nobody gave; the tests that
compare the readings with each other (kinematic, step, stuck) go on.  The
command-response test goes on too: pausing it split one long cruise into many alarms
(measured on the i3 drives, docs/results.md), since the cruise control also regenerates
less than a released pedal would, which this rule does not see.  An attack that mimics the cruise control (driving torque with the pedal
released) is not seen by the pedal-based tests; a blocked or zeroed pedal is (it gives
less torque, not more).  Logs without a torque channel: never automatic.

Examples
--------
>>> st = np.full(1, 1e9)
>>> [automatic_step(st, thr, tq, 5.0, 2) for thr, tq in ((0.3, 40.0), (0.0, 20.0), (0.0, -5.0), (0.2, 30.0),
...                                                       (0.2, 30.0), (0.2, 30.0))]
[False, True, True, True, False, False]
"""

from __future__ import annotations

import numpy as np
from numba import njit

from vids.model.features import seconds_to_samples

#: the accelerator counts as released at or below this (0..1)
PEDAL_REST = 0.02
#: share of the training drives' driving torque (99th percentile) that counts as driving
TORQUE_SHARE = 0.03
#: the state holds this long after the evidence (s): the response test's command history and settling
HOLD_S = 3.0
#: the torque channel
CHANNEL = "motor_torque"


def automatic_torque(traces) -> float:
    """:math:`\\tau_{min}` from attack-free ``traces`` (inf when any lacks the torque channel).

    >>> import pandas as pd
    >>> round(automatic_torque([pd.DataFrame({"motor_torque": np.linspace(-50, 200, 101)})]), 3)
    5.941
    """
    if not traces or not all(CHANNEL in tr.columns for tr in traces):
        return float("inf")
    tq = np.concatenate([tr[CHANNEL].to_numpy(dtype=np.float64) for tr in traces])
    tq = tq[np.isfinite(tq) & (tq > 0)]
    if len(tq) < 10:
        return float("inf")
    return float(TORQUE_SHARE * np.quantile(tq, 0.99))


def hold_samples(dt: float) -> int:
    """:data:`HOLD_S` in samples."""
    return seconds_to_samples(HOLD_S, dt)


@njit(cache=True)
def automatic_step(st, throttle, torque, torque_min, hold):
    """One sample; ``st[0]`` samples since the evidence (mutated; start it at a large value)."""
    if np.isfinite(throttle) and np.isfinite(torque) and throttle <= PEDAL_REST and torque > torque_min:
        st[0] = 0.0
    else:
        st[0] += 1.0
    return st[0] <= hold


def automatic_mask(trace, torque_min: float, dt: float) -> np.ndarray | None:
    """:math:`\\mathrm{auto}_k` over a trace, or None (no torque channel, or the model has no such limit)."""
    if not np.isfinite(torque_min) or CHANNEL not in trace.columns:
        return None
    out = np.zeros(len(trace), dtype=np.bool_)
    _run(np.full(1, 1e9), trace["throttle"].to_numpy(dtype=np.float64), trace[CHANNEL].to_numpy(dtype=np.float64),
         float(torque_min), hold_samples(dt), out)
    return out


@njit(cache=True)
def _run(st, throttle, torque, torque_min, hold, out):
    for k in range(throttle.shape[0]):
        out[k] = automatic_step(st, throttle[k], torque[k], torque_min, hold)
