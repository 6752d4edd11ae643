r"""The stuck-reading test: a reading that stops changing while the vehicle moves.

A blocked sensor message that the receiver fills with zeros (the paper's sensor DoS), a
frozen or replayed-constant value, a sensor that hangs: each makes a reading repeat
*exactly*, sample after sample, while the car is moving and the other readings change.
A real sensor in motion is noisy and quantised: it repeats its last value now and
then, for a few samples, never for long.  The test counts, per reading :math:`c`, the run

.. math::
    n_k^c = \begin{cases} n_{k-1}^c + 1 & y_k^c = y_{k-1}^c \text{ and } \hat v_k > v_{min} \\
                          0 & \text{otherwise} \end{cases}

(:math:`\hat v` the filter's speed, which a gated or zeroed speed reading does not move;
below :data:`MIN_SPEED` a parked car's readings may rest) and alarms while
:math:`n_k^c \ge L^c`, naming the reading :math:`c`.  A car that rolls slowly (:data:`SLOW_SPEED` to
:data:`MIN_SPEED`) has a band of its own, with limits from the training drives' runs in it: some
accelerometers repeat more there, some do not (on the i3 the runs are as short as above walking pace,
and half the accelerometer DoS pulses it missed were there; docs/results.md, "Round 11").  A run is held to
the most lenient limit of the bands it spans; a reading without a slow-band limit rests there as below it.  It needs no vehicle model, so it
carries over to any vehicle; it is blind to an attack that keeps the reading moving
(a bias, a scale, a replay of varying values) -- the other tests' work.

Calibration (:func:`stuck_limits`, on attack-free driving).  Runs of repeats are close
to geometric: a run that has lasted :math:`n` samples goes on with probability
:math:`q`.  With :math:`\lambda` runs started per moving sample, the alarms per hour
at limit :math:`L` are

.. math::
    \mathrm{FA}(L) = \frac{3600}{\Delta t} \lambda q^{L-1}

(maximum-likelihood :math:`q = 1 - m / \sum_j n_j` over the :math:`m` runs seen).  Repeats cluster,
though: a steady yaw rate on a straight road or a steady speed repeats far more often than the
average run says, so the tail is heavier than one geometric law.  The tail gets its own law: the
:math:`m_2` runs that reached 2 samples go on with :math:`q_2 = (m_3 + 1) / (m_2 + 2)` (Laplace's
rule: sparse counts err towards a heavier tail), :math:`\mathrm{FA}_2(L) = \frac{3600}{\Delta t}
\lambda_2 q_2^{L-2}`.  :math:`L` is the smallest limit with both at most :data:`BUDGET` of the model's
target (at 10 Hz, the single law gave the yaw rate a limit of 4 samples on a sports saloon whose
next hour held a run of 4; docs/results.md, "Round 10"), and
at least :data:`MARGIN` samples beyond the longest run seen; a reading whose limit would
exceed :data:`MAX_HOLD_S` (a signal that holds its value by design) gets no test (0).

Examples
--------
An accelerometer that reads 0 from the second sample on, limit 3 samples:

>>> st = stuck_state(); lim = np.array([3.0, 0.0, 3.0, 0.0, 0.0, 0.0])
>>> [stuck_step(st, lim, 10.0, 10.0 + k, 0.0, a) for k, a in enumerate((0.5, 0.0, 0.0, 0.0, 0.0, 0.3))]
[0, 0, 0, 0, 4, 0]
"""

from __future__ import annotations

import numpy as np
from numba import njit

