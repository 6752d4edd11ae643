"""Offline ingest of CAN logs: the real RAV4 drive, log formats, the CLI, bad input."""

from __future__ import annotations

import gzip
import json
import math

import can
import numpy as np
import pandas as pd
import pytest

from vids.can import CARS, ingest, ingest_frames, read_frames, resolve_setup
from vids.can.decode import KINDS
from vids.can.rav4 import RAV4_CAR, RAV4_LOG
from vids.cli import main
from vids.errors import InputError, VidsError
from vids.trace import read_trace, validate_trace

#: what the embedded log holds (counted independently of python-can below)
RAV4_FRAMES = 135_468
RAV4_CAN0_FRAMES = 53_800


@pytest.fixture(scope="module")
def rav4():
    return ingest(RAV4_LOG, car=RAV4_CAR)


@pytest.fixture(scope="module")
def can0_head():
    """The first 8000 can0 frames, re-timed to start at 0 (so every format keeps the clock)."""
    frames = [m for m in read_frames(RAV4_LOG) if m.channel == "can0"][:8000]
    t0 = frames[0].timestamp
    return [
        can.Message(timestamp=round(m.timestamp - t0, 6), arbitration_id=m.arbitration_id, data=m.data,
                    is_extended_id=False, channel="can0")
        for m in frames
    ]


def test_log_line_count_matches_frames():
    with gzip.open(RAV4_LOG, "rt") as fh:
        lines = [line for line in fh if line.strip()]
    assert len(lines) == RAV4_FRAMES
    assert sum(" can0 " in line for line in lines) == RAV4_CAN0_FRAMES


def test_rav4_ingest_counts_every_frame(rav4):
    trace, report = rav4
    assert report.frames == RAV4_FRAMES
    assert sum(report.kinds.values()) == RAV4_FRAMES and set(report.kinds) == set(KINDS)
    assert report.kinds["other_channel"] == RAV4_FRAMES - RAV4_CAN0_FRAMES
    assert report.undecodable == 0 and report.checksum_failed == 0
    assert report.kinds["unknown_id"] == 16_060 and len(report.unknown_ids) == 59  # IDs the DBC does not know
    assert report.decoded_by_message == {"KINEMATICS": 4974, "STEER_ANGLE_SENSOR": 4974, "WHEEL_SPEEDS": 4974,
                                         "BRAKE_MODULE": 2487, "GAS_PEDAL": 1890}
    assert report.missing_columns == () and report.out_of_order == 0
    assert report.channels == {"can0": 53_800, "can1": 45_000, "can2": 12_434, "can3": 24_234}


def test_rav4_trace_is_a_valid_uniform_grid(rav4):
    trace, report = rav4
    validate_trace(trace)
    dt = np.diff(trace["t"].to_numpy())
    assert np.allclose(dt, 0.05, atol=1e-9)
    assert report.samples == len(trace) == 1200 and report.duration == pytest.approx(59.95)
    assert report.t_start == pytest.approx(46408.60) and abs(report.t_start * 20 - round(report.t_start * 20)) < 1e-6
    assert trace.notna().all().all()
    # highway drive: 8 to 20 m/s, pedal up to 39 %, steering within a few degrees
    assert 7.5 < trace.speed.min() < trace.speed.max() < 20.5
    assert trace.throttle.max() == pytest.approx(0.39)
    assert np.abs(trace.steer).max() * 540 < 5.0


def test_offline_ingest_never_looks_ahead(rav4, can0_head):
    """Cutting the log after a frame changes no sample before that frame's time."""
    setup = resolve_setup(RAV4_CAR)
    full = ingest_frames(can0_head, setup, channel=None)
    cut = can0_head[:5000]
    part = ingest_frames(cut, setup, channel=None)
    t_cut = cut[-1].timestamp - full.report.t_start
    keep = part.trace["t"] < t_cut
    assert keep.sum() > 50
    pd.testing.assert_frame_equal(part.trace[keep], full.trace.iloc[: int(keep.sum())])


@pytest.mark.parametrize("suffix", [".log", ".log.gz", ".asc", ".blf", ".trc", ".csv", ".asc.gz"])
def test_log_formats_give_the_same_trace(tmp_path, can0_head, suffix):
    path = tmp_path / f"drive{suffix}"
    with can.Logger(str(path)) as logger:
        for m in can0_head:
            logger.on_message_received(m)
    reference = ingest_frames(can0_head, resolve_setup(RAV4_CAR), channel=None).trace
    got = ingest(path, car=RAV4_CAR, channel=None)
    assert got.report.frames == len(can0_head)
    pd.testing.assert_frame_equal(got.trace, reference)


