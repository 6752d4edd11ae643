"""The streaming zero-order hold against a brute-force reference (vids.can.resample)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from vids.can.resample import HoldParams, ZeroOrderHold, first_index_at_or_after, grid_time

N = 3  # columns: 0 a command (holds when stale), 1 and 2 measurements


def brute_force(events, params):
    """Every grid time, straight from the definition: latest update at time <= g."""
    f = params.rate_hz
    times = np.maximum.accumulate([t for t, _ in events])  # out-of-order frames count as arriving late
    k = first_index_at_or_after(times[0], f)
    out, warmup, gap = [], 0, 0
    while grid_time(k, f) <= times[-1]:
        g = grid_time(k, f)
        latest = [None] * N
        for (t, updates), t_eff in zip(events, times):
            if t_eff > g:
                break
            for i, v in updates:
                latest[i] = (t_eff, v)
        if not out and any(params.required[i] and latest[i] is None for i in range(N)):
            warmup += 1
        elif not any(latest[i] is not None and latest[i][0] >= g - params.stale_after for i in range(N)):
            gap += 1
        else:
            row = []
            for i in range(N):
                if latest[i] is None:
                    row.append(params.fill[i] if params.hold_stale[i] else math.nan)
                elif latest[i][0] < g - params.stale_after and not params.hold_stale[i]:
                    row.append(math.nan)
                else:
                    row.append(latest[i][1])
            out.append((k, g, tuple(row)))
        k += 1
    return out, warmup, gap


def run_stream(events, params):
    hold = ZeroOrderHold(params)
    out = []
    for t, updates in events:
        got = hold.update(t, updates)
        assert all(s.time < max(t, hold.state.last_t) for s in got)  # never ahead of the frame that completed it
        out.extend(got)
    out.extend(hold.flush())
    return [(s.k, s.time, s.values) for s in out], hold


def same_rows(a, b):
    return len(a) == len(b) and all(
        ka == kb and ga == gb and np.array_equal(va, vb, equal_nan=True) for (ka, ga, va), (kb, gb, vb) in zip(a, b)
    )


@st.composite
def event_streams(draw, ordered=True):
    n = draw(st.integers(1, 60))
    # times on a 1 ms lattice so that frames often fall exactly on grid times
    steps = draw(st.lists(st.integers(0, 400), min_size=n, max_size=n))
    if not ordered:
        steps = [s if draw(st.booleans()) else -s // 4 for s in steps]
    start = draw(st.integers(-2000, 2000))
    times = list(np.cumsum([start, *steps])[1:] / 1000.0)
    events = []
    for t in times:
        cols = draw(st.lists(st.integers(0, N - 1), max_size=N, unique=True))
        events.append((float(t), tuple((i, draw(st.floats(-10, 10, allow_nan=False))) for i in cols)))
    return events


params_strategy = st.builds(
    HoldParams,
    rate_hz=st.sampled_from([5.0, 10.0, 20.0, 50.0, 7.3]),
    required=st.tuples(st.booleans(), st.booleans(), st.booleans()),
    hold_stale=st.just((True, False, False)),
    fill=st.just((0.0, math.nan, math.nan)),
    stale_after=st.sampled_from([math.inf, 0.15, 0.5]),
)


@settings(max_examples=150, deadline=None)
@given(events=event_streams(), params=params_strategy)
def test_stream_equals_brute_force(events, params):
    expected, warmup, gap = brute_force(events, params)
    got, hold = run_stream(events, params)
    assert same_rows(got, expected)
    assert (hold.warmup, hold.gap) == (warmup, gap)


@settings(max_examples=60, deadline=None)
@given(events=event_streams(ordered=False), params=params_strategy)
def test_out_of_order_frames_count_as_late(events, params):
    expected, _, _ = brute_force(events, params)
    got, hold = run_stream(events, params)
    assert same_rows(got, expected)
    late = sum(t < max(u for u, _ in events[:j]) for j, (t, _) in enumerate(events) if j)
    assert hold.out_of_order == late


@settings(max_examples=60, deadline=None)
@given(events=event_streams(), params=params_strategy, cut=st.floats(0, 1))
def test_no_look_ahead_prefix_samples_do_not_change(events, params, cut):
    """What a prefix of the frames emitted (before flush) is final: later frames never alter it."""
    j = int(cut * len(events))
    hold = ZeroOrderHold(params)
    early = [s for t, u in events[:j] for s in hold.update(t, u)]
    full, _ = run_stream(events, params)
    assert same_rows([(s.k, s.time, s.values) for s in early], full[: len(early)])


def test_frame_exactly_on_a_grid_time_counts_for_it():
    params = HoldParams(10.0, (True,), (False,), (math.nan,))
    hold = ZeroOrderHold(params)
    rows = [*hold.update(0.1, [(0, 1.0)]), *hold.update(0.2, [(0, 2.0)]), *hold.update(0.25, [(0, 3.0)]), *hold.flush()]
    assert [(s.k, s.values[0]) for s in rows] == [(1, 1.0), (2, 2.0)]


def test_staleness_and_gaps():
    params = HoldParams(10.0, (True, True, False), (True, False, False), (0.0, math.nan, math.nan), stale_after=0.25)
    hold = ZeroOrderHold(params)
    rows = []
    rows += hold.update(0.0, [(0, 0.5), (1, 7.0)])
    rows += hold.update(0.1, [(0, 0.6)])          # measurement 1 not refreshed
    rows += hold.update(0.4, [(0, 0.7)])          # command keeps the samples alive
    rows += hold.update(5.0, [(0, 0.8), (1, 8.0)])  # logger pause: a gap, not 46 stale rows
    rows += hold.flush()
    values = {s.k: s.values for s in rows}
    assert values[2][:2] == (0.6, 7.0) and math.isnan(values[2][2])  # g = 0.2: all fresh; column 2 never seen
    assert math.isnan(values[3][1]) and values[3][0] == 0.6  # 0.3: measurement stale, command held
    assert sorted(values) == [0, 1, 2, 3, 4, 5, 6, 50]
    assert hold.gap == 43 and hold.stale == [0, 4, 0]


def test_bad_parameters_raise():
    with pytest.raises(ValueError, match="rate"):
        HoldParams(0.0, (True,), (False,), (0.0,))
    with pytest.raises(ValueError, match="one entry per column"):
        HoldParams(20.0, (True,), (False, True), (0.0,))


@given(t=st.floats(-1e9, 1e10, allow_nan=False), rate=st.sampled_from([1.0, 20.0, 100.0, 7.3]))
def test_first_index_at_or_after(t, rate):
    k = first_index_at_or_after(t, rate)
    assert grid_time(k, rate) >= t > grid_time(k - 1, rate)
