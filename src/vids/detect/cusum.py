"""Sliding-window CUSUM test of the paper (Algorithm 1, eqs. 15-17), O(1) per step.

Symbols: ``r`` residual vector ``[speed, yaw_rate, accel]``, ``N`` window length,
``w1`` the weight vector :math:`W_{r1}`, ``W2`` the matrix :math:`W_{r2}`.

.. math::
    s_1^k = \\sum_{i=k-N+1}^{k} W_{r1} r^i, \\qquad
    s_2^k = \\sum_{i=k-N+1}^{k} (r^i - \\bar r)^T W_{r2} (r^i - \\bar r),

    \\text{alarm} \\iff |s_1| > t_1 \\;\\wedge\\; s_2 > t_2, \\qquad t_2 = \\gamma t_1

with :math:`\\bar r` the window mean.  Before the window has filled, the sums
run over the residuals seen so far (Algorithm 1 appends before it trims).

**Weights.** The paper gives :math:`W_{r1} = [1, 0.01, 0]^T`,
:math:`W_{r2} = \\mathrm{diag}(1, 0.01, 0)` and "focuses on the acceleration
residual", so its weight 1 is the acceleration's.  Our residual order is
``[speed, yaw_rate, accel]``, hence :data:`W_R1` ``= [0, 0.01, 1]`` and
:data:`W_R2` ``= diag(0, 0.01, 1)``: acceleration 1, yaw rate 0.01, speed 0.

**Window and gamma.** The paper gives no window length; ``N = 4`` samples
(0.2 s at 20 Hz) is vids's default (on 1 s PWM pulses the per-sample F1 falls
as the window grows: the window sum lags the pulse by about ``N/2`` samples and
smears it into the off phase; 3-5 samples was best, 4 keeps the median delay
under 0.25 s).  :math:`\\gamma` carries units (:math:`t_2/t_1`, m/s^2 here) and
the paper calls it a tuning parameter; its 0.04 (:data:`PAPER_GAMMA`) is the
default (:data:`GAMMA`, the "paper" profile).  On our simulator the variance
test works *against* detection: a DoS-zeroed reading is noise-free, so the
window variance drops exactly while the attack is on, and a blocked actuator
gives a steady offset, not more variance; the "robust" profile
(:mod:`vids.pipeline.profiles`) therefore uses ``gamma = 0``: the alarm is then
:math:`|s_1| > t_1 \\wedge s_2 > 0` (a window that is not constant).

**O(1) per step.** The kernel keeps the window in a ring buffer with running
sums :math:`\\sum r` and :math:`\\sum r r^T`; then
:math:`s_2 = \\sum_{jl} W_{jl} (\\sum r_j r_l - n \\bar r_j \\bar r_l)`.  Every time
the ring wraps (each ``N`` steps) the sums are recomputed exactly from the
buffer, so rounding drift never accumulates beyond one window.

Kernel state ``acc`` (16 numbers): count, head, sum r (3), sum r r^T (9),
spare (2).

Examples
--------
>>> import numpy as np
>>> det = WindowCusum(window=3)
>>> res = np.array([[0, 0, 0.1], [0, 0, -0.1], [0, 0, 2.0], [0, 0, 2.0]])
>>> s1, s2 = det.run(res)
>>> s1.round(6).tolist(), s2.round(6).tolist()
([0.1, 0.0, 2.0, 3.9], [0.0, 0.02, 2.686667, 2.94])
>>> alarms(s1, s2, threshold=1.0, gamma=0.04).tolist()
[False, False, True, True]
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol

import numpy as np
from numba import njit

#: paper weights mapped onto [speed, yaw_rate, accel] (module docstring)
W_R1 = (0.0, 0.01, 1.0)
W_R2 = ((0.0, 0.0, 0.0), (0.0, 0.01, 0.0), (0.0, 0.0, 1.0))
#: the paper's gamma (eq. 20), the default; see "Window and gamma" in the module docstring
PAPER_GAMMA = 0.04
GAMMA = PAPER_GAMMA
WINDOW = 4
ACC_SIZE = 16
A_COUNT, A_HEAD, A_SUM, A_SUMSQ = 0, 1, 2, 5


class Detector(Protocol):
    """Consumes the innovation stream, one residual vector per step."""

    def run(self, residuals: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Test statistics ``(s1, s2)`` of every step."""
        ...


@njit(cache=True, error_model="numpy")
def window_reset(ring, acc):
    """Empty the window."""
    for i in range(acc.shape[0]):
        acc[i] = 0.0
    for i in range(ring.shape[0]):
        for j in range(ring.shape[1]):
            ring[i, j] = 0.0


@njit(cache=True, error_model="numpy", inline="always")
def window_push(ring, acc, r):
    """Append residual ``r`` (length 3) to the window, dropping the oldest when full."""
    N = ring.shape[0]
    count = int(acc[A_COUNT])
    head = int(acc[A_HEAD])
    if count == N:
        for j in range(3):
            old = ring[head, j]
            acc[A_SUM + j] -= old
            for l in range(3):
                acc[A_SUMSQ + 3 * j + l] -= old * ring[head, l]
    else:
        count += 1
    for j in range(3):
        ring[head, j] = r[j]
        acc[A_SUM + j] += r[j]
        for l in range(3):
            acc[A_SUMSQ + 3 * j + l] += r[j] * r[l]
    head += 1
    if head == N:
        head = 0
        for j in range(3):  # exact recomputation once per lap
            s = 0.0
            for i in range(count):
                s += ring[i, j]
            acc[A_SUM + j] = s
            for l in range(3):
                s = 0.0
                for i in range(count):
                    s += ring[i, j] * ring[i, l]
                acc[A_SUMSQ + 3 * j + l] = s
    acc[A_COUNT] = count
    acc[A_HEAD] = head