def _on_log_clock(result):
    tr, report = result
    return tr.set_index(np.round((tr.t + report.t_start) * 100).astype(int)).drop(columns="t")


def test_rate_option(can0_head):
    setup = resolve_setup(RAV4_CAR)
    ten = ingest_frames(can0_head, setup, rate_hz=10.0, channel=None)
    twenty = ingest_frames(can0_head, setup, rate_hz=20.0, channel=None)
    assert np.allclose(np.diff(ten.trace.t), 0.1)
    # every 10 Hz grid time is a 20 Hz grid time, and the hold gives the same values there
    a, b = _on_log_clock(ten), _on_log_clock(twenty)
    common = a.index.intersection(b.index)
    assert len(common) >= len(a) - 1
    pd.testing.assert_frame_equal(a.loc[common], b.loc[common])
    with pytest.raises(VidsError, match="rate"):
        ingest_frames(can0_head, setup, rate_hz=0.0)


def test_damaged_frames_are_counted_not_fatal(can0_head):
    frames = list(can0_head[:3000])
    gas = [i for i, m in enumerate(frames) if m.arbitration_id == 0x2C1]
    bad = bytearray(frames[gas[3]].data)
    bad[-1] ^= 0xFF
    frames[gas[3]] = can.Message(timestamp=frames[gas[3]].timestamp, arbitration_id=0x2C1, data=bad,
                                 channel="can0", is_extended_id=False)
    frames[gas[5]] = can.Message(timestamp=frames[gas[5]].timestamp, arbitration_id=0x2C1, data=b"\x00",
                                 channel="can0", is_extended_id=False)
    frames.insert(10, can.Message(timestamp=frames[10].timestamp, arbitration_id=0x7AB, data=b"\x01",
                                  channel="can0", is_extended_id=False))
    report = ingest_frames(frames, resolve_setup(RAV4_CAR), channel=None).report
    assert report.checksum_failed == 1 and report.undecodable == 1
    assert report.failed_by_message == {"GAS_PEDAL": 2}
    assert report.unknown_ids["0x7AB"] == 1
    assert "checksum failed 1" in report.summary() and "undecodable 1" in report.summary()


def test_partial_mapping_fills_and_reports(can0_head, tmp_path):
    mapping = tmp_path / "m.toml"
    mapping.write_text('dbc = "opendbc:toyota_new_mc_pt"\n[speed]\nmessage = "SPEED"\nsignal = "SPEED"\n'
                       '[throttle]\nmessage = "GAS_PEDAL_HYBRID"\nsignal = "GAS_PEDAL"\n')
    result = ingest_frames(can0_head, resolve_setup(mapping=mapping), channel=None)
    tr, report = result
    assert set(report.missing_columns) == {"throttle", "brake", "steer", "yaw_rate", "accel"}
    assert (tr.throttle == 0).all() and (tr.brake == 0).all() and tr.yaw_rate.isna().all()
    assert any("throttle: mapped, but no frame of it decoded" in n for n in report.notes)
    # SPEED (0x0B4) is the speedometer value: 1-4 % above the mean wheel speed
    speedo = _on_log_clock(result).speed
    wheels = _on_log_clock(ingest_frames(can0_head, resolve_setup(RAV4_CAR), channel=None)).speed
    common = speedo.index.intersection(wheels.index)
    assert 1.01 < np.median(speedo[common] / wheels[common]) < 1.04


def test_no_mapped_signal_is_a_clear_error(tmp_path, can0_head):
    mapping = tmp_path / "honda.toml"
    mapping.write_text('dbc = "opendbc:acura_ilx_2016_nidec"\n[speed]\nmessage = "VEHICLE_STATE"\nsignal = "VEHICLE_SPEED"\n')
    with pytest.raises(InputError, match="none of the mapped messages decoded .VEHICLE_STATE .0x300.*wrong car or DBC"):
        ingest_frames(can0_head, resolve_setup(mapping=mapping), channel=None)
    with pytest.raises(InputError, match="no frames on channel 'can7'; channels in the log: can0"):
        ingest_frames(can0_head, resolve_setup(RAV4_CAR), channel="can7")


