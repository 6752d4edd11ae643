"""The trace schema of docs/design.md and its validation.

A trace is one drive as a :class:`pandas.DataFrame`, one row per sample, SI units.
:func:`validate_trace` checks a table against the schema and raises
:class:`vids.errors.InputError` naming file, column and 1-based row of the first
problem it finds.

Decisions (also in README, "Data requirements"):

* ``t`` and the commands must be finite everywhere.
* A measurement cell may be *missing* (empty in CSV, NaN in Parquet): the sample is
  a missing reading and the estimators do a predict-only step for it.  ``inf`` is
  never accepted.
* ``t`` must be strictly increasing; a sample interval below half the median
  interval is an irregular rate and rejected.  Longer intervals are gaps, which
  the monitor bridges or resets on (see :mod:`vids.pipeline`).

Examples
--------
>>> import pandas as pd
>>> df = pd.DataFrame({"t": [0.0, 0.05], "throttle": [0.2, 0.2], "brake": [0, 0],
...                    "steer": [0, 0], "speed": [10, 10.1], "yaw_rate": [0, 0],
...                    "accel": [0.1, 0.1]})
>>> validate_trace(df).shape
(2, 7)
>>> validate_trace(df.assign(speed=[10, -1]), source="d.csv")
Traceback (most recent call last):
...
vids.errors.InputError: d.csv: column 'speed', row 2: value -1.0 is below 0 (speed must be >= 0)
"""

from __future__ import annotations

import difflib
from dataclasses import dataclass

import numpy as np
import pandas as pd

from vids.errors import InputError


@dataclass(frozen=True)
class Column:
    name: str
    unit: str
    lo: float | None = None
    hi: float | None = None
    missing_ok: bool = False
    meaning: str = ""


COMMANDS = ("throttle", "brake", "steer")
MEASUREMENTS = ("speed", "yaw_rate", "accel")

SCHEMA: dict[str, Column] = {
    c.name: c
    for c in (
        Column("t", "s", meaning="sample time, strictly increasing"),
        Column("throttle", "1", 0.0, 1.0, meaning="throttle command as sent"),
        Column("brake", "1", 0.0, 1.0, meaning="brake command as sent"),
        Column("steer", "1", -1.0, 1.0, meaning="steering command, positive left"),
        Column("speed", "m/s", 0.0, None, True, "measured longitudinal speed"),
        Column("yaw_rate", "rad/s", None, None, True, "measured yaw rate, ISO 8855"),
        Column("accel", "m/s^2", None, None, True, "measured longitudinal acceleration"),
    )
}
#: the columns every trace has; ``brake``, ``steer`` and ``yaw_rate`` may be absent (docs/design.md, "Trace")
REQUIRED = ("t", "throttle", "speed", "accel")
#: core channels a log may lack (a one-pedal electric car, a logger without steering)
ABSENT_OK = ("brake", "steer", "yaw_rate")
#: further channels a model may use when present; validated when a trace has them (NaN = missing reading)
EXTRA_CHANNELS: dict[str, Column] = {
    c.name: c
    for c in (
        Column("gear", "1", -1.0, 20.0, True, "selected gear (integer; 0 neutral, -1 reverse)"),
        Column("engine_rpm", "1/min", 0.0, 30000.0, True, "engine or motor speed"),
        Column("motor_torque", "N m", -5000.0, 5000.0, True, "electric motor torque (negative: regenerating)"),
        Column("regen", "1", 0.0, 1.0, True, "regenerative braking level"),
        Column("brake_pressure", "bar", 0.0, 300.0, True, "brake pressure"),
    )
}
OPTIONAL = {"attack": Column("attack", "0/1", 0.0, 1.0, meaning="ground truth label"), **EXTRA_CHANNELS}

#: a sample interval shorter than this fraction of the median is an irregular rate
MIN_INTERVAL_FRACTION = 0.5


def _fail(msg: str, source: str | None, column: str | None = None, row: int | None = None):
    raise InputError(msg, file=source, column=column, row=row)


def check_columns(columns: list[str], source: str | None) -> None:
    """Reject duplicated, missing or misnamed required columns."""
    seen: set[str] = set()
    for c in columns:
        if c in seen:
            _fail("duplicated column", source, c)
        seen.add(c)
    for req in REQUIRED:
        if req not in seen:
            near = difflib.get_close_matches(req, [c for c in columns if c not in SCHEMA], n=1, cutoff=0.6)
            hint = f" (found {near[0]!r}: misnamed?)" if near else ""
            _fail(f"missing required column{hint}; a trace needs {', '.join(REQUIRED)} "
                  f"(and may have {', '.join(ABSENT_OK)})", source, req)


def _as_float(series: pd.Series, name: str, source: str | None) -> np.ndarray:
    if pd.api.types.is_bool_dtype(series.dtype):
        return series.to_numpy(dtype=float)
    if pd.api.types.is_numeric_dtype(series.dtype):
        return series.to_numpy(dtype=float, na_value=np.nan)
    converted = pd.to_numeric(series, errors="coerce")
    bad = converted.isna() & series.notna() & (series.astype(str).str.strip() != "")
    if bad.any():
        i = int(np.flatnonzero(bad.to_numpy())[0])
        _fail(f"not a number: {str(series.iloc[i])[:40]!r}", source, name, i + 1)
    return converted.to_numpy(dtype=float, na_value=np.nan)


