"""The attack modes (docs/design.md, "Attacks"), one small class each, and their registry.

A mode builds the :class:`~vids.attack.base.Plan` that rewrites one channel on the
active samples (see :mod:`vids.attack.base`); adding a mode is one class (here or in a
file of its own) and one line in :data:`MODES`.  In the examples a reading ``x`` is attacked from 2 s to
5 s (the window opens at 2 s):

>>> import numpy as np
>>> from vids.attack.schedule import Window
>>> t, x = np.arange(7.0), np.array([1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0])
>>> w = Window(start=2.0, end=5.0)
>>> def show(a):
...     return a.transform(x, t, a.active(t), a.generator()).tolist()
>>> show(Bias("sensor", ("speed",), w, value=0.5))
[1.0, 2.0, 3.5, 4.5, 5.5, 6.0, 7.0]
>>> show(Ramp("sensor", ("speed",), w, value=0.5))
[1.0, 2.0, 3.0, 4.5, 6.0, 6.0, 7.0]
>>> show(Freeze("sensor", ("speed",), w))
[1.0, 2.0, 3.0, 3.0, 3.0, 6.0, 7.0]
>>> show(Replay("sensor", ("speed",), w, lag=2.0))
[1.0, 2.0, 1.0, 2.0, 1.0, 6.0, 7.0]
>>> show(Delay("sensor", ("speed",), w, lag=2.0))
[1.0, 2.0, 1.0, 2.0, 3.0, 6.0, 7.0]
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from vids.attack.base import AttackBase, Plan, at_or_before, num_text, window_opens
from vids.errors import SpecError


def _keep(n: int) -> np.ndarray:
    return np.arange(n)


@dataclass(frozen=True)
class Dos(AttackBase):
    """``dos``: the value is 0 (denial of service, the paper's ``a^k[i] = 0``); PWM by default.

    >>> from vids.attack.schedule import PwmSchedule
    >>> Dos("actuator", ("brake", "throttle"), PwmSchedule()).spec()
    'dos-actuator:throttle+brake@20s,period=2s,duty=0.5'
    """

    mode: ClassVar[str] = "dos"
    always_pwm: ClassVar[bool] = True
    summary: ClassVar[str] = "the value is 0"

    def plan(self, t, active, rng) -> Plan:
        n = len(t)
        return Plan(_keep(n), np.zeros(n), np.zeros(n))


@dataclass(frozen=True)
class Bias(AttackBase):
    """``bias``: ``+ value`` (in the channel's unit)."""

    mode: ClassVar[str] = "bias"
    options: ClassVar[tuple[str, ...]] = ("value",)
    summary: ClassVar[str] = "adds value"
    value: float

    def plan(self, t, active, rng) -> Plan:
        n = len(t)
        return Plan(_keep(n), np.ones(n), np.full(n, self.value))


@dataclass(frozen=True)
class Scale(AttackBase):
    """``scale``: ``x value``.

    >>> import numpy as np
    >>> from vids.attack.schedule import Window
    >>> a = Scale("actuator", ("throttle",), Window(1.0), value=0.4)
    >>> t = np.arange(3.0)
    >>> a.transform(np.array([0.5, 0.5, 1.0]), t, a.active(t), a.generator()).tolist()
    [0.5, 0.2, 0.4]
    """

    mode: ClassVar[str] = "scale"
    options: ClassVar[tuple[str, ...]] = ("value",)
    summary: ClassVar[str] = "multiplies by value"
    value: float

    def plan(self, t, active, rng) -> Plan:
        n = len(t)
        return Plan(_keep(n), np.full(n, self.value), np.zeros(n))


@dataclass(frozen=True)
class Ramp(AttackBase):
    """``ramp``: ``+ value x`` the time since the window opened (value per second)."""

    mode: ClassVar[str] = "ramp"
    options: ClassVar[tuple[str, ...]] = ("value",)
    summary: ClassVar[str] = "adds value x seconds since the window opened"
    value: float

    def plan(self, t, active, rng) -> Plan:
        n = len(t)
        return Plan(_keep(n), np.ones(n), self.value * (t - t[window_opens(active)]))


@dataclass(frozen=True)
class Freeze(AttackBase):
    """``freeze``: the value at the window's first active sample."""

    mode: ClassVar[str] = "freeze"
    summary: ClassVar[str] = "holds the value of the window's first sample"

    def plan(self, t, active, rng) -> Plan:
        n = len(t)
        return Plan(window_opens(active), np.ones(n), np.zeros(n))


@dataclass(frozen=True)
class Replay(AttackBase):
    """``replay``: the value ``lag`` s earlier, from a recording made before the window opened.

    The attacker replays the ``lag`` seconds recorded just before each window, looped
    when the window is longer than ``lag``; so it never replays its own attack.  The
    recording must lie inside the trace: a window opening less than ``lag`` after the
    first sample is a SpecError.
    """

    mode: ClassVar[str] = "replay"
    options: ClassVar[tuple[str, ...]] = ("lag",)
    positive: ClassVar[tuple[str, ...]] = ("lag",)
    summary: ClassVar[str] = "replays the lag seconds recorded before the window"
    lag: float

    def plan(self, t, active, rng) -> Plan:
        n = len(t)
        opens = window_opens(active)
        t_open = t[opens]
        source = np.minimum(at_or_before(t, t_open - self.lag + np.mod(t - t_open, self.lag)), opens - 1)
        short = active & (source < 0)
        if short.any():
            k = int(np.flatnonzero(short)[0])
            raise SpecError(
                f"{self.spec()}: the window opening at {t_open[k]:g} s would replay from {t_open[k] - self.lag:g} s, "
                f"before the trace's first sample ({t[0]:g} s); use a lag of at most "
                f"{num_text(float(t_open[k] - t[0]))} s or a later start")
        return Plan(source, np.ones(n), np.zeros(n))


@dataclass(frozen=True)
class Delay(AttackBase):
    """``delay``: the value ``lag`` s earlier, continuously (the first sample's until ``lag`` s have passed)."""

    mode: ClassVar[str] = "delay"
    options: ClassVar[tuple[str, ...]] = ("lag",)
    positive: ClassVar[tuple[str, ...]] = ("lag",)
    summary: ClassVar[str] = "the value lag seconds earlier"
    lag: float

    def plan(self, t, active, rng) -> Plan:
        n = len(t)
        return Plan(np.maximum(at_or_before(t, t - self.lag), 0), np.ones(n), np.zeros(n))


@dataclass(frozen=True)
class Noise(AttackBase):
    """``noise``: ``+`` Gaussian noise of standard deviation ``value``, drawn from ``rng`` (one draw per sample)."""

    mode: ClassVar[str] = "noise"
    options: ClassVar[tuple[str, ...]] = ("value",)
    positive: ClassVar[tuple[str, ...]] = ("value",)
    summary: ClassVar[str] = "adds Gaussian noise of sd value"
    value: float

    def plan(self, t, active, rng) -> Plan:
        n = len(t)
        return Plan(_keep(n), np.ones(n), self.value * rng.standard_normal(n))


#: mode name -> class; an explicit registry, never a subclass scan (a mode in a file of its own:
#: ``"name": vids.plugin.resolve("module:Class")``)
MODES: dict[str, type[AttackBase]] = {
    "dos": Dos,
    "bias": Bias,
    "scale": Scale,
    "ramp": Ramp,
    "freeze": Freeze,
    "replay": Replay,
    "delay": Delay,
    "noise": Noise,
}
