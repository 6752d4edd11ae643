"""Threshold sweeps of the window test: rates and F1 against ``t1``.

The paper swept ``t1`` over 10..25 on its own residual scale (Fig. 3, 4).  Our
residual scale depends on the plant and the model, so :func:`auto_thresholds`
picks the range from the statistics themselves and widens it until the F1 peak
lies strictly inside.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from vids.evaluate.metrics import Confusion, rates_for_thresholds

N_POINTS = 121


@dataclass(frozen=True)
class Sweep:
    """Per-sample confusion counts for each threshold of a sweep."""

    thresholds: np.ndarray
    tp: np.ndarray
    fp: np.ndarray
    tn: np.ndarray
    fn: np.ndarray

    def confusion(self, k: int) -> Confusion:
        return Confusion(int(self.tp[k]), int(self.fp[k]), int(self.tn[k]), int(self.fn[k]))

    @property
    def f1(self) -> np.ndarray:
        den = 2 * self.tp + self.fp + self.fn
        with np.errstate(invalid="ignore", divide="ignore"):
            return np.where(den > 0, 2 * self.tp / np.maximum(den, 1), np.nan)

    @property
    def best(self) -> int:
        """Index of the F1-optimal threshold (the largest threshold among ties)."""
        f1 = np.nan_to_num(self.f1, nan=-1.0)
        return int(np.flatnonzero(f1 == f1.max())[-1])

    def to_dict(self) -> dict:
        def rate(num, den):
            with np.errstate(invalid="ignore", divide="ignore"):
                r = num / den
            return [None if not np.isfinite(v) else float(v) for v in r]

        pos = self.tp + self.fn
        neg = self.fp + self.tn
        return {
            "thresholds": self.thresholds.tolist(),
            "tp_rate": rate(self.tp, pos),
            "fn_rate": rate(self.fn, pos),
            "fp_rate": rate(self.fp, neg),
            "tn_rate": rate(self.tn, neg),
            "f1": [None if not np.isfinite(v) else float(v) for v in self.f1],
        }


def sweep(labels, s1, s2, thresholds, gamma: float, fixed_alarm=None) -> Sweep:
    """Confusion counts at every threshold (see :func:`rates_for_thresholds`)."""
    th = np.asarray(thresholds, dtype=float)
    r = rates_for_thresholds(labels, s1, s2, th, gamma, fixed_alarm)
    return Sweep(th, r["tp"], r["fp"], r["tn"], r["fn"])


def parse_range(text: str) -> np.ndarray:
    """``"LO:HI:STEP"`` -> thresholds ``LO, LO+STEP, ... <= HI``.

    >>> parse_range("10:25:5").tolist()
    [10.0, 15.0, 20.0, 25.0]
    """
    from vids.errors import SpecError

    try:
        lo, hi, step = (float(p) for p in text.split(":"))
    except ValueError:
        raise SpecError(f"--sweep {text!r}: expected LO:HI:STEP, three numbers") from None
    if not (np.isfinite([lo, hi, step]).all() and 0 <= lo < hi and step > 0):
        raise SpecError(f"--sweep {text!r}: need 0 <= LO < HI and STEP > 0")
    if (hi - lo) / step > 100_000:
        raise SpecError(f"--sweep {text!r}: more than 100000 thresholds")
    return lo + step * np.arange(int(np.floor((hi - lo) / step + 1e-9)) + 1)


def auto_thresholds(labels, s1, s2, gamma: float, n: int = N_POINTS, fixed_alarm=None) -> np.ndarray:
    """Log-spaced thresholds spanning the data, widened until the F1 peak is inside.

    Starts from the 50th percentile of ``|s1|`` to its maximum; if the best F1
    sits on an end of the range, that end moves out by a factor 4 (up to 6 times).
    """
    a = np.abs(np.asarray(s1, dtype=float))
    a = a[np.isfinite(a)]
    if a.size == 0 or a.max() <= 0:
        return np.linspace(0.0, 1.0, n)
    lo = max(float(np.quantile(a, 0.5)), float(a.max()) * 1e-6)
    hi = float(a.max()) * 1.05
    th = np.geomspace(lo, hi, n)
    if not np.asarray(labels).astype(bool).any():  # no attack: F1 is 0 everywhere
        return th
    for _ in range(6):
        th = np.geomspace(lo, hi, n)
        k = sweep(labels, s1, s2, th, gamma, fixed_alarm).best
        if 0 < k < n - 1:
            break
        if k == 0:
            lo /= 4.0
        else:
            hi *= 4.0
    return th