def validate_trace(df: pd.DataFrame, source: str | None = None) -> pd.DataFrame:
    """Check ``df`` against the trace schema; return a copy with float columns.

    Parameters
    ----------
    df : pandas.DataFrame
        The table to check; extra columns are kept unchanged.
    source : str, optional
        File name used in error messages.

    Returns
    -------
    pandas.DataFrame
        The validated trace; required columns (and ``attack``) as float64
        (``attack`` as int8), index reset to 0..n-1.

    Raises
    ------
    vids.errors.InputError
        On the first violation, naming file, column and 1-based row.
    """
    check_columns([str(c) for c in df.columns], source)
    if len(df) == 0:
        _fail("the trace has no samples", source)
    out = df.reset_index(drop=True).copy()
    specs = {name: spec for name, spec in SCHEMA.items() if name in out.columns}
    specs.update({name: spec for name, spec in OPTIONAL.items() if name in out.columns})
    for name, spec in specs.items():
        values = _as_float(out[name], name, source)
        finite = np.isfinite(values)
        if not finite.all():
            nan = np.isnan(values)
            bad_inf = ~finite & ~nan
            if bad_inf.any():
                i = int(np.flatnonzero(bad_inf)[0])
                _fail(f"value {values[i]} is not finite", source, name, i + 1)
            if not spec.missing_ok:
                i = int(np.flatnonzero(nan)[0])
                _fail("missing value (NaN/empty) where a value is required", source, name, i + 1)
        with np.errstate(invalid="ignore"):
            if spec.lo is not None and (low := values < spec.lo).any():
                i = int(np.flatnonzero(low)[0])
                _fail(f"value {values[i]} is below {spec.lo:g} ({name} must be >= {spec.lo:g})", source, name, i + 1)
            if spec.hi is not None and (high := values > spec.hi).any():
                i = int(np.flatnonzero(high)[0])
                _fail(f"value {values[i]} is above {spec.hi:g} ({name} must be <= {spec.hi:g})", source, name, i + 1)
        if name in ("attack", "gear"):
            with np.errstate(invalid="ignore"):
                frac = np.isfinite(values) & (values != np.round(values))
            if frac.any():
                i = int(np.flatnonzero(frac)[0])
                what = "label" if name == "attack" else "gear"
                _fail(f"{what} {values[i]} is not {'0 or 1' if name == 'attack' else 'an integer'}", source, name,
                      i + 1)
            out[name] = values.astype(np.int8) if name == "attack" else values
        else:
            out[name] = values
    check_time(out["t"].to_numpy(), source)
    return out


def check_time(t: np.ndarray, source: str | None) -> None:
    """``t`` strictly increasing, no duplicates, no interval < half the median."""
    if len(t) < 2:
        return
    dt = np.diff(t)
    if (dup := dt == 0).any():
        i = int(np.flatnonzero(dup)[0])
        _fail(f"duplicated time {float(t[i + 1])!r} (same as row {i + 1})", source, "t", i + 2)
    if (back := dt < 0).any():
        i = int(np.flatnonzero(back)[0])
        _fail(f"time goes backwards ({float(t[i])!r} -> {float(t[i + 1])!r}); t must be strictly increasing", source, "t",
              i + 2)
    med = float(np.median(dt))
    if (short := dt < MIN_INTERVAL_FRACTION * med).any():
        i = int(np.flatnonzero(short)[0])
        _fail(
            f"irregular sample rate: interval {dt[i]:.6g} s is under half the median {med:.6g} s",
            source, "t", i + 2,
        )


def channels_of(trace: pd.DataFrame) -> tuple[str, ...]:
    """The optional channels a trace has: those of :data:`ABSENT_OK` and :data:`EXTRA_CHANNELS` present.

    >>> channels_of(pd.DataFrame(columns=["t", "throttle", "speed", "accel", "motor_torque", "x"]))
    ('motor_torque',)
    """
    return tuple(c for c in (*ABSENT_OK, *EXTRA_CHANNELS) if c in trace.columns)


def complete_channels(trace: pd.DataFrame) -> pd.DataFrame:
    """``trace`` with each absent core channel (:data:`ABSENT_OK`) as a column of zeros.

    A model trained without ``brake``, ``steer`` or ``yaw_rate`` sees them as constant 0
    (released pedal, straight wheel, no measured yaw), so the same kernel runs; the model
    records which were absent and its verdicts report NaN for an absent reading.

    >>> complete_channels(pd.DataFrame({"t": [0.0], "throttle": [0.1], "speed": [1.0], "accel": [0.0]})).columns.tolist()
    ['t', 'throttle', 'speed', 'accel', 'brake', 'steer', 'yaw_rate']
    """
    missing = [c for c in ABSENT_OK if c not in trace.columns]
    if not missing:
        return trace
    out = trace.copy()
    for c in missing:
        out[c] = 0.0
    return out


def sample_interval(trace: pd.DataFrame) -> float:
    """The nominal sample interval of a trace (median of ``diff(t)``), in seconds.

    >>> sample_interval(pd.DataFrame({"t": [0.0, 0.05, 0.1, 0.2]}))
    0.05
    """
    t = trace["t"].to_numpy(dtype=float)
    if len(t) < 2:
        raise InputError("a trace needs at least 2 samples to have a rate", column="t")
    return float(np.round(np.median(np.diff(t)), 9))
