"""A fleet run: vehicles in batches, each batch read, detected, written and dropped; on Dask or here.

:func:`detect_dataset` splits the vehicles (:mod:`vids.fleet.inputs`) into batches
of ``batch`` in input order; :func:`run_batch` reads one batch's traces, runs them
through the fleet kernel together (:func:`vids.fleet.verdicts.iter_verdicts`),
writes ``part-NNNNN.parquet`` and returns one summary row per vehicle.  Only one
batch is in memory at a time (per worker).  A vehicle whose trace or model is bad
(unreadable, a column error, another rate) gets its one-line error in its summary
row; the others go on.

With ``dask`` the batches are tasks on a Dask cluster (``"local:N"``: a
:class:`distributed.LocalCluster` of ``N`` single-threaded worker processes;
otherwise the address of a running scheduler, whose workers must see the traces,
models and OUTDIR at the same paths).  The batches, and so the files, are the
same as without Dask.
"""

from __future__ import annotations

import contextlib
import logging
import os
import re
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from typing import Callable

import numba
import numpy as np
import pyarrow as pa

from vids.errors import InputError, SpecError, VidsError
from vids.fleet.dataset import (
    incidents, merge_schemas, part_name, prepare_outdir, probe, to_arrow, write_part, write_summary,
)
from vids.fleet.inputs import ModelSource, Vehicle, has_column, vehicles
from vids.pipeline.registry import DEFAULT_METHOD

#: vehicles per batch unless told
BATCH = 256


@dataclass(frozen=True)
class Settings:
    """What :meth:`vids.Model.detect` is asked for every vehicle: ``method``, ``threshold``
    (None: each model's calibrated one), ``adapt`` (None: the model's setting)."""

    method: str = DEFAULT_METHOD
    threshold: float | None = None
    adapt: bool | None = None


@dataclass(frozen=True)
class BatchJob:
    """One batch: its ``index`` (the part file's number), vehicles, models, output and settings."""

    index: int
    vehicles: tuple
    models: ModelSource
    outdir: str
    schema: pa.Schema
    settings: Settings = field(default_factory=Settings)
    threads: int | None = None


def _row(v: Vehicle, part="", samples=None, alarms=None, n_incidents=None, error="") -> dict:
    return {"vehicle": v.name, "trace": v.trace, "part": part, "samples": samples, "alarms": alarms,
            "incidents": n_incidents, "error": error}


def _message(exc: BaseException) -> str:
    if isinstance(exc, OSError) and exc.filename is not None:
        return f"{exc.filename}: {exc.strerror or exc}"
    return " ".join(str(exc).split())


def run_batch(job: BatchJob) -> list[dict]:
    """Detect one batch and write its part file; a summary row per vehicle, in the batch's order."""
    from vids.fleet.verdicts import iter_verdicts, prepare

    s = job.settings
    rows: dict[str, dict] = {}
    ready, kept = [], []

    def load(v: Vehicle):
        """The vehicle prepared for the kernel, or the one-line error that stops it."""
        try:
            if not os.path.exists(v.trace):  # before the format check, which would blame the suffix
                raise InputError("no such file or directory", file=v.trace)
            model = job.models.load(v.name)
            return prepare(model, v.trace, method=s.method, threshold=s.threshold, adapt=s.adapt)
        except (VidsError, OSError) as exc:
            return _message(exc)

    # the traces are read on the numba threads' count of threads (reading a file releases the GIL), in order
    workers = job.threads if job.threads is not None else numba.get_num_threads()
    with ThreadPoolExecutor(max(1, int(workers))) as pool:
        for v, got in zip(job.vehicles, pool.map(load, job.vehicles)):
            if isinstance(got, str):
                rows[v.name] = _row(v, error=got)
            else:
                ready.append(got)
                kept.append(v)
    part = part_name(job.index)
    verdicts = iter_verdicts(ready, s.method, job.threads)
    del ready  # the generator holds the batch now, and lets go of each trace once it is done

    def tables():
        for v, table in zip(kept, verdicts):
            alarm = table["alarm"].to_numpy()
            rows[v.name] = _row(v, part, len(table), int(np.count_nonzero(alarm)), incidents(alarm))
            yield to_arrow(table, v.name, job.schema)

    write_part(tables(), os.path.join(job.outdir, part), job.schema)
    return [rows[v.name] for v in job.vehicles]


def fleet_schema(models: ModelSource, fleet: list[Vehicle], settings: Settings) -> pa.Schema:
    """The dataset's schema: the union of what every vehicle's model gives (:func:`probe`).

    One model: a broken file or a bad threshold is an error for the whole run.  A model
    directory: a vehicle whose model cannot be loaded or probed is left out here; its
    batch reports it.
    """
    attack = any(has_column(v.trace, "attack") for v in fleet)
    s = settings
    if not models.per_vehicle:
        return merge_schemas([probe(models.load(""), s.method, s.threshold, s.adapt, attack)])
    schemas, seen = [], set()
    for v in fleet:
        path = models.path_for(v.name)
        if path in seen:
            continue
        seen.add(path)
        try:
            schemas.append(probe(models.load(v.name), s.method, s.threshold, s.adapt, attack))
        except VidsError:
            continue
    return merge_schemas(schemas)


