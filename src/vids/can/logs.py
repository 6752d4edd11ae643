"""Reading CAN log files with python-can, format chosen by the file's suffix.

Supported: ``candump -L`` text (``.log``), Vector ASC (``.asc``) and BLF
(``.blf``), PEAK TRC (``.trc``), python-can's CSV (``.csv``) and SQLite (``.db``),
each optionally gzip-compressed (``.log.gz``), and ASAM MF4 (``.mf4``) when the
optional ``asammdf`` package is installed (``pip install 'vids[mf4]'``).

Examples
--------
>>> from vids.can.rav4 import RAV4_LOG
>>> frame = next(iter(read_frames(RAV4_LOG)))
>>> hex(frame.arbitration_id), frame.channel
('0x260', 'can0')
"""

from __future__ import annotations

import importlib.util
import os
from pathlib import Path
from typing import Iterator

from vids.errors import InputError, VidsError

#: suffix -> format name, for messages and --help
FORMATS = {
    ".log": "candump -L",
    ".asc": "Vector ASC",
    ".blf": "Vector BLF",
    ".trc": "PEAK TRC",
    ".csv": "python-can CSV",
    ".db": "python-can SQLite",
    ".mf4": "ASAM MF4, needs asammdf",
}


def log_format(path: str | os.PathLike) -> str:
    """The format suffix of a log (``.log``, ``.asc``, ...), ``.gz`` looked through.

    >>> log_format("drive.log.gz"), log_format("x.BLF")
    ('.log', '.blf')
    """
    suffixes = [s.lower() for s in Path(path).suffixes]
    if suffixes and suffixes[-1] == ".gz":
        suffixes = suffixes[:-1]
    suffix = suffixes[-1] if suffixes else ""
    if suffix not in FORMATS:
        known = ", ".join(f"{k} ({v})" for k, v in FORMATS.items())
        raise InputError(f"unknown CAN log format {suffix or '(no suffix)'!r}; known: {known}, optionally .gz", file=str(path))
    return suffix


def read_frames(path: str | os.PathLike) -> Iterator:
    """The :class:`can.Message` frames of a log file, in file order (an iterator).

    The file is checked and opened at once; records are read as they are iterated.

    Raises
    ------
    vids.errors.InputError
        Missing file, unknown format, or a malformed record (naming the frame
        number after which reading failed).
    vids.errors.VidsError
        An MF4 file while the optional ``asammdf`` package is missing.
    """
    import can

    from vids.trace import require_file

    p = Path(path)
    suffix = log_format(p)
    src = require_file(p, "CAN log")
    if suffix == ".mf4":
        if importlib.util.find_spec("asammdf") is None:
            raise VidsError(f"{src}: reading MF4 needs the optional asammdf package: pip install 'vids[mf4]'")
        if p.suffix.lower() == ".gz":
            raise InputError("gzip-compressed MF4 is not supported; decompress it first", file=src)
    try:
        reader = can.LogReader(src)
    except Exception as exc:
        raise InputError(f"cannot open as {FORMATS[suffix]} ({type(exc).__name__}: {str(exc)[:100]})", file=src) from None
    return _frames(reader, src, suffix)


def _frames(reader, src: str, suffix: str) -> Iterator:
    count = 0
    try:
        with reader:
            for msg in reader:
                count += 1
                yield msg
    except UnicodeDecodeError as exc:
        line = _first_bad_text_line(src)
        raise InputError(
            f"not UTF-8 text in a {FORMATS[suffix]} log ({exc.reason}; byte {exc.object[exc.start]:#04x})",
            file=src,
            row=line,
        ) from None
    except (ValueError, IndexError, KeyError, EOFError, OSError) as exc:
        raise InputError(
            f"malformed {FORMATS[suffix]} record after frame {count} ({type(exc).__name__}: {str(exc)[:100]})",
            file=src,
            row=count + 1,
        ) from None


def _first_bad_text_line(src: str) -> int | None:
    """The 1-based line of the first byte that is not UTF-8 (python-can decodes in blocks, so its
    error does not say); ``None`` when it cannot be found."""
    import codecs
    import gzip

    opener = gzip.open if src.lower().endswith(".gz") else open
    decoder = codecs.getincrementaldecoder("utf-8")()
    line = 1
    try:
        with opener(src, "rb") as fh:
            while block := fh.read(1 << 16):
                try:
                    decoder.decode(block)
                except UnicodeDecodeError as exc:
                    return line + block[: exc.start].count(b"\n")
                line += block.count(b"\n")
    except (OSError, EOFError):
        return None
    return None