#: the suspect bits of the readings (speed, yaw rate, accel), as :mod:`vids.detect.isolate` numbers them
BITS = (1, 2, 4)
#: readings the test watches, in the kernel's order
READINGS = ("speed", "yaw_rate", "accel")
#: above this filter speed (m/s) the car moves: the moving band
MIN_SPEED = 1.5
#: between this and :data:`MIN_SPEED` (m/s) the slow band, with limits of its own; below it a reading may rest
SLOW_SPEED = 0.3
#: the slow band needs this much attack-free driving in it (s), else it gets no test
MIN_SLOW_S = 60.0
#: the limits: speed, yaw rate, accel in the moving band, then the same in the slow band
LIMITS_SIZE = 6
#: share of the false-alarm target this test may spend
BUDGET = 0.1
#: the limit is at least this many samples beyond the longest attack-free run
MARGIN = 2
#: a limit longer than this (s) means the signal holds its value by design: no test
MAX_HOLD_S = 2.0
#: the smallest limit (samples)
MIN_LIMIT = 3


def repeat_runs(values: np.ndarray, moving: np.ndarray) -> np.ndarray:
    """Lengths of the runs of exact repeats (``values[k] == values[k-1]`` while ``moving[k]``).

    >>> repeat_runs(np.array([1., 1, 1, 2, 2, 3]), np.ones(6, bool)).tolist()
    [2, 1]
    """
    v = np.asarray(values, dtype=np.float64)
    same = np.zeros(len(v), dtype=bool)
    same[1:] = (v[1:] == v[:-1]) & np.asarray(moving, dtype=bool)[1:] & np.isfinite(v[1:])
    edges = np.diff(np.r_[0, same.astype(np.int8), 0])
    return np.flatnonzero(edges == -1) - np.flatnonzero(edges == 1)


def stuck_limit(runs: np.ndarray, moving_samples: int, dt: float, false_alarms_per_hour: float) -> int:
    """The limit :math:`L` (samples) of one reading (module docstring); 0: no test.

    >>> stuck_limit(np.array([], dtype=int), 72000, 0.05, 1.0)
    3
    >>> stuck_limit(np.r_[np.ones(15000), np.full(5000, 2)], 72000, 0.05, 1.0)  # q = 0.2: 9 samples
    9

    The sports saloon's yaw rate at 10 Hz (docs/results.md, "Round 10"): the single law alone gives 4, the
    tail's 5:

    >>> stuck_limit(np.r_[np.ones(452), np.full(10, 2)], 16790, 0.1, 1.0)
    5
    """
    if moving_samples <= 0:
        return 0
    runs = np.asarray(runs, dtype=np.float64)
    longest = int(runs.max()) if len(runs) else 0
    floor = max(MIN_LIMIT, longest + MARGIN)
    if len(runs):
        allowed = BUDGET * false_alarms_per_hour * dt / 3600.0
        m, total = float(len(runs)), float(runs.sum())
        floor = max(floor, _geometric_limit(m / moving_samples, 1.0 - m / total, allowed, 1))
        # the tail: runs that reached 2 go on as often as they did (Laplace's rule on sparse counts), which
        # holds where repeats cluster (a straight road, a steady speed) and the overall fit is too light
        n2, n3 = float((runs >= 2).sum()), float((runs >= 3).sum())
        floor = max(floor, _geometric_limit(n2 / moving_samples, (n3 + 1.0) / (n2 + 2.0), allowed, 2))
    return 0 if floor * dt > MAX_HOLD_S else int(floor)


def _geometric_limit(rate: float, q: float, allowed: float, start: int) -> int:
    """The least :math:`L` with ``rate * q ** (L - start) <= allowed``: runs that reach ``start`` samples at
    ``rate`` per moving sample, each going on with probability ``q``."""
    if rate <= allowed:
        return start
    if q <= 0.0:
        return start + 1
    return start + int(np.ceil(np.log(allowed / rate) / np.log(q)))


def speed_bands(speed: np.ndarray) -> np.ndarray:
    """Per sample: 0 moving (above :data:`MIN_SPEED`), 1 rolling slowly (above :data:`SLOW_SPEED`), -1 resting;
    :func:`stuck_step`'s bands.

    >>> speed_bands(np.array([0.0, 1.0, 2.0])).tolist()
    [-1, 1, 0]
    """
    v = np.asarray(speed, dtype=np.float64)
    return np.where(v > MIN_SPEED, 0, np.where(v > SLOW_SPEED, 1, -1))


