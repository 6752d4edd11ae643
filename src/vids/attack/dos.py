"""Denial-of-service attacks on actuators and sensors (paper, section "Attack Model").

* :class:`ActuatorDos` zeroes the targeted plant inputs (``throttle``, ``brake``,
  ``steer``) on blocked samples, ``a^k[i] = 0 for i in Gamma_a``.  It must act
  inside the closed loop, so it is applied by :func:`vids.simulate.simulate`;
  the trace keeps the driver's commands and logs what the plant received in
  ``applied_*``.
* :class:`SensorDos` zeroes the targeted readings (``speed``, ``yaw_rate``,
  ``accel``) on blocked samples, ``y_a^k[i] = 0 for i in Gamma_s``; it can be
  applied to any trace (:meth:`SensorDos.apply`), recorded ones included.

Both set the ground-truth ``attack`` column to 1 exactly on blocked samples
(ORed with what a trace already carries).

>>> import pandas as pd
>>> tr = pd.DataFrame({"t": [0.0, 0.5, 1.0, 1.5], "speed": [5.0, 5.0, 5.0, 5.0]})
>>> out = SensorDos(("speed",), PwmSchedule(start=0.5, period=1.0, duty=0.5)).apply(tr)
>>> out["speed"].tolist(), out["attack"].tolist(), out["clean_speed"].tolist()
([5.0, 0.0, 5.0, 0.0], [0, 1, 0, 1], [5.0, 5.0, 5.0, 5.0])
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import ClassVar, Iterable, Protocol, runtime_checkable

import numpy as np
import pandas as pd

from vids.attack.schedule import PwmSchedule
from vids.errors import InputError, SpecError
from vids.trace import COMMANDS, MEASUREMENTS


@runtime_checkable
class Attack(Protocol):
    """What every attack offers: its kind, targets, schedule, blocked samples and spec."""

    kind: ClassVar[str]

    @property
    def targets(self) -> tuple[str, ...]: ...

    @property
    def schedule(self) -> PwmSchedule: ...

    def blocked(self, t: np.ndarray) -> np.ndarray: ...

    def spec(self) -> str: ...


def _num(x: float) -> str:
    """Shortest text that reads back as the same float: 20.0 -> '20', 0.1 -> '0.1'."""
    if x == float("inf"):
        return "inf"
    text = repr(float(x))
    return text[:-2] if text.endswith(".0") else text


def _normalise_targets(kind: str, targets, allowed: tuple[str, ...]) -> tuple[str, ...]:
    if isinstance(targets, str):
        targets = [p.strip() for p in targets.split("+")]
    try:
        names = [str(t).strip() for t in targets]
    except TypeError:
        raise SpecError(f"{kind} targets must be names from {', '.join(allowed)}, not {targets!r}") from None
    if "all" in names:
        names = [n for n in names if n != "all"] + list(allowed)
    bad = [n for n in names if n not in allowed]
    if bad:
        raise SpecError(f"{kind} cannot target {bad[0]!r} (allowed: {', '.join(allowed)}, or all)")
    if not names:
        raise SpecError(f"{kind} needs at least one target (allowed: {', '.join(allowed)}, or all)")
    return tuple(a for a in allowed if a in names)  # canonical order, no duplicates


@dataclass(frozen=True)
class _Dos:
    kind: ClassVar[str] = ""
    allowed: ClassVar[tuple[str, ...]] = ()
    targets: tuple[str, ...]
    schedule: PwmSchedule = field(default_factory=PwmSchedule)

    def __post_init__(self) -> None:
        object.__setattr__(self, "targets", _normalise_targets(self.kind, self.targets, self.allowed))
        if not isinstance(self.schedule, PwmSchedule):
            raise SpecError(f"{self.kind} schedule must be a PwmSchedule, not {type(self.schedule).__name__}")

    def blocked(self, t: np.ndarray) -> np.ndarray:
        """Boolean mask of blocked sample times (the schedule's)."""
        return self.schedule.blocked(t)

    def spec(self) -> str:
        """The compact spec string; ``parse_attack(a.spec()) == a``."""
        s = self.schedule
        text = f"{self.kind}:{'+'.join(self.targets)}@{_num(s.start)}s,period={_num(s.period)}s,duty={_num(s.duty)}"
        return text + (f",end={_num(s.end)}s" if s.end != float("inf") else "")


@dataclass(frozen=True)
class ActuatorDos(_Dos):
    """DoS on plant inputs: on blocked samples the plant receives 0 on ``targets``.

    >>> ActuatorDos(("brake", "throttle")).spec()
    'dos-actuator:throttle+brake@20s,period=2s,duty=0.5'
    """

    kind: ClassVar[str] = "dos-actuator"
    allowed: ClassVar[tuple[str, ...]] = COMMANDS


@dataclass(frozen=True)
class SensorDos(_Dos):
    """DoS on sensors: on blocked samples the targeted readings are 0."""

    kind: ClassVar[str] = "dos-sensor"
    allowed: ClassVar[tuple[str, ...]] = MEASUREMENTS

    def apply(self, trace: pd.DataFrame) -> pd.DataFrame:
        """A copy of ``trace`` with the targeted readings zeroed on blocked rows.

        Adds ``clean_<reading>`` (the readings before any sensor attack) when absent,
        and ORs the blocked mask into ``attack``.  ``trace`` is not changed.
        """
        if "t" not in trace:
            raise InputError("missing required column; a sensor attack needs the sample times", column="t")
        for m in self.targets:
            if m not in trace:
                raise InputError(f"the trace has no {m!r} column to attack", column=m)
        out = trace.copy()
        mask = self.blocked(out["t"].to_numpy(dtype=np.float64))
        for m in MEASUREMENTS:
            if m in out and f"clean_{m}" not in out:
                out[f"clean_{m}"] = pd.to_numeric(out[m], errors="coerce").to_numpy(dtype=np.float64)
        for m in self.targets:
            values = pd.to_numeric(out[m], errors="coerce").to_numpy(dtype=np.float64).copy()
            values[mask] = 0.0
            out[m] = values
        before = out["attack"].to_numpy() != 0 if "attack" in out else np.zeros(len(out), dtype=bool)
        out["attack"] = (before | mask).astype(np.int8)
        return out


ATTACK_KINDS: dict[str, type[_Dos]] = {ActuatorDos.kind: ActuatorDos, SensorDos.kind: SensorDos}


def as_attacks(attacks) -> list[Attack]:
    """``None``, one attack, a spec string, or a sequence of those, as a list of attacks."""
    from vids.attack.spec import parse_attack

    if attacks is None:
        return []
    if isinstance(attacks, str):
        return [parse_attack(attacks)]
    if isinstance(attacks, Attack):
        return [attacks]
    if isinstance(attacks, Iterable):
        out: list[Attack] = []
        for a in attacks:
            out.extend(as_attacks(a))
        return out
    raise SpecError(f"not an attack: {attacks!r} (use ActuatorDos, SensorDos or a spec string)")


def apply_attacks(trace: pd.DataFrame, attacks) -> pd.DataFrame:
    """Apply sensor attacks to an existing trace (a copy is returned).

    Actuator attacks need the plant in the loop; on a recorded trace they are a
    :class:`~vids.errors.SpecError` (simulate them with ``vids simulate --attack``).

    >>> import pandas as pd
    >>> tr = pd.DataFrame({"t": [19.9, 20.0], "accel": [0.5, 0.5]})
    >>> apply_attacks(tr, "dos-sensor:accel@20s")["accel"].tolist()
    [0.5, 0.0]
    """
    out = trace
    listed = as_attacks(attacks)
    for a in listed:
        if not isinstance(a, SensorDos):
            raise SpecError(
                f"{a.spec()}: an actuator attack needs the plant in the loop and cannot be applied to a recorded "
                "trace; simulate it (vids simulate --attack) or use a dos-sensor attack")
    for a in listed:
        out = a.apply(out)
    return out if listed else trace.copy()
