"""Attack specifications: the compact CLI string and TOML files.

Compact form (units ``s`` or ``ms`` optional, ``duty`` a fraction or a percentage)::

    KIND:TARGET[+TARGET...][@START][,period=P][,duty=D][,end=E]
    dos-actuator:throttle+brake@20s,period=2s,duty=0.5,end=80s
    dos-sensor:accel@35,duty=25%

Defaults: start 20 s, period 2 s, duty 0.5, end inf.  TOML: one or more
``[[attack]]`` tables with ``kind``, ``targets`` (a list or ``"a+b"``),
``start``, ``period``, ``duty``, ``end``::

    [[attack]]
    kind = "dos-sensor"
    targets = ["speed"]
    start = 20.0

Every malformed spec is one :class:`~vids.errors.SpecError` line saying what is
wrong and what is allowed.

>>> parse_attack("dos-actuator:throttle+brake@20s,period=2s,duty=0.5")
ActuatorDos(targets=('throttle', 'brake'), schedule=PwmSchedule(start=20.0, period=2.0, duty=0.5, end=inf))
>>> parse_attack("dos-sensor:speed,period=500ms").schedule.period
0.5
>>> parse_attack("dos-sensor:gps")
Traceback (most recent call last):
...
vids.errors.SpecError: attack 'dos-sensor:gps': dos-sensor cannot target 'gps' (allowed: speed, yaw_rate, accel, or all)
"""

from __future__ import annotations

import math
import os
import re
from pathlib import Path

from vids.attack.dos import ATTACK_KINDS, Attack
from vids.attack.schedule import PwmSchedule
from vids.errors import SpecError

KEYS = ("period", "duty", "end", "start")
TABLE_KEYS = ("kind", "targets", "start", "period", "duty", "end")
_NUMBER = r"[+-]?(?:\d+(?:\.\d*)?|\.\d+)(?:[eE][+-]?\d+)?"
_TIME = re.compile(rf"^({_NUMBER})\s*(s|ms)?$")
_FORMAT = "KIND:TARGET[+TARGET]@START,period=P,duty=D,end=E, e.g. dos-actuator:throttle+brake@20s,period=2s,duty=0.5"


def _time(text: str, name: str) -> float:
    text = text.strip().lower()
    if name == "end" and text in ("inf", "infinity", "never"):
        return math.inf
    m = _TIME.match(text)
    if not m:
        raise SpecError(f"{name} must be a time in seconds such as 20, 20s or 500ms, not {text!r}")
    value = float(m.group(1))
    return value / 1000.0 if m.group(2) == "ms" else value


def _duty(text: str) -> float:
    text = text.strip()
    pct = text.endswith("%")
    body = text[:-1].strip() if pct else text
    if not re.fullmatch(_NUMBER, body):
        raise SpecError(f"duty must be a fraction in (0, 1] or a percentage such as 50%, not {text!r}")
    return float(body) / 100.0 if pct else float(body)


def _build(kind: str, targets, start: float, period: float, duty: float, end: float) -> Attack:
    cls = ATTACK_KINDS.get(kind)
    if cls is None:
        raise SpecError(f"unknown attack kind {kind!r} (allowed: {', '.join(ATTACK_KINDS)})")
    return cls(targets, PwmSchedule(start=start, period=period, duty=duty, end=end))


def parse_attack(spec: str) -> Attack:
    """Parse a compact attack spec (see the module docstring); raises SpecError."""
    if not isinstance(spec, str):
        raise SpecError(f"an attack spec is a string, not {type(spec).__name__}")
    try:
        head, *options = [p.strip() for p in spec.strip().split(",")]
        if ":" not in head:
            raise SpecError(f"missing ':' after the kind (format: {_FORMAT})")
        kind, rest = (p.strip() for p in head.split(":", 1))
        if kind not in ATTACK_KINDS:
            raise SpecError(f"unknown attack kind {kind!r} (allowed: {', '.join(ATTACK_KINDS)})")
        targets, _, at = rest.partition("@")
        values = {"start": 20.0, "period": 2.0, "duty": 0.5, "end": math.inf}
        seen: set[str] = set()
        if at.strip():
            values["start"] = _time(at, "start")
            seen.add("start")
        elif "@" in rest:
            raise SpecError("nothing after '@': give the start time, e.g. @20s")
        for opt in options:
            key, eq, value = (p.strip() for p in opt.partition("="))
            if not eq or key not in KEYS or not value:
                what = f"unknown option {key!r}" if key not in KEYS else f"option {key!r} needs a value"
                raise SpecError(f"{what if opt else 'empty option'} (allowed: period=, duty=, end=, start=)")
            if key in seen:
                raise SpecError(f"{key} given twice")
            seen.add(key)
            values[key] = _duty(value) if key == "duty" else _time(value, key)
        if not targets.strip():
            raise SpecError(f"no targets after '{kind}:' (format: {_FORMAT})")
        return _build(kind, targets, **values)
    except SpecError as exc:
        raise SpecError(f"attack {spec!r}: {exc}") from None


def _table_value(value, name: str) -> float:
    if isinstance(value, bool):
        raise SpecError(f"{name} must be a number, not {value!r}")
    if isinstance(value, (int, float)):
        return float(value)
    if isinstance(value, str):
        return _duty(value) if name == "duty" else _time(value, name)
    raise SpecError(f"{name} must be a number, not {value!r}")


def attack_from_table(table: dict) -> Attack:
    """One attack from a mapping with the TOML table's keys (kind, targets, start, period, duty, end)."""
    if not isinstance(table, dict):
        raise SpecError(f"an attack is a table with keys {', '.join(TABLE_KEYS)}")
    unknown = [k for k in table if k not in TABLE_KEYS]
    if unknown:
        raise SpecError(f"unknown key {unknown[0]!r} (allowed: {', '.join(TABLE_KEYS)})")
    for req in ("kind", "targets"):
        if req not in table:
            raise SpecError(f"missing key {req!r} (an attack needs kind and targets)")
    kind = table["kind"]
    if not isinstance(kind, str):
        raise SpecError(f"kind must be a string such as 'dos-actuator', not {kind!r}")
    targets = table["targets"]
    if not isinstance(targets, (str, list)):
        raise SpecError(f"targets must be a list of names or 'a+b', not {targets!r}")
    values = {"start": 20.0, "period": 2.0, "duty": 0.5, "end": math.inf}
    for key in values:
        if key in table:
            values[key] = _table_value(table[key], key)
    return _build(kind, targets, **values)


def load_attack_file(path: str | os.PathLike) -> list[Attack]:
    """Read the ``[[attack]]`` tables of a TOML file; raises SpecError naming file and table."""
    import tomllib

    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise SpecError(f"{p}: no such attack file") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise SpecError(f"{p}: cannot read the attack file ({exc})") from None
    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise SpecError(f"{p}: not valid TOML ({exc})") from None
    extra = [k for k in doc if k != "attack"]
    if extra:
        raise SpecError(f"{p}: unknown top-level key {extra[0]!r} (an attack file holds [[attack]] tables)")
    tables = doc.get("attack")
    if not isinstance(tables, list) or not tables:
        raise SpecError(f"{p}: no [[attack]] tables (each needs kind and targets; start, period, duty, end optional)")
    attacks = []
    for i, table in enumerate(tables, start=1):
        try:
            attacks.append(attack_from_table(table))
        except SpecError as exc:
            raise SpecError(f"{p}: [[attack]] #{i}: {exc}") from None
    return attacks
