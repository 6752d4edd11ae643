"""Threshold calibration for a target false-alarm rate.

Rule: on held-out attack-free samples, with the alarm margin
:math:`m_k = \\min(|s_1^k|, s_2^k/\\gamma)` (the alarm at :math:`t_1` is exactly
:math:`m_k > t_1`), the calibrated :math:`t_1` is the smallest threshold whose
held-out per-sample alarm fraction is at most the target rate :math:`\\alpha`:
the :math:`(\\lfloor \\alpha n \\rfloor + 1)`-th largest margin.  :math:`t_2 =
\\gamma t_1`.  An explicit threshold given at detection time overrides it.

Examples
--------
>>> import numpy as np
>>> s1 = np.arange(1000, dtype=float); s2 = np.full(1000, 1e9)
>>> calibrate_threshold(s1, s2, gamma=0.04, false_alarm_rate=0.01)
989.0
>>> calibrate_threshold(s1, s2, gamma=0.0, false_alarm_rate=0.01)
989.0
>>> float(np.mean(np.abs(s1) > 989.0))
0.01
"""

from __future__ import annotations

import numpy as np

from vids.detect.cusum import GAMMA, alarm_margin

#: default target per-sample false-alarm rate on held-out attack-free data (1 %: the per-sample
#: F1 on the simulator's PWM attacks was best between 0.5 % and 2 %; see docs/performance.md)
FALSE_ALARM_RATE = 0.01


def calibrate_threshold(s1, s2, gamma: float = GAMMA, false_alarm_rate: float = FALSE_ALARM_RATE) -> float:
    """:math:`t_1` for a per-sample false-alarm rate (rule in the module docstring)."""
    if not 0.0 <= false_alarm_rate < 1.0:
        raise ValueError(f"false-alarm rate must be in [0, 1), got {false_alarm_rate}")
    m = alarm_margin(s1, s2, gamma)
    m = m[np.isfinite(m)]
    if len(m) == 0:
        raise ValueError("no held-out samples to calibrate the threshold on")
    k = int(np.floor(false_alarm_rate * len(m)))
    desc = np.sort(m)[::-1]
    return float(max(desc[min(k, len(m) - 1)], 0.0))
