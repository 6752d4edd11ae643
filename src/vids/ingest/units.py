"""Units of decoded-signal logs and their factors to the trace's units.

Each trace channel has one unit (docs/design.md, "Trace"): SI for the measurements, 1 for the
normalised commands.  :data:`UNITS` lists, per channel, the source units vids knows and
the factor that takes a value in that unit to the channel's unit.  The normalised
channels (``throttle``, ``brake``, ``regen`` in [0, 1]; ``steer`` in [-1, 1]) take ``1``
or ``%``; any other source unit (a pedal travel in mm, a steering-wheel angle in deg)
needs ``full_scale``, the value in that unit that reads as 1.

Unit names are matched without regard to case or spaces (``"Km/h"``, ``"m/s ^2"``).

Examples
--------
>>> unit_factor("speed", "km/h")
0.2777777777777778
>>> unit_factor("steer", "deg", full_scale=450.0)
0.0022222222222222222
>>> unit_factor("speed", "kmh")
Traceback (most recent call last):
...
ValueError: unknown unit 'kmh' for speed (m/s); known: m/s, km/h, kph, mph, kn
"""

from __future__ import annotations

import math


def normalise_unit(unit: str) -> str:
    """A unit's name for look-up: lower case, no spaces except in ``n m``.

    >>> normalise_unit(" Km / H "), normalise_unit("N m"), normalise_unit("M/S^2")
    ('km/h', 'n m', 'm/s^2')
    """
    text = " ".join(unit.strip().lower().split())
    return text if text == "n m" else text.replace(" ", "")


#: channel -> the trace unit it is written in
CHANNEL_UNITS: dict[str, str] = {
    "throttle": "1",
    "brake": "1",
    "steer": "1",
    "speed": "m/s",
    "yaw_rate": "rad/s",
    "accel": "m/s^2",
    "gear": "1",
    "engine_rpm": "1/min",
    "motor_torque": "Nm",
    "regen": "1",
    "brake_pressure": "bar",
}

#: every channel a mapping may feed, in trace order
CHANNELS: tuple[str, ...] = tuple(CHANNEL_UNITS)

#: channels normalised to [0, 1] (or [-1, 1] for steer): their unit is 1, % or needs full_scale
NORMALISED = ("throttle", "brake", "steer", "regen")

_RATIO = {"1": 1.0, "-": 1.0, "%": 0.01}

#: channel -> {source unit: factor to the channel's unit}
UNITS: dict[str, dict[str, float]] = {
    "throttle": _RATIO,
    "brake": _RATIO,
    "steer": _RATIO,
    "regen": _RATIO,
    "speed": {"m/s": 1.0, "km/h": 1 / 3.6, "kph": 1 / 3.6, "mph": 0.44704, "kn": 1852 / 3600},
    "yaw_rate": {"rad/s": 1.0, "deg/s": math.pi / 180.0},
    "accel": {"m/s^2": 1.0, "m/s2": 1.0, "m/s²": 1.0, "g": 9.80665},
    "gear": {"1": 1.0, "-": 1.0},
    "engine_rpm": {"1/min": 1.0, "rpm": 1.0, "min^-1": 1.0, "1/s": 60.0, "hz": 60.0, "rad/s": 30.0 / math.pi},
    "motor_torque": {"nm": 1.0, "n m": 1.0, "n*m": 1.0, "n.m": 1.0, "knm": 1000.0},
    "brake_pressure": {"bar": 1.0, "mbar": 0.001, "kpa": 0.01, "mpa": 10.0, "pa": 1e-5, "psi": 0.0689475729},
}

#: units accepted beside ``full_scale`` on a normalised channel (the unit of full_scale itself)
FULL_SCALE_UNITS = {"deg", "°", "rad", "mm", "m", "bar", "kpa", "n", "nm", "v", "1", "%"}

_ALL_UNITS = {normalise_unit(u) for table in UNITS.values() for u in table}

#: time units -> seconds; ``datetime`` (date-time text or a datetime column) is handled apart
TIME_UNITS: dict[str, float] = {"s": 1.0, "ms": 1e-3, "us": 1e-6, "µs": 1e-6, "ns": 1e-9, "min": 60.0, "h": 3600.0,
                                 "sec": 1.0, "msec": 1e-3, "usec": 1e-6}
DATETIME = "datetime"


def _names(table: dict[str, float]) -> str:
    return ", ".join(table)


def unit_factor(channel: str, unit: str | None, full_scale: float | None = None) -> float:
    """The factor from ``unit`` to ``channel``'s trace unit; :class:`ValueError` if unknown.

    ``unit=None`` means "already in the channel's unit" (a factor of 1).  ``full_scale``
    (normalised channels only) replaces the unit's factor by ``1 / full_scale``.
    """
    if channel not in UNITS:
        raise ValueError(f"unknown channel {channel!r}; channels are {', '.join(CHANNELS)}")
    table = UNITS[channel]
    key = None if unit is None else normalise_unit(unit)
    if full_scale is not None:
        if channel not in NORMALISED:
            raise ValueError(f"full_scale applies to the normalised channels only ({', '.join(NORMALISED)})")
        if key is not None and key not in FULL_SCALE_UNITS | _ALL_UNITS:
            raise ValueError(f"unknown unit {unit!r} for {channel} with full_scale")
        return 1.0 / full_scale
    if key is None:
        return 1.0
    lookup = {normalise_unit(u): f for u, f in table.items()}
    if key not in lookup:
        hint = "; or give full_scale, the value that reads as 1" if channel in NORMALISED else ""
        raise ValueError(
            f"unknown unit {unit!r} for {channel} ({CHANNEL_UNITS[channel]}); known: {_names(table)}{hint}"
        )
    return lookup[key]


def known_unit(channel: str, unit: str) -> bool:
    """Whether ``unit`` converts to ``channel`` without ``full_scale``.

    >>> known_unit("accel", "m/s^2"), known_unit("accel", "deg")
    (True, False)
    """
    return normalise_unit(unit) in {normalise_unit(u) for u in UNITS[channel]}


def time_factor(unit: str) -> float:
    """Seconds per ``unit`` of time; :class:`ValueError` if unknown.

    >>> time_factor("ms")
    0.001
    """
    key = normalise_unit(unit)
    if key not in TIME_UNITS:
        raise ValueError(f"unknown time unit {unit!r}; known: {', '.join(TIME_UNITS)}, {DATETIME}")
    return TIME_UNITS[key]
