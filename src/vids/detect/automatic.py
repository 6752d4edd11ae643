r"""Automatic drive: the pedal is not in command (cruise control, adaptive cruise).

The tests that predict the car from the driver's pedals (the window and Page tests on
the learned model's innovations, the command-response test) assume the pedals command
the drivetrain.  Under cruise control they do not: the pedal rests at 0 while the
motor keeps the speed.  A log that has the drivetrain's own torque shows it -- a
*positive* (driving) torque while the accelerator is released cannot come from the
pedal, which at rest asks for coasting or regeneration:

.. math::
    e_k = \big[\, T_k \le u_{rest} \;\wedge\; \tau_k > \tau_{min} \,\big], \qquad
    \ell_k = \big(e_{k-E+1} \wedge \dots \wedge e_k\big) \vee \big(\ell_{k-1} \wedge T_k \le u_{rest}\big)

latched (:math:`\ell`) once the evidence has lasted :math:`E` samples (:data:`ENTRY_S`), until
the driver presses the accelerator, and held :math:`H` s after

(:math:`T` the throttle, :math:`\tau` the motor torque, :math:`\tau_{min}` a small share
of the training drives' driving torque, :func:`automatic_torque`).  While it holds,
the tests on the learned model's innovations (window and Page) abstain and the Page sums
restart, instead of accumulating evidence against a command nobody gave, and the
command-response test pauses when it is driven by the pedals (one driven by the logged torque
sees what the cruise control does, :mod:`vids.pipeline.response`); the tests that compare the readings with each other (kinematic,
step, stuck) go on.  The state latches: a cruise control also regenerates with the pedal
released (less than a released pedal would), which the torque alone does not tell from
the driver coasting, so only the accelerator ends it (without the latch the state
flickers through a cruise, and each return to the tests raises a new alarm: docs/results.md,
"Round 4").  An attack that mimics the cruise control (driving torque with the pedal
released) is not seen by the pedal-based tests; a blocked or zeroed pedal is (it gives
less torque, not more).  Logs without a torque channel: never automatic.

Examples
--------
>>> st = new_state()
>>> drive = ((0.3, 40.0), (0.0, 20.0), (0.3, 40.0), (0.0, 20.0), (0.0, 20.0), (0.0, -40.0), (0.2, 30.0),
...          (0.2, 30.0), (0.2, 30.0))
>>> [automatic_step(st, thr, tq, 5.0, 2, 2) for thr, tq in drive]
[False, False, False, False, True, True, True, True, False]

(one sample of torque after the lift-off does not latch, two do; the regeneration at ``-40`` N m
keeps the latch: only the accelerator ends it, then :data:`HOLD_S`).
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
#: the evidence must last this long to latch (s): the torque takes a few tenths of a second to fall
#: after the driver lifts off; a cruise control holds it for seconds
ENTRY_S = 1.0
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


def hold_samples(dt: float) -> tuple[int, int]:
    """:data:`HOLD_S` and :data:`ENTRY_S` in samples."""
    return seconds_to_samples(HOLD_S, dt), seconds_to_samples(ENTRY_S, dt, least=1)


@njit(cache=True, error_model="numpy")
def automatic_step(st, throttle, torque, torque_min, hold, entry):
    """One sample; ``st`` = [samples since the state last held, 1 while latched, samples of evidence in a
    row] (mutated; start with :func:`new_state`).  The evidence latches once it has lasted ``entry``
    samples, until the driver presses the accelerator: a cruise control also regenerates and brakes with
    the pedal released, which the torque alone does not tell from a released pedal; the torque left for a
    moment after the driver lifts off does not latch."""
    released = np.isfinite(throttle) and throttle <= PEDAL_REST
    if released and np.isfinite(torque) and torque > torque_min:
        st[2] += 1.0
        if st[2] >= entry:
            st[1] = 1.0
    else:
        st[2] = 0.0
    if not released:
        st[1] = 0.0
    if st[1] != 0.0:
        st[0] = 0.0
    else:
        st[0] += 1.0
    return st[0] <= hold


def new_state() -> np.ndarray:
    """A fresh state for :func:`automatic_step`."""
    return np.array([1e9, 0.0, 0.0])


def automatic_mask(trace, torque_min: float, dt: float) -> np.ndarray | None:
    """:math:`\\mathrm{auto}_k` over a trace, or None (no torque channel, or the model has no such limit)."""
    if not np.isfinite(torque_min) or CHANNEL not in trace.columns:
        return None
    out = np.zeros(len(trace), dtype=np.bool_)
    _run(new_state(), trace["throttle"].to_numpy(dtype=np.float64), trace[CHANNEL].to_numpy(dtype=np.float64),
         float(torque_min), *hold_samples(dt), out)
    return out


@njit(cache=True, error_model="numpy", nogil=True)
def _run(st, throttle, torque, torque_min, hold, entry, out):
    for k in range(throttle.shape[0]):
        out[k] = automatic_step(st, throttle[k], torque[k], torque_min, hold, entry)
