r"""The unseen brake: in a log without a brake channel, braking explains a car that slows more than predicted.

Many real logs (OBD, a battery-management log like the BMW i3's of ``../shared/data/tum-i3``)
have the accelerator but not the brake.  The learned dynamics then see a released pedal
whether the driver coasts or brakes hard, and the friction brake shows as an acceleration
*below* the prediction: a negative acceleration innovation that the window and Page tests
read as an anomaly.  Braking can only slow the car; so, with no brake channel and the
accelerator released (:math:`T_k \le u_{rest}`), the negative part of the acceleration
innovation is explained and left out of both tests:

.. math::
    \tilde r_k = \begin{cases} \max(r_k, 0) & T_k \le u_{rest} \\ r_k & \text{else} \end{cases},
    \qquad
    \tilde s_{1,k} = s_{1,k} - w_a \sum_{j=k-N+1}^{k} (r_j - \tilde r_j)

(:math:`r` the acceleration innovation, :math:`w_a` its weight :math:`W_{r1}` in the window
statistic :math:`s_1` of :mod:`vids.detect.cusum`, :math:`N` the window; the sum restarts with
the filter).  The window test alarms on :math:`|\tilde s_1| > t_1` (and :math:`s_2 > t_2`), the Page
test (:mod:`vids.detect.page`) runs on :math:`\tilde r`.  What an attack does stays visible: a zeroed
or frozen accelerometer while the car slows reads *more* than predicted (a positive innovation), a
zeroed speed reading moves the speed innovation, a blocked accelerator happens with the pedal pressed,
and the kinematic, step and stuck-reading tests compare the readings with each other.  What is given
up: an accelerometer biased *down* while the pedal is released.  On the i3's held-out trips
this took the false alarms from 1.9 to 0.6 per hour (and from 1.8 to 0.9 on the other split) at
no cost in detection (docs/results.md, "Round 5").

Examples
--------
>>> ring, st = new_state(2)
>>> [round(unseen_step(ring, st, r, rel, False), 2) for r, rel in ((-0.5, True), (-0.3, True), (0.4, True),
...                                                                (-0.2, False))]
[-0.5, -0.8, -0.3, 0.0]
"""

from __future__ import annotations

import numpy as np
from numba import njit

from vids.detect.automatic import PEDAL_REST


def new_state(window: int) -> tuple[np.ndarray, np.ndarray]:
    """A fresh ``(ring, state)`` for a window of ``window`` samples; state = [head, count]."""
    return np.zeros(max(int(window), 1)), np.zeros(2)


@njit(cache=True, error_model="numpy")
def unseen_step(ring, st, r_accel, released, reset, updated=True):
    """Push this sample's explained share :math:`\\min(r, 0)` (0 unless ``released``; NaN counts 0) and
    return the window's sum of them, :math:`\\sum_j (r_j - \\tilde r_j)`; ``reset`` empties the window;
    a sample without any reading (``updated`` False) leaves it as it is, as it does the window test's."""
    n = ring.shape[0]
    if reset:
        for i in range(n):
            ring[i] = 0.0
        st[0] = 0.0
        st[1] = 0.0
    head = int(st[0])
    count = int(st[1])
    if not updated:
        total = 0.0
        for i in range(count):
            total += ring[(head - count + i) % n]
        return total
    v = 0.0
    if released and np.isfinite(r_accel) and r_accel < 0.0:
        v = r_accel
    ring[head] = v
    st[0] = float((head + 1) % n)
    st[1] = min(st[1] + 1.0, float(n))
    total = 0.0
    count = int(st[1])
    for i in range(count):  # oldest first: the same order in batch and streaming
        total += ring[(head - count + 1 + i) % n]
    return total


@njit(cache=True, error_model="numpy", nogil=True)
def _run(ring, st, r_accel, released, resets, updated, out):
    for k in range(r_accel.shape[0]):
        out[k] = unseen_step(ring, st, r_accel[k], released[k], resets[k], updated[k])


def released_pedal(throttle: np.ndarray) -> np.ndarray:
    """:math:`T_k \\le u_{rest}` (NaN: not released)."""
    with np.errstate(invalid="ignore"):
        return np.asarray(throttle, dtype=np.float64) <= PEDAL_REST


def explained(residuals: np.ndarray, throttle: np.ndarray, resets: np.ndarray, window: int) -> np.ndarray:
    """:math:`\\sum_{j=k-N+1}^{k} (r_j - \\tilde r_j)` for every sample of a trace (batch of
    :func:`unseen_step`); ``residuals`` the ``(n, 3)`` innovations of speed, yaw rate, acceleration."""
    ring, st = new_state(window)
    out = np.empty(len(residuals))
    updated = np.isfinite(residuals).any(axis=1)
    _run(ring, st, np.ascontiguousarray(residuals[:, 2], dtype=np.float64), released_pedal(throttle),
         np.ascontiguousarray(resets, dtype=np.bool_), updated, out)
    return out


def page_accel(r_accel: np.ndarray, throttle: np.ndarray) -> np.ndarray:
    """:math:`\\tilde r_k`: the acceleration innovation with its negative part left out where the pedal
    is released (a copy)."""
    r = np.array(r_accel, dtype=np.float64, copy=True)
    rel = released_pedal(throttle) & (r < 0.0)
    r[rel] = 0.0
    return r


def page_accel_step(r_accel: float, throttle: float) -> float:
    """:func:`page_accel` for one sample."""
    return 0.0 if (throttle <= PEDAL_REST and r_accel < 0.0) else r_accel
