"""Per-sample detection metrics (docs/design.md, "Metrics"; the paper's Table 3).

.. math::

    \\mathrm{tp\\_rate} = \\frac{TP}{TP+FN},\\quad
    \\mathrm{fp\\_rate} = \\frac{FP}{FP+TN},\\quad
    \\mathrm{precision} = \\frac{TP}{TP+FP},\\quad
    F_1 = \\frac{2TP}{2TP+FP+FN}

Rates whose denominator is zero are reported as ``nan`` (not 0), so that an
attack-free run never shows a made-up true-positive rate.

Examples
--------
>>> c = Confusion.from_arrays([1, 1, 0, 0, 1], [1, 0, 0, 1, 1])
>>> c
Confusion(tp=2, fp=1, tn=1, fn=1)
>>> round(c.f1, 4), c.tp_rate, c.fp_rate
(0.6667, 0.6666666666666666, 0.5)
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np


def _ratio(num: float, den: float) -> float:
    return float(num) / float(den) if den else float("nan")


@dataclass(frozen=True)
class Confusion:
    """A confusion matrix of per-sample alarms against per-sample labels."""

    tp: int
    fp: int
    tn: int
    fn: int

    @classmethod
    def from_arrays(cls, labels, alarms) -> "Confusion":
        """Count TP/FP/TN/FN of boolean ``alarms`` against boolean ``labels``."""
        y = np.asarray(labels).astype(bool)
        a = np.asarray(alarms).astype(bool)
        if y.shape != a.shape:
            raise ValueError(f"labels {y.shape} and alarms {a.shape} differ in shape")
        tp = int(np.count_nonzero(y & a))
        fp = int(np.count_nonzero(~y & a))
        fn = int(np.count_nonzero(y & ~a))
        return cls(tp, fp, int(y.size - tp - fp - fn), fn)

    def __add__(self, other: "Confusion") -> "Confusion":
        return Confusion(self.tp + other.tp, self.fp + other.fp, self.tn + other.tn, self.fn + other.fn)

    @property
    def tp_rate(self) -> float:
        return _ratio(self.tp, self.tp + self.fn)

    @property
    def fn_rate(self) -> float:
        return _ratio(self.fn, self.tp + self.fn)

    @property
    def fp_rate(self) -> float:
        return _ratio(self.fp, self.fp + self.tn)

    @property
    def tn_rate(self) -> float:
        return _ratio(self.tn, self.fp + self.tn)

    @property
    def precision(self) -> float:
        return _ratio(self.tp, self.tp + self.fp)

    @property
    def f1(self) -> float:
        return _ratio(2 * self.tp, 2 * self.tp + self.fp + self.fn)

    def to_dict(self) -> dict:
        """Counts and rates, JSON-ready (``nan`` becomes ``None``)."""
        out: dict = asdict(self)
        for name in ("tp_rate", "fn_rate", "fp_rate", "tn_rate", "precision", "f1"):
            v = getattr(self, name)
            out[name] = None if np.isnan(v) else v
        return out


def rates_for_thresholds(labels: np.ndarray, s1: np.ndarray, s2: np.ndarray, thresholds: np.ndarray, gamma: float,
                         fixed_alarm: np.ndarray | None = None):
    """Confusion counts of the window test for many thresholds at once.

    The alarm at threshold :math:`t_1` is :math:`|s_1| > t_1 \\wedge s_2 > \\gamma t_1`
    (paper eq. 17 with :math:`t_2 = \\gamma t_1`); it needs only the statistics,
    so one detector run serves the whole sweep.  ``fixed_alarm`` (e.g. the Page
    test's alarms at its own calibrated threshold) is OR-ed into every alarm.

    Returns
    -------
    dict of numpy arrays
        ``tp``, ``fp``, ``tn``, ``fn``, one entry per threshold.

    >>> r = rates_for_thresholds(np.array([1, 0, 1]), np.array([5.0, 1.0, 2.0]),
    ...                          np.array([9.0, 9.0, 9.0]), np.array([0.5, 1.5, 3.0]), 0.04)
    >>> r["tp"].tolist(), r["fp"].tolist()
    ([2, 2, 1], [1, 0, 0])
    """
    y = np.asarray(labels).astype(bool)
    a1 = np.abs(np.asarray(s1, dtype=float))
    a2 = np.asarray(s2, dtype=float)
    th = np.asarray(thresholds, dtype=float)
    extra = np.zeros(y.shape, bool) if fixed_alarm is None else np.asarray(fixed_alarm).astype(bool)
    tp = np.empty(th.size, dtype=np.int64)
    fp = np.empty(th.size, dtype=np.int64)
    for k, t1 in enumerate(th):  # one pass each; vectorising over k would need n*k memory
        alarm = ((a1 > t1) & (a2 > gamma * t1)) | extra
        tp[k] = np.count_nonzero(alarm & y)
        fp[k] = np.count_nonzero(alarm & ~y)
    pos = int(np.count_nonzero(y))
    neg = int(y.size - pos)
    return {"tp": tp, "fp": fp, "fn": pos - tp, "tn": neg - fp}
