"""The attack seam: what every attack is, and the one kernel that applies any of them.

An attack (docs/design.md, "Attacks") has a *mode* (what it does to a value), a *side*
(``actuator``: the commands ``throttle``, ``brake``, ``steer`` that the plant
receives; ``sensor``: the readings ``speed``, ``yaw_rate``, ``accel``), the
*channels* it targets, and a *schedule* (when it is on).

Every mode is a causal rewrite of one channel's samples: on an active sample ``k``::

    out[k] = gain[k] * values[source[k]] + offset[k]        with source[k] <= k

(``out[k] = offset[k]`` where ``gain[k] == 0``, so a DoS yields 0 even on a missing
reading).  A mode only says how to build that :class:`Plan` from the sample times,
the active mask and a random generator; :meth:`AttackBase.transform` runs it over a
whole trace and :class:`vids.attack.apply.CommandLoop` runs the very same plan sample
by sample inside the simulator's closed loop, so both give the same values bit for bit.
The attacked value is then clipped to the channel's range in the trace schema (a pedal
cannot be pressed beyond fully, a speed reading is never negative).

A *window* of an attack is a run of consecutive active samples (the whole window of a
:class:`~vids.attack.schedule.Window`, each pulse of a PWM schedule); it *opens* at its
first active sample.

>>> import numpy as np
>>> active = np.array([False, True, True, False, True])
>>> window_opens(active).tolist()
[0, 1, 1, 3, 4]
>>> plan = Plan(source=np.array([0, 1, 1, 3, 4]), gain=np.ones(5), offset=np.zeros(5))
>>> apply_plan(plan, np.array([1.0, 2.0, 3.0, 4.0, 5.0]), active).tolist()
[1.0, 2.0, 2.0, 4.0, 5.0]
"""

from __future__ import annotations

import math
import zlib
from dataclasses import dataclass
from typing import ClassVar, NamedTuple, Protocol, runtime_checkable

import numpy as np
import pandas as pd

from vids.attack.schedule import PwmSchedule, Schedule
from vids.errors import InputError, SpecError
from vids.trace import COMMANDS, MEASUREMENTS, SCHEMA

#: side -> the channels an attack on that side may target
SIDES: dict[str, tuple[str, ...]] = {"actuator": COMMANDS, "sensor": MEASUREMENTS}
#: channel -> (lowest, highest) value it can take (the trace schema's range)
RANGES: dict[str, tuple[float, float]] = {
    c: (-math.inf if SCHEMA[c].lo is None else SCHEMA[c].lo, math.inf if SCHEMA[c].hi is None else SCHEMA[c].hi)
    for c in (*COMMANDS, *MEASUREMENTS)
}
#: two sample times closer than this (s) are the same instant (traces keep t to the microsecond)
TIME_TOLERANCE = 1e-6


class Plan(NamedTuple):
    """How one channel is rewritten: ``out[k] = gain[k] * values[source[k]] + offset[k]`` on active ``k``."""

    source: np.ndarray  #: int, ``source[k] <= k``: the sample whose value is used
    gain: np.ndarray  #: float, 0 replaces the value by ``offset``
    offset: np.ndarray  #: float, added (in the channel's unit)


def apply_plan(plan: Plan, values: np.ndarray, active: np.ndarray) -> np.ndarray:
    """``values`` rewritten by ``plan`` on the ``active`` samples (a new array)."""
    values = np.asarray(values, dtype=np.float64)
    gain = np.broadcast_to(plan.gain, values.shape)
    with np.errstate(invalid="ignore"):
        new = np.where(gain == 0, plan.offset, gain * values[plan.source] + plan.offset)
    return np.where(active, new, values)


def window_opens(active: np.ndarray) -> np.ndarray:
    """For each active sample, the index of its window's first sample (``k`` itself elsewhere)."""
    active = np.asarray(active, dtype=bool)
    k = np.arange(len(active))
    first = active & ~np.r_[False, active[:-1]]
    return np.where(active, np.maximum.accumulate(np.where(first, k, 0)), k)