def test_read_errors_are_one_line(tmp_path):
    bad = tmp_path / "bad.log"
    bad.write_text("(1.0) can0 123#0011\n(1.1) can0 zz#\n")
    with pytest.raises(InputError, match=r"bad.log: row 2: malformed candump -L record after frame 1"):
        list(read_frames(bad))
    with pytest.raises(InputError, match="unknown CAN log format '.xyz'"):
        list(read_frames(tmp_path / "drive.xyz"))
    with pytest.raises(InputError, match="no such file"):
        list(read_frames(tmp_path / "none.log"))


def test_mf4_without_asammdf_is_a_clear_error(tmp_path, monkeypatch):
    import importlib.util

    path = tmp_path / "drive.mf4"
    path.write_bytes(b"MDF     4.10    ")
    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec", lambda name, *a: None if name == "asammdf" else real(name, *a))
    with pytest.raises(VidsError, match=r"MF4 needs the optional asammdf package: pip install 'vids\[mf4\]'"):
        list(read_frames(path))


def test_cli_ingest_writes_a_trace_and_report(tmp_path, capsys):
    out, rep = tmp_path / "rav4.csv", tmp_path / "rav4.json"
    assert main(["ingest-can", str(RAV4_LOG), "--car", RAV4_CAR, "-o", str(out), "--report", str(rep)]) == 0
    trace = read_trace(out)
    assert len(trace) == 1200
    report = json.loads(rep.read_text())
    assert report["frames"] == RAV4_FRAMES and report["kinds"]["undecodable"] == 0
    err = capsys.readouterr().err
    assert "135468 frames" in err and "1200 samples" in err


def test_cli_help_names_the_cars(capsys):
    with pytest.raises(SystemExit) as exit_:
        main(["ingest-can", "--help"])
    assert exit_.value.code == 0
    text = capsys.readouterr().out
    assert all(name in text for name in CARS) and "toyota-rav4-2017" in text


@pytest.mark.parametrize(
    "args, message",
    [
        (["--car", "toyota-rav5-2017", "-o", "x.csv"], "unknown car 'toyota-rav5-2017' (did you mean toyota-rav4-2017"),
        (["-o", "x.csv"], "give --car NAME or --mapping FILE"),
        (["--car", RAV4_CAR, "-o", "x.json"], "x.json: unknown trace format"),
        (["--car", RAV4_CAR, "-o", "x.csv", "--rate", "-5"], "rate must be in (0, 10000] Hz"),
        (["--car", RAV4_CAR, "-o", "x.csv", "--dbc", "opendbc:nosuch"], "opendbc has no database 'nosuch'"),
    ],
)
def test_cli_user_errors_exit_2_with_one_line(tmp_path, capsys, monkeypatch, args, message):
    monkeypatch.chdir(tmp_path)
    assert main(["ingest-can", str(RAV4_LOG), *args]) == 2
    err = capsys.readouterr().err.strip()
    assert message in err and len(err.splitlines()) == 1 and "Traceback" not in err


def test_cli_show_mapping_reads_back(tmp_path, capsys):
    assert main(["ingest-can", "--car", RAV4_CAR, "--show-mapping"]) == 0
    path = tmp_path / "m.toml"
    path.write_text(capsys.readouterr().out)
    from vids.can import load_mapping

    assert load_mapping(path) == CARS[RAV4_CAR].mapping


def test_stale_measurements_go_missing_in_a_dropout(can0_head):
    """Drop every KINEMATICS frame for 2 s: yaw rate and accel read missing after 1 s, commands hold."""
    t_lo, t_hi = 3.0, 5.0
    frames = [m for m in can0_head if not (m.arbitration_id == 0x24 and t_lo <= m.timestamp < t_hi)]
    tr, report = ingest_frames(frames, resolve_setup(RAV4_CAR), channel=None)
    t_abs = tr.t + report.t_start
    gone = (t_abs >= t_lo + 1.0 + 0.05) & (t_abs < t_hi)
    assert tr.loc[gone, "yaw_rate"].isna().all() and tr.loc[gone, "accel"].isna().all()
    assert tr.loc[gone, "speed"].notna().all()
    assert report.stale["yaw_rate"] == report.stale["accel"]
    assert gone.sum() <= report.stale["accel"] <= gone.sum() + 2  # the edges at 4.0 s and 5.0 s
    assert math.isclose(gone.sum(), (t_hi - t_lo - 1.0) / 0.05, abs_tol=1)
