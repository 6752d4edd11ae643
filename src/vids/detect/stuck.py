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
:math:`n_k^c \ge L^c`, naming the reading :math:`c`.  It needs no vehicle model, so it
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

>>> st = np.full((3, 2), np.nan); lim = np.array([3.0, 0.0, 3.0])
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
#: below this filter speed (m/s) a reading may rest: no evidence
MIN_SPEED = 1.5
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


def stuck_limits(traces, dt: float, false_alarms_per_hour: float, watched=READINGS) -> tuple[np.ndarray, dict]:
    """Limits ``[speed, yaw_rate, accel]`` (samples, 0: no test) from attack-free ``traces`` for the
    ``watched`` readings, and a record."""
    limits = np.zeros(3)
    record = {}
    for i, name in enumerate(READINGS):
        if name not in watched or not all(name in tr.columns for tr in traces):
            continue
        runs, moving = [], 0
        for tr in traces:
            mv = tr["speed"].to_numpy(dtype=np.float64) > MIN_SPEED
            moving += int(mv.sum())
            runs.append(repeat_runs(tr[name].to_numpy(dtype=np.float64), mv))
        r = np.concatenate(runs) if runs else np.zeros(0, dtype=int)
        limits[i] = stuck_limit(r, moving, dt, false_alarms_per_hour)
        record[name] = {"limit": int(limits[i]), "runs": int(len(r)), "longest": int(r.max()) if len(r) else 0,
                        "moving_samples": moving}
    return limits, record


@njit(cache=True)
def stuck_step(st, limits, speed_hat, speed, yaw_rate, accel):
    """One sample; ``st`` ``(3, 2)`` = last value and run per reading (mutated); returns the suspect bits
    of the readings stuck at their limit (0: none)."""
    moving = speed_hat > MIN_SPEED
    code = 0
    for i in range(3):
        y = speed if i == 0 else (yaw_rate if i == 1 else accel)
        if moving and np.isfinite(y) and y == st[i, 0]:
            st[i, 1] = (st[i, 1] if np.isfinite(st[i, 1]) else 0.0) + 1.0
        else:
            st[i, 1] = 0.0
        st[i, 0] = y
        if limits[i] > 0.0 and st[i, 1] >= limits[i]:
            code |= 1 << i
    return code


@njit(cache=True)
def stuck_run(st, limits, speed_hat, readings, resets, out):
    """:func:`stuck_step` over rows of ``readings`` ``(n, 3)``; a reset forgets the runs."""
    for k in range(readings.shape[0]):
        if resets[k]:
            st[:, 0] = np.nan
            st[:, 1] = 0.0
        out[k] = stuck_step(st, limits, speed_hat[k], readings[k, 0], readings[k, 1], readings[k, 2])
