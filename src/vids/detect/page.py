"""Two-sided Page CUSUM on a weighted residual: sustained one-sided deviations.

Symbols: ``r`` residual ``[speed, yaw_rate, accel]``, ``w`` channel weights,
``nu`` the drift (allowance), :math:`g^\\pm` the two cumulative sums.

.. math::

    x_k = w^T r_k, \\qquad
    g^+_k = \\max(0,\\; g^+_{k-1} + x_k - \\nu), \\qquad
    g^-_k = \\max(0,\\; g^-_{k-1} - x_k - \\nu), \\qquad
    p_k = \\max(g^+_k, g^-_k)

and the test alarms when :math:`p_k > h` (Page 1954, *Continuous inspection
schemes*, Biometrika 41).  It complements the paper's window test: a blocked
throttle leaves the acceleration residual on one side for the whole pulse, so
:math:`g^-` grows steadily, while a gear-shift torque dip is followed by its
recovery and the sum falls back -- on the embedded simulator, 62-67 % of the
largest window statistics of attack-free driving sit at gear shifts
(docs/results.md).  The sums restart at 0 when the filter re-initialises; a
non-finite weighted residual (a missing reading) leaves them unchanged; each
``x_k`` is clamped to :data:`CLAMP` so that absurd readings cannot overflow them,
and each sum is held below :data:`CAP_FACTOR` times the alarm threshold so the
alarm clears soon after any anomaly ends.

Examples
--------
>>> import numpy as np
>>> r = np.zeros((6, 3)); r[2:5, 2] = -1.0
>>> page_statistic(r, np.zeros(6, bool), PageConfig(drift=0.25)).tolist()
[0.0, 0.0, 0.75, 1.5, 2.25, 2.0]
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

#: the largest |w . r| one sample may add (keeps the sums finite under absurd readings)
CLAMP = 1e6
#: the sums are held at most at this multiple of the alarm threshold
CAP_FACTOR = 2.0


@dataclass(frozen=True)
class PageConfig:
    """``drift`` :math:`\\nu` (0 = test off), channel ``weights`` :math:`w`, and
    ``headroom``: the calibrated threshold is ``headroom`` times what the
    false-alarm rule finds on the training drives (:func:`vids.train`).

    The headroom exists because the rule sees the residuals of the very drives
    the MLP was fitted on, whose tails are lighter than a new drive's; attacks
    drive the sums far beyond it (the measurements: docs/results.md, "Evidence
    moved out of the code").
    """

    drift: float = 0.0
    weights: tuple = (0.0, 0.0, 1.0)
    headroom: float = 3.0

    @property
    def enabled(self) -> bool:
        return self.drift > 0.0

    def problem(self) -> str | None:
        """Why these settings cannot run, or None."""
        w = np.asarray(self.weights, dtype=float)
        if w.shape != (3,) or not np.isfinite(w).all():
            return f"page weights must be 3 finite numbers, got {self.weights!r}"
        if not (np.isfinite(self.drift) and self.drift >= 0):
            return f"page drift must be a finite number >= 0, got {self.drift!r}"
        if not (np.isfinite(self.headroom) and self.headroom >= 1):
            return f"page headroom must be a finite number >= 1, got {self.headroom!r}"
        return None


@njit(cache=True)
def page_step(g, r0, r1, r2, w0, w1, w2, drift, reset, cap):
    """Advance ``g = [g+, g-]`` (mutated) by one residual; return :math:`p_k`.

    Each sum is held at most at ``cap`` (:data:`CAP_FACTOR` times the alarm
    threshold in :class:`~vids.pipeline.model.Model`), so that once an anomaly
    ends the alarm clears within ``(cap - h) / drift`` samples, however large
    the anomaly was."""
    if reset:
        g[0] = 0.0
        g[1] = 0.0
    x = w0 * r0 + w1 * r1 + w2 * r2
    if np.isfinite(x):
        if x > CLAMP:
            x = CLAMP
        elif x < -CLAMP:
            x = -CLAMP
        a = g[0] + x - drift
        b = g[1] - x - drift
        g[0] = min(a, cap) if a > 0.0 else 0.0
        g[1] = min(b, cap) if b > 0.0 else 0.0
    return g[0] if g[0] > g[1] else g[1]


@njit(cache=True)
def page_run(g, residuals, resets, w, drift, cap, out):
    """:func:`page_step` over a whole ``(n, 3)`` residual array into ``out``."""
    for k in range(residuals.shape[0]):
        out[k] = page_step(g, residuals[k, 0], residuals[k, 1], residuals[k, 2],
                           w[0], w[1], w[2], drift, resets[k], cap)


def page_cap(threshold: float) -> float:
    """The ceiling of the sums for an alarm threshold ``h``: :data:`CAP_FACTOR` ``h`` (inf if h is)."""
    return CAP_FACTOR * threshold if np.isfinite(threshold) else np.inf


def page_statistic(residuals, resets, config: PageConfig, cap: float = np.inf) -> np.ndarray:
    """:math:`p_k` for every row of ``residuals`` (restarting where ``resets``)."""
    r = np.ascontiguousarray(residuals, dtype=np.float64)
    out = np.empty(len(r))
    page_run(np.zeros(2), r, np.ascontiguousarray(resets, dtype=np.bool_),
             np.asarray(config.weights, dtype=np.float64), float(config.drift), float(cap), out)
    return out
