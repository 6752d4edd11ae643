"""Reading decoded-signal logs: CSV (any separator and encoding, gzip too), Parquet, MF4.

A reader returns the requested columns of a log as a :class:`RawLog`, each as it was
stored (text for CSV, numbers for Parquet and MF4), with the data-row number of every
row (row 1 is the first line after the header; blank lines count, so a row number is
a line number less the header's) and the unit each column's header states.

Header quirks are looked through: stray and doubled spaces, a byte-order mark, case,
and a unit in brackets (``Velocity [km/h]`` also answers to ``Velocity``).  A
requested column the log lacks is an error that names the closest header.

Separators are sniffed from the header and the first lines (``,`` ``;`` tab ``|``);
encodings are detected (a BOM, else UTF-8, else cp1252, else latin-1) unless the
mapping states them.  Gzip is recognised by its magic bytes, whatever the suffix.

MF4 (through asammdf): columns are channel names; time is their master time in
seconds.  Channels of different rates are put on the time base of the fastest one,
each holding its latest sample at or before that time (never a later one).

Examples
--------
>>> match_column("velocity", ["Time [s]", "Velocity [km/h]"], "log.csv", "speed")
'Velocity [km/h]'
>>> match_column("Velocty [km/h]", ["Time [s]", "Velocity [km/h]"], "log.csv", "speed")
Traceback (most recent call last):
...
vids.errors.InputError: log.csv: column 'Velocty [km/h]': no such column in the log (closest: 'Velocity [km/h]'); the mapping feeds speed from it
"""

from __future__ import annotations

import codecs
import csv
import difflib
import gzip
import io
import itertools
import logging
import operator
import os
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from vids.errors import InputError, VidsError
from vids.ingest.mapping import ReaderOptions
from vids.progress import bar_enabled, progress_bar

CANDIDATE_SEPS = (",", ";", "\t", "|")
FORMATS = {"csv": "CSV text (any separator, encoding; .gz too)", "parquet": "Parquet", "mf4": "ASAM MF4 (asammdf)"}
_SUFFIXES = {".csv": "csv", ".txt": "csv", ".tsv": "csv", ".dat": "csv", ".parquet": "parquet", ".pq": "parquet",
             ".mf4": "mf4", ".mdf": "mf4"}
_UNIT = re.compile(r"^(?P<name>.*?)\s*[\[(](?P<unit>[^\[\]()]*)[\])]$")
_SNIFF_LINES = 20
#: CSV rows read between two updates of the progress bar
BAR_ROWS = 1 << 16


@dataclass
class RawLog:
    """Requested columns of a log, as stored, keyed by the name the mapping asked for."""

    source: str
    format: str
    columns: dict[str, pd.Series]
    rows: np.ndarray
    headers: dict[str, str] = field(default_factory=dict)  # requested name -> the header it matched
    units: dict[str, str] = field(default_factory=dict)  # requested name -> unit stated by the log
    time: np.ndarray | None = None  # master time in s (MF4), else None
    sep: str | None = None
    encoding: str | None = None

    def __len__(self) -> int:
        return len(self.rows)


def clean_header(name: str) -> str:
    """A header without BOM, quotes, and stray or doubled spaces.

    >>> clean_header("\\ufeff Regenerative  Braking Signal ")
    'Regenerative Braking Signal'
    """
    return " ".join(str(name).replace("\ufeff", "").strip().strip('"').split())


def split_unit(name: str) -> tuple[str, str | None]:
    """``("Velocity", "km/h")`` from ``"Velocity [km/h]"``; ``(name, None)`` without brackets.

    >>> split_unit("Longitudinal Acceleration [m/s^2]"), split_unit("Torque (Nm)"), split_unit("Gear")
    (('Longitudinal Acceleration', 'm/s^2'), ('Torque', 'Nm'), ('Gear', None))
    """
    m = _UNIT.match(clean_header(name))
    if not m or not m.group("name"):
        return clean_header(name), None
    return m.group("name"), m.group("unit").strip() or None


