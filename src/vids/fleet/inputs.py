"""What a fleet run reads: the vehicles (trace files) and where each one's model comes from.

A vehicle is a trace file; its name is the file's stem.  Inputs are trace files or
directories of them (the ``.csv``, ``.parquet`` and ``.pq`` files directly inside,
in name order; hidden files skipped).  The model is one file for every vehicle, or a
directory of ``<vehicle>.vids`` files, one per vehicle.

Examples
--------
>>> import tempfile, pathlib
>>> d = pathlib.Path(tempfile.mkdtemp())
>>> for name in ("b.csv", "a.parquet", "notes.md", ".hidden.csv"):
...     _ = (d / name).write_text("")
>>> [v.name for v in vehicles([str(d)])]
['a', 'b']
"""

from __future__ import annotations

import csv
import os
import threading
from dataclasses import dataclass
from pathlib import Path

from vids.errors import ModelFileError, SpecError

#: the trace files a directory input contributes (a named file may be any trace format)
DIRECTORY_SUFFIXES = (".csv", ".parquet", ".pq")
#: the file name of a vehicle's own model in a model directory
MODEL_SUFFIX = ".vids"


@dataclass(frozen=True)
class Vehicle:
    """One vehicle of the fleet: its ``name`` (the trace file's stem) and the ``trace`` path."""

    name: str
    trace: str


def vehicles(inputs) -> list[Vehicle]:
    """The vehicles of ``inputs`` (trace files or directories), in the order given.

    A named file that does not exist is still a vehicle (its run reports "no such file");
    a directory without trace files, or two traces with the same stem, is a
    :class:`~vids.errors.SpecError`.
    """
    found: list[Vehicle] = []
    for item in inputs:
        p = Path(item)
        if p.is_dir():
            files = sorted(f for f in p.iterdir()
                           if f.suffix.lower() in DIRECTORY_SUFFIXES and not f.name.startswith(".") and f.is_file())
            if not files:
                raise SpecError(f"{p}: no trace files ({', '.join(DIRECTORY_SUFFIXES)}) in this directory")
            found += [Vehicle(f.stem, os.path.abspath(f)) for f in files]
        else:
            found.append(Vehicle(p.stem, os.path.abspath(p)))
    if not found:
        raise SpecError("no input traces")
    seen: dict[str, str] = {}
    for v in found:
        if v.name in seen:
            raise SpecError(f"two traces name the same vehicle {v.name!r}: {seen[v.name]} and {v.trace}; "
                            "a vehicle's name is its trace file's stem")
        seen[v.name] = v.trace
    return found


@dataclass(frozen=True)
class ModelSource:
    """Where the vehicles' models are: one model ``path`` for all, or (``per_vehicle``) a directory
    holding ``<vehicle>.vids`` for each."""

    path: str
    per_vehicle: bool

    @classmethod
    def of(cls, path) -> "ModelSource":
        p = Path(path)
        if not p.exists():
            raise ModelFileError(f"{p}: no such model file or directory")
        return cls(os.path.abspath(p), p.is_dir())

    def path_for(self, vehicle: str) -> str:
        return os.path.join(self.path, vehicle + MODEL_SUFFIX) if self.per_vehicle else self.path

    def load(self, vehicle: str):
        """The model of ``vehicle``; a missing or broken one is a :class:`~vids.errors.VidsError`."""
        path = self.path_for(vehicle)
        if self.per_vehicle and not os.path.isfile(path):
            raise ModelFileError(f"{path}: no model for vehicle {vehicle!r} in the model directory")
        return _load_cached(path)


_CACHE: dict = {}
#: the batch's traces are prepared on several threads: one loads a model while the others wait for it
_CACHE_LOCK = threading.Lock()


def _load_cached(path: str):
    """:func:`~vids.pipeline.modelfile.load_model`, remembering the last few files (a worker
    process runs many batches with the same model)."""
    from vids.pipeline.modelfile import load_model

    try:
        st = os.stat(path)
    except OSError as exc:
        raise ModelFileError(f"{path}: cannot read ({exc.strerror})") from None
    key = (path, st.st_mtime_ns, st.st_size)
    with _CACHE_LOCK:
        model = _CACHE.get(key)
        if model is None:
            model = load_model(path)
            if len(_CACHE) >= 4:
                _CACHE.pop(next(iter(_CACHE)))
            _CACHE[key] = model
    return model


def has_column(path: str, column: str) -> bool:
    """Whether the trace file's header names ``column`` (False when it cannot be read: the
    vehicle's own run reports that)."""
    try:
        if Path(path).suffix.lower() in (".parquet", ".pq"):
            import pyarrow.parquet as pq

            return column in pq.read_schema(path).names
        with open(path, encoding="utf-8-sig", errors="replace", newline="") as fh:
            header = next(csv.reader([fh.readline()]), [])
        return column in (h.strip() for h in header)
    except Exception:  # noqa: BLE001 - any unreadable file: its run gives the error
        return False