def stuck_limits(traces, dt: float, false_alarms_per_hour: float, watched=READINGS) -> tuple[np.ndarray, dict]:
    """Limits (samples, 0: no test; :data:`LIMITS_SIZE`: ``[speed, yaw_rate, accel]`` in the moving band, then in
    the slow band) from attack-free ``traces`` for the ``watched`` readings, and a record.  The slow band watches
    the yaw rate and the accelerometer; a speed reading that falls to 0 there is the drop test's
    (:mod:`vids.detect.drop`)."""
    limits = np.zeros(LIMITS_SIZE)
    record = {}
    bands = [speed_bands(tr["speed"].to_numpy(dtype=np.float64)) for tr in traces]
    for b, label, least_s in ((0, "", 0.0), (1, " slow", MIN_SLOW_S)):
        for i, name in enumerate(READINGS):
            if name not in watched or not all(name in tr.columns for tr in traces) or (b and name == "speed"):
                continue
            runs = [repeat_runs(tr[name].to_numpy(dtype=np.float64), band == b) for tr, band in zip(traces, bands)]
            r = np.concatenate(runs) if runs else np.zeros(0, dtype=int)
            moving = int(sum((band == b).sum() for band in bands))
            limits[3 * b + i] = stuck_limit(r, moving, dt, false_alarms_per_hour) if moving * dt >= least_s else 0
            record[name + label] = {"limit": int(limits[3 * b + i]), "runs": int(len(r)),
                                    "longest": int(r.max()) if len(r) else 0, "moving_samples": moving}
    return limits, record


@njit(cache=True, error_model="numpy")
def stuck_step(st, limits, speed_hat, speed, yaw_rate, accel, reset=False):
    """One sample; ``st`` ``(3, 3)`` = last value, run and the run's limit per reading (mutated); ``limits``
    :data:`LIMITS_SIZE` (the moving band's, then the slow band's; 3: no slow band); a ``reset`` forgets the
    runs; returns the suspect bits of the readings stuck at their limit (0: none)."""
    if reset:
        st[:, 0] = np.nan
        st[:, 1] = 0.0
    band = 0 if speed_hat > MIN_SPEED else (1 if speed_hat > SLOW_SPEED else -1)  # as speed_bands
    code = 0
    for i in range(3):
        y = speed if i == 0 else (yaw_rate if i == 1 else accel)
        lim = 0.0
        if band == 0:
            lim = limits[i]
        elif band == 1 and limits.shape[0] == LIMITS_SIZE:
            lim = limits[3 + i]
        counted = band == 0 or lim > 0.0  # a reading with no test in the slow band rests there
        lim = lim if lim > 0.0 else np.inf
        if counted and np.isfinite(y) and y == st[i, 0]:
            st[i, 1] = (st[i, 1] if np.isfinite(st[i, 1]) else 0.0) + 1.0
            st[i, 2] = max(st[i, 2], lim)  # held to the most lenient limit of the speeds it spans
        else:
            st[i, 1] = 0.0
            st[i, 2] = lim
        st[i, 0] = y
        if st[i, 1] >= st[i, 2]:
            code |= 1 << i
    return code


@njit(cache=True, error_model="numpy", nogil=True)
def stuck_run(st, limits, speed_hat, readings, resets, out):
    """:func:`stuck_step` over rows of ``readings`` ``(n, 3)``; a reset forgets the runs."""
    for k in range(readings.shape[0]):
        out[k] = stuck_step(st, limits, speed_hat[k], readings[k, 0], readings[k, 1], readings[k, 2], resets[k])


def stuck_state() -> np.ndarray:
    """A fresh state for :func:`stuck_step`."""
    st = np.full((3, 3), np.nan)
    st[:, 1] = 0.0
    return st
