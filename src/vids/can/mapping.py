"""Signal mappings: which CAN message and signal feed each trace column, and how.

A mapping is a small TOML file.  Top-level keys set the database, the channel and
the checksum family; one table per trace column names its source::

    dbc = "opendbc:toyota_new_mc_pt"   # optional; --dbc and --car override
    channel = "can0"                   # optional channel filter for logs
    checksum = "toyota"                # optional, see vids.can.dbc.CHECKSUMS
    stale_after = 1.0                  # s; older measurements read as missing

    [speed]
    message = "WHEEL_SPEEDS"           # name, or frame id such as 0xAA / "0xAA"
    signals = ["WHEEL_SPEED_FL", "WHEEL_SPEED_FR", "WHEEL_SPEED_RL", "WHEEL_SPEED_RR"]
    combine = "mean"                   # mean | sum (of several signals)
    unit = "km/h"                      # default: the DBC's unit of the signal

    [accel]
    message = "KINEMATICS"
    signal = "ACCEL_X"
    sign = -1                          # the sensor's x axis points backwards

The value written to the column is

.. math::  v = \\mathrm{sign}\\,(\\mathrm{scale}\\cdot u(c)) + \\mathrm{offset},

where :math:`c` is the signal (or the mean / sum of the signals) in its DBC unit and
:math:`u` converts it to the column's unit: for ``speed``, ``yaw_rate`` and
``accel`` from the stated unit to SI (:data:`UNITS`); for the normalised commands
``throttle``, ``brake``, ``steer``, ``u(c) = c / full_scale`` when ``full_scale``
is given (in the signal's unit: a pedal travel, a steering-wheel angle), else
``c / 100`` for ``%`` and ``c`` for unit ``1``.  The result is clipped to the
column's range of the trace schema (``[0, 1]``, ``[-1, 1]``, speed ``>= 0``) and
clipped values are counted in the ingest report.

Examples
--------
>>> m = parse_mapping({"speed": {"message": "SPEED", "signal": "SPEED", "unit": "km/h"}})
>>> m.source("speed").signals
('SPEED',)
>>> parse_mapping({"sped": {"message": "SPEED", "signal": "SPEED"}}, source="m.toml")
Traceback (most recent call last):
...
vids.errors.InputError: m.toml: column 'sped': not a trace column (did you mean 'speed'?); a mapping feeds throttle, brake, steer, speed, yaw_rate, accel
"""

from __future__ import annotations

import difflib
import math
import os
import tomllib
from dataclasses import dataclass, field

from vids.errors import InputError
from vids.trace.schema import COMMANDS, MEASUREMENTS, SCHEMA

#: the columns a mapping may feed, in trace order
COLUMNS = COMMANDS + MEASUREMENTS

#: column -> {unit: factor to the column's SI unit}
UNITS: dict[str, dict[str, float]] = {
    "speed": {"m/s": 1.0, "km/h": 1 / 3.6, "kph": 1 / 3.6, "mph": 0.44704},
    "yaw_rate": {"rad/s": 1.0, "deg/s": math.pi / 180.0},
    "accel": {"m/s^2": 1.0, "m/s2": 1.0, "g": 9.80665},
}
COMBINES = ("mean", "sum")
TOP_KEYS = {"dbc", "channel", "checksum", "stale_after"}
SOURCE_KEYS = {"message", "signal", "signals", "combine", "unit", "full_scale", "scale", "sign", "offset"}


@dataclass(frozen=True)
class ColumnSource:
    """Where one trace column comes from, and its conversion (see module docs)."""

    column: str
    message: str | int
    signals: tuple[str, ...]
    combine: str = "mean"
    unit: str | None = None
    full_scale: float | None = None
    scale: float = 1.0
    sign: float = 1.0
    offset: float = 0.0


@dataclass(frozen=True)
class Mapping:
    """A whole mapping: column sources plus database, channel, checksum, staleness."""

    sources: tuple[ColumnSource, ...]
    dbc: str | None = None
    channel: str | None = None
    checksum: str | None = None
    stale_after: float = 1.0
    name: str | None = field(default=None, compare=False)

    def source(self, column: str) -> ColumnSource | None:
        """The source of ``column``, or None when the mapping leaves it out."""
        for s in self.sources:
            if s.column == column:
                return s
        return None

    @property
    def columns(self) -> tuple[str, ...]:
        return tuple(s.column for s in self.sources)


