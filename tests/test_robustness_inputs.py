"""Robustness of the other entry points: trace reader repairs, writers, attack specs, simulator, CAN logs.

Complements tests/test_trace.py and tests/test_trace_properties.py (which cover the
schema errors one by one): here the documented *repairs* (what vids accepts and
how), row numbers that survive blank lines, unreadable and unwritable files,
fuzzed attack specs and TOML files, and limits on what one call may ask for.
"""

from __future__ import annotations

import gzip
import os
import stat
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from _plant import drive, trained_model
import vids
from vids.attack import load_attack_file, parse_attack
from vids.evaluate import evaluate
from vids.errors import InputError, SpecError, VidsError
from vids.trace import read_trace, write_table, write_trace

HEADER = "t,throttle,brake,steer,speed,yaw_rate,accel\n"


def _csv(tmp_path, text: str | bytes, name="d.csv") -> Path:
    p = tmp_path / name
    p.write_bytes(text if isinstance(text, bytes) else text.encode())
    return p


# -- what the reader repairs, and how ---------------------------------------------------------------------------

def test_documented_repairs(tmp_path):
    rows = "0, 0.1 ,0,0,1,0,0\r\n0.05,0.1,0,0, 1.5 ,0,0\r\n\r\n0.1,0.1,0,0,,0,0\r\n"
    p = _csv(tmp_path, "\ufeff" + HEADER.replace("\n", "\r\n") + rows)  # BOM, CRLF, spaces, a blank line
    tr = read_trace(p)
    assert list(tr["t"]) == [0.0, 0.05, 0.1] and tr["throttle"].iloc[0] == 0.1 and tr["speed"].iloc[1] == 1.5
    assert np.isnan(tr["speed"].iloc[2])  # an empty reading is a missing reading
    df = drive(5.0, seed=1)
    q = tmp_path / "dict.parquet"
    df.astype({"steer": "category"}).to_parquet(q)  # a dictionary-encoded number column is still numbers
    np.testing.assert_array_equal(read_trace(q)["steer"].to_numpy(), df["steer"].to_numpy())
    r = tmp_path / "ints.parquet"
    df.assign(brake=0, t=np.arange(len(df)) * 0.05).astype({"brake": "int64"}).to_parquet(r)
    assert read_trace(r)["brake"].dtype == np.float64


def test_rows_count_file_lines_even_after_blank_lines(tmp_path):
    body = "0,0,0,0,1,0,0\n\n\n0.05,0,0,0,1,0,0\n0.1,0,0,0,-1,0,0\n"
    with pytest.raises(InputError) as err:
        read_trace(_csv(tmp_path, HEADER + body))
    assert err.value.row == 5 and err.value.column == "speed"  # line 6 of the file, as an editor shows it
    with pytest.raises(InputError) as err:
        read_trace(_csv(tmp_path, HEADER + body.replace("-1,0,0\n", "1,0\n")))
    assert err.value.row == 5  # the truncated-line check counts the same way


def test_messages_show_plain_numbers(tmp_path):
    with pytest.raises(InputError) as err:
        read_trace(_csv(tmp_path, HEADER + "0.1,0,0,0,1,0,0\n0.1,0,0,0,1,0,0\n"))
    assert "duplicated time 0.1 " in str(err.value) and "np." not in str(err.value)
    with pytest.raises(InputError) as err:
        read_trace(_csv(tmp_path, HEADER + "0.1,0,0,0,1,0,0\n0.05,0,0,0,1,0,0\n"))
    assert "(0.1 -> 0.05)" in str(err.value)


def test_non_utf8_csv_names_its_line(tmp_path):
    p = _csv(tmp_path, (HEADER + "0,0,0,0,1,0,0\n0.05,0,0,0,1,0,0\n").encode() + b"0.1,0,0,0,1\xe9,0,0\n")
    with pytest.raises(InputError) as err:
        read_trace(p)
    assert err.value.row == 3 and "not UTF-8" in str(err.value)


def test_unreadable_trace_is_an_input_error(tmp_path, monkeypatch):
    p = _csv(tmp_path, HEADER + "0,0,0,0,1,0,0\n")

    def denied(self):
        raise PermissionError(13, "Permission denied", str(self))

    monkeypatch.setattr(Path, "read_bytes", denied)
    with pytest.raises(InputError, match="cannot read .Permission denied") as err:
        read_trace(p)
    assert err.value.file == str(p)


# -- writers ------------------------------------------------------------------------------------------------------

