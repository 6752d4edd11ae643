"""Streaming zero-order hold: multi-rate CAN updates onto one uniform time grid.

The grid is :math:`g_k = k / f` on the log's own clock (``f`` the rate in Hz, ``k``
an integer), so it does not depend on where a log starts.  The sample at
:math:`g_k` holds, for each column, the *latest value received at a time*
:math:`\\le g_k` (zero-order hold): it never looks into the future, so it can be
computed live.  A sample is emitted as soon as a frame with a later time arrives
(or at :func:`hold_flush`, for the grid times up to the last frame), which makes
offline ingest and live monitoring give the same samples from the same frames.

Rules, all in :class:`HoldParams`:

* *warm-up*: grid times before every required column has a value are dropped;
* *staleness*: a measurement whose latest value is older than ``stale_after``
  seconds reads as missing (NaN; the estimators predict through it); commands hold
  their last value (the schema needs them finite);
* *gaps*: grid times at which every column is stale are dropped (the trace then
  has a gap, which the schema allows) instead of filling a pause of the logger;
* *out-of-order* frames (time before the latest seen) count as arriving at the
  latest time seen.

Kernel names: ``k`` grid index, ``t`` frame time, ``f`` rate.

Examples
--------
>>> params = HoldParams(rate_hz=10.0, required=(True,), hold_stale=(False,), fill=(0.0,))
>>> stream = ZeroOrderHold(params)
>>> [stream.update(t, ((0, v),)) for t, v in [(0.03, 1.0), (0.12, 2.0), (0.2, 3.0), (0.35, 4.0)]]
[[], [GridSample(k=1, time=0.1, values=(1.0,))], [], [GridSample(k=2, time=0.2, values=(3.0,)), GridSample(k=3, time=0.3, values=(3.0,))]]
>>> stream.flush()
[]
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Iterable, NamedTuple


@dataclass(frozen=True)
class HoldParams:
    """Grid rate and per-column rules (one entry per column, in trace order)."""

    rate_hz: float
    required: tuple[bool, ...]
    hold_stale: tuple[bool, ...]
    fill: tuple[float, ...]
    stale_after: float = math.inf

    def __post_init__(self) -> None:
        if not (math.isfinite(self.rate_hz) and self.rate_hz > 0):
            raise ValueError(f"rate must be a positive number of Hz, not {self.rate_hz!r}")
        if not (self.stale_after > 0):
            raise ValueError(f"stale_after must be > 0 s, not {self.stale_after!r}")
        if not len(self.required) == len(self.hold_stale) == len(self.fill):
            raise ValueError("required, hold_stale and fill need one entry per column")


class GridSample(NamedTuple):
    """One grid sample: index ``k``, time ``k / rate`` on the log clock, values."""

    k: int
    time: float
    values: tuple[float, ...]


@dataclass(frozen=True)
class HoldState:
    """Latest value and its time per column, the next grid index, the latest time."""

    values: tuple[float, ...]
    stamps: tuple[float, ...]
    next_k: int | None = None
    last_t: float = -math.inf
    started: bool = False


class HoldStep(NamedTuple):
    """What one step gave: the new state, the samples it completed, and counts."""

    state: HoldState
    samples: tuple[GridSample, ...]
    warmup: int = 0
    gap: int = 0
    out_of_order: bool = False


def hold_init(params: HoldParams) -> HoldState:
    """The state before any frame: every column unset."""
    n = len(params.required)
    return HoldState(values=tuple(params.fill), stamps=(-math.inf,) * n)


def grid_time(k: int, rate_hz: float) -> float:
    """:math:`g_k = k / f`, computed one way everywhere so both paths agree."""
    return k / rate_hz


def first_index_at_or_after(t: float, rate_hz: float) -> int:
    """The smallest ``k`` with :math:`g_k \\ge t`."""
    k = math.ceil(t * rate_hz)
    while grid_time(k, rate_hz) < t:
        k += 1
    while grid_time(k - 1, rate_hz) >= t:
        k -= 1
    return k


def _emit(state: HoldState, params: HoldParams, until: float, inclusive: bool):
    """Emit grid samples with :math:`g_k < until` (or ``<=``); the pure core."""
    samples = []
    warmup = gap = 0
    k = state.next_k
    started = state.started
    f = params.rate_hz
    n = len(params.required)
    while True:
        g = grid_time(k, f)
        if not (g <= until if inclusive else g < until):
            break
        if not started:
            if any(params.required[i] and state.stamps[i] == -math.inf for i in range(n)):
                warmup += 1
                k += 1
                continue
            started = True
        horizon = g - params.stale_after
        fresh = [state.stamps[i] >= horizon for i in range(n)]
        if not any(fresh[i] for i in range(n) if state.stamps[i] > -math.inf):
            # every column is stale, and stays so until the next frame: a gap
            k_end = first_index_at_or_after(until, f)
            if inclusive and grid_time(k_end, f) == until:
                k_end += 1
            k_end = max(k_end, k + 1)
            gap += k_end - k
            k = k_end
            continue
        values = tuple(
            state.values[i] if (fresh[i] or params.hold_stale[i]) else math.nan for i in range(n)
        )
        samples.append(GridSample(k, g, values))
        k += 1
    return replace(state, next_k=k, started=started), tuple(samples), warmup, gap


def hold_step(state: HoldState, params: HoldParams, t: float, updates: Iterable[tuple[int, float]]) -> HoldStep:
    """Advance to a frame at time ``t`` carrying ``(column index, value)`` updates.

    First completes every grid time before ``t`` (their values are final: later
    frames are later than them), then applies the updates with time ``t``.
    """
    out_of_order = t < state.last_t
    if out_of_order:
        t = state.last_t
    if state.next_k is None:
        state = replace(state, next_k=first_index_at_or_after(t, params.rate_hz))
    state, samples, warmup, gap = _emit(state, params, t, inclusive=False)
    updates = tuple(updates)
    if updates:
        values = list(state.values)
        stamps = list(state.stamps)
        for i, v in updates:
            values[i] = v
            stamps[i] = t
        state = replace(state, values=tuple(values), stamps=tuple(stamps))
    state = replace(state, last_t=t)
    return HoldStep(state, samples, warmup, gap, out_of_order)


def hold_flush(state: HoldState, params: HoldParams) -> HoldStep:
    """End of stream: complete every grid time up to and including the latest time."""
    if state.next_k is None:
        return HoldStep(state, ())
    state, samples, warmup, gap = _emit(state, params, state.last_t, inclusive=True)
    return HoldStep(state, samples, warmup, gap)


class ZeroOrderHold:
    """Stateful shell over :func:`hold_step`, with running counts.

    Attributes
    ----------
    warmup, gap, out_of_order : int
        Grid times dropped before warm-up, dropped in gaps, and frames that
        arrived out of order.
    stale : list of int
        Per column index, cells of required columns emitted as missing (stale).
    """

    def __init__(self, params: HoldParams) -> None:
        self.params = params
        self.state = hold_init(params)
        self.warmup = 0
        self.gap = 0
        self.out_of_order = 0
        self.stale = [0] * len(params.required)

    def _take(self, step: HoldStep) -> list[GridSample]:
        self.state = step.state
        self.warmup += step.warmup
        self.gap += step.gap
        self.out_of_order += int(step.out_of_order)
        required = self.params.required
        for s in step.samples:
            for i, v in enumerate(s.values):
                if v != v and required[i]:
                    self.stale[i] += 1
        return list(step.samples)

    def update(self, t: float, updates: Iterable[tuple[int, float]]) -> list[GridSample]:
        """Feed one frame's updates at time ``t``; return the samples it completed."""
        return self._take(hold_step(self.state, self.params, float(t), updates))

    def flush(self) -> list[GridSample]:
        """Complete the grid up to the latest frame time (end of log or of a session)."""
        return self._take(hold_flush(self.state, self.params))
