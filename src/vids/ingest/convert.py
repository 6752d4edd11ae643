"""From a decoded-signal log and a mapping to a validated trace.

Steps: read the mapped columns (:mod:`vids.ingest.readers`); parse numbers (a cell that
is not one is an error naming its row); convert time to seconds and check that it is
strictly increasing; convert each channel to its unit (:mod:`vids.ingest.mapping`);
check the rate; optionally resample; validate against the trace schema.

The rate is kept as logged when it is within 5..100 Hz (docs/design.md, "Trace").  With
``rate=`` the trace is put on the uniform grid :math:`g_k = k / f` of the log's clock
(:func:`vids.can.resample.grid_time`), each grid sample holding, per column, the
latest row at or before :math:`g_k`, never a later one.  Either way ``t`` counts from
the trace's first sample; the report keeps the log-clock start.

Examples
--------
>>> grid_hold(np.array([0.0, 0.13, 0.31]), {"v": np.array([1.0, 2.0, 3.0])}, 10.0)
(array([0. , 0.1, 0.2, 0.3]), {'v': array([1., 1., 2., 2.])})
"""

from __future__ import annotations

import math
import os
import re
from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from vids.can.resample import first_index_at_or_after, grid_time
from vids.errors import InputError, VidsError
from vids.ingest.mapping import LogMapping, resolve_mapping
from vids.ingest.readers import RawLog, read_log
from vids.ingest.units import CHANNELS
from vids.trace.schema import check_time, validate_trace

#: the trace contract's rates (docs/design.md, "Trace")
MIN_RATE_HZ, MAX_RATE_HZ = 5.0, 100.0
_MISSING = {"", "nan", "NaN", "NAN", "NA", "N/A", "n/a", "null", "NULL", "None", "-"}
_COMMA_NUMBER = re.compile(r"^[+-]?\d*,\d+(?:[eE][+-]?\d+)?$")
_RATE_TOL = 1e-3


@dataclass(frozen=True)
class IngestReport:
    """What an ingest read and wrote; :meth:`summary` is the one line the CLI prints."""

    source: str
    format: str
    rows: int
    samples: int
    log_rate_hz: float
    rate_hz: float
    resampled: bool
    channels: tuple[str, ...]
    kept: tuple[str, ...]
    t_start: float
    duration: float
    clipped: dict[str, int] = field(default_factory=dict)
    sep: str | None = None
    encoding: str | None = None

    def summary(self) -> str:
        how = f"resampled to {self.rate_hz:g} Hz from {self.log_rate_hz:.4g} Hz" if self.resampled else \
            f"{self.rate_hz:.4g} Hz"
        text = (f"{self.source}: {self.rows} rows -> {self.samples} samples, {how}, "
                f"{self.duration:.6g} s from {self.t_start:.6g} s of the log's clock; channels {', '.join(self.channels)}")
        if self.kept:
            text += f"; kept {', '.join(self.kept)}"
        clipped = {c: n for c, n in self.clipped.items() if n}
        if clipped:
            text += "; clipped " + ", ".join(f"{c} {n}" for c, n in clipped.items())
        return text


@dataclass(frozen=True)
class IngestResult:
    """The validated trace and its :class:`IngestReport`."""

    trace: pd.DataFrame
    report: IngestReport


def to_numbers(values: pd.Series, raw: RawLog, name: str, decimal: str | None = None,
               strict: bool = True) -> np.ndarray | None:
    """A column as float64 (missing cells NaN); a cell that is no number is an error naming its row.

    ``decimal=None`` reads a decimal comma where the log's separator is not a comma and
    the column's numbers look so (``1,5``).  With ``strict=False`` a column that is not
    numeric gives None instead of an error.
    """
    if pd.api.types.is_bool_dtype(values.dtype):
        return values.to_numpy(dtype=float)
    if pd.api.types.is_numeric_dtype(values.dtype):
        return values.to_numpy(dtype=float, na_value=np.nan)
    text = values.astype("string").str.strip()
    missing = text.isna() | text.isin(_MISSING)
    if decimal is None and raw.sep != "," and text[~missing].head(200).str.match(_COMMA_NUMBER).any():
        decimal = ","
    if decimal == ",":
        text = text.str.replace(",", ".", regex=False)
    numbers = pd.to_numeric(text.where(~missing), errors="coerce")
    bad = numbers.isna() & ~missing
    if bad.any():
        if not strict:
            return None
        i = int(np.flatnonzero(bad.to_numpy())[0])
        raise InputError(f"not a number: {str(values.iloc[i])[:40]!r}", file=raw.source,
                         column=raw.headers.get(name, name), row=int(raw.rows[i]))
    return numbers.to_numpy(dtype=float, na_value=np.nan)


