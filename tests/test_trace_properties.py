"""Property and fuzz tests that attack the trace reader.

* any valid trace is accepted and round-trips;
* any single corruption of a valid trace is rejected, naming the right column and row;
* random bytes never crash the CSV reader with anything but an InputError.
"""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from vids.errors import InputError
from vids.trace import read_trace, validate_trace, write_trace
from vids.trace.schema import REQUIRED

FAST = settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])


@st.composite
def valid_traces(draw):
    n = draw(st.integers(2, 60))
    rate = draw(st.sampled_from([10.0, 20.0, 50.0, 100.0]))
    t0 = draw(st.floats(0, 1e5, allow_nan=False))
    seed = draw(st.integers(0, 2**32 - 1))
    rng = np.random.default_rng(seed)
    jitter = rng.uniform(-0.2, 0.2, n) / rate  # a real logger is not perfectly regular
    t = t0 + np.arange(n) / rate + jitter
    return pd.DataFrame(
        {
            "t": t,
            "throttle": rng.uniform(0, 1, n),
            "brake": rng.uniform(0, 1, n),
            "steer": rng.uniform(-1, 1, n),
            "speed": rng.uniform(0, 60, n),
            "yaw_rate": rng.normal(0, 0.3, n),
            "accel": rng.normal(0, 2, n),
        }
    )


@FAST
@given(valid_traces())
def test_any_valid_trace_is_accepted_and_roundtrips(tmp_path_factory, df):
    out = validate_trace(df)
    assert len(out) == len(df)
    p = tmp_path_factory.mktemp("rt") / "d.csv"
    write_trace(df, p)
    back = read_trace(p)
    np.testing.assert_allclose(back[list(REQUIRED)].to_numpy(), df[list(REQUIRED)].to_numpy(), rtol=1e-8, atol=1e-12)


CORRUPTIONS = {
    "text": lambda col: "oops",
    "inf": lambda col: float("inf"),
    "range": lambda col: {"throttle": 1.5, "brake": -0.2, "steer": 3.0, "speed": -1.0}.get(col),
    "nan": lambda col: float("nan") if col in ("t", "throttle", "brake", "steer") else None,
}


@FAST
@given(valid_traces(), st.sampled_from(REQUIRED), st.sampled_from(sorted(CORRUPTIONS)), st.data())
def test_any_single_corruption_is_located(df, column, kind, data):
    value = CORRUPTIONS[kind](column)
    if value is None or (column == "t" and kind == "range"):
        return  # this corruption is valid for this column (e.g. NaN speed is a missing reading)
    row = data.draw(st.integers(0, len(df) - 1))
    bad = df.astype({column: object})
    bad.loc[row, column] = value
    with pytest.raises(InputError) as err:
        validate_trace(bad, source="x.csv")
    assert err.value.column == column
    assert err.value.row == row + 1


@FAST
@given(valid_traces(), st.data())
def test_time_corruption_is_located(df, data):
    row = data.draw(st.integers(1, len(df) - 1))
    bad = df.copy()
    bad.loc[row, "t"] = bad.loc[row - 1, "t"]  # duplicate
    with pytest.raises(InputError) as err:
        validate_trace(bad)
    assert err.value.column == "t" and err.value.row == row + 1


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(st.binary(max_size=400) | st.text(max_size=400).map(lambda s: s.encode()))
def test_fuzz_csv_reader_raises_only_input_error(tmp_path_factory, blob):
    p = tmp_path_factory.mktemp("fz") / "f.csv"
    header = b"t,throttle,brake,steer,speed,yaw_rate,accel\n"
    for content in (blob, header + blob):
        p.write_bytes(content)
        try:
            read_trace(p)
        except InputError as exc:
            assert "\n" not in str(exc)