def test_unwritable_destinations_are_input_errors(tmp_path):
    df = drive(2.0, seed=1)
    blocker = tmp_path / "file"
    blocker.write_text("keep")
    folder = tmp_path / "out.csv"
    folder.mkdir()
    for target, words in ((folder, "is a directory"), (blocker / "x.csv", "cannot write here")):
        with pytest.raises(InputError, match=words) as err:
            write_trace(df, target)
        assert err.value.file == str(target)
    assert blocker.read_text() == "keep" and not [p for p in os.listdir(tmp_path) if p.endswith(".tmp")]


def test_a_full_disk_during_a_write_is_an_input_error_and_keeps_the_old_file(tmp_path, monkeypatch):
    target = tmp_path / "v.csv"
    target.write_text("old")

    def full(self, path, **kw):
        Path(path).write_text("half")
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(pd.DataFrame, "to_csv", full)
    with pytest.raises(InputError, match="No space left"):
        write_table(pd.DataFrame({"a": [1]}), target)
    assert target.read_text() == "old" and sorted(os.listdir(tmp_path)) == ["v.csv"]


def test_rewritten_files_keep_their_permissions(tmp_path):
    target = tmp_path / "m.vids"
    trained_model().save(target)
    os.chmod(target, 0o640)
    trained_model().save(target)
    assert stat.S_IMODE(os.stat(target).st_mode) == 0o640


# -- attack specifications and files -------------------------------------------------------------------------

@settings(max_examples=300, deadline=None)
@given(st.text(max_size=60) | st.from_regex(
    r"(dos-(actuator|sensor)|dos|x):[a-z_+ ]{0,20}(@[-0-9.e ]{0,6}(s|ms)?)?(,[a-z]{0,7}=[-0-9.%e a-z]{0,8}){0,4}",
    fullmatch=True))
def test_any_attack_spec_parses_or_is_one_spec_error(spec):
    try:
        attack = parse_attack(spec)
    except SpecError as exc:
        assert "\n" not in str(exc)
        return
    s = attack.schedule
    assert 0 <= s.start < s.end and s.period > 0 and 0 < s.duty <= 1
    assert parse_attack(attack.spec()) == attack  # whatever was accepted means one thing


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(st.binary(max_size=200) | st.from_regex(
    r'(\[\[attack\]\]\n(kind = "[a-z-]{0,14}"\n)?(targets = (\[("[a-z_]{0,8}",? ?){0,3}\]|"[a-z+]{0,12}"|[0-9]+)\n)?'
    r'((start|period|duty|end|color) = ([-0-9.e]{1,6}|"[0-9a-z %]{0,6}"|true|inf|nan)\n){0,3}){0,2}',
    fullmatch=True).map(str.encode))
def test_any_attack_file_loads_or_is_one_spec_error(tmp_path_factory, blob):
    p = tmp_path_factory.mktemp("atk") / "a.toml"
    p.write_bytes(blob)
    try:
        attacks = load_attack_file(p)
    except SpecError as exc:
        assert str(p) in str(exc) and "\n" not in str(exc)
        return
    assert attacks and all(0 < a.schedule.duty <= 1 and a.schedule.period > 0 for a in attacks)


def test_simulator_refuses_requests_it_cannot_hold():
    from vids.simulate import simulate

    with pytest.raises(SpecError, match="shorter drives"):
        simulate("mixed", duration=1e12)  # would have been killed for memory
    with pytest.raises(SpecError, match="shorter drives"):
        simulate("mixed", duration=86400.0 * 7, rate_hz=20.0)


# -- the model's rate --------------------------------------------------------------------------------------------

@pytest.mark.parametrize("dt", [0.1, 0.025, 0.0505, 50.0])
def test_a_rate_the_model_was_not_trained_for_is_refused_everywhere(dt):
    model = trained_model()
    tr = drive(10.0, seed=3).assign(t=lambda d: np.arange(len(d)) * dt)
    for call in (lambda: model.detect(tr), lambda: evaluate(model, [tr], names=["fast.csv"])):
        with pytest.raises(InputError, match="trained at 20 Hz") as err:
            call()
        assert err.value.column == "t"
    with pytest.raises(InputError) as err:
        evaluate(model, [drive(10.0, seed=3), tr], names=["ok.csv", "odd.csv"])
    assert err.value.file == "odd.csv"


def test_a_half_percent_clock_error_is_accepted():
    model = trained_model()
    tr = drive(20.0, seed=3).assign(t=lambda d: np.arange(len(d)) * 0.05 * 1.005)
    assert len(model.detect(tr)) == len(tr)