def _time(raw: RawLog, mapping: LogMapping) -> tuple[np.ndarray, str]:
    """Seconds on the log's clock, and the name of the time column for messages."""
    if raw.time is not None:
        return raw.time.astype(float), "time (MF4 master)"
    ts = mapping.time
    name = ts.column
    column = raw.headers[name]
    values = raw.columns[name]
    is_dt = pd.api.types.is_datetime64_any_dtype(values.dtype)
    if ts.is_datetime or is_dt:
        if not is_dt:
            if pd.api.types.is_numeric_dtype(values.dtype):
                raise InputError("numbers, not date-times: give the time unit (s, ms, ...) instead of datetime",
                                 file=raw.source, column=column)
            stamps = pd.to_datetime(values.astype("string").str.strip(), errors="coerce", format="mixed")
        else:
            stamps = values
        if stamps.isna().any():
            i = int(np.flatnonzero(stamps.isna().to_numpy())[0])
            raise InputError(f"not a date-time: {str(values.iloc[i])[:40]!r}", file=raw.source, column=column,
                             row=int(raw.rows[i]))
        return ((stamps - stamps.iloc[0]).dt.total_seconds()).to_numpy(dtype=float), column
    try:
        factor = ts.factor(raw.units.get(name))
    except ValueError as exc:
        raise InputError(f"{exc}; state unit = ... in the mapping's [t]", file=raw.source, column=column) from None
    t = to_numbers(values, raw, name, mapping.reader.decimal) * factor
    return t, column


def check_increasing(t: np.ndarray, raw: RawLog, column: str) -> None:
    """Every time present, finite and later than the one before; else an error naming the row."""
    bad = ~np.isfinite(t)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise InputError("missing or infinite time", file=raw.source, column=column, row=int(raw.rows[i]))
    dt = np.diff(t)
    stop = dt <= 0
    if stop.any():
        i = int(np.flatnonzero(stop)[0])
        what = (f"duplicated time {float(t[i + 1])!r} s (same as row {int(raw.rows[i])})" if dt[i] == 0
                else f"time goes backwards ({float(t[i])!r} -> {float(t[i + 1])!r} s)")
        raise InputError(f"{what}; the time must be strictly increasing", file=raw.source, column=column,
                         row=int(raw.rows[i + 1]))


def check_rate(rate_hz) -> float:
    """An output rate in Hz within the trace contract's 5..100 Hz; :class:`VidsError` otherwise."""
    try:
        rate = float(rate_hz)
    except (TypeError, ValueError):
        raise VidsError(f"--rate must be a number of Hz, not {rate_hz!r}") from None
    if not (math.isfinite(rate) and MIN_RATE_HZ <= rate <= MAX_RATE_HZ):
        raise VidsError(f"--rate must be within {MIN_RATE_HZ:g}..{MAX_RATE_HZ:g} Hz (a trace's rates), not {rate_hz!r}")
    return rate


def grid_hold(t: np.ndarray, columns: dict[str, np.ndarray], rate_hz: float):
    """``(grid, held)``: grid times :math:`g_k \\in [t_0, t_{-1}]` and, per column, the value of the
    latest row at or before each (zero-order hold); ``grid`` counts from its first time."""
    k0 = first_index_at_or_after(float(t[0]), rate_hz)
    k1 = math.floor(float(t[-1]) * rate_hz) + 1
    while grid_time(k1, rate_hz) > t[-1]:
        k1 -= 1
    ks = np.arange(k0, k1 + 1)
    g = np.array([grid_time(int(k), rate_hz) for k in ks], dtype=float)
    idx = np.searchsorted(t, g, side="right") - 1  # t[idx] <= g < t[idx + 1]
    held = {name: np.asarray(values)[idx] for name, values in columns.items()}
    return (ks - k0) / rate_hz, held