def match_column(wanted: str, headers, source: str, purpose: str) -> str:
    """The header that ``wanted`` names: exactly, then ignoring case and spaces, then ignoring a
    bracketed unit; an :class:`InputError` naming the closest header when none matches."""
    headers = list(headers)
    clean = {h: clean_header(h) for h in headers}
    target = clean_header(wanted)
    for key in (lambda h: h, str.casefold, lambda h: split_unit(h)[0].casefold()):
        want = key(target)
        found = [h for h in headers if key(clean[h]) == want]
        if len(found) == 1:
            return found[0]
        if len(found) > 1:
            raise InputError(f"ambiguous: matches {', '.join(map(repr, found))}; name one exactly",
                             file=source, column=wanted)
    near = difflib.get_close_matches(target, [clean[h] for h in headers], n=1, cutoff=0.5)
    if not near:
        near = difflib.get_close_matches(split_unit(target)[0].casefold(),
                                         [split_unit(clean[h])[0].casefold() for h in headers], n=1, cutoff=0.5)
        near = [clean[h] for h in headers if split_unit(clean[h])[0].casefold() in near][:1]
    more = ", ..." if len(headers) > 8 else ""
    hint = f" (closest: {near[0]!r})" if near else f"; the log has {', '.join(map(repr, headers[:8]))}{more}"
    raise InputError(f"no such column in the log{hint}; the mapping feeds {purpose} from it", file=source,
                     column=wanted)


def log_format(path: Path, head: bytes) -> str:
    """``csv``, ``parquet`` or ``mf4``: by magic bytes, else by suffix (``.gz`` looked through)."""
    if head.startswith(b"PAR1"):
        return "parquet"
    if head.startswith(b"MDF "):
        return "mf4"
    suffixes = [s.lower() for s in path.suffixes]
    if suffixes and suffixes[-1] == ".gz":
        suffixes = suffixes[:-1]
    return _SUFFIXES.get(suffixes[-1] if suffixes else "", "csv")


def _read_bytes(p: Path, src: str) -> bytes:
    try:
        raw = p.read_bytes()
    except OSError as exc:
        raise InputError(f"cannot read ({exc.strerror})", file=src) from None
    if raw[:2] == b"\x1f\x8b":
        try:
            raw = gzip.decompress(raw)
        except (OSError, EOFError, gzip.BadGzipFile) as exc:
            raise InputError(f"broken gzip data ({exc})", file=src) from None
    if not raw:
        raise InputError("empty file", file=src)
    return raw


def read_log(path: str | os.PathLike, wanted: list[tuple[str, str]], options: ReaderOptions = ReaderOptions(),
             time: str | None = None, progress: bool = False) -> RawLog:
    """Read the ``wanted`` columns (``(log column, what it feeds)`` pairs) of a log file.

    ``time`` names the time column, read first; an MF4 file uses its master time instead
    (``RawLog.time``), and needs none.  ``progress`` shows a bar (CSV rows, MF4
    channels) on stderr when it is a terminal (:mod:`vids.progress`).

    Raises
    ------
    vids.errors.InputError
        Missing or unreadable file, undecodable text, a line with the wrong number of
        fields, a missing column (naming the closest header).
    """
    from vids.trace import require_file

    p = Path(path)
    src = require_file(p, "log file")
    raw = _read_bytes(p, src)
    kind = log_format(p, raw[:8])
    if kind == "mf4":
        if p.suffix.lower() == ".gz":
            raise InputError("gzip-compressed MF4 is not supported; decompress it first", file=src)
        return _read_mf4(src, wanted, progress)
    if time is None:
        raise InputError("the mapping names no time column: add [t] with column = ...", file=src)
    wanted = [(time, "t")] + [w for w in wanted if w[0] != time]
    if kind == "parquet":
        return _read_parquet(raw, src, wanted)
    return _read_csv(raw, src, wanted, options, progress)


