"""Logs of every shape: any rate from 5 to 100 Hz, absent brake/steer/yaw_rate (issue 10)."""

from pathlib import Path

import numpy as np
import pytest

import vids
from vids.cli import main
from vids.simulate import simulate

EXCERPT = Path(__file__).parent / "data" / "tum_i3_excerpt.csv.gz"


@pytest.fixture(scope="module")
def i3_trace():
    from vids.ingest import ingest_log

    return ingest_log(EXCERPT, "bmw-i3").trace


def test_i3_excerpt_trains_at_10_hz_on_throttle_speed_accel_and_detects(i3_trace, tmp_path):
    assert not {"brake", "steer", "yaw_rate"} & set(i3_trace.columns)
    model = vids.train([i3_trace], epochs=30)
    assert model.sample_rate == pytest.approx(10.0) and model.lead == 1 and model.channels == ()
    # no brake channel: the pedals do not say what the car should do; the response test runs on the torque
    assert model.response is not None and model.response.command == "motor_torque"
    assert not np.isfinite(model.blocked_threshold) and model.stop_speed > 0
    with pytest.raises(vids.InputError, match="motor_torque"):
        model.detect(i3_trace.drop(columns="motor_torque"))
    pedals = vids.train([i3_trace.drop(columns="motor_torque")], epochs=30)
    assert pedals.response is None  # neither the brake nor the torque: no command-response test
    path = tmp_path / "i3.vids"
    model.save(path)
    back = vids.load_model(path)
    v = back.detect(i3_trace)
    assert len(v) == len(i3_trace) and v["r_yaw_rate"].isna().all() and np.isfinite(v["r_accel"].iloc[5:]).all()
    assert {"suspect", "alarm", "s1", "s2"} <= set(v.columns)
    mon = back.monitor()
    stream = [mon.step(r) for r in i3_trace.to_dict("records")]
    assert [int(s.alarm) for s in stream] == v["alarm"].tolist()


def test_a_channel_the_model_lacks_or_needs_is_a_one_line_error(i3_trace, tmp_path, capsys):
    model = vids.train([i3_trace], epochs=10)
    mpath = tmp_path / "i3.vids"
    model.save(mpath)
    extra = tmp_path / "extra.csv"
    vids.write_trace(i3_trace.assign(brake=0.0), extra)
    assert main(["detect", "--model", str(mpath), str(extra), "-o", str(tmp_path / "v.csv")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "'brake'" in err[0] and "trained without it" in err[0]
    full = vids.train([simulate("urban", duration=200, seed=1)], epochs=10, profile="paper")
    with pytest.raises(vids.InputError, match="trained with 'yaw_rate'"):
        full.detect(simulate("urban", duration=20, seed=2).drop(columns=["yaw_rate"]))


@pytest.mark.parametrize("rate", [5.0, 10.0, 40.0])
def test_simulated_drives_train_and_detect_at_other_rates(rate):
    tr = simulate("mixed", duration=400, seed=3, rate_hz=rate)
    model = vids.train([tr], epochs=10, profile="paper")
    assert model.sample_rate == pytest.approx(rate) and model.lead == max(1, round(0.05 * rate))
    assert model.detector.window == max(2, round(0.2 * rate))
    v = model.detect(simulate("urban", duration=30, seed=4, rate_hz=rate))
    assert np.isfinite(v["s1"]).all()
    with pytest.raises(vids.InputError, match="Hz"):
        model.detect(simulate("urban", duration=30, seed=4, rate_hz=20.0 if rate != 20.0 else 10.0))


def test_cross_fitting_folds_hold_every_kind_of_driving():
    from vids.pipeline.crosscal import folds

    four = [(f"d{i}", simulate("urban", duration=400, seed=i)) for i in range(2)]
    (a, b), (b2, a2) = folds(four, 0.05)
    assert [n for n, _ in a] == ["d0[part 1/2]", "d1[part 1/2]"] and a2 == a and b2 == b
    many = [(f"d{i}", simulate("urban", duration=120, seed=i)) for i in range(6)]
    (a, b), _ = folds(many, 0.05)
    assert [n for n, _ in a] == ["d0", "d2", "d4"]
    assert folds([("short", simulate("urban", duration=100, seed=1))], 0.05) == []
    quarters = folds(four, 0.05, k=4)  # 800 s: two folds of 400 s, not four of 200 s
    assert len(quarters) == 2
    long = [(f"d{i}", simulate("urban", duration=900, seed=i)) for i in range(2)]
    four_folds = folds(long, 0.05, k=4)
    assert len(four_folds) == 4
    for fit, test in four_folds:  # every sample is tested once and fitted on in the other folds
        assert sum(len(t) for _, t in fit) + sum(len(t) for _, t in test) == sum(len(t) for _, t in long)
    assert sorted(n for _, test in four_folds for n, _ in test) == sorted(
        f"d{i}[part {j}/4]" for i in range(2) for j in range(1, 5))


def test_a_torque_driven_model_runs_in_the_fleet_as_in_detect(i3_trace, tmp_path):
    from vids.fleet import detect_dataset

    model = vids.train([i3_trace], epochs=30)
    assert model.response.command == "motor_torque"
    model.save(tmp_path / "i3.vids")
    d = tmp_path / "logs"
    d.mkdir()
    vids.write_trace(i3_trace, d / "car1.csv")
    vids.write_trace(i3_trace.drop(columns="motor_torque"), d / "car2.csv")  # lacks what the model runs on
    summary = detect_dataset(tmp_path / "i3.vids", [d], tmp_path / "out").set_index("vehicle")
    assert summary.loc["car1", "error"] == "" and "motor_torque" in summary.loc["car2", "error"]
    import pandas as pd

    got = pd.read_parquet(tmp_path / "out")
    assert len(got) == len(i3_trace) and (got["alarm"].to_numpy() == model.detect(i3_trace)["alarm"].to_numpy()).all()


def test_train_says_the_detector_runs_at_its_own_rate_above_25_hz(tmp_path, capsys):
    from vids.trace import write_trace

    path = tmp_path / "fast.csv"
    write_trace(simulate("mixed", duration=150, seed=3, rate_hz=50.0), path)
    assert main(["train", str(path), "-o", str(tmp_path / "m.vids"), "--epochs", "3"]) == 0
    err = capsys.readouterr().err
    assert "sampled at 50 Hz" in err and "one sample in 3 (16.67 Hz)" in err and "warning: the detector" not in err
    assert vids.load_model(tmp_path / "m.vids").decimation == 3
    assert main(["train", str(path), "-o", str(tmp_path / "p.vids"), "--epochs", "3", "--profile", "paper"]) == 0
    assert "sampled at" not in capsys.readouterr().err  # the paper's own method: reproduced as it is
    assert vids.load_model(tmp_path / "p.vids").decimation == 1
