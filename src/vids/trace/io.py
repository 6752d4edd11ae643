"""Reading and writing traces (CSV, Parquet), validated on read, atomic on write.

Every write goes to a temporary file in the destination's directory, is flushed
and fsynced, and is then renamed onto the final name (:func:`os.replace`), so a
crash never leaves a half-written file under the final name.
"""

from __future__ import annotations

import contextlib
import csv
import io
import os
import tempfile
from pathlib import Path
from typing import Callable, Iterator

import pandas as pd

from vids.errors import InputError
from vids.trace.schema import validate_trace

CSV_SUFFIXES = {".csv", ".txt"}
PARQUET_SUFFIXES = {".parquet", ".pq"}


def _kind(path: Path) -> str:
    suffix = path.suffix.lower()
    if suffix in CSV_SUFFIXES:
        return "csv"
    if suffix in PARQUET_SUFFIXES:
        return "parquet"
    raise InputError(f"unknown trace format {suffix!r}: use .csv or .parquet", file=str(path))


def require_file(path: str | os.PathLike, what: str) -> str:
    """``str(path)`` if it names an existing file; else an :class:`InputError` ("no such
    file", or "is a directory, not a ``what``").

    >>> require_file(".", "trace file")
    Traceback (most recent call last):
    ...
    vids.errors.InputError: .: is a directory, not a trace file
    """
    p = Path(path)
    if not p.exists():
        raise InputError("no such file", file=str(p))
    if p.is_dir():
        raise InputError(f"is a directory, not a {what}", file=str(p))
    return str(p)


def read_table(path: str | os.PathLike) -> pd.DataFrame:
    """Read a CSV or Parquet table without schema checks; format errors are InputError."""
    return _read_table(path)[0]


def _read_table(path: str | os.PathLike) -> tuple[pd.DataFrame, list[int] | None]:
    """The table and, for a CSV with blank lines between its rows, the file's data-row number of each row.

    Rows are numbered as in the file (the line after the header is row 1), so an
    error found after blank lines were skipped still points at the right line.
    """
    p = Path(path)
    kind = _kind(p)
    src = require_file(p, "trace file")
    try:
        size = p.stat().st_size
    except OSError as exc:
        raise InputError(f"cannot read ({exc.strerror})", file=src) from None
    if size == 0:
        raise InputError("empty file", file=src)
    if kind == "parquet":
        try:
            import pyarrow.parquet as pq

            return pq.read_table(p).to_pandas(), None
        except Exception as exc:  # pyarrow raises many types for broken files
            raise InputError(f"not a readable Parquet file ({type(exc).__name__}: {str(exc)[:80]})", file=src) from None
    try:
        raw = p.read_bytes()
    except OSError as exc:
        raise InputError(f"cannot read ({exc.strerror})", file=src) from None
    if b"\x00" in raw[:65536]:
        raise InputError("binary data in a CSV file (NUL byte)", file=src)
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        line = raw[: exc.start].count(b"\n")
        where = f"line {line + 1}, " if line else ""
        raise InputError(f"not UTF-8 text ({where}byte {exc.start})", file=src, row=line or None) from None
    lines = text.splitlines()
    if not lines or not lines[0].strip():
        raise InputError("empty file: no header row", file=src)
    header = next(csv.reader([lines[0]]))
    header = [h.strip() for h in header]
    seen: set[str] = set()
    for h in header:
        if h in seen:
            raise InputError("duplicated column", file=src, column=h)
        seen.add(h)
    width = len(header)
    kept, rows = [lines[0]], []
    for i, line in enumerate(lines[1:], start=1):
        if line.strip() == "":
            continue
        n = len(next(csv.reader([line])))
        if n != width:
            raise InputError(f"{n} fields where the header has {width} (truncated or malformed line)", file=src, row=i)
        kept.append(line)
        rows.append(i)
    try:
        df = pd.read_csv(io.StringIO("\n".join(kept) + "\n"), dtype=str, keep_default_na=False,
                         skip_blank_lines=False)
    except Exception as exc:
        raise InputError(f"malformed CSV ({str(exc)[:80]})", file=src) from None
    df.columns = header
    df = df.replace({"": None, "nan": None, "NaN": None, "NA": None})
    return df, (None if rows == list(range(1, len(rows) + 1)) else rows)


def read_trace(path: str | os.PathLike) -> pd.DataFrame:
    """Read and validate a trace (CSV with header, or Parquet).

    Raises :class:`vids.errors.InputError` naming file, column and row on any
    violation of the schema in docs/design.md.
    """
    table, rows = _read_table(path)
    if _kind(Path(path)) == "parquet":
        for name in table.columns:
            dtype = table[name].dtype
            if name in ("t", "throttle", "brake", "steer", "speed", "yaw_rate", "accel", "attack") and not (
                pd.api.types.is_numeric_dtype(dtype) or pd.api.types.is_bool_dtype(dtype)
            ):
                raise InputError(f"Parquet column has type {dtype}, expected a number", file=str(path), column=str(name))
    try:
        return validate_trace(table, source=str(path))
    except InputError as exc:
        if rows is None or exc.row is None or not 1 <= exc.row <= len(rows):
            raise
        raise InputError(exc.message, file=exc.file, column=exc.column, row=rows[exc.row - 1]) from None


def _new_file_mode(final: Path) -> int:
    """The permissions the final file gets: an existing file's own, else ``0o666`` less the umask."""
    try:
        return final.stat().st_mode & 0o7777
    except OSError:
        mask = os.umask(0)
        os.umask(mask)
        return 0o666 & ~mask


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; on success rename it onto ``path``.

    On any exception the temporary file is removed and ``path`` is untouched.
    The new file gets the permissions a plain ``open(path, "w")`` would give it
    (those of the file it replaces, or ``0o666`` less the umask).  A destination
    that cannot be written (a directory, a missing or read-only folder, a full
    disk) is an :class:`~vids.errors.InputError` naming it.
    """
    final = Path(path)
    if final.is_dir():
        raise InputError("is a directory; give a file name to write", file=str(final))
    try:
        final.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{final.name}.", suffix=".tmp", dir=final.parent)
        os.close(fd)
    except OSError as exc:
        raise InputError(f"cannot write here ({exc.strerror or exc})", file=str(final)) from None
    tmp_path = Path(tmp)
    try:
        try:
            yield tmp_path
            with open(tmp_path, "rb+") as fh:
                os.fsync(fh.fileno())
            os.chmod(tmp_path, _new_file_mode(final))
            os.replace(tmp_path, final)
        except OSError as exc:
            raise InputError(f"cannot write ({exc.strerror or exc})", file=str(final)) from None
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            tmp_path.unlink()
        raise


def atomic_write(path: str | os.PathLike, writer: Callable[[Path], None]) -> None:
    """Call ``writer(tmp_path)`` and move the result onto ``path`` atomically."""
    with atomic_path(path) as tmp:
        writer(tmp)


def write_table(df: pd.DataFrame, path: str | os.PathLike) -> None:
    """Write any table as CSV or Parquet (by extension), atomically."""
    kind = _kind(Path(path))
    if kind == "csv":
        # no float_format: pandas writes the shortest repr that round-trips, so t stays exact
        atomic_write(path, lambda p: df.to_csv(p, index=False))
    else:
        atomic_write(path, lambda p: df.to_parquet(p, index=False))


def write_trace(trace: pd.DataFrame, path: str | os.PathLike) -> None:
    """Validate ``trace`` and write it as CSV or Parquet (by extension), atomically."""
    write_table(validate_trace(trace, source=str(path)), path)
