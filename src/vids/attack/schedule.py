"""The PWM schedule of a DoS attack (DESIGN.md, "Attacks").

A sample at time ``t`` is *blocked* when::

    start <= t < end   and   (t - start) mod period < duty * period

evaluated in float64 exactly as written, on the trace's own ``t`` values, so the
``attack`` label of a trace is this formula and nothing else.

>>> import numpy as np
>>> s = PwmSchedule(start=1.0, period=1.0, duty=0.5, end=3.0)
>>> s.blocked(np.arange(0, 4, 0.25)).astype(int).tolist()
[0, 0, 0, 0, 1, 1, 0, 0, 1, 1, 0, 0, 0, 0, 0, 0]
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from vids.errors import SpecError


@dataclass(frozen=True)
class PwmSchedule:
    """Blocked ``duty`` of every ``period`` seconds from ``start`` until ``end`` (s).

    Parameters
    ----------
    start : float
        First blocked instant, s (the paper attacks from 20 s), ``>= 0``.
    period : float
        PWM period, s, ``> 0``.
    duty : float
        Blocked fraction of each period, ``0 < duty <= 1`` (1: blocked throughout).
    end : float
        The attack stops at ``end`` (exclusive), ``> start``; ``inf`` never stops.
    """

    start: float = 20.0
    period: float = 2.0
    duty: float = 0.5
    end: float = math.inf

    def __post_init__(self) -> None:
        for name in ("start", "period", "duty", "end"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
                raise SpecError(f"PWM {name} must be a number, not {value!r}")
            object.__setattr__(self, name, float(value))
        if not math.isfinite(self.start) or self.start < 0:
            raise SpecError(f"PWM start must be a finite time >= 0 s, not {self.start:g}")
        if not math.isfinite(self.period) or self.period <= 0:
            raise SpecError(f"PWM period must be a finite time > 0 s, not {self.period:g}")
        if not 0 < self.duty <= 1:
            raise SpecError(f"PWM duty must be in (0, 1] (a fraction of the period), not {self.duty:g}")
        if math.isnan(self.end) or self.end <= self.start:
            raise SpecError(f"PWM end ({self.end:g} s) must be after start ({self.start:g} s)")

    def blocked(self, t: np.ndarray) -> np.ndarray:
        """Boolean array: which of the sample times ``t`` (s) are blocked."""
        t = np.asarray(t, dtype=np.float64)
        with np.errstate(invalid="ignore"):
            return (t >= self.start) & (t < self.end) & (np.mod(t - self.start, self.period) < self.duty * self.period)