def chunks(items, size: int):
    """``items`` in lists of ``size`` (the last one shorter).

    >>> list(chunks(range(5), 2))
    [[0, 1], [2, 3], [4]]
    """
    it = iter(items)
    while chunk := list(itertools.islice(it, size)):
        yield chunk


def decode_text(raw: bytes, src: str, encoding: str | None) -> tuple[str, str]:
    """``(text, encoding)``: the stated encoding, else a BOM's, else UTF-8, cp1252, latin-1."""
    if encoding is None:
        if raw.startswith(codecs.BOM_UTF8):
            encoding = "utf-8-sig"
        elif raw.startswith((codecs.BOM_UTF16_LE, codecs.BOM_UTF16_BE)):
            encoding = "utf-16"
        else:
            for guess in ("utf-8", "cp1252", "latin-1"):
                try:
                    return raw.decode(guess), guess
                except UnicodeDecodeError:
                    continue
    try:
        text = raw.decode(encoding)
    except UnicodeDecodeError as exc:
        line = raw[: exc.start].count(b"\n")
        raise InputError(f"not {encoding} text (byte {raw[exc.start]:#04x} at offset {exc.start})", file=src,
                         row=line or None) from None
    return text.lstrip("\ufeff"), encoding


def sniff_sep(lines: list[str]) -> str:
    """The separator that splits the header and the next lines into the same number (> 1) of fields.

    >>> sniff_sep(["a;b;c", "1,5;2,5;3", "2;3;4"]), sniff_sep(["a\\tb", "1\\t2"]), sniff_sep(["x"])
    (';', '\\t', ',')
    """
    best, score = ",", (False, 1)
    for sep in CANDIDATE_SEPS:
        counts = [len(r) for r in csv.reader(lines, delimiter=sep) if r]
        if not counts or counts[0] < 2:
            continue
        consistent = all(c in (counts[0], counts[0] + 1) for c in counts[1:])
        if (consistent, counts[0]) > score:
            best, score = sep, (consistent, counts[0])
    return best


def _read_csv(raw: bytes, src: str, wanted: list[tuple[str, str]], options: ReaderOptions,
              progress: bool = False) -> RawLog:
    if b"\x00" in raw[:65536] and not raw.startswith((codecs.BOM_UTF16_LE, codecs.BOM_UTF16_BE)):
        raise InputError("binary data in a text log (NUL byte); not a CSV file", file=src)
    text, encoding = decode_text(raw, src, options.encoding)
    lines = text.splitlines()
    skip = options.skip_rows
    body = lines[skip:]
    if not body or not body[0].strip():
        raise InputError("no header row" + (f" after the {skip} skipped lines" if skip else ""), file=src)
    sep = options.sep or sniff_sep([ln for ln in body[: _SNIFF_LINES + 1] if ln.strip()])
    reader = csv.reader(body, delimiter=sep)
    header = [clean_header(h) for h in next(reader)]
    width = len(header)
    names = [match_column(name, header, src, purpose) for name, purpose in wanted]
    index = [header.index(h) for h in names]
    pick = operator.itemgetter(*index) if index else (lambda r: ())
    picked, rows = [], []
    with progress_bar(len(body) - 1, f"reading {Path(src).name}", bar_enabled(progress), unit="row") as bar:
        for chunk in chunks(enumerate(reader, start=1), BAR_ROWS):
            for i, record in chunk:
                n = len(record)
                if n != width:
                    if n == 0 or (n == 1 and not record[0].strip()):
                        continue  # a blank line
                    trailing = n == width + 1 and record[-1] == "" or n == width - 1 and header[-1] == ""
                    if not trailing:
                        raise InputError(f"{n} fields where the header has {width} (separator {sep!r}; truncated "
                                         "or malformed line)", file=src, row=i)
                values = pick(record)
                picked.append(values if len(index) != 1 else (values,))
                rows.append(i)
            bar.update(len(chunk))
    if not rows:
        raise InputError("no data rows after the header", file=src)
    columns = list(zip(*picked)) if picked else [()] * len(index)
    table = {name: pd.Series(col, dtype=object) for (name, _), col in zip(wanted, columns)}
    return RawLog(source=src, format="csv", columns=table, rows=np.asarray(rows),
                  headers={w: h for (w, _), h in zip(wanted, names)},
                  units={w: u for (w, _), h in zip(wanted, names) if (u := split_unit(h)[1])},
                  sep=sep, encoding=encoding)


