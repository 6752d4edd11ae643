"""Decoding frames into trace-column updates: a pure plan and a counting shell.

:func:`compile_plan` checks a :class:`~vids.can.mapping.Mapping` against a database
once (every message and signal must exist, every unit must convert) and gives a
:class:`DecodePlan`.  :func:`decode_frame` is the pure per-frame step: it sorts a
frame into exactly one :data:`KINDS` bucket and, for a decoded frame, returns the
converted column values.  :class:`FrameDecoder` holds the plan and the counts.

Kinds: ``other_channel`` (filtered out by the channel), ``error_or_remote``
(error and remote frames, no data), ``unknown_id`` (not in the database),
``unmapped`` (in the database but feeding no column; not decoded), ``undecodable``
(a mapped message that cantools cannot decode, e.g. too short),
``checksum_failed`` (decoded, but its ``CHECKSUM`` signal is wrong; dropped) and
``decoded``.  The counts of all kinds add up to the frames seen.

Examples
--------
>>> import can
>>> from vids.can.cars import find_car
>>> from vids.can.dbc import load_dbc
>>> car = find_car("toyota-rav4-2017")
>>> plan = compile_plan(car.mapping, load_dbc(car.dbc))
>>> msg = can.Message(arbitration_id=0x24, data=bytes.fromhex("01FE01D541F980BB"),
...                   is_extended_id=False, channel="can0")
>>> result = decode_frame(plan, msg)
>>> result.kind, [(plan.columns[i], round(v, 4)) for i, v, _ in result.updates]
('decoded', [('yaw_rate', -0.0098), ('accel', 1.5426)])
"""

from __future__ import annotations

import difflib
import math
from collections import Counter
from dataclasses import dataclass, field
from typing import Callable, NamedTuple

from vids.can.dbc import CHECKSUMS
from vids.can.mapping import COLUMNS, ColumnSource, Mapping, column_range, unit_factor
from vids.errors import InputError

KINDS = ("other_channel", "error_or_remote", "unknown_id", "unmapped", "undecodable", "checksum_failed", "decoded")


@dataclass(frozen=True)
class ColumnPlan:
    """One column's conversion, resolved against the database."""

    column: str
    index: int
    signals: tuple[str, ...]
    combine: str
    factor: float
    sign: float
    offset: float
    lo: float
    hi: float


@dataclass(frozen=True, eq=False)
class MessagePlan:
    """A mapped message: its cantools object, its columns, its checksum rule."""

    frame_id: int
    name: str
    message: object
    columns: tuple[ColumnPlan, ...]
    checksum: Callable[[int, bytes], int] | None


@dataclass(frozen=True, eq=False)
class DecodePlan:
    """Everything :func:`decode_frame` needs; ``columns`` is the trace order."""

    messages: dict[int, MessagePlan]
    known_ids: frozenset[int]
    channel: str | None
    mapped: tuple[str, ...]
    stale_after: float
    columns: tuple[str, ...] = COLUMNS


class FrameResult(NamedTuple):
    """What one frame gave: its kind and ``(column index, value, clipped)`` updates."""

    kind: str
    updates: tuple[tuple[int, float, bool], ...] = ()


def _find_message(db, src: ColumnSource, where: str | None):
    try:
        if isinstance(src.message, int):
            return db.get_message_by_frame_id(src.message)
        return db.get_message_by_name(src.message)
    except KeyError:
        names = [m.name for m in db.messages]
        near = difflib.get_close_matches(str(src.message), names, n=1) if isinstance(src.message, str) else []
        hint = f" (did you mean {near[0]!r}?)" if near else ""
        what = f"0x{src.message:X}" if isinstance(src.message, int) else repr(src.message)
        raise InputError(f"the DBC has no message {what}{hint}", file=where, column=src.column) from None


