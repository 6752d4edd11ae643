"""Attack schedules, specs, TOML files and sensor DoS on existing traces."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from vids.attack import (
    ActuatorDos, Attack, PwmSchedule, SensorDos, apply_attacks, load_attack_file, parse_attack,
)
from vids.errors import InputError, SpecError
from vids.trace import COMMANDS, MEASUREMENTS


def formula(t, start, period, duty, end):
    return (t >= start) & (t < end) & (np.mod(t - start, period) < duty * period)


@settings(max_examples=80, deadline=None)
@given(
    start=st.floats(0, 100, allow_nan=False), period=st.floats(0.05, 10), duty=st.floats(0.01, 1.0),
    length=st.floats(0.1, 200) | st.just(math.inf), rate=st.sampled_from([10.0, 20.0, 50.0, 100.0]),
)
def test_blocked_is_the_pwm_formula(start, period, duty, length, rate):
    t = np.round(np.arange(4000) / rate, 6)
    s = PwmSchedule(start, period, duty, start + length)
    np.testing.assert_array_equal(s.blocked(t), formula(t, start, period, duty, start + length))


def test_pwm_edges_at_20_hz():
    t = np.round(np.arange(0, 600) / 20.0, 6)
    b = dict(zip(t.tolist(), PwmSchedule(20.0, 2.0, 0.5, 26.0).blocked(t).tolist()))
    assert not b[19.95] and b[20.0] and b[20.95] and not b[21.0] and b[22.0] and not b[23.0] and b[24.95]
    assert not b[26.0] and not b[27.0]  # end is exclusive
    assert PwmSchedule(5.0, 1.0, 1.0).blocked(t).sum() == (t >= 5.0).sum()  # duty 1: blocked throughout


@pytest.mark.parametrize("kwargs, match", [
    ({"start": -1.0}, "start"), ({"period": 0.0}, "period"), ({"duty": 0.0}, "duty"), ({"duty": 1.5}, "duty"),
    ({"start": 10.0, "end": 5.0}, "end"), ({"period": math.inf}, "period"), ({"start": "20"}, "number"),
])
def test_bad_schedules(kwargs, match):
    with pytest.raises(SpecError, match=match):
        PwmSchedule(**kwargs)


def test_parse_forms_and_defaults():
    a = parse_attack("dos-actuator:throttle+brake")
    assert a == ActuatorDos(("throttle", "brake"), PwmSchedule(20.0, 2.0, 0.5, math.inf))
    assert isinstance(a, Attack) and a.kind == "dos-actuator"
    b = parse_attack(" dos-sensor : accel @ 35 , period = 500ms , duty = 25% , end = 80s ")
    assert b == SensorDos(("accel",), PwmSchedule(35.0, 0.5, 0.25, 80.0))
    assert parse_attack("dos-sensor:all").targets == MEASUREMENTS
    assert parse_attack("dos-actuator:steer+throttle,start=3,end=inf").targets == ("throttle", "steer")
    assert parse_attack("dos-actuator:brake@20s").spec() == "dos-actuator:brake@20s,period=2s,duty=0.5"


@settings(max_examples=60, deadline=None)
@given(
    kind=st.sampled_from(["dos-actuator", "dos-sensor"]), data=st.data(),
    start=st.floats(0, 1e4, allow_nan=False), period=st.floats(1e-3, 1e3), duty=st.floats(1e-3, 1.0),
    length=st.floats(1e-3, 1e4) | st.just(math.inf),
)
def test_spec_round_trips(kind, data, start, period, duty, length):
    allowed = COMMANDS if kind == "dos-actuator" else MEASUREMENTS
    targets = data.draw(st.lists(st.sampled_from(allowed), min_size=1, unique=True))
    end = start + length
    if end <= start:
        return
    cls = ActuatorDos if kind == "dos-actuator" else SensorDos
    a = cls(tuple(targets), PwmSchedule(start, period, duty, end))
    assert parse_attack(a.spec()) == a


@pytest.mark.parametrize("spec, match", [
    ("", "missing ':'"),
    ("dos-actuator", "missing ':'"),
    ("dos-brakes:throttle", "unknown attack kind 'dos-brakes' \\(allowed: dos-actuator, dos-sensor\\)"),
    ("dos-actuator:", "no targets"),
    ("dos-actuator:speed", "cannot target 'speed' \\(allowed: throttle, brake, steer"),
    ("dos-sensor:throttle", "cannot target 'throttle' \\(allowed: speed, yaw_rate, accel"),
    ("dos-actuator:throttle@", "nothing after '@'"),
    ("dos-actuator:throttle@soon", "start must be a time"),
    ("dos-actuator:throttle,period=2h", "period must be a time"),
    ("dos-actuator:throttle,dutty=0.5", "unknown option 'dutty' \\(allowed: period=, duty=, end=, start=\\)"),
    ("dos-actuator:throttle,duty", "needs a value"),
    ("dos-actuator:throttle,duty=half", "duty must be a fraction"),
    ("dos-actuator:throttle,duty=0", "duty must be in \\(0, 1\\]"),
    ("dos-actuator:throttle,duty=150%", "duty must be in"),
    ("dos-actuator:throttle@20s,end=10s", "end \\(10 s\\) must be after start"),
    ("dos-actuator:throttle,period=1,period=2", "given twice"),
    ("dos-actuator:throttle,,duty=0.5", "empty option"),
])
def test_bad_specs_are_one_line_spec_errors(spec, match):
    with pytest.raises(SpecError, match=match) as info:
        parse_attack(spec)
    assert "\n" not in str(info.value) and str(info.value).startswith("attack ")


def test_toml_files(tmp_path):
    good = tmp_path / "attacks.toml"
    good.write_text(
        '[[attack]]\nkind = "dos-actuator"\ntargets = ["throttle", "brake"]\nstart = 20\nperiod = 2.0\n'
        'duty = 0.5\nend = 80.0\n\n[[attack]]\nkind = "dos-sensor"\ntargets = "speed+accel"\nstart = "30s"\n'
        'end = "inf"\n'
    )
    a, b = load_attack_file(good)
    assert a == parse_attack("dos-actuator:throttle+brake@20,end=80")
    assert b == parse_attack("dos-sensor:speed+accel@30")
    cases = {
        "[[attack]]\nkind = 'dos-sensor'\n": "#1: missing key 'targets'",
        "[[attack]]\nkind = 'dos-sensor'\ntargets = ['speed']\ndutty = 0.5\n": "unknown key 'dutty' \\(allowed: kind",
        "[[attack]]\nkind = 'dos-sensor'\ntargets = ['speed']\n[[attack]]\nkind = 'dos-x'\ntargets = ['a']\n":
            "#2: unknown attack kind",
        "[[attack]]\nkind = 'dos-sensor'\ntargets = ['speed']\nduty = true\n": "duty must be a number",
        "[[attack]]\nkind = 'dos-sensor'\ntargets = 5\n": "targets must be",
        "attack = 3\n": "no \\[\\[attack\\]\\] tables",
        "title = 'x'\n": "unknown top-level key 'title'",
        "[[attack]\n": "not valid TOML",
    }
    for i, (text, match) in enumerate(cases.items()):
        path = tmp_path / f"bad{i}.toml"
        path.write_text(text)
        with pytest.raises(SpecError, match=match) as info:
            load_attack_file(path)
        assert str(info.value).startswith(str(path))
    with pytest.raises(SpecError, match="no such attack file"):
        load_attack_file(tmp_path / "missing.toml")


def _trace(n=200, rate=20.0, seed=0):
    rng = np.random.default_rng(seed)
    return pd.DataFrame({
        "t": np.round(np.arange(n) / rate, 6), "throttle": rng.uniform(0, 1, n), "brake": np.zeros(n),
        "steer": rng.uniform(-0.1, 0.1, n), "speed": rng.uniform(5, 20, n), "yaw_rate": rng.normal(0, 0.1, n),
        "accel": rng.normal(0, 1, n), "vehicle_id": "car-1",
    })


@settings(max_examples=40, deadline=None)
@given(targets=st.lists(st.sampled_from(MEASUREMENTS), min_size=1, unique=True), start=st.floats(0, 9),
       period=st.floats(0.1, 3), duty=st.floats(0.05, 1.0))
def test_sensor_dos_zeroes_exactly_the_targets_on_blocked_rows(targets, start, period, duty):
    tr = _trace()
    before = tr.copy()
    attack = SensorDos(tuple(targets), PwmSchedule(start, period, duty))
    out = attack.apply(tr)
    pd.testing.assert_frame_equal(tr, before)  # never mutates its input
    mask = formula(tr["t"].to_numpy(), start, period, duty, math.inf)
    np.testing.assert_array_equal(out["attack"].to_numpy(), mask.astype(np.int8))
    for m in MEASUREMENTS:
        np.testing.assert_array_equal(out[f"clean_{m}"], tr[m])
        expected = np.where(mask, 0.0, tr[m]) if m in targets else tr[m].to_numpy()
        np.testing.assert_array_equal(out[m], expected)
    for c in ("t", *COMMANDS, "vehicle_id"):
        pd.testing.assert_series_equal(out[c], tr[c])


def test_sensor_attacks_compose():
    tr = _trace()
    first = SensorDos(("speed",), PwmSchedule(1.0, 2.0, 0.5))
    second = SensorDos(("accel",), PwmSchedule(2.0, 1.0, 0.25))
    out = apply_attacks(tr, [first, "dos-sensor:accel@2s,period=1s,duty=0.25"])
    t = tr["t"].to_numpy()
    assert out["attack"].tolist() == (first.blocked(t) | second.blocked(t)).astype(int).tolist()
    np.testing.assert_array_equal(out["clean_speed"], tr["speed"])  # clean_* from before the first attack
    np.testing.assert_array_equal(out["clean_accel"], tr["accel"])
    with_label = tr.assign(attack=np.r_[np.ones(5, np.int8), np.zeros(195, np.int8)])
    assert apply_attacks(with_label, first)["attack"].iloc[:5].tolist() == [1] * 5  # existing labels kept
    pd.testing.assert_frame_equal(apply_attacks(tr, None), tr)


def test_actuator_attacks_need_the_plant_and_bad_inputs_fail():
    with pytest.raises(SpecError, match="needs the plant"):
        apply_attacks(_trace(), "dos-actuator:throttle@1s")
    with pytest.raises(SpecError, match="not an attack"):
        apply_attacks(_trace(), 42)
    with pytest.raises(InputError, match="no 'yaw_rate' column"):
        SensorDos(("yaw_rate",)).apply(_trace().drop(columns=["yaw_rate"]))
    with pytest.raises(SpecError, match="at least one target"):
        SensorDos(())
