"""Live CAN: frames from a python-can bus into grid samples, as they arrive.

:class:`LiveDecoder` is the streaming twin of :func:`vids.can.ingest`: the same
decoder (:class:`~vids.can.decode.FrameDecoder`) and the same zero-order-hold
kernel (:class:`~vids.can.resample.ZeroOrderHold`) on the frames' own
timestamps, so the samples it gives equal the offline ingest of the same frames.
Live, the columns it waits for before the first sample are all the mapped
columns (offline, those the log carries); a live bus is one channel, so there is
no channel filter.

:func:`run_bus` reads a bus until a duration passes or a stop event is set,
feeding each frame and handing every completed sample to a callback.  Any
python-can interface works by configuration: ``can.Bus(interface="socketcan",
channel="can0")`` on Linux, ``interface="virtual"`` for tests.

Examples
--------
>>> import itertools
>>> from vids.can.rav4 import RAV4_LOG, RAV4_CAR
>>> live = LiveDecoder.for_car(RAV4_CAR)
>>> samples = []
>>> for msg in itertools.takewhile(lambda m: m.timestamp < 46409.0, read_frames(RAV4_LOG)):
...     if msg.channel == "can0":
...         samples.extend(live.feed(msg))
>>> samples.extend(live.flush())
>>> len(samples), samples[0]["t"], round(samples[0]["speed"], 3)
(8, 0.0, 7.981)
"""

from __future__ import annotations

import math
import threading
import time
from dataclasses import dataclass
from typing import Callable

from vids.can.decode import FrameDecoder, compile_plan
from vids.can.ingest import DEFAULT_RATE_HZ, check_rate, hold_params, resolve_setup
from vids.can.logs import read_frames
from vids.can.mapping import COLUMNS
from vids.can.resample import GridSample, ZeroOrderHold

__all__ = ["LiveDecoder", "LiveReport", "MonitorReport", "monitor_bus", "open_bus", "read_frames", "replay", "run_bus",
           "verdict_record"]


class LiveDecoder:
    """Frames in, trace samples (``dict`` column -> float, with ``t``) out.

    Parameters
    ----------
    setup : vids.can.ingest.Setup
        Mapping and database (see :func:`vids.can.ingest.resolve_setup`).
    rate_hz : float
        Grid rate; use the rate the model was trained at.
    """

    def __init__(self, setup, rate_hz: float = DEFAULT_RATE_HZ) -> None:
        self.setup = setup
        self.rate_hz = check_rate(rate_hz)
        self.plan = compile_plan(setup.mapping, setup.db, channel=None)
        self.decoder = FrameDecoder(self.plan)
        self.hold = ZeroOrderHold(hold_params(self.plan, self.rate_hz, self.plan.mapped))
        self.k0: int | None = None
        self.t_start: float | None = None
        self.samples = 0

    @classmethod
    def for_car(cls, car=None, dbc=None, mapping=None, rate_hz: float = DEFAULT_RATE_HZ) -> "LiveDecoder":
        """Build from a car name, DBC and/or mapping, as :func:`vids.can.ingest` takes them."""
        return cls(resolve_setup(car, dbc, mapping), rate_hz)

    @property
    def frames(self) -> int:
        """Frames fed so far."""
        return self.decoder.counts.total

    def _as_dicts(self, samples: list[GridSample]) -> list[dict]:
        out = []
        for s in samples:
            if self.k0 is None:
                self.k0 = s.k
                self.t_start = s.time
            row = {"t": (s.k - self.k0) / self.rate_hz}
            row.update(zip(COLUMNS, s.values))
            out.append(row)
        self.samples += len(out)
        return out

    def feed(self, msg) -> list[dict]:
        """Decode one :class:`can.Message`; return the samples its time completed."""
        updates = self.decoder.decode(msg)
        return self._as_dicts(self.hold.update(float(msg.timestamp), [(i, v) for i, v, _ in updates]))

    def flush(self) -> list[dict]:
        """Complete the grid up to the latest frame (end of a session)."""
        return self._as_dicts(self.hold.flush())


@dataclass(frozen=True)
class LiveReport:
    """How a live session went: frames by kind, samples, wall time, why it stopped."""

    frames: int
    kinds: dict[str, int]
    samples: int
    wall_s: float
    stopped_by: str
    t_start: float | None