def compile_plan(mapping: Mapping, db, channel: str | None = "mapping") -> DecodePlan:
    """Resolve ``mapping`` against the cantools database ``db``.

    Parameters
    ----------
    mapping : Mapping
    db : cantools.database.can.Database
    channel : str or None
        Channel filter; the default ``"mapping"`` takes the mapping's own, ``None``
        accepts every channel (a live bus is one channel).

    Raises
    ------
    vids.errors.InputError
        Naming the mapping and column for a missing message or signal or a unit
        that does not convert.
    """
    where = mapping.name
    checksum = CHECKSUMS[mapping.checksum] if mapping.checksum else None
    grouped: dict[int, list[ColumnPlan]] = {}
    messages = {}
    for src in mapping.sources:
        msg = _find_message(db, src, where)
        names = {s.name: s for s in msg.signals}
        units = set()
        for sig in src.signals:
            if sig not in names:
                near = difflib.get_close_matches(sig, list(names), n=1)
                hint = f" (did you mean {near[0]!r}?)" if near else ""
                raise InputError(f"message {msg.name} has no signal {sig!r}{hint}", file=where, column=src.column)
            units.add(names[sig].unit or "")
        unit = src.unit if src.unit is not None else (units.pop() if len(units) == 1 else None)
        lo, hi = column_range(src.column)
        plan = ColumnPlan(
            column=src.column,
            index=COLUMNS.index(src.column),
            signals=src.signals,
            combine=src.combine,
            factor=src.scale * unit_factor(src, unit, where),
            sign=src.sign,
            offset=src.offset,
            lo=lo,
            hi=hi,
        )
        grouped.setdefault(msg.frame_id, []).append(plan)
        messages[msg.frame_id] = msg
    plans = {
        fid: MessagePlan(
            frame_id=fid,
            name=messages[fid].name,
            message=messages[fid],
            columns=tuple(cols),
            checksum=checksum if any(s.name == "CHECKSUM" for s in messages[fid].signals) else None,
        )
        for fid, cols in grouped.items()
    }
    return DecodePlan(
        messages=plans,
        known_ids=frozenset(m.frame_id for m in db.messages),
        channel=mapping.channel if channel == "mapping" else channel,
        mapped=mapping.columns,
        stale_after=mapping.stale_after,
    )


def convert(plan: ColumnPlan, decoded: dict) -> tuple[float, bool]:
    """Combine a column's signals, convert the unit, apply sign/offset, clip.

    Returns the value and whether it was clipped.
    """
    values = [float(decoded[s]) for s in plan.signals]
    c = values[0] if len(values) == 1 else (sum(values) / len(values) if plan.combine == "mean" else sum(values))
    v = plan.sign * (plan.factor * c) + plan.offset
    if v < plan.lo:
        return plan.lo, True
    if v > plan.hi:
        return plan.hi, True
    return v, False


def decode_frame(plan: DecodePlan, msg) -> FrameResult:
    """Sort one :class:`can.Message` into a kind and give its column updates."""
    if plan.channel is not None and str(msg.channel) != plan.channel:
        return FrameResult("other_channel")
    if msg.is_error_frame or msg.is_remote_frame:
        return FrameResult("error_or_remote")
    fid = msg.arbitration_id
    mp = plan.messages.get(fid)
    if mp is None:
        return FrameResult("unmapped" if fid in plan.known_ids else "unknown_id")
    if bool(msg.is_extended_id) != bool(mp.message.is_extended_frame):
        return FrameResult("unknown_id")  # same number, other identifier format: another message
    data = bytes(msg.data)
    try:
        decoded = mp.message.decode(data, decode_choices=False)
    except Exception:  # cantools raises DecodeError, ValueError, struct/bitstruct errors
        return FrameResult("undecodable")
    if mp.checksum is not None and int(decoded["CHECKSUM"]) != mp.checksum(fid, data):
        return FrameResult("checksum_failed")
    updates = []
    for col in mp.columns:
        v, clipped = convert(col, decoded)
        if not math.isfinite(v):
            return FrameResult("undecodable")
        updates.append((col.index, v, clipped))
    return FrameResult("decoded", tuple(updates))


@dataclass
class FrameCounts:
    """Running counts of frames by kind, by channel, message and column."""

    kinds: Counter = field(default_factory=Counter)
    channels: Counter = field(default_factory=Counter)
    unknown_ids: Counter = field(default_factory=Counter)
    decoded_by_message: Counter = field(default_factory=Counter)
    failed_by_message: Counter = field(default_factory=Counter)
    clipped: Counter = field(default_factory=Counter)
    by_column: Counter = field(default_factory=Counter)

    @property
    def total(self) -> int:
        return sum(self.kinds.values())


class FrameDecoder:
    """Stateful shell over :func:`decode_frame` that keeps :class:`FrameCounts`."""

    def __init__(self, plan: DecodePlan) -> None:
        self.plan = plan
        self.counts = FrameCounts()

    def decode(self, msg) -> tuple[tuple[int, float, bool], ...]:
        """Decode ``msg``, count it, and return its column updates (maybe none)."""
        result = decode_frame(self.plan, msg)
        c = self.counts
        c.kinds[result.kind] += 1
        c.channels[str(msg.channel)] += 1
        if result.kind == "unknown_id":
            c.unknown_ids[msg.arbitration_id] += 1
        elif result.kind == "decoded":
            c.decoded_by_message[self.plan.messages[msg.arbitration_id].name] += 1
            for index, _, clipped in result.updates:
                c.by_column[self.plan.columns[index]] += 1
                if clipped:
                    c.clipped[self.plan.columns[index]] += 1
        elif result.kind in ("undecodable", "checksum_failed"):
            c.failed_by_message[self.plan.messages[msg.arbitration_id].name] += 1
        return result.updates