def at_or_before(t: np.ndarray, when: np.ndarray) -> np.ndarray:
    """Index of the last sample at or before each time ``when`` (-1 before the first sample)."""
    return np.searchsorted(t, np.asarray(when) + TIME_TOLERANCE, side="right") - 1


def normalise_channels(kind: str, channels, allowed: tuple[str, ...], side: str) -> tuple[str, ...]:
    """``channels`` (``'a+b'``, a sequence, or ``all``) as a tuple in canonical order; SpecError if bad."""
    if isinstance(channels, str):
        channels = [p.strip() for p in channels.split("+")]
    try:
        names = [str(c).strip() for c in channels]
    except TypeError:
        raise SpecError(f"{kind} targets must be names from {', '.join(allowed)}, not {channels!r}") from None
    if "all" in names:
        names = [n for n in names if n != "all"] + list(allowed)
    bad = [n for n in names if n not in allowed]
    if bad:
        hint = ""
        for other, names_there in SIDES.items():
            if other != side and bad[0] in names_there:
                what = "a sensor reading" if other == "sensor" else "a command"
                hint = f"; {bad[0]} is {what}: use {kind.split('-')[0]}-{other}"
        raise SpecError(f"{kind} cannot target {bad[0]!r} (allowed: {', '.join(allowed)}, or all){hint}")
    if not names:
        raise SpecError(f"{kind} needs at least one target (allowed: {', '.join(allowed)}, or all)")
    return tuple(a for a in allowed if a in names)  # canonical order, no duplicates


def number(value, name: str, *, positive: bool = False) -> float:
    """``value`` as a finite float (``> 0`` if ``positive``); SpecError naming ``name`` otherwise."""
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise SpecError(f"{name} must be a number, not {value!r}")
    value = float(value)
    if not math.isfinite(value) or (positive and value <= 0):
        raise SpecError(f"{name} must be a finite number{' > 0' if positive else ''}, not {value:g}")
    return value


def num_text(x: float) -> str:
    """Shortest text that reads back as the same float: 20.0 -> '20', 0.1 -> '0.1'."""
    if x == math.inf:
        return "inf"
    text = repr(float(x))
    return text[:-2] if text.endswith(".0") else text


@runtime_checkable
class Attack(Protocol):
    """What every attack offers (docs/design.md, "Attacks")."""

    mode: ClassVar[str]
    side: str
    channels: tuple[str, ...]
    schedule: Schedule

    def active(self, t: np.ndarray) -> np.ndarray: ...

    def plan(self, t: np.ndarray, active: np.ndarray, rng: np.random.Generator) -> Plan: ...

    def transform(self, values: np.ndarray, t: np.ndarray, active: np.ndarray,
                  rng: np.random.Generator) -> np.ndarray: ...

    def spec(self) -> str: ...


