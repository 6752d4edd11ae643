"""``vids train`` and ``vids detect`` end to end (in-process CLI)."""

import pandas as pd
import numpy as np
import pytest

from _plant import drive
from vids.cli import main
from vids.trace import write_trace


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    d = tmp_path_factory.mktemp("cli")
    paths = []
    for s in (1, 2):
        tr = drive(120.0, seed=40 + s)
        tr["attack"] = 0
        tr.loc[100:120, "attack"] = 1  # left out of training
        p = d / f"train{s}.csv"
        write_trace(tr, p)
        paths.append(str(p))
    attacked = d / "attacked.parquet"
    write_trace(drive(60.0, seed=49, actuator_attack=("throttle", "brake"), pwm={"start": 10.0}), attacked)
    model = d / "m.vids"
    return d, paths, str(attacked), str(model)


def test_train_then_detect(files, capsys):
    d, paths, attacked, model = files
    assert main(["train", *paths, "-o", model, "--seed", "3", "--epochs", "40", "--window", "8", "--profile", "paper",
                 "--false-alarm-rate", "0.01"]) == 0
    out, err = capsys.readouterr()
    assert "thresholds t1" in out and "epoch" in out and "ukf-mlp" in out and "kf-physics" in out
    assert out.startswith("profile paper:") and "0.01 per sample" in out
    assert "training on" in err
    assert "vids train: warning: only" in err and "calibrated for 0.01 per sample" in err  # minutes of driving, not an hour
    for method in ("ukf-mlp", "kf-physics"):
        verdicts = d / f"v-{method}.csv"
        assert main(["detect", "--model", model, attacked, "-o", str(verdicts), "--method", method]) == 0
        line = capsys.readouterr().out.strip().splitlines()[-1]
        assert line.startswith("samples 1200, alarms") and "f1" in line and "tp_rate" in line
        v = pd.read_csv(verdicts)
        assert list(v.columns) == ["t", "alarm", "s1", "s2", "r_speed", "r_yaw_rate", "r_accel", "nis", "gated",
                                   "missing", "reset", "bridged", "suspect", "attack"]
        assert len(v) == 1200
    verdicts = d / "v.parquet"
    assert main(["detect", "--model", model, attacked, "-o", str(verdicts), "--no-adapt", "--threshold", "1e9"]) == 0
    assert "alarms 0 " in capsys.readouterr().out
    assert pd.read_parquet(verdicts)["alarm"].sum() == 0


def test_user_errors_exit_2(files, capsys, tmp_path):
    d, paths, attacked, model = files
    bad = tmp_path / "bad.vids"
    bad.write_bytes(b"garbage")
    assert main(["detect", "--model", str(bad), attacked, "-o", str(tmp_path / "v.csv")]) == 2
    err = capsys.readouterr().err
    assert str(bad) in err and len(err.strip().splitlines()) == 1
    slow = tmp_path / "slow.csv"
    write_trace(drive(20.0, seed=1, dt=0.1), slow)
    if not (d / "m.vids").exists():
        assert main(["train", *paths, "-o", model, "--epochs", "5"]) == 0
    assert main(["detect", "--model", model, str(slow), "-o", str(tmp_path / "v.csv")]) == 2
    assert "trained at 20 Hz" in capsys.readouterr().err
    odd = tmp_path / "odd.csv"
    slow = drive(60.0, seed=1)
    slow["t"] = np.arange(len(slow)) * 0.5  # 2 Hz: outside the 5-100 Hz vids supports
    write_trace(slow, odd)
    assert main(["train", str(odd), "-o", str(tmp_path / "x.vids")]) == 2
    assert "outside the 5-100 Hz" in capsys.readouterr().err


def test_train_profile_robust(files, capsys, tmp_path):
    d, paths, attacked, _ = files
    out_model = tmp_path / "robust.vids"
    assert main(["train", *paths, "-o", str(out_model), "--epochs", "20", "--profile", "robust"]) == 0
    out = capsys.readouterr().out
    assert out.startswith("profile robust:") and "1 false alarm(s)/h" in out and "gate 8 sigma on speed, yaw_rate" in out
    from vids.pipeline.modelfile import load_model

    m = load_model(out_model)
    assert m.profile == "robust" and m.gating.gates().tolist() == [8.0, 8.0, 0.0] and m.detector.gamma == 0.0
    with pytest.raises(SystemExit) as exc:
        main(["train", *paths, "-o", str(out_model), "--profile", "fast"])
    assert exc.value.code == 2 and "invalid choice" in capsys.readouterr().err


def test_training_advice_by_minutes_of_driving():
    from vids.commands.train import GOOD_MINUTES, MIN_MINUTES, training_advice

    hourly = "1 false alarm(s)/h"
    assert training_advice(MIN_MINUTES - 1, hourly).startswith("warning: only 29.0 min")
    assert "calibrated for 1 false alarm(s)/h" in training_advice(5.0, hourly)
    assert training_advice(MIN_MINUTES, hourly).startswith("note: 30.0 min") and "Round 14" in training_advice(45.0, hourly)
    assert training_advice(GOOD_MINUTES, hourly) is None and training_advice(600.0, "0.01 per sample") is None


def test_train_cross_folds(tmp_path, capsys):
    paths = []
    for s in (1, 2):  # 640 s in all: room for two folds of 300 s, not for the three asked for
        p = tmp_path / f"d{s}.csv"
        write_trace(drive(320.0, seed=60 + s), p)
        paths.append(str(p))
    out_model = tmp_path / "m.vids"
    assert main(["train", *paths, "-o", str(out_model), "--epochs", "5", "--cross-folds", "3"]) == 0
    from vids.pipeline.modelfile import load_model

    m = load_model(out_model)
    assert m.training["cross_fitted"] and m.training["cross_folds"] == 2
    capsys.readouterr()
    assert main(["train", *paths, "-o", str(tmp_path / "bad.vids"), "--cross-folds", "1"]) != 0
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "cross_folds must be an integer of at least 2" in err[0]
    assert not (tmp_path / "bad.vids").exists()