# -- CAN logs ----------------------------------------------------------------------------------------------------

def test_non_utf8_can_log_names_the_line(tmp_path):
    from vids.can.logs import read_frames
    from vids.can.rav4 import RAV4_LOG

    lines = gzip.decompress(Path(RAV4_LOG).read_bytes()).splitlines(keepends=True)[:400]
    lines[299] = lines[299][:20] + b"\xff" + lines[299][21:]
    for name, data in (("c.log", b"".join(lines)), ("c.log.gz", gzip.compress(b"".join(lines)))):
        p = tmp_path / name
        p.write_bytes(data)
        with pytest.raises(InputError, match="not UTF-8") as err:
            sum(1 for _ in read_frames(p))
        assert err.value.row == 300 and str(p) in str(err.value)


def test_every_user_error_is_a_vids_error():
    for exc in (InputError("x"), SpecError("x"), vids.ModelFileError("x")):
        assert isinstance(exc, VidsError)


# -- fuzzed real files and configurations ----------------------------------------------------------------------

@pytest.fixture(scope="module")
def real_csv(tmp_path_factory):
    p = tmp_path_factory.mktemp("csv") / "d.csv"
    write_trace(drive(3.0, seed=8).assign(attack=0), p)
    return p.read_bytes(), read_trace(p)


@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(st.lists(st.tuples(st.sampled_from(["flip", "byte", "cut", "dup"]), st.integers(0, 10**9),
                          st.integers(0, 255)), min_size=1, max_size=4))
def test_fuzzed_real_csv_is_rejected_or_a_valid_trace(tmp_path_factory, real_csv, hows):
    raw, ref = real_csv
    b = bytearray(raw)
    for kind, pos, arg in hows:
        i = pos % len(b)
        if kind == "flip":
            b[i] ^= 1 << (arg % 8)
        elif kind == "byte":
            b[i] = arg
        elif kind == "cut":
            b = b[:i]
        else:
            b[i:i] = b[i:i + 1 + arg % 40]  # repeat a stretch
        if not b:
            b = bytearray(b"\n")
    p = tmp_path_factory.mktemp("fz") / "d.csv"
    p.write_bytes(bytes(b))
    try:
        tr = read_trace(p)
    except InputError as exc:
        assert "\n" not in str(exc) and str(p) in str(exc)
        return
    vids.validate_trace(tr)  # whatever is accepted is a valid trace ...
    assert tr["t"].is_monotonic_increasing
    assert "attack" not in tr.columns or set(tr["attack"].unique()) <= {0, 1}  # (a flip may rename the column)


def test_edited_can_mappings_parse_or_are_one_input_error():
    import copy
    import tomllib

    from vids.can.ingest import resolve_setup
    from vids.can.mapping import format_mapping, parse_mapping

    base = tomllib.loads(format_mapping(resolve_setup("toyota-rav4-2017").mapping))
    values = [True, 0, -1, 1e308, float("nan"), float("inf"), "x", [], {}, ["a"], {"a": 1}, "0xZZ", 2**70, "<del>"]
    n = 0
    for column, table in base.items():
        keys = list(table) if isinstance(table, dict) else [None]
        for key in keys:
            for value in values:
                doc = copy.deepcopy(base)
                parent, name = (doc, column) if key is None else (doc[column], key)
                if value == "<del>":
                    del parent[name]
                else:
                    parent[name] = value
                try:
                    parse_mapping(doc, source="m.toml")
                except InputError as exc:
                    assert "\n" not in str(exc) and "m.toml" in str(exc)
                n += 1
    assert n > 200


def test_training_on_a_parked_car_is_refused():
    n = 3000
    parked = pd.DataFrame({"t": np.arange(n) * 0.05, **{c: np.zeros(n) for c in
                                                         ("throttle", "brake", "steer", "speed", "yaw_rate", "accel")}})
    with pytest.raises(InputError, match="speed"):
        vids.train([parked], epochs=5)


@pytest.mark.parametrize("spoil", ["all-attacked", "no-accel", "every-other-speed"])
def test_training_data_without_usable_samples_is_refused(spoil):
    tr = drive(60.0, seed=9)
    if spoil == "all-attacked":
        tr["attack"] = 1
    elif spoil == "no-accel":
        tr["accel"] = np.nan
    else:
        tr.loc[::2, "speed"] = np.nan
    with pytest.raises(InputError, match="usable"):
        vids.train([tr], epochs=5)
