"""Fleet verdicts: :meth:`vids.Model.detect` for many vehicles, the kernel for all of them at once.

:func:`detect_fleet` prepares each vehicle's trace as ``detect`` does, runs the
monitor kernel of all vehicles in one parallel call (:func:`vids.fleet.kernel.run_fleet`),
then finishes each vehicle's table with the post-kernel tests exactly as ``detect``
does (:func:`finish`: the Page test, the command-response test, isolation).  The
result is, per vehicle, bit for bit the table of ``model.detect(trace)``
(tests/test_fleet.py checks it for both profiles).

Examples
--------
>>> import vids
>>> from vids.simulate import simulate
>>> drive = simulate("urban", duration=60, seed=3)
>>> model = vids.train([drive], epochs=5, profile="paper")
>>> [table] = detect_fleet([(model, drive)])
>>> table.equals(model.detect(drive))
True
"""

from __future__ import annotations

from collections import deque
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from typing import Sequence

import numba
import numpy as np
import pandas as pd

from vids.errors import VidsError
from vids.fleet.kernel import FleetState, offsets, run_fleet
from vids.pipeline import kernel as K
from vids.pipeline.model import trace_samples
from vids.pipeline.rate import decimate, expand
from vids.pipeline.registry import DEFAULT_METHOD


@dataclass(frozen=True)
class Prepared:
    """One vehicle ready for the kernel: its model, checked trace (the rows the detector runs on) and
    kernel configuration; ``rows``: the input rows' ``t`` (and ``attack``) when the model runs on every
    ``decimation``-th sample (:mod:`vids.pipeline.rate`), else None."""

    model: object
    trace: pd.DataFrame
    cfg: np.ndarray
    mats: np.ndarray
    rows: pd.DataFrame | None = None


def prepare(model, trace, source: str | None = None, method: str = DEFAULT_METHOD,
            threshold: float | None = None, adapt: bool | None = None) -> Prepared:
    """Check ``trace`` (a DataFrame or a path) against ``model`` as :meth:`vids.Model.detect` does.

    Raises the same :class:`~vids.errors.InputError` (unreadable file, column, rate, channels) and
    :class:`~vids.errors.SpecError` (threshold) that ``detect`` would.
    """
    full = model.checked_trace(trace, source)
    cfg, mats = model.kernel_config(method, threshold, adapt)
    if model.decimation <= 1:
        return Prepared(model, full, cfg, mats)
    return Prepared(model, decimate(full, model.decimation), cfg, mats,
                    full[[c for c in ("t", "attack") if c in full.columns]])


def finish(model, trace: pd.DataFrame, out: np.ndarray, method: str = DEFAULT_METHOD,
           rows: pd.DataFrame | None = None) -> pd.DataFrame:
    """The verdict table of one vehicle's kernel outputs ``out``: :meth:`vids.Model.verdicts`, the very
    step :meth:`vids.Model.detect` ends with (spread over ``rows``, the input rows, when decimated)."""
    table = model.verdicts(trace, out, method)
    return table if rows is None else expand(table, rows, model.decimation)


def iter_verdicts(vehicles: Sequence[Prepared], method: str = DEFAULT_METHOD, threads: int | None = None):
    """The verdict tables of prepared vehicles, in order: one parallel kernel call for all of them,
    then :func:`finish` on ``threads`` threads (numba's count by default), the tables handed out in order
    with at most ``threads + 1`` made ahead (so a caller may write and drop each table as it comes).  The
    generator lets go of each vehicle once it is handed to a thread: a caller that passes its only
    reference to the list frees each trace as it goes."""
    vehicles = list(vehicles)
    if not vehicles:
        return
    at = offsets([len(v.trace) for v in vehicles])
    samples = np.empty((int(at[-1]), len(K.SAMPLE_COLUMNS)))
    for i, v in enumerate(vehicles):  # the rows run_trace would give, without a second copy of all of them
        samples[at[i]:at[i + 1]] = trace_samples(v.trace)
    state = FleetState.pack([v.model.new_state() for v in vehicles], [v.cfg for v in vehicles],
                            [v.mats for v in vehicles])
    out = run_fleet(state, samples, at, threads)
    del state, samples
    workers = numba.get_num_threads() if threads is None else max(1, int(threads))
    # the post-kernel tests of several vehicles at once: their compiled runs release the GIL (nogil), so
    # the threads share the cores; at most workers + 1 tables are made ahead of the caller, in order
    with ThreadPoolExecutor(workers, thread_name_prefix="vids-finish") as pool:
        pending = deque()
        for i in range(len(vehicles)):
            v, vehicles[i] = vehicles[i], None
            pending.append(pool.submit(finish, v.model, v.trace, out[at[i]:at[i + 1]], method, v.rows))
            del v
            if len(pending) > workers:
                yield pending.popleft().result()
        while pending:
            yield pending.popleft().result()


def run_prepared(vehicles: Sequence[Prepared], method: str = DEFAULT_METHOD,
                 threads: int | None = None) -> list[pd.DataFrame]:
    """:func:`iter_verdicts` as a list."""
    return list(iter_verdicts(vehicles, method, threads))


def detect_fleet(pairs, method: str = DEFAULT_METHOD, threshold: float | None = None,
                 adapt: bool | None = None, threads: int | None = None) -> list:
    """``model.detect(trace)`` for every ``(model, trace)`` pair, the kernels running together.

    Parameters
    ----------
    pairs : iterable of (Model, DataFrame or path)
        Each vehicle's model and trace (the models may differ).
    method, threshold, adapt
        As :meth:`vids.Model.detect`.
    threads : int, optional
        numba threads for the kernel call.

    Returns
    -------
    list
        Per pair, its verdict table, or the :class:`~vids.errors.VidsError` that ``detect``
        would have raised for it (the other vehicles are not affected).
    """
    results: list = []
    ready, where = [], []
    for model, trace in pairs:
        try:
            ready.append(prepare(model, trace, method=method, threshold=threshold, adapt=adapt))
            where.append(len(results))
            results.append(None)
        except VidsError as exc:
            results.append(exc)
    for i, table in zip(where, run_prepared(ready, method, threads)):
        results[i] = table
    return results
