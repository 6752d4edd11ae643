"""Offline ingest: a CAN log, a DBC and a mapping in, a validated trace out.

Frames are read in file order (:mod:`vids.can.logs`), kept when they pass the
channel filter, decoded (:mod:`vids.can.decode`) and fed, with their own
timestamps, to the same streaming zero-order hold that live monitoring uses
(:mod:`vids.can.resample`).  The grid is ``k / rate`` on the log's clock; the
trace's ``t`` counts from the first grid sample (``report.t_start`` is that
sample's time on the log clock).  Offline, the required columns are the mapped
columns that the log carries; a mapped column the log lacks is reported and filled
(commands with 0, measurements missing).

Examples
--------
>>> import itertools
>>> from vids.can.rav4 import RAV4_LOG, RAV4_CAR
>>> result = ingest(RAV4_LOG, car=RAV4_CAR)                 # doctest: +SKIP
>>> result.report.frames, len(result.trace)                 # doctest: +SKIP
(135468, 1200)
>>> head = itertools.islice(read_frames(RAV4_LOG), 5000)   # the first 2.2 s
>>> result = ingest_frames(head, resolve_setup(RAV4_CAR))
>>> len(result.trace), result.report.kinds["decoded"], result.report.undecodable
(44, 713, 0)
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import asdict, dataclass, field
from typing import Iterable, NamedTuple

import numpy as np
import pandas as pd

from vids.can.cars import CarSpec, find_car
from vids.can.dbc import load_dbc
from vids.can.decode import KINDS, DecodePlan, FrameDecoder, compile_plan
from vids.can.logs import read_frames
from vids.can.mapping import COLUMNS, Mapping, load_mapping
from vids.can.resample import GridSample, HoldParams, ZeroOrderHold
from vids.errors import InputError, VidsError
from vids.trace.schema import COMMANDS, validate_trace

DEFAULT_RATE_HZ = 20.0


class Setup(NamedTuple):
    """A resolved car/DBC/mapping choice: the mapping, the database and its name."""

    mapping: Mapping
    db: object
    dbc: str
    car: str | None


def resolve_setup(car: str | CarSpec | None = None, dbc=None, mapping: str | os.PathLike | Mapping | None = None) -> Setup:
    """Pick mapping and database: ``dbc`` beats the mapping's ``dbc`` beats the car's.

    Raises
    ------
    vids.errors.VidsError
        When neither a car nor a mapping is given, or no database can be found.
    """
    spec = find_car(car) if isinstance(car, str) else car
    if mapping is None:
        if spec is None:
            raise VidsError("give a car (--car NAME) or a mapping file (--mapping FILE)")
        mapping = spec.mapping
    elif not isinstance(mapping, Mapping):
        mapping = load_mapping(mapping)
    source = dbc if dbc is not None else (mapping.dbc or (spec.dbc if spec else None))
    if source is None:
        raise VidsError("no DBC: give --dbc FILE, a 'dbc' key in the mapping, or --car NAME")
    return Setup(mapping, load_dbc(source), str(source), spec.name if spec else None)


def hold_params(plan: DecodePlan, rate_hz: float, required: tuple[str, ...]) -> HoldParams:
    """Zero-order-hold rules for a plan: commands hold when stale, measurements go missing."""
    return HoldParams(
        rate_hz=float(rate_hz),
        required=tuple(c in required for c in COLUMNS),
        hold_stale=tuple(c in COMMANDS for c in COLUMNS),
        fill=tuple(0.0 if c in COMMANDS else math.nan for c in COLUMNS),
        stale_after=plan.stale_after,
    )


def check_rate(rate_hz: float) -> float:
    """A grid rate in Hz, positive and finite; :class:`VidsError` otherwise."""
    try:
        rate = float(rate_hz)
    except (TypeError, ValueError):
        raise VidsError(f"rate must be a number of Hz, not {rate_hz!r}") from None
    if not (math.isfinite(rate) and 0 < rate <= 10_000):
        raise VidsError(f"rate must be in (0, 10000] Hz, not {rate_hz!r}")
    return rate


def samples_frame(samples: list[GridSample], rate_hz: float) -> pd.DataFrame:
    """Grid samples as a trace table; ``t`` counts from the first sample."""
    if not samples:
        return pd.DataFrame({c: pd.Series(dtype=float) for c in ("t", *COLUMNS)})
    k0 = samples[0].k
    values = np.array([s.values for s in samples], dtype=float)
    table = {"t": [(s.k - k0) / rate_hz for s in samples]}
    table.update({c: values[:, i] for i, c in enumerate(COLUMNS)})
    return pd.DataFrame(table)


@dataclass(frozen=True)
class IngestReport:
    """What an ingest saw and did; :meth:`summary` prints it, :meth:`to_dict` saves it.

    ``kinds`` counts frames by kind (see :data:`vids.can.decode.KINDS`); they add up
    to ``frames``.  ``t_start`` is the first sample's time on the log clock.
    """

    source: str
    car: str | None
    dbc: str
    channel: str | None
    rate_hz: float
    frames: int
    kinds: dict[str, int]
    channels: dict[str, int]
    decoded_by_message: dict[str, int]
    failed_by_message: dict[str, int]
    unknown_ids: dict[str, int]
    clipped: dict[str, int]
    stale: dict[str, int]
    missing_columns: tuple[str, ...]
    samples: int
    t_start: float
    duration: float
    warmup_dropped: int = 0
    gap_dropped: int = 0
    out_of_order: int = 0
    notes: tuple[str, ...] = field(default_factory=tuple)

    @property
    def undecodable(self) -> int:
        return self.kinds.get("undecodable", 0)

    @property
    def checksum_failed(self) -> int:
        return self.kinds.get("checksum_failed", 0)

    @property
    def unknown_id(self) -> int:
        return self.kinds.get("unknown_id", 0)

    def to_dict(self) -> dict:
        out = asdict(self)
        out["missing_columns"] = list(self.missing_columns)
        out["notes"] = list(self.notes)
        return out

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), indent=2, sort_keys=True)

    def summary(self) -> str:
        k = self.kinds
        lines = [
            f"{self.source}: {self.frames} frames; decoded {k.get('decoded', 0)}, "
            f"unknown id {k.get('unknown_id', 0)}, unmapped {k.get('unmapped', 0)}, "
            f"undecodable {k.get('undecodable', 0)}, checksum failed {k.get('checksum_failed', 0)}, "
            f"other channel {k.get('other_channel', 0)}, error/remote {k.get('error_or_remote', 0)}",
            f"  grid: {self.samples} samples at {self.rate_hz:g} Hz over {self.duration:.2f} s "
            f"(log time {self.t_start:.3f}); dropped {self.warmup_dropped} warm-up, {self.gap_dropped} in gaps; "
            f"{self.out_of_order} frames out of order",
        ]
        if self.decoded_by_message:
            lines.append("  decoded: " + ", ".join(f"{n} {c}" for n, c in sorted(self.decoded_by_message.items())))
        if self.failed_by_message:
            lines.append("  failed: " + ", ".join(f"{n} {c}" for n, c in sorted(self.failed_by_message.items())))
        if any(self.clipped.values()):
            lines.append("  clipped to range: " + ", ".join(f"{c} {n}" for c, n in self.clipped.items() if n))
        if any(self.stale.values()):
            lines.append("  stale (missing) cells: " + ", ".join(f"{c} {n}" for c, n in self.stale.items() if n))
        lines.extend(f"  note: {n}" for n in self.notes)
        return "\n".join(lines)


class IngestResult(NamedTuple):
    """A validated trace and the report of how it was made."""

    trace: pd.DataFrame
    report: IngestReport


def _no_signal_error(log: str, plan: DecodePlan, decoder: FrameDecoder) -> VidsError:
    c = decoder.counts
    wanted = ", ".join(f"{m.name} (0x{fid:X})" for fid, m in sorted(plan.messages.items()))
    if plan.channel is not None and c.kinds.get("other_channel", 0) == c.total and c.total:
        seen = ", ".join(sorted(c.channels))
        return InputError(f"no frames on channel {plan.channel!r}; channels in the log: {seen} (use --channel)", file=log)
    failed = c.kinds.get("undecodable", 0) + c.kinds.get("checksum_failed", 0)
    return InputError(
        f"none of the mapped messages decoded ({wanted}); {c.total} frames: "
        f"{c.kinds.get('unknown_id', 0)} unknown id, {failed} undecodable or failed checksum: wrong car or DBC?",
        file=log,
    )


def ingest(
    log_path: str | os.PathLike,
    car: str | CarSpec | None = None,
    dbc: str | os.PathLike | None = None,
    mapping: str | os.PathLike | Mapping | None = None,
    rate_hz: float = DEFAULT_RATE_HZ,
    *,
    channel: str | None = "mapping",
) -> IngestResult:
    """Decode a CAN log into a trace on a uniform grid.

    Parameters
    ----------
    log_path : path
        A CAN log (see :mod:`vids.can.logs` for the formats).
    car : str or CarSpec, optional
        A built-in car (:data:`vids.can.CARS`): its DBC and mapping.
    dbc : path or ``opendbc:NAME``, optional
        The database; overrides the mapping's and the car's.
    mapping : path or Mapping, optional
        A TOML mapping (:func:`vids.can.load_mapping`); overrides the car's.
    rate_hz : float
        Grid rate (default 20 Hz).
    channel : str or None
        Channel filter; ``"mapping"`` (default) uses the mapping's, None keeps all.

    Returns
    -------
    IngestResult
        ``trace`` passes :func:`vids.trace.validate_trace`; ``report`` counts frames
        by kind (undecodable, unknown id and checksum failures are not fatal).

    Raises
    ------
    vids.errors.VidsError
        Bad options, an unreadable log, or a log where no mapped message decodes.
    """
    rate = check_rate(rate_hz)
    setup = resolve_setup(car, dbc, mapping)
    return ingest_frames(read_frames(log_path), setup, rate, channel=channel, source=str(log_path))


def ingest_frames(
    frames: Iterable,
    setup: Setup,
    rate_hz: float = DEFAULT_RATE_HZ,
    *,
    channel: str | None = "mapping",
    source: str = "<frames>",
) -> IngestResult:
    """:func:`ingest` over any iterable of :class:`can.Message` (a list, a bus recording)."""
    rate = check_rate(rate_hz)
    plan = compile_plan(setup.mapping, setup.db, channel)
    decoder = FrameDecoder(plan)
    src = source
    events: list[tuple[float, tuple]] = []
    for msg in frames:
        updates = decoder.decode(msg)
        if plan.channel is None or str(msg.channel) == plan.channel:
            events.append((float(msg.timestamp), tuple((i, v) for i, v, _ in updates)))
    counts = decoder.counts
    if counts.kinds.get("decoded", 0) == 0:
        raise _no_signal_error(src, plan, decoder)
    present = tuple(c for c in plan.mapped if counts.by_column.get(c, 0))
    hold = ZeroOrderHold(hold_params(plan, rate, present))
    samples: list[GridSample] = []
    for t, updates in events:
        samples.extend(hold.update(t, updates))
    samples.extend(hold.flush())
    if not samples:
        raise InputError(f"the log is shorter than one grid interval ({1 / rate:g} s) once every signal has a value", file=src)
    trace = validate_trace(samples_frame(samples, rate), source=src)
    missing = tuple(c for c in COLUMNS if c not in present)
    notes = []
    for c in missing:
        why = "not in the mapping" if c not in plan.mapped else "mapped, but no frame of it decoded"
        fill = "filled with 0" if c in COMMANDS else "missing (NaN)"
        notes.append(f"{c}: {why}; {fill}")
    report = IngestReport(
        source=src,
        car=setup.car,
        dbc=setup.dbc,
        channel=plan.channel,
        rate_hz=rate,
        frames=counts.total,
        kinds={k: counts.kinds.get(k, 0) for k in KINDS},
        channels=dict(counts.channels),
        decoded_by_message=dict(counts.decoded_by_message),
        failed_by_message=dict(counts.failed_by_message),
        unknown_ids={f"0x{i:X}": n for i, n in counts.unknown_ids.most_common()},
        clipped={c: counts.clipped.get(c, 0) for c in plan.mapped},
        stale={c: hold.stale[COLUMNS.index(c)] for c in present},
        missing_columns=missing,
        samples=len(trace),
        t_start=samples[0].time,
        duration=float(trace["t"].iloc[-1]),
        warmup_dropped=hold.warmup,
        gap_dropped=hold.gap,
        out_of_order=hold.out_of_order,
        notes=tuple(notes),
    )
    return IngestResult(trace, report)