@njit(cache=True, error_model="numpy", inline="always")
def window_stats(acc, w1, W2):
    """``(s1, s2)`` of the current window (0, 0 when empty)."""
    n = acc[A_COUNT]
    if n == 0:
        return 0.0, 0.0
    s1 = 0.0
    for j in range(3):
        s1 += w1[j] * acc[A_SUM + j]
    s2 = 0.0
    for j in range(3):
        for l in range(3):
            w = W2[3 * j + l]
            if w != 0.0:
                s2 += w * (acc[A_SUMSQ + 3 * j + l] - acc[A_SUM + j] * acc[A_SUM + l] / n)
    return s1, s2


@njit(cache=True, error_model="numpy")
def window_run(residuals, window, w1, W2, s1_out, s2_out):
    ring = np.zeros((window, 3))
    acc = np.zeros(ACC_SIZE)
    for k in range(residuals.shape[0]):
        window_push(ring, acc, residuals[k])
        s1, s2 = window_stats(acc, w1, W2)
        s1_out[k] = s1
        s2_out[k] = s2


@dataclass(frozen=True)
class WindowCusum:
    """The paper's detector; ``threshold`` is :math:`t_1` (``None``: statistics only).

    Parameters
    ----------
    window : int
        Window length ``N`` in samples.
    w1, w2 : sequence
        :math:`W_{r1}` (3) and :math:`W_{r2}` (3 x 3) over ``[speed, yaw_rate, accel]``.
    gamma : float
        :math:`t_2 = \\gamma t_1` (default the paper's 0.04, :data:`PAPER_GAMMA`).
    """

    window: int = WINDOW
    w1: tuple = W_R1
    w2: tuple = W_R2
    gamma: float = GAMMA
    threshold: float | None = None
    _w: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self):
        if int(self.window) < 1:
            raise ValueError(f"window must be >= 1 sample, got {self.window}")
        w1 = np.asarray(self.w1, dtype=float).reshape(3)
        w2 = np.asarray(self.w2, dtype=float).reshape(3, 3)
        object.__setattr__(self, "_w", np.concatenate([w1, w2.ravel()]))

    @property
    def weights(self) -> np.ndarray:
        """``[w1 (3), W2 row-major (9)]`` as the kernels take them."""
        return self._w

    def run(self, residuals: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        r = np.ascontiguousarray(residuals, dtype=float).reshape(-1, 3)
        s1, s2 = np.empty(len(r)), np.empty(len(r))
        window_run(r, int(self.window), self._w[:3], self._w[3:], s1, s2)
        return s1, s2


def brute_force_stats(residuals: np.ndarray, window: int, w1=W_R1, w2=W_R2) -> tuple[np.ndarray, np.ndarray]:
    """Eqs. 15-16 evaluated directly on each window (reference for tests)."""
    r = np.asarray(residuals, dtype=float)
    w1, w2 = np.asarray(w1, float), np.asarray(w2, float)
    s1, s2 = np.empty(len(r)), np.empty(len(r))
    for k in range(len(r)):
        win = r[max(0, k - window + 1):k + 1]
        d = win - win.mean(axis=0)
        s1[k] = float(np.sum(win @ w1))
        s2[k] = float(np.einsum("ij,jl,il->", d, w2, d))
    return s1, s2


def alarm_margin(s1, s2, gamma: float = GAMMA) -> np.ndarray:
    """``min(|s1|, s2 / gamma)``: the alarm at any threshold ``t1 >= 0`` is ``margin > t1``.

    With ``gamma = 0`` the variance test is ``s2 > 0``: the margin is ``|s1|`` where
    ``s2 > 0`` and 0 elsewhere.

    >>> alarm_margin([3.0, -2.0], [0.04, 1.0], 0.04).tolist(), alarm_margin([3.0, 2.0], [0.0, 1.0], 0.0).tolist()
    ([1.0, 2.0], [0.0, 2.0])
    """
    a1 = np.abs(np.asarray(s1, float))
    s2 = np.asarray(s2, float)
    if gamma > 0:
        return np.minimum(a1, s2 / gamma)
    if gamma < 0:
        raise ValueError(f"gamma must be >= 0, got {gamma}")
    return np.where(s2 > 0, a1, 0.0)


def alarms(s1, s2, threshold: float, gamma: float = GAMMA) -> np.ndarray:
    """Paper eq. 17: ``|s1| > t1 and s2 > gamma t1``."""
    return (np.abs(np.asarray(s1, float)) > threshold) & (np.asarray(s2, float) > gamma * threshold)


def alarms_for_thresholds(s1, s2, thresholds, gamma: float = GAMMA) -> np.ndarray:
    """Alarms for many ``t1`` at once, shape ``(len(s1), len(thresholds))``.

    >>> alarms_for_thresholds([3.0, -1.0], [1.0, 1.0], [0.5, 2.0], gamma=0.04).tolist()
    [[True, True], [True, False]]
    """
    th = np.asarray(thresholds, dtype=float)
    return alarm_margin(s1, s2, gamma)[:, None] > th[None, :]


def alarm_counts(s1, s2, thresholds, gamma: float = GAMMA) -> np.ndarray:
    """Number of alarmed samples for each ``t1``, in O((n + k) log n) (sorted margins).

    >>> alarm_counts([3.0, -1.0, 0.2], [1.0, 1.0, 1.0], [0.1, 0.5, 2.0], gamma=0.04).tolist()
    [3, 2, 1]
    """
    m = np.sort(alarm_margin(s1, s2, gamma))
    th = np.asarray(thresholds, dtype=float)
    return len(m) - np.searchsorted(m, th, side="right")
