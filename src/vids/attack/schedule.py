"""When an attack is on: a window or a PWM schedule (docs/design.md, "Attacks").

A sample at time ``t`` is *active* under a :class:`Window` when ``start <= t < end``,
and under a :class:`PwmSchedule` when::

    start <= t < end   and   (t - start) mod period < duty * period

evaluated in float64 exactly as written, on the trace's own ``t`` values, so the
``attack`` label of a trace is this formula and nothing else.  A window is PWM with
duty 1 and no period (``Window.period`` is ``inf``, ``Window.duty`` is 1).

>>> import numpy as np
>>> s = PwmSchedule(start=1.0, period=1.0, duty=0.5, end=3.0)
>>> s.active(np.arange(0, 4, 0.25)).astype(int).tolist()
[0, 0, 0, 0, 1, 1, 0, 0, 1, 1, 0, 0, 0, 0, 0, 0]
>>> Window(start=1.0, end=2.0).active(np.arange(0, 4, 0.5)).astype(int).tolist()
[0, 0, 1, 1, 0, 0, 0, 0]
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar, Protocol, runtime_checkable

import numpy as np

from vids.errors import SpecError


@runtime_checkable
class Schedule(Protocol):
    """What an attack's schedule offers: its bounds, PWM shape and active samples."""

    start: float
    end: float

    @property
    def period(self) -> float: ...

    @property
    def duty(self) -> float: ...

    def active(self, t: np.ndarray) -> np.ndarray: ...


def _numbers(obj, names: tuple[str, ...], what: str) -> None:
    for name in names:
        value = getattr(obj, name)
        if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
            raise SpecError(f"{what} {name} must be a number, not {value!r}")
        object.__setattr__(obj, name, float(value))


def _check_start(start: float, what: str) -> None:
    if not math.isfinite(start) or start < 0:
        raise SpecError(f"{what} start must be a finite time >= 0 s, not {start:g}")


def _check_end(start: float, end: float, what: str) -> None:
    if math.isnan(end) or end <= start:
        raise SpecError(f"{what} end ({end:g} s) must be after start ({start:g} s)")


@dataclass(frozen=True)
class Window:
    """Active from ``start`` (inclusive) to ``end`` (exclusive), s; ``inf`` never stops."""

    start: float = 20.0
    end: float = math.inf
    period: ClassVar[float] = math.inf
    duty: ClassVar[float] = 1.0

    def __post_init__(self) -> None:
        _numbers(self, ("start", "end"), "window")
        _check_start(self.start, "window")
        _check_end(self.start, self.end, "window")

    def active(self, t: np.ndarray) -> np.ndarray:
        """Boolean array: which of the sample times ``t`` (s) are inside the window."""
        t = np.asarray(t, dtype=np.float64)
        with np.errstate(invalid="ignore"):
            return (t >= self.start) & (t < self.end)


@dataclass(frozen=True)
class PwmSchedule:
    """Active ``duty`` of every ``period`` seconds from ``start`` until ``end`` (s).

    Parameters
    ----------
    start : float
        First active instant, s (the paper attacks from 20 s), ``>= 0``.
    period : float
        PWM period, s, ``> 0``.
    duty : float
        Active fraction of each period, ``0 < duty <= 1`` (1: active throughout).
    end : float
        The attack stops at ``end`` (exclusive), ``> start``; ``inf`` never stops.
    """

    start: float = 20.0
    period: float = 2.0
    duty: float = 0.5
    end: float = math.inf

    def __post_init__(self) -> None:
        _numbers(self, ("start", "period", "duty", "end"), "PWM")
        _check_start(self.start, "PWM")
        if not math.isfinite(self.period) or self.period <= 0:
            raise SpecError(f"PWM period must be a finite time > 0 s, not {self.period:g}")
        if not 0 < self.duty <= 1:
            raise SpecError(f"PWM duty must be in (0, 1] (a fraction of the period), not {self.duty:g}")
        _check_end(self.start, self.end, "PWM")

    def active(self, t: np.ndarray) -> np.ndarray:
        """Boolean array: which of the sample times ``t`` (s) are active (blocked, for a DoS)."""
        t = np.asarray(t, dtype=np.float64)
        with np.errstate(invalid="ignore"):
            return (t >= self.start) & (t < self.end) & (np.mod(t - self.start, self.period) < self.duty * self.period)

    blocked = active  # the name of the DoS-only API