def parse_dask(spec: str) -> tuple[str, int | None]:
    """``("local", N)`` for ``local:N``, else ``(address, None)``.

    >>> parse_dask("local:2"), parse_dask("tcp://10.0.0.5:8786")
    (('local', 2), ('tcp://10.0.0.5:8786', None))
    """
    m = re.fullmatch(r"local:(.*)", spec.strip())
    if m is None:
        if not spec.strip():
            raise SpecError("--dask needs local:N or a scheduler address")
        return spec.strip(), None
    try:
        n = int(m.group(1))
    except ValueError:
        n = 0
    if n < 1:
        raise SpecError(f"--dask local:N needs a whole number of workers >= 1, got {spec!r}")
    return "local", n


@contextlib.contextmanager
def dask_client(spec: str):
    """A :class:`distributed.Client` for ``spec`` (:func:`parse_dask`), closed (with its local
    cluster) on exit."""
    try:
        from distributed import Client, LocalCluster
    except ImportError:  # pragma: no cover - a dependency of vids
        raise SpecError("--dask needs the 'distributed' package: pip install 'dask[distributed]'") from None
    where, n = parse_dask(spec)
    if n is not None:
        cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True, dashboard_address=None,
                               silence_logs=logging.ERROR)
        try:
            with Client(cluster) as client:
                yield client
        finally:
            cluster.close()
        return
    try:
        client = Client(where, timeout="20s")
    except (OSError, TimeoutError, ValueError) as exc:
        raise SpecError(f"cannot join the Dask scheduler at {where!r}: {_message(exc)}") from None
    with client:
        yield client


def detect_dataset(model, inputs, outdir, *, batch: int = BATCH, dask: str | None = None,
                   settings: Settings = Settings(), threads: int | None = None,
                   progress: Callable[[int, int, list], None] | None = None):
    """Detect every vehicle of ``inputs`` and write the dataset in ``outdir`` (:mod:`vids.fleet.dataset`).

    Parameters
    ----------
    model : path
        One model file for every vehicle, or a directory of ``<vehicle>.vids`` files.
    inputs : sequence of paths
        Trace files or directories of them (:func:`vids.fleet.inputs.vehicles`).
    outdir : path
        The dataset directory: new, empty, or a previous fleet output (replaced).
    batch : int
        Vehicles per batch (memory grows with it; the kernel runs a batch's vehicles in parallel).
    dask : str, optional
        ``"local:N"`` or a scheduler address (module docstring); None runs here.
    settings : Settings
        Method, threshold and adaptation for every vehicle.
    threads : int, optional
        numba threads per process (default: all cores; with ``local:N``, the cores shared out).
    progress : callable, optional
        Called as ``progress(0, batches, [])`` once before the first batch starts, then as
        ``progress(batches_done, batches, rows)`` after each batch (in completion order).

    Returns
    -------
    pandas.DataFrame
        The summary (also written as ``outdir/_summary.csv``), one row per vehicle in input order.
    """
    if isinstance(batch, bool) or not isinstance(batch, (int, np.integer)) or batch < 1:
        raise SpecError(f"batch must be a whole number of vehicles >= 1, got {batch!r}")
    t = settings.threshold
    if t is not None and not (np.isfinite(t) and t >= 0):
        raise SpecError(f"threshold must be a finite number >= 0, got {t}")
    fleet = vehicles(inputs)
    models = ModelSource.of(model)
    if dask is not None:
        _, n = parse_dask(dask)
        if threads is None and n is not None:
            threads = max(1, (os.cpu_count() or 1) // n)
    schema = fleet_schema(models, fleet, settings)
    rows: dict[str, dict] = {}
    # join the cluster first: a scheduler that cannot be reached must not cost the previous output
    with (dask_client(dask) if dask is not None else contextlib.nullcontext()) as client:
        out = str(prepare_outdir(outdir).resolve())
        jobs = [BatchJob(i, tuple(fleet[k:k + batch]), models, out, schema, settings, threads)
                for i, k in enumerate(range(0, len(fleet), batch))]

        def collect(done: int, batch_rows: list) -> None:
            rows.update((r["vehicle"], r) for r in batch_rows)
            if progress is not None:
                progress(done, len(jobs), batch_rows)

        if progress is not None:
            progress(0, len(jobs), [])
        if client is None:
            for i, job in enumerate(jobs):
                collect(i + 1, run_batch(job))
        else:
            from distributed import as_completed

            futures = client.map(run_batch, jobs, pure=False)
            for i, fut in enumerate(as_completed(futures)):
                collect(i + 1, fut.result())
    return write_summary([rows[v.name] for v in fleet], out)
