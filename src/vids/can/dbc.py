"""DBC databases: opendbc's include convention, loading with cantools, checksums.

opendbc keeps some databases only as *generator sources*: a file whose head holds
lines ``CM_ "IMPORT _other.dbc";`` that stand for the whole text of the named file
(in the same folder).  opendbc's generator builds the usable database by writing the
imported files first, in order, then the importing file with its import lines
removed.  :func:`resolve_includes` does the same at load time (recursively, with a
cycle check), so vids depends on the opendbc package without copying its files.

A database is named either by a path to a ``.dbc`` file or as ``opendbc:NAME``,
where ``NAME`` is a file of ``opendbc/dbc/`` or of one of its generator folders
(``opendbc:toyota_new_mc_pt`` is ``dbc/generator/toyota/toyota_new_mc_pt.dbc``;
the suffix ``_generated`` is accepted and ignored).

Checksums are an explicit registry, :data:`CHECKSUMS`, from a family name to a
function ``(frame_id, data) -> int`` that gives the expected value of the
message's ``CHECKSUM`` signal.

Examples
--------
>>> db = load_dbc("opendbc:toyota_new_mc_pt")
>>> db.get_message_by_name("SPEED").frame_id == 0xB4
True
>>> toyota_checksum(0xB4, bytes.fromhex("000000001D0B7A5E"))
94
"""

from __future__ import annotations

import difflib
import functools
import os
import re
from pathlib import Path
from typing import Callable

from vids.errors import InputError, VidsError

#: an opendbc import line, as opendbc's generator matches it
IMPORT_LINE = re.compile(r'CM_ "IMPORT (.*?)";[ \t]*\r?\n?')
OPENDBC_PREFIX = "opendbc:"


def opendbc_dir() -> Path:
    """The ``dbc`` folder of the installed opendbc package."""
    try:
        import opendbc
    except ImportError:  # pragma: no cover - a declared dependency
        raise VidsError("the opendbc package is not installed (pip install opendbc)") from None
    return Path(opendbc.DBC_PATH)


def opendbc_names() -> list[str]:
    """Names that ``opendbc:NAME`` accepts (plain and generator-source databases).

    >>> "toyota_new_mc_pt" in opendbc_names()
    True
    """
    root = opendbc_dir()
    names = {p.stem for p in root.glob("*.dbc")}
    names |= {p.stem for p in (root / "generator").glob("*/*.dbc") if not p.name.startswith("_")}
    return sorted(names)


def find_opendbc(name: str) -> Path:
    """The file behind ``opendbc:NAME``; a :class:`VidsError` with close names if none."""
    stem = name.removesuffix(".dbc").removesuffix("_generated")
    root = opendbc_dir()
    candidates = [root / f"{stem}.dbc", *sorted((root / "generator").glob(f"*/{stem}.dbc"))]
    for path in candidates:
        if path.is_file():
            return path
    near = difflib.get_close_matches(stem, opendbc_names(), n=3, cutoff=0.6)
    hint = f" (did you mean {', '.join(near)}?)" if near else ""
    raise VidsError(f"opendbc has no database {name!r}{hint}")


def resolve_includes(path: str | os.PathLike, _stack: tuple[Path, ...] = ()) -> str:
    """The text of a DBC file with every ``CM_ "IMPORT x.dbc";`` line expanded.

    The imported files come first, in the order of their import lines, then the
    importing file with the import lines removed (opendbc's generator order).
    Imported files are looked up beside the importing file; imports inside imported
    files are expanded too.

    Raises
    ------
    vids.errors.InputError
        If a file or an imported file is missing, or the imports form a cycle.
    """
    p = Path(path).resolve()
    if p in _stack:
        chain = " -> ".join(q.name for q in (*_stack, p))
        raise InputError(f"DBC imports form a cycle: {chain}", file=str(path))
    try:
        text = p.read_text(encoding="utf-8", errors="replace")
    except FileNotFoundError:
        where = f" (imported by {_stack[-1].name})" if _stack else ""
        raise InputError(f"no such DBC file{where}", file=str(path)) from None
    parts = []
    for name in IMPORT_LINE.findall(text):
        parts.append(f'\nCM_ "vids: imported {name} starts here";\n')
        parts.append(resolve_includes(p.parent / name, (*_stack, p)))
    parts.append(f'\nCM_ "vids: {p.name} starts here";\n')
    parts.append(IMPORT_LINE.sub("", text))
    return "".join(parts)


def dbc_path(spec: str | os.PathLike) -> Path:
    """The file that a DBC spec (``opendbc:NAME`` or a path) names."""
    text = str(spec)
    if text.startswith(OPENDBC_PREFIX):
        return find_opendbc(text[len(OPENDBC_PREFIX):])
    p = Path(text)
    if not p.is_file():
        raise InputError("no such DBC file", file=text)
    return p


@functools.lru_cache(maxsize=16)
def _load_cached(path: str, mtime: float):
    import cantools

    text = resolve_includes(path)
    try:
        return cantools.database.load_string(text, database_format="dbc", strict=False)
    except Exception as exc:  # cantools raises its own ParseError and others
        raise InputError(f"not a readable DBC database ({type(exc).__name__}: {str(exc)[:100]})", file=path) from None


def load_dbc(spec: str | os.PathLike):
    """Load a DBC database with cantools (``strict=False``), imports resolved.

    Parameters
    ----------
    spec : str or path
        ``opendbc:NAME`` or a path to a ``.dbc`` file.

    Returns
    -------
    cantools.database.can.Database
        Cached per file and modification time, so reloading is free.
    """
    p = dbc_path(spec)
    return _load_cached(str(p), p.stat().st_mtime)


def toyota_checksum(frame_id: int, data: bytes) -> int:
    """Toyota's message checksum: the byte sum of the frame.

    The sum of the data length, the bytes of the identifier and every data byte but
    the last, modulo 256; it is carried in the last byte (signal ``CHECKSUM``).

    >>> data = bytes.fromhex("0014DF14BBCA3A91")
    >>> toyota_checksum(0x2C1, data) == data[-1]
    True
    """
    total = len(data)
    ident = int(frame_id)
    while ident:
        total += ident & 0xFF
        ident >>= 8
    total += sum(data[:-1])
    return total & 0xFF


#: checksum family -> ``(frame_id, data) -> expected CHECKSUM value``
CHECKSUMS: dict[str, Callable[[int, bytes], int]] = {
    "toyota": toyota_checksum,
}
