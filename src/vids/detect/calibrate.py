"""Threshold calibration on held-out attack-free data: false alarms per hour (default) or per sample.

Both rules work on the alarm margin
:math:`m_k = \\min(|s_1^k|, s_2^k/\\gamma)` (with :math:`\\gamma = 0`:
:math:`|s_1^k|` where :math:`s_2^k > 0`, else 0), so that the alarm at
:math:`t_1` is exactly :math:`m_k > t_1` (:func:`vids.detect.cusum.alarm_margin`);
:math:`t_2 = \\gamma t_1`.  An explicit threshold given at detection time
overrides either.

**False alarms per hour** (:func:`calibrate_false_alarms_per_hour`, the
default, target :math:`F` = ``false_alarms_per_hour`` = 1).  A false alarm is a
*run* of alarmed samples, so the rule counts excursions, not samples
(peaks over threshold, with runs declustering; Coles 2001, ch. 4 and 5.3):

1. :math:`u` = the ``quantile`` (0.99) of the held-out margins;
2. excursions = maximal runs of :math:`m_k > u` inside each contiguous held-out
   piece; :math:`R_u` = their number per hour of held-out data (``n dt / 3600``
   hours); their peaks :math:`p_j`;
3. exponential tail above :math:`u`: :math:`\\beta = \\overline{p_j - u}`, so
   the rate of excursions above :math:`t` is :math:`R_u e^{-(t - u)/\\beta}`;
4. :math:`t_1 = u + \\beta \\ln(R_u / F)` when :math:`R_u > F`, else :math:`u`;
5. :math:`t_1 = \\max(t_1, 1.05\\, p_{(K+1)})` (``headroom``), :math:`p_{(K+1)}` the
   :math:`(K+1)`-th largest excursion peak and :math:`K = \\lceil F \\cdot \\text{hours} \\rceil - 1`
   the false alarms the target surely allows in the held-out data: the held-out data themselves
   raise no more alarms than the target allows.  Up to an hour of data at 1 per hour
   (:math:`K = 0`) that is :math:`1.05 \\max_k m_k`: they raise none.  The exponential fit
   alone is not enough on more data: on 2 h of training drives it set thresholds that
   gave 2-18 false alarms per hour on new drives of sixteen drawn cars (docs/results.md,
   "Round 14"), since the statistics' tails are heavier than exponential.

**Per-sample rate** (:func:`calibrate_threshold`, used when
``false_alarm_rate`` :math:`\\alpha` is given): the smallest threshold whose
held-out alarm fraction is at most :math:`\\alpha`, the
:math:`(\\lfloor \\alpha n \\rfloor + 1)`-th largest margin.  A per-sample rate
of 1 % meant ~1,000 alarm runs per hour on new normal drives: too many to
deploy, hence the per-hour default.

Examples
--------
>>> import numpy as np
>>> s1 = np.arange(1000, dtype=float); s2 = np.full(1000, 1e9)
>>> calibrate_threshold(s1, s2, gamma=0.04, false_alarm_rate=0.01)
989.0
>>> float(np.mean(np.abs(s1) > 989.0))
0.01
>>> m = np.random.default_rng(0).exponential(size=72_000)        # one hour at 20 Hz
>>> cal = calibrate_false_alarms_per_hour(m, 0.05, target=1.0, headroom=0.0)
>>> round(cal.threshold, 1), cal.excursions, round(cal.rate_above_u)   # ln(72,000) = 11.2
(11.6, 712, 712)
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from vids.detect.cusum import GAMMA, alarm_margin

#: default target: false alarms (alarm runs) per hour of attack-free driving
FALSE_ALARMS_PER_HOUR = 1.0
#: per-sample rate of the alternative rule when asked for without a value (the old default)
FALSE_ALARM_RATE = 0.01
#: level of the peaks-over-threshold fit and the headroom over the held-out maximum
POT_QUANTILE = 0.99
HEADROOM = 1.05


@dataclass(frozen=True)
class Calibration:
    """A calibrated ``t1`` and what it came from (stored in the model's training summary)."""

    threshold: float
    rule: str  # "false_alarms_per_hour" or "false_alarm_rate"
    target: float  # alarms per hour, or the per-sample rate
    samples: int
    hours: float
    u: float | None = None  # POT level
    quantile: float | None = None
    excursions: int | None = None
    rate_above_u: float | None = None  # excursions per hour above u
    beta: float | None = None  # mean excess of the peaks over u
    max_margin: float | None = None
    headroom: float | None = None
    fit_threshold: float | None = None  # t1 before the headroom floor

    def to_dict(self) -> dict:
        return asdict(self)


def _pieces(margins):
    if isinstance(margins, np.ndarray) or np.isscalar(margins) or (
            len(margins) and np.isscalar(margins[0])):
        margins = [margins]
    out = []
    for m in margins:
        m = np.asarray(m, dtype=float).ravel()
        m = m[np.isfinite(m)]
        if len(m):
            out.append(m)
    if not out:
        raise ValueError("no held-out samples to calibrate the threshold on")
    return out


def excursion_peaks(m: np.ndarray, u: float) -> np.ndarray:
    """Peaks of the maximal runs of ``m > u``.

    >>> excursion_peaks(np.array([0, 2, 3, 0, 5, 0, 0, 4]), 1.0).tolist()
    [3.0, 5.0, 4.0]
    """
    m = np.asarray(m, dtype=float)
    above = m > u
    if not above.any():
        return np.empty(0)
    edges = np.diff(np.concatenate(([0], above.astype(np.int8), [0])))
    starts = np.flatnonzero(edges == 1)
    # each slice from a run's start to the next run's start holds that run and a gap <= u after it
    return np.maximum.reduceat(m, starts)


def calibrate_false_alarms_per_hour(margins, sample_interval: float, target: float = FALSE_ALARMS_PER_HOUR,
                                    quantile: float = POT_QUANTILE, headroom: float = HEADROOM) -> Calibration:
    """:math:`t_1` for ``target`` false alarms per hour (rule in the module docstring).

    Parameters
    ----------
    margins : array or sequence of arrays
        Held-out alarm margins; a sequence holds contiguous pieces (runs never
        cross from one piece into the next).
    sample_interval : float
        Seconds between samples.
    target : float
        False alarms (alarm runs) per hour, > 0.
    quantile : float
        Level ``u`` of the peaks-over-threshold fit, in (0, 1).
    headroom : float
        ``t1 >= headroom * p[K]``, ``p`` the excursion peaks from the largest down and
        ``K = ceil(target * hours) - 1``; ``headroom * max(m)`` when ``K = 0`` (0 turns the
        floor off).

    >>> m = np.zeros(3 * 72_000); m[[1000, 80_000, 150_000, 200_000]] = [30.0, 20.0, 10.0, 5.0]  # 3 h at 20 Hz
    >>> round(calibrate_false_alarms_per_hour(m, 0.05, target=1.0).threshold, 2)  # 2 alarms surely allowed in 3 h
    10.5
    >>> calibrate_false_alarms_per_hour(m[:72_000], 0.05, target=1.0).threshold   # none in the first hour
    31.5
    """
    if not target > 0:
        raise ValueError(f"false alarms per hour must be positive, got {target}")
    if not 0.0 < quantile < 1.0:
        raise ValueError(f"quantile must be in (0, 1), got {quantile}")
    if not sample_interval > 0:
        raise ValueError(f"sample interval must be positive, got {sample_interval}")
    pieces = _pieces(margins)
    allm = np.concatenate(pieces)
    n = len(allm)
    hours = n * sample_interval / 3600.0
    u = float(np.quantile(allm, quantile))
    peaks = np.concatenate([excursion_peaks(p, u) for p in pieces])
    rate_u = len(peaks) / hours
    beta = float(np.mean(peaks - u)) if len(peaks) else 0.0
    fit = u + beta * np.log(rate_u / target) if rate_u > target else u
    top = float(allm.max())
    allowed = max(int(np.ceil(target * hours)) - 1, 0)  # the false alarms the target surely allows in these data
    if allowed == 0:
        floor = headroom * top
    else:
        desc = np.sort(peaks)[::-1]
        floor = headroom * float(desc[allowed]) if len(desc) > allowed else 0.0
    t1 = float(max(fit, floor, 0.0))
    return Calibration(t1, "false_alarms_per_hour", float(target), n, hours, u, float(quantile), int(len(peaks)),
                       float(rate_u), beta, top, float(headroom), float(fit))


def calibrate_threshold(s1, s2, gamma: float = GAMMA, false_alarm_rate: float = FALSE_ALARM_RATE) -> float:
    """:math:`t_1` for a per-sample false-alarm rate (rule in the module docstring)."""
    if not 0.0 <= false_alarm_rate < 1.0:
        raise ValueError(f"false-alarm rate must be in [0, 1), got {false_alarm_rate}")
    return _per_sample(alarm_margin(s1, s2, gamma), false_alarm_rate)


def _per_sample(m, false_alarm_rate):
    m = m[np.isfinite(m)]
    if len(m) == 0:
        raise ValueError("no held-out samples to calibrate the threshold on")
    k = int(np.floor(false_alarm_rate * len(m)))
    desc = np.sort(m)[::-1]
    return float(max(desc[min(k, len(m) - 1)], 0.0))


def calibrate(s1_pieces, s2_pieces, gamma: float, sample_interval: float,
              false_alarms_per_hour: float = FALSE_ALARMS_PER_HOUR,
              false_alarm_rate: float | None = None) -> Calibration:
    """Either rule on held-out ``s1``/``s2`` pieces: per sample when ``false_alarm_rate`` is given.

    >>> rng = np.random.default_rng(1)
    >>> s1 = [rng.normal(size=4000), rng.normal(size=3000)]; s2 = [np.ones(4000), np.ones(3000)]
    >>> calibrate(s1, s2, 0.04, 0.05, false_alarm_rate=0.01).rule
    'false_alarm_rate'
    >>> c = calibrate(s1, s2, 0.04, 0.05); c.rule, c.threshold >= 1.05 * c.max_margin
    ('false_alarms_per_hour', True)
    """
    margins = [alarm_margin(a, b, gamma) for a, b in zip(s1_pieces, s2_pieces)]
    if false_alarm_rate is not None:
        if not 0.0 <= false_alarm_rate < 1.0:
            raise ValueError(f"false-alarm rate must be in [0, 1), got {false_alarm_rate}")
        m = np.concatenate(margins)
        t1 = _per_sample(m, float(false_alarm_rate))
        n = int(np.isfinite(m).sum())
        return Calibration(t1, "false_alarm_rate", float(false_alarm_rate), n, n * sample_interval / 3600.0)
    return calibrate_false_alarms_per_hour(margins, sample_interval, false_alarms_per_hour)
