"""The fleet's output: a Parquet dataset of verdict rows with a ``vehicle`` column, and a summary.

``OUTDIR/part-NNNNN.parquet`` holds batch ``NNNNN``'s vehicles (in input order),
``OUTDIR/_summary.csv`` one row per vehicle (``vehicle, trace, part, samples,
alarms, incidents, error``; incidents are runs of ``alarm == 1``).  pyarrow and
pandas skip names that start with ``_`` or ``.``, so ``pandas.read_parquet(OUTDIR)``
reads the verdicts whole; every file is written atomically
(:func:`vids.trace.atomic_path`).

Every part file has the same schema: ``vehicle`` then the union of the columns
that the run's models give (:func:`probe`: the fleet's own pipeline on a
three-sample trace), so that a dataset reader, which takes the schema of one
file, loses no column; a vehicle without one of them (a model without the Page
test among models with it, a trace without ``attack``) has nulls there.

Examples
--------
>>> incidents(np.array([0, 1, 1, 0, 1, 0, 0, 1]))
3
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow as pa

from vids.errors import InputError, SpecError

SUMMARY = "_summary.csv"
SUMMARY_COLUMNS = ("vehicle", "trace", "part", "samples", "alarms", "incidents", "error")
_PART = re.compile(r"part-\d+\.parquet")
_LEFTOVER = re.compile(r"\.(part-\d+\.parquet|_summary\.csv)\..*\.tmp")


def part_name(index: int) -> str:
    return f"part-{index:05d}.parquet"


def incidents(alarm) -> int:
    """The number of runs of consecutive alarmed samples."""
    a = np.asarray(alarm) != 0
    return int(np.count_nonzero(a[1:] & ~a[:-1]) + (1 if len(a) and a[0] else 0))


def probe(model, method: str, threshold, adapt, attack: bool) -> pa.Schema:
    """The verdict columns (as an Arrow schema) that ``model`` gives a trace with or without ``attack``."""
    from vids.fleet.verdicts import prepare, run_prepared

    dt = model.input_interval
    cols = {"t": np.arange(3) * dt, "throttle": np.zeros(3), "speed": np.zeros(3), "accel": np.zeros(3)}
    cols.update({c: np.zeros(3) for c in model.channels})
    if model.response_column is not None:  # a torque-driven response model needs its column
        cols[model.response_column] = np.zeros(3)
    if attack:
        cols["attack"] = np.zeros(3, dtype=np.int8)
    [table] = run_prepared([prepare(model, pd.DataFrame(cols), "(probe)", method, threshold, adapt)], method)
    return pa.Schema.from_pandas(table, preserve_index=False).remove_metadata()


def merge_schemas(schemas) -> pa.Schema:
    """``vehicle`` (string), then every column of ``schemas``, each new one after its predecessor.

    >>> a = pa.schema([("t", pa.float64()), ("alarm", pa.int8())])
    >>> b = pa.schema([("t", pa.float64()), ("page", pa.float64()), ("alarm", pa.int8())])
    >>> merge_schemas([a, b]).names
    ['vehicle', 't', 'page', 'alarm']
    """
    names: list[str] = []
    types: dict = {}
    for schema in schemas:
        prev = None
        for f in schema:
            if f.name not in types:
                names.insert(names.index(prev) + 1 if prev is not None else 0, f.name)
                types[f.name] = f.type
            prev = f.name
    if "vehicle" in types:
        raise ValueError("a verdict table has a 'vehicle' column of its own")
    return pa.schema([pa.field("vehicle", pa.string())] + [pa.field(n, types[n]) for n in names])


def to_arrow(table: pd.DataFrame, vehicle: str, schema: pa.Schema) -> pa.Table:
    """One vehicle's verdict table in the dataset's ``schema`` (absent columns as nulls, NaN as null as
    :meth:`pyarrow.Table.from_pandas` makes it), column by column from the frame's arrays (no pandas
    block conversion)."""
    extra = set(table.columns) - set(schema.names)
    if extra:  # the probe missed a column: a bug, never silently dropped data
        raise RuntimeError(f"verdict columns {sorted(extra)} are not in the fleet's schema")
    n = len(table)
    columns = []
    for f in schema:
        if f.name == "vehicle":
            columns.append(pa.repeat(pa.scalar(vehicle, pa.string()), n))
        elif f.name in table.columns:
            values = table[f.name].array
            col = pa.array(values, from_pandas=True) if hasattr(values, "__arrow_array__") else (
                pa.array(np.asarray(values), from_pandas=True))
            columns.append(col if col.type == f.type else col.cast(f.type))
        else:
            columns.append(pa.nulls(n, f.type))
    return pa.Table.from_arrays(columns, schema=schema)


def write_part(tables, path, schema: pa.Schema) -> bool:
    """Write an iterable of Arrow ``tables`` (each one row group) as one Parquet file, atomically.

    The tables are written as they come, so only one is in memory at a time; no file is made
    when there are none.  Returns whether a file was written.
    """
    import pyarrow.parquet as pq

    from vids.trace import atomic_path

    tables = iter(tables)
    first = next(tables, None)
    if first is None:
        return False
    # dictionary pages for the text columns only (vehicle, suspect): on the floats they cost time and save nothing
    text = [f.name for f in schema if pa.types.is_string(f.type) or pa.types.is_large_string(f.type)]
    with atomic_path(path) as tmp:
        with pq.ParquetWriter(tmp, schema, use_dictionary=text) as writer:
            writer.write_table(first)
            del first
            for table in tables:
                writer.write_table(table)
    return True


def prepare_outdir(path) -> Path:
    """Create OUTDIR, or clear a previous fleet output there; anything else in it is a SpecError."""
    p = Path(path)
    if p.exists() and not p.is_dir():
        raise SpecError(f"{p}: exists and is not a directory; the fleet output is a directory")
    if p.is_dir():
        entries = list(p.iterdir())
        ours = [e for e in entries if e.is_file() and (_PART.fullmatch(e.name) or e.name == SUMMARY
                                                       or _LEFTOVER.fullmatch(e.name))]
        if len(ours) != len(entries):
            other = sorted(e.name for e in entries if e not in ours)[0]
            raise SpecError(f"{p}: not empty and not a vids fleet output (it holds {other!r}); "
                            "give a new or empty directory")
        for e in ours:  # a previous run's parts: a shorter run must not leave them in the dataset
            e.unlink()
    try:
        p.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise InputError(f"cannot create the output directory ({exc.strerror or exc})", file=str(p)) from None
    return p


def write_summary(rows, outdir) -> pd.DataFrame:
    """Write ``OUTDIR/_summary.csv`` (rows: dicts with :data:`SUMMARY_COLUMNS`) atomically; return it."""
    from vids.trace import write_table

    table = pd.DataFrame(list(rows), columns=list(SUMMARY_COLUMNS))
    for c in ("samples", "alarms", "incidents"):
        table[c] = table[c].astype("Int64")
    write_table(table, Path(outdir) / SUMMARY)
    return table