def ingest_log(path: str | os.PathLike, mapping: str | os.PathLike | LogMapping,
               rate: float | None = None, progress: bool = False) -> IngestResult:
    """Read a decoded-signal log through a mapping into a validated trace.

    Parameters
    ----------
    path : path-like
        CSV (any separator and encoding, ``.gz`` too), Parquet or MF4.
    mapping : str, path-like or LogMapping
        A built-in mapping name (:func:`vids.ingest.builtin_mappings`), a TOML file, or
        a parsed mapping.
    rate : float, optional
        Resample onto a uniform grid of this rate (Hz) by zero-order hold.  Without
        it the log's own rate is kept, and must be within 5..100 Hz.
    progress : bool
        Show a progress bar while reading (CSV rows, MF4 channels) when stderr is a
        terminal; nothing otherwise.

    Raises
    ------
    vids.errors.InputError
        One line naming the file, the column and the row of the first problem.
    """
    m = resolve_mapping(mapping)
    if rate is not None:
        rate = check_rate(rate)
    src = str(path)
    wanted = [(s.column, s.channel) for s in m.sources] + [(col, f"the kept column {name}") for name, col in m.keep]
    raw = read_log(path, _unique(wanted), m.reader, time=None if m.time is None else m.time.column,
                   progress=progress)
    t, t_column = _time(raw, m)
    check_increasing(t, raw, t_column)
    channels, clipped = {}, {}
    for s in sorted(m.sources, key=lambda s: CHANNELS.index(s.channel)):
        try:
            factor = s.factor(raw.units.get(s.column))
        except ValueError as exc:
            raise InputError(str(exc), file=m.name or src, column=s.channel) from None
        v = s.sign * factor * to_numbers(raw.columns[s.column], raw, s.column, m.reader.decimal) + s.offset
        if s.clip is not None:
            with np.errstate(invalid="ignore"):
                clipped[s.channel] = int(((v < s.clip[0]) | (v > s.clip[1])).sum())
            v = np.clip(v, *s.clip)
        channels[s.channel] = v
    for name, column in m.keep:
        values = raw.columns[column]
        numbers = to_numbers(values, raw, column, m.reader.decimal, strict=False)
        channels[name] = numbers if numbers is not None else values.to_numpy()
    log_rate = _log_rate(t, raw, t_column)
    if rate is None:
        if not (MIN_RATE_HZ * (1 - _RATE_TOL) <= log_rate <= MAX_RATE_HZ * (1 + _RATE_TOL)):
            raise InputError(
                f"the log's rate is {log_rate:.4g} Hz, outside {MIN_RATE_HZ:g}..{MAX_RATE_HZ:g} Hz: give --rate HZ to "
                f"resample, or check the time unit ({_unit_text(m)})", file=src, column=t_column)
        _check_regular(t, raw, t_column)
        trace_t, table = t - t[0], channels
    else:
        trace_t, table = grid_hold(t, channels, rate)
    trace = pd.DataFrame({"t": trace_t, **table})
    trace = _validate(trace, raw, m, resampled=rate is not None)
    report = IngestReport(
        source=src, format=raw.format, rows=len(raw), samples=len(trace), log_rate_hz=log_rate,
        rate_hz=log_rate if rate is None else rate, resampled=rate is not None,
        channels=tuple(c for c in CHANNELS if c in channels), kept=tuple(n for n, _ in m.keep),
        t_start=float(t[0]), duration=float(trace_t[-1] - trace_t[0]) if len(trace_t) else 0.0,
        clipped=clipped, sep=raw.sep, encoding=raw.encoding,
    )
    return IngestResult(trace, report)


def _unique(wanted: list[tuple[str, str]]) -> list[tuple[str, str]]:
    seen, out = set(), []
    for name, purpose in wanted:
        if name not in seen:
            seen.add(name)
            out.append((name, purpose))
    return out


def _unit_text(m: LogMapping) -> str:
    if m.time is None:
        return "MF4 master time, s"
    if m.time.scale is not None:
        return f"scale {m.time.scale:g}"
    return f"the mapping says {m.time.unit}" if m.time.unit else "read as s, or the header's unit"


def _log_rate(t: np.ndarray, raw: RawLog, column: str) -> float:
    if len(t) < 2:
        raise InputError("a log needs at least 2 rows to have a rate", file=raw.source, column=column)
    return 1.0 / float(np.median(np.diff(t)))


def _check_regular(t: np.ndarray, raw: RawLog, column: str) -> None:
    try:
        check_time(t, raw.source)
    except InputError as exc:
        row = exc.row if exc.row is None else int(raw.rows[exc.row - 1])
        raise InputError(f"{exc.message}; give --rate HZ to resample onto a uniform grid", file=raw.source,
                         column=column, row=row) from None


def _validate(trace: pd.DataFrame, raw: RawLog, m: LogMapping, resampled: bool) -> pd.DataFrame:
    """The schema's check, its errors put back on the log's column and row."""
    try:
        return validate_trace(trace, source=raw.source)
    except InputError as exc:
        source = m.source(exc.column) if exc.column else None
        if source is None:
            raise
        row = exc.row
        note = f" (trace column {exc.column})"
        if row is not None and not resampled:
            row = int(raw.rows[row - 1])
        elif row is not None:
            note = f" (trace column {exc.column}, row of the resampled trace)"
        raise InputError(exc.message + note, file=raw.source, column=raw.headers.get(source.column, source.column),
                         row=row) from None