def open_bus(interface: str, channel: str, **kwargs):
    """``can.Bus(interface=..., channel=...)`` with a one-line error on failure."""
    import can

    from vids.errors import VidsError

    try:
        return can.Bus(interface=interface, channel=channel, **kwargs)
    except (can.CanError, OSError, ImportError, ValueError, NotImplementedError) as exc:
        raise VidsError(f"cannot open CAN bus {interface}:{channel} ({type(exc).__name__}: {str(exc)[:120]})") from None


def run_bus(
    bus,
    live: LiveDecoder,
    on_sample: Callable[[dict], None],
    *,
    duration: float | None = None,
    stop: threading.Event | None = None,
    poll_s: float = 0.05,
) -> LiveReport:
    """Read ``bus`` into ``live`` until ``duration`` (wall seconds) or ``stop``.

    When ``stop`` is set, the frames already queued on the bus are read too (a
    replay that has finished sending loses none); then the grid is flushed.
    ``on_sample`` gets every completed sample, in time order.
    """
    start = time.monotonic()
    deadline = math.inf if duration is None else start + float(duration)
    stopped_by = "duration"
    try:
        while time.monotonic() < deadline:
            if stop is not None and stop.is_set():
                stopped_by = "stop"
                while (msg := bus.recv(timeout=0.0)) is not None:
                    for sample in live.feed(msg):
                        on_sample(sample)
                break
            msg = bus.recv(timeout=poll_s)
            if msg is not None:
                for sample in live.feed(msg):
                    on_sample(sample)
    except KeyboardInterrupt:
        stopped_by = "interrupt"
    for sample in live.flush():
        on_sample(sample)
    c = live.decoder.counts
    return LiveReport(
        frames=c.total,
        kinds=dict(c.kinds),
        samples=live.samples,
        wall_s=time.monotonic() - start,
        stopped_by=stopped_by,
        t_start=live.t_start,
    )


def replay(bus, frames, speed: float = 1.0, stop: threading.Event | None = None) -> int:
    """Send ``frames`` onto ``bus`` at ``speed`` times their own pace; return the count.

    Timing follows the frames' timestamps (a ``speed`` of 10 plays a minute in six
    seconds).  The frames keep their timestamps when the bus preserves them
    (python-can's virtual bus with ``preserve_timestamps=True``).
    """
    sent = 0
    t0_frame = None
    t0_wall = time.monotonic()
    for msg in frames:
        if stop is not None and stop.is_set():
            break
        if t0_frame is None:
            t0_frame = msg.timestamp
        due = t0_wall + (msg.timestamp - t0_frame) / speed
        wait = due - time.monotonic()
        if wait > 0.002:
            time.sleep(wait)
        bus.send(msg)
        sent += 1
    return sent


def _json_number(x):
    x = float(x)
    return x if math.isfinite(x) else None


def verdict_record(sample: dict, verdict, t_start: float | None) -> dict:
    """One verdict as a JSON-ready dict: trace time, log time, alarm, statistics, residuals."""
    r = verdict.residual
    return {
        "t": round(float(sample["t"]), 9),
        "t_log": None if t_start is None else round(t_start + float(sample["t"]), 6),
        "alarm": int(bool(verdict.alarm)),
        "s1": _json_number(verdict.s1),
        "s2": _json_number(verdict.s2),
        "r_speed": _json_number(r.speed),
        "r_yaw_rate": _json_number(r.yaw_rate),
        "r_accel": _json_number(r.accel),
    }


@dataclass(frozen=True)
class MonitorReport:
    """A live monitoring session: the bus side (:class:`LiveReport`) and the verdicts."""

    live: LiveReport
    verdicts: int
    alarms: int


def monitor_bus(
    bus,
    live: LiveDecoder,
    monitor,
    on_verdict: Callable[[dict, object], None] | None = None,
    *,
    duration: float | None = None,
    stop: threading.Event | None = None,
) -> MonitorReport:
    """Decode ``bus`` and step ``monitor`` (anything with ``step(sample) -> verdict``).

    Each completed grid sample goes to ``monitor.step``; ``on_verdict(sample,
    verdict)`` sees every result.  The grid runs on the frames' own timestamps with
    the same zero-order hold as :func:`vids.can.ingest`, so the verdicts equal
    ``model.detect`` on the offline ingest of the same frames.
    """
    counts = {"verdicts": 0, "alarms": 0}

    def on_sample(sample: dict) -> None:
        verdict = monitor.step(sample)
        counts["verdicts"] += 1
        counts["alarms"] += int(bool(verdict.alarm))
        if on_verdict is not None:
            on_verdict(sample, verdict)

    report = run_bus(bus, live, on_sample, duration=duration, stop=stop)
    return MonitorReport(report, counts["verdicts"], counts["alarms"])