@dataclass(frozen=True)
class AttackBase:
    """Fields and behaviour shared by every mode; a mode adds its options and :meth:`plan`.

    Class attributes of a mode: ``mode`` (its name in specs), ``options`` (the
    mode's own spec options, each a float field: ``value``, ``lag``), ``positive``
    (those of them that must be > 0), ``always_pwm`` (a spec without ``period``
    still gets a PWM schedule) and ``summary`` (one phrase for help and error texts).
    """

    mode: ClassVar[str] = ""
    options: ClassVar[tuple[str, ...]] = ()
    positive: ClassVar[tuple[str, ...]] = ()  #: options that must be > 0
    always_pwm: ClassVar[bool] = False
    summary: ClassVar[str] = ""
    side: str
    channels: tuple[str, ...]
    schedule: Schedule

    def __post_init__(self) -> None:
        if not isinstance(self.side, str) or self.side not in SIDES:
            raise SpecError(f"unknown attack side {self.side!r} for {self.mode} (allowed: {', '.join(SIDES)})")
        allowed = SIDES[self.side]
        object.__setattr__(self, "channels", normalise_channels(self.kind, self.channels, allowed, self.side))
        if not isinstance(self.schedule, Schedule):
            raise SpecError(f"{self.kind} schedule must be a Window or PwmSchedule, not {type(self.schedule).__name__}")
        if self.always_pwm and not isinstance(self.schedule, PwmSchedule):
            raise SpecError(f"{self.kind} needs a PwmSchedule (use duty=1 to keep it on throughout)")
        for name in self.options:
            object.__setattr__(self, name, number(getattr(self, name), f"{self.mode} {name}",
                                                  positive=name in self.positive))

    @property
    def kind(self) -> str:
        """``MODE-SIDE``, e.g. ``dos-actuator``."""
        return f"{self.mode}-{self.side}"

    @property
    def targets(self) -> tuple[str, ...]:
        """The channels (the name of the DoS-only API)."""
        return self.channels

    def active(self, t: np.ndarray) -> np.ndarray:
        """Boolean mask of the active sample times (the schedule's)."""
        return self.schedule.active(t)

    blocked = active  # the name of the DoS-only API

    def plan(self, t: np.ndarray, active: np.ndarray, rng: np.random.Generator) -> Plan:
        """How this mode rewrites one channel over samples at times ``t``."""
        raise NotImplementedError

    def transform(self, values: np.ndarray, t: np.ndarray, active: np.ndarray,
                  rng: np.random.Generator) -> np.ndarray:
        """One channel's ``values`` at times ``t`` under this attack (a new array; no clipping)."""
        t = np.asarray(t, dtype=np.float64)
        return apply_plan(self.plan(t, np.asarray(active, dtype=bool), rng), values, active)

    def apply_channel(self, channel: str, values: np.ndarray, t: np.ndarray, active: np.ndarray,
                      rng: np.random.Generator) -> np.ndarray:
        """:meth:`transform`, clipped to ``channel``'s range on the active samples."""
        lo, hi = RANGES[channel]
        new = self.transform(values, t, active, rng)
        return np.where(active, np.clip(new, lo, hi), new)

    def generator(self) -> np.random.Generator:
        """The attack's own random generator, seeded by the CRC-32 of its spec (same spec, same draws)."""
        return np.random.default_rng(zlib.crc32(self.spec().encode("utf-8")))

    def spec(self) -> str:
        """The compact spec string; ``parse_attack(a.spec()) == a``."""
        s = self.schedule
        text = f"{self.kind}:{'+'.join(self.channels)}@{num_text(s.start)}s"
        if isinstance(s, PwmSchedule):
            text += f",period={num_text(s.period)}s,duty={num_text(s.duty)}"
        text += f",end={num_text(s.end)}s" if s.end != math.inf else ""
        for name in self.options:
            text += f",{name}={num_text(getattr(self, name))}{'s' if name == 'lag' else ''}"
        return text

    def apply(self, trace: pd.DataFrame) -> pd.DataFrame:
        """A copy of ``trace`` with the targeted readings attacked on active rows.

        Adds ``clean_<reading>`` (the readings before any sensor attack) when absent,
        and ORs the active mask into ``attack``.  ``trace`` is not changed.  Actuator
        attacks need the plant in the loop: they are a SpecError here.
        """
        if self.side != "sensor":
            raise SpecError(
                f"{self.spec()}: an actuator attack needs the plant in the loop and cannot be applied to a recorded "
                f"trace; simulate it (vids simulate --attack) or use a {self.mode}-sensor attack")
        if "t" not in trace:
            raise InputError("missing required column; a sensor attack needs the sample times", column="t")
        for m in self.channels:
            if m not in trace:
                raise InputError(f"the trace has no {m!r} column to attack", column=m)
        out = trace.copy()
        t = out["t"].to_numpy(dtype=np.float64)
        mask = self.active(t)
        for m in MEASUREMENTS:  # kept from an earlier sensor attack, as numbers (a CSV reads them as text)
            if m in out:
                clean = out[f"clean_{m}"] if f"clean_{m}" in out else out[m]
                out[f"clean_{m}"] = pd.to_numeric(clean, errors="coerce").to_numpy(dtype=np.float64)
        rng = self.generator()
        for m in self.channels:
            values = pd.to_numeric(out[m], errors="coerce").to_numpy(dtype=np.float64)
            out[m] = self.apply_channel(m, values, t, mask, rng)
        before = out["attack"].to_numpy() != 0 if "attack" in out else np.zeros(len(out), dtype=bool)
        out["attack"] = (before | mask).astype(np.int8)
        return out