def _bad(msg: str, source: str | None, column: str | None = None):
    raise InputError(msg, file=source, column=column)


def _number(value, what: str, source, column, positive: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        _bad(f"{what} must be a finite number, not {value!r}", source, column)
    if positive and value <= 0:
        _bad(f"{what} must be > 0, not {value!r}", source, column)
    return float(value)


def _message(value, source, column) -> str | int:
    if isinstance(value, bool):
        _bad(f"message must be a name or a frame id, not {value!r}", source, column)
    if isinstance(value, int):
        return value
    if isinstance(value, str) and value.strip():
        text = value.strip()
        if text.lower().startswith("0x"):
            try:
                return int(text, 16)
            except ValueError:
                _bad(f"message {value!r} is not a hexadecimal frame id", source, column)
        return text
    _bad(f"message must be a name or a frame id, not {value!r}", source, column)


def _column_source(column: str, table, source: str | None) -> ColumnSource:
    if not isinstance(table, dict):
        _bad("expected a table with message and signal", source, column)
    unknown = sorted(set(table) - SOURCE_KEYS)
    if unknown:
        near = difflib.get_close_matches(unknown[0], sorted(SOURCE_KEYS), n=1)
        hint = f" (did you mean {near[0]!r}?)" if near else ""
        _bad(f"unknown key {unknown[0]!r}{hint}; keys are {', '.join(sorted(SOURCE_KEYS))}", source, column)
    if "message" not in table:
        _bad("missing key 'message'", source, column)
    if ("signal" in table) == ("signals" in table):
        _bad("give exactly one of 'signal' or 'signals'", source, column)
    raw = [table["signal"]] if "signal" in table else table["signals"]
    if not isinstance(raw, list) or not raw or not all(isinstance(s, str) and s for s in raw):
        _bad("'signals' must be a non-empty list of signal names", source, column)
    combine = table.get("combine", "mean")
    if combine not in COMBINES:
        _bad(f"combine must be one of {', '.join(COMBINES)}, not {combine!r}", source, column)
    unit = table.get("unit")
    if unit is not None and not isinstance(unit, str):
        _bad(f"unit must be a string, not {unit!r}", source, column)
    full_scale = table.get("full_scale")
    if full_scale is not None:
        full_scale = _number(full_scale, "full_scale", source, column, positive=True)
        if column not in COMMANDS:
            _bad("full_scale applies to the normalised commands only (throttle, brake, steer)", source, column)
    sign = _number(table.get("sign", 1), "sign", source, column)
    if sign not in (1.0, -1.0):
        _bad(f"sign must be 1 or -1, not {sign:g}", source, column)
    out = ColumnSource(
        column=column,
        message=_message(table["message"], source, column),
        signals=tuple(raw),
        combine=combine,
        unit=unit,
        full_scale=full_scale,
        scale=_number(table.get("scale", 1.0), "scale", source, column),
        sign=sign,
        offset=_number(table.get("offset", 0.0), "offset", source, column),
    )
    if out.unit is not None:
        unit_factor(out, out.unit, source)
    return out


def parse_mapping(data: dict, source: str | None = None) -> Mapping:
    """Build a :class:`Mapping` from parsed TOML (a dict); errors name file and key."""
    if not isinstance(data, dict):
        _bad("a mapping is a TOML table", source)
    sources = []
    for key in data:
        if key in TOP_KEYS:
            continue
        if key not in COLUMNS:
            near = difflib.get_close_matches(key, [*COLUMNS, *TOP_KEYS], n=1, cutoff=0.6)
            hint = f" (did you mean {near[0]!r}?)" if near else ""
            _bad(f"not a trace column{hint}; a mapping feeds {', '.join(COLUMNS)}", source, key)
    for column in COLUMNS:
        if column in data:
            sources.append(_column_source(column, data[column], source))
    if not sources:
        _bad(f"the mapping feeds no column; add a table for one of {', '.join(COLUMNS)}", source)
    for key in ("dbc", "channel", "checksum"):
        if key in data and not (isinstance(data[key], str) and data[key].strip()):
            _bad(f"{key} must be a non-empty string, not {data[key]!r}", source, key)
    stale = _number(data.get("stale_after", 1.0), "stale_after", source, "stale_after", positive=True)
    checksum = data.get("checksum")
    if checksum is not None:
        from vids.can.dbc import CHECKSUMS

        if checksum not in CHECKSUMS:
            _bad(f"unknown checksum family {checksum!r}; known: {', '.join(CHECKSUMS)}", source, "checksum")
    return Mapping(
        sources=tuple(sources),
        dbc=data.get("dbc"),
        channel=data.get("channel"),
        checksum=checksum,
        stale_after=stale,
        name=source,
    )


def load_mapping(path: str | os.PathLike) -> Mapping:
    """Read a TOML mapping file (see the module docs for the format).

    Raises
    ------
    vids.errors.InputError
        Naming the file (and the column or key) for a missing file, bad TOML, an
        unknown column, key, unit, combine rule or checksum family.
    """
    p = str(path)
    try:
        with open(p, "rb") as fh:
            data = tomllib.load(fh)
    except FileNotFoundError:
        raise InputError("no such mapping file", file=p) from None
    except IsADirectoryError:
        raise InputError("is a directory, not a mapping file", file=p) from None
    except tomllib.TOMLDecodeError as exc:
        raise InputError(f"not valid TOML ({exc})", file=p) from None
    except UnicodeDecodeError:
        raise InputError("not UTF-8 text", file=p) from None
    return parse_mapping(data, source=p)


def unit_factor(src: ColumnSource, unit: str | None, source: str | None = None) -> float:
    """The factor :math:`u` from the signal's ``unit`` to the column's unit.

    >>> unit_factor(ColumnSource("speed", "SPEED", ("SPEED",)), "km/h")
    0.2777777777777778
    >>> unit_factor(ColumnSource("steer", "S", ("A",), full_scale=540.0), "deg")
    0.001851851851851852
    """
    column = src.column
    if column in COMMANDS:
        if src.full_scale is not None:
            return 1.0 / src.full_scale
        if unit == "%":
            return 0.01
        if unit in (None, "", "1"):
            return 1.0
        _bad(f"unit {unit!r} of a normalised command needs full_scale (the value that reads as 1)", source, column)
    table = UNITS[column]
    if unit is None or unit == "":
        _bad(f"no unit for {column}: the DBC gives none, so state it (one of {', '.join(table)})", source, column)
    if unit not in table:
        _bad(f"unknown unit {unit!r} for {column}; known: {', '.join(table)}", source, column)
    return table[unit]


def column_range(column: str) -> tuple[float, float]:
    """The schema's range of a column as ``(lo, hi)``, infinite where open."""
    spec = SCHEMA[column]
    lo = -math.inf if spec.lo is None else spec.lo
    hi = math.inf if spec.hi is None else spec.hi
    return lo, hi


def _toml_value(value) -> str:
    if isinstance(value, str):
        return '"' + value.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return f"0x{value:X}"
    if isinstance(value, float):
        return repr(value)
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    raise TypeError(type(value))


def format_mapping(mapping: Mapping) -> str:
    """The mapping as TOML text that :func:`load_mapping` reads back unchanged.

    >>> m = parse_mapping({"steer": {"message": 0x25, "signal": "STEER_ANGLE", "full_scale": 540.0}})
    >>> parse_mapping(tomllib.loads(format_mapping(m))) == m
    True
    """
    lines = []
    for key in ("dbc", "channel", "checksum"):
        if getattr(mapping, key) is not None:
            lines.append(f"{key} = {_toml_value(getattr(mapping, key))}")
    lines.append(f"stale_after = {mapping.stale_after!r}")
    for s in mapping.sources:
        lines.append("")
        lines.append(f"[{s.column}]")
        lines.append(f"message = {_toml_value(s.message)}")
        if len(s.signals) == 1:
            lines.append(f"signal = {_toml_value(s.signals[0])}")
        else:
            lines.append(f"signals = {_toml_value(list(s.signals))}")
            lines.append(f"combine = {_toml_value(s.combine)}")
        if s.unit is not None:
            lines.append(f"unit = {_toml_value(s.unit)}")
        if s.full_scale is not None:
            lines.append(f"full_scale = {s.full_scale!r}")
        if s.scale != 1.0:
            lines.append(f"scale = {s.scale!r}")
        if s.sign != 1.0:
            lines.append(f"sign = {int(s.sign)}")
        if s.offset != 0.0:
            lines.append(f"offset = {s.offset!r}")
    return "\n".join(lines) + "\n"
