"""``vids simulate`` on the command line."""

from __future__ import annotations

import numpy as np
import pytest

from vids.cli import main
from vids.trace import read_trace


def test_writes_a_trace_and_one_summary_line(tmp_path, capsys):
    out = tmp_path / "drive.csv"
    assert main(["simulate", "-o", str(out), "--scenario", "urban", "--duration", "20", "--seed", "4"]) == 0
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "urban" in err[0] and "400 samples" in err[0] and "no attack" in err[0]
    tr = read_trace(out)
    assert len(tr) == 400 and tr["attack"].sum() == 0 and "applied_throttle" in tr
    assert not list(tmp_path.glob(".*.tmp"))  # atomic write left no temporary file


def test_attacks_from_specs_and_toml_parquet(tmp_path, capsys):
    toml = tmp_path / "a.toml"
    toml.write_text('[[attack]]\nkind = "dos-sensor"\ntargets = ["speed"]\nstart = 5\nperiod = 1\nduty = 0.5\n')
    out = tmp_path / "drive.parquet"
    argv = ["simulate", "-o", str(out), "--scenario", "highway", "--duration", "10", "--rate", "20",
            "--attack", "dos-actuator:throttle@2s,period=2s,duty=0.5,end=6s", "--attack", str(toml)]
    assert main(argv) == 0
    assert "dos-actuator:throttle@2s" in capsys.readouterr().err
    tr = read_trace(out)
    t = tr["t"].to_numpy()
    throttle = (t >= 2) & (t < 6) & (np.mod(t - 2, 2) < 1)
    speed = (t >= 5) & (np.mod(t - 5, 1) < 0.5)
    np.testing.assert_array_equal(tr["attack"], (throttle | speed).astype(int))
    assert (tr.loc[speed, "speed"] == 0).all() and (tr.loc[throttle, "applied_throttle"] == 0).all()


@pytest.mark.parametrize("argv, message", [
    (["--attack", "dos-actuator:gas@20s"], "cannot target 'gas'"),
    (["--attack", "missing.toml"], "no such attack file"),
    (["--scenario", "moon"], "unknown scenario 'moon'"),
    (["--duration", "-3"], "duration must be a positive"),
    (["-o", "x.xlsx"], "unknown trace format '.xlsx'"),
    ([], "-o TRACE is required"),
])
def test_user_errors_exit_2_with_one_line(tmp_path, capsys, monkeypatch, argv, message):
    monkeypatch.chdir(tmp_path)
    out = [] if "-o" in argv or not argv else ["-o", "out.csv"]
    assert main(["simulate", *out, *argv]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and message in err and err.startswith("vids simulate: error:")
    assert not (tmp_path / "out.csv").exists()


def test_list_scenarios(capsys):
    assert main(["simulate", "--list-scenarios"]) == 0
    names = [line.split()[0] for line in capsys.readouterr().out.splitlines()]
    assert names == ["urban", "suburban", "highway", "mixed"]


def test_vehicle_option_and_list_vehicles(tmp_path, capsys):
    assert main(["simulate", "--list-vehicles"]) == 0
    names = [line.split()[0] for line in capsys.readouterr().out.splitlines()]
    assert names[0] == "sedan" and {"van", "ev", "towing"} <= set(names)
    out = tmp_path / "ev.csv"
    assert main(["simulate", "-o", str(out), "--scenario", "urban", "--duration", "10", "--vehicle", "ev"]) == 0
    assert ", ev," in capsys.readouterr().err
    tr = read_trace(out)
    assert {"gear", "engine_rpm", "motor_torque", "regen"} <= set(tr.columns) and (tr["gear"] == 1).all()


def test_unknown_vehicle_exits_2_naming_the_choices(tmp_path, capsys):
    assert main(["simulate", "-o", str(tmp_path / "x.csv"), "--vehicle", "bus"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "unknown vehicle 'bus' (choose from sedan, van, ev, towing, or drawn:N)" in err
    assert not (tmp_path / "x.csv").exists()