def _read_parquet(raw: bytes, src: str, wanted: list[tuple[str, str]]) -> RawLog:
    import pyarrow.parquet as pq

    try:
        table = pq.read_table(io.BytesIO(raw))
    except Exception as exc:  # pyarrow raises many types for broken files
        raise InputError(f"not a readable Parquet file ({type(exc).__name__}: {str(exc)[:80]})", file=src) from None
    header = [str(c) for c in table.column_names]
    names = [match_column(name, header, src, purpose) for name, purpose in wanted]
    columns = {}
    for (name, _), h in zip(wanted, names):
        col = table.column(header.index(h))
        columns[name] = col.to_pandas().reset_index(drop=True)
    if table.num_rows == 0:
        raise InputError("no data rows", file=src)
    return RawLog(source=src, format="parquet", columns=columns, rows=np.arange(1, table.num_rows + 1),
                  headers={w: h for (w, _), h in zip(wanted, names)},
                  units={w: u for (w, _), h in zip(wanted, names) if (u := split_unit(h)[1])})


def _read_mf4(src: str, wanted: list[tuple[str, str]], progress: bool = False) -> RawLog:
    try:
        from asammdf import MDF
    except ImportError:  # pragma: no cover - asammdf is a dependency
        raise VidsError(f"{src}: reading MF4 needs the asammdf package: pip install 'asammdf>=7.4,<9'") from None
    logging.getLogger("asammdf").setLevel(logging.CRITICAL)
    try:
        mdf = MDF(src)
    except Exception as exc:  # asammdf raises many types for broken files
        raise InputError(f"not a readable MF4 file ({type(exc).__name__}: {str(exc)[:80]})", file=src) from None
    try:
        masters = {(g, i) for g, i in getattr(mdf, "masters_db", {}).items()}
        where = {}
        for name, places in mdf.channels_db.items():
            for place in places:
                if tuple(place) not in masters:
                    where.setdefault(str(name), tuple(place))
                    break
        names = [match_column(name, list(where), src, purpose) for name, purpose in wanted]
        signals = []
        with progress_bar(len(names), f"reading {Path(src).name}", bar_enabled(progress), unit="channel") as bar:
            for (name, _), h in zip(wanted, names):
                group, index = where[h]
                sig = mdf.get(h, group=group, index=index)
                if sig.samples.ndim != 1:
                    raise InputError("not a scalar channel (array or structure samples)", file=src, column=name)
                signals.append(sig)
                bar.update(1)
    finally:
        mdf.close()
    if not signals:
        raise InputError("no channels requested", file=src)
    base = max(signals, key=lambda s: len(s.timestamps)).timestamps.astype(float)
    if len(base) == 0:
        raise InputError("the channels hold no samples", file=src)
    columns, units = {}, {}
    for (name, _), sig in zip(wanted, signals):
        ts = sig.timestamps.astype(float)
        values = sig.samples
        if values.dtype.kind == "S":
            values = np.char.decode(values, "latin-1")
        if len(ts) == len(base) and np.array_equal(ts, base):
            columns[name] = pd.Series(values)
        else:  # latest sample at or before each base time; missing before the channel's first
            idx = np.searchsorted(ts, base, side="right") - 1
            held = pd.Series(values[np.maximum(idx, 0)])
            if values.dtype.kind in "fiub":
                held = held.astype(float)
            held[idx < 0] = np.nan if values.dtype.kind in "fiub" else None
            columns[name] = held
        if sig.unit:
            units[name] = str(sig.unit)
    return RawLog(source=src, format="mf4", columns=columns, rows=np.arange(1, len(base) + 1),
                  headers=dict(zip((w for w, _ in wanted), names)), units=units, time=base)
