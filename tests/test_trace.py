"""Trace I/O: schema validation errors name file, column and row; writes are atomic."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap

import numpy as np
import pandas as pd
import pytest

from vids.errors import InputError
from vids.trace import read_trace, write_trace


def good_trace(n: int = 20) -> pd.DataFrame:
    t = np.round(np.arange(n) * 0.05, 9)
    return pd.DataFrame(
        {
            "t": t,
            "throttle": np.linspace(0, 0.5, n),
            "brake": np.zeros(n),
            "steer": np.linspace(-0.1, 0.1, n),
            "speed": np.linspace(5, 6, n),
            "yaw_rate": np.zeros(n),
            "accel": np.full(n, 0.3),
            "attack": np.zeros(n, dtype=int),
            "vehicle_id": ["car-1"] * n,
        }
    )


@pytest.mark.parametrize("suffix", [".csv", ".parquet"])
def test_roundtrip_keeps_values_and_extra_columns(tmp_path, suffix):
    df = good_trace()
    path = tmp_path / f"drive{suffix}"
    write_trace(df, path)
    back = read_trace(path)
    assert list(back.columns) == list(df.columns)
    np.testing.assert_allclose(back["speed"], df["speed"], rtol=1e-8)
    assert back["attack"].dtype == np.int8
    assert (back["vehicle_id"] == "car-1").all()


def write_csv(tmp_path, text: str, name: str = "d.csv"):
    p = tmp_path / name
    p.write_text(textwrap.dedent(text).lstrip())
    return p


HEADER = "t,throttle,brake,steer,speed,yaw_rate,accel\n"


@pytest.mark.parametrize(
    "body, column, row, words",
    [
        ("0,0,0,0,1,0,0\n0.05,0,0,0,abc,0,0\n", "speed", 2, "not a number"),
        ("0,0,0,0,1,0,0\n0.05,1.5,0,0,1,0,0\n", "throttle", 2, "above 1"),
        ("0,0,0,0,1,0,0\n0.05,0,0,-2,1,0,0\n", "steer", 2, "below -1"),
        ("0,0,0,0,-1,0,0\n", "speed", 1, "below 0"),
        ("0,0,0,0,1,0,0\n0,0,0,0,1,0,0\n", "t", 2, "duplicated time"),
        ("0,0,0,0,1,0,0\n0.05,0,0,0,1,0,0\n0.02,0,0,0,1,0,0\n", "t", 3, "backwards"),
        ("0,0,0,0,1,0,0\n0.05,0,0,0,1,inf,0\n", "yaw_rate", 2, "not finite"),
        ("0,0,0,0,1,0,0\n0.05,,0,0,1,0,0\n", "throttle", 2, "missing value"),
        ("0,0,0,0,1,0,0\n0.05,0,0,0,1,0,0\n0.1,0,0,0,1,0,0\n0.11,0,0,0,1,0,0\n", "t", 4, "irregular"),
    ],
)
def test_bad_cells_are_located(tmp_path, body, column, row, words):
    p = write_csv(tmp_path, HEADER + body)
    with pytest.raises(InputError) as err:
        read_trace(p)
    assert err.value.column == column and err.value.row == row
    assert words in str(err.value) and str(p) in str(err.value)
    assert "\n" not in str(err.value)


def test_missing_measurement_is_allowed_as_missing_reading(tmp_path):
    p = write_csv(tmp_path, HEADER + "0,0,0,0,1,0,0\n0.05,0,0,0,,0,0\n")
    df = read_trace(p)
    assert np.isnan(df["speed"].iloc[1])


@pytest.mark.parametrize(
    "header, column, words",
    [
        ("t,throttle,brake,steer,sped,yaw_rate,accel\n", "speed", "misnamed"),
        ("t,throttle,brake,steer,yaw_rate,accel\n", "speed", "missing required column"),
        ("t,throttle,brake,steer,speed,speed,yaw_rate,accel\n", "speed", "duplicated column"),
    ],
)
def test_bad_headers(tmp_path, header, column, words):
    n = header.count(",") + 1
    p = write_csv(tmp_path, header + ",".join(["0"] * n) + "\n")
    with pytest.raises(InputError) as err:
        read_trace(p)
    assert err.value.column == column and words in str(err.value)


def test_empty_binary_truncated_and_unknown_files(tmp_path):
    empty = tmp_path / "e.csv"
    empty.write_bytes(b"")
    with pytest.raises(InputError, match="empty file"):
        read_trace(empty)
    binary = tmp_path / "b.csv"
    binary.write_bytes(b"\x00\x01\x02garbage")
    with pytest.raises(InputError, match="binary"):
        read_trace(binary)
    trunc = write_csv(tmp_path, HEADER + "0,0,0,0,1,0,0\n0.05,0,0,0,1\n")
    with pytest.raises(InputError) as err:
        read_trace(trunc)
    assert err.value.row == 2
    with pytest.raises(InputError, match="unknown trace format"):
        read_trace(tmp_path / "x.json")
    with pytest.raises(InputError, match="no such file"):
        read_trace(tmp_path / "nope.csv")
    headeronly = write_csv(tmp_path, HEADER)
    with pytest.raises(InputError, match="no samples"):
        read_trace(headeronly)


def test_parquet_wrong_types_and_garbage(tmp_path):
    df = good_trace().astype({"speed": str})
    p = tmp_path / "w.parquet"
    df.to_parquet(p)
    with pytest.raises(InputError) as err:
        read_trace(p)
    assert err.value.column == "speed"
    junk = tmp_path / "j.parquet"
    junk.write_bytes(b"PAR1 not really")
    with pytest.raises(InputError, match="Parquet"):
        read_trace(junk)


def test_write_is_atomic_when_killed(tmp_path):
    """A process killed in the middle of a write leaves no file under the final name."""
    target = tmp_path / "big.csv"
    code = textwrap.dedent(
        f"""
        import os, signal, numpy as np, pandas as pd
        import vids.trace.io as tio
        orig = pd.DataFrame.to_csv
        def slow(self, path, **kw):
            orig(self.iloc[:10], path, **kw)   # part of the file is on disk ...
            os.kill(os.getpid(), signal.SIGKILL)  # ... and the process dies
        pd.DataFrame.to_csv = slow
        n = 1000
        df = pd.DataFrame({{c: np.zeros(n) for c in ["throttle","brake","steer","speed","yaw_rate","accel"]}})
        df.insert(0, "t", np.arange(n) * 0.05)
        tio.write_trace(df, {str(target)!r})
        """
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True)
    assert proc.returncode != 0
    assert not target.exists()
    leftovers = [p for p in os.listdir(tmp_path) if p.endswith(".tmp")]
    assert len(leftovers) <= 1  # a killed process cannot clean up, but the final name is never half-written


def test_failed_write_leaves_previous_file(tmp_path):
    target = tmp_path / "d.csv"
    write_trace(good_trace(), target)
    before = target.read_bytes()
    with pytest.raises(InputError):
        write_trace(good_trace().assign(speed=-1.0), target)
    assert target.read_bytes() == before
