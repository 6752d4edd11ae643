"""The drop test (vids.detect.drop) and the stuck-reading test's slow band (vids.detect.stuck)."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from _plant import simulated_robust_model
import vids
from vids.detect.drop import DropTest, drop_run, drop_state, drop_statistics
from vids.detect.stuck import stuck_run, stuck_state
from vids.simulate import simulate


@given(st.lists(st.sampled_from([0.0, 0.0, 0.02, 0.3, 1.0, np.nan]), min_size=1, max_size=60),
       st.floats(0.01, 0.5))
@settings(max_examples=80, deadline=None)
def test_the_alarm_starts_exactly_where_the_statistic_passes_the_limit(values, limit):
    v = np.array(values)
    a = np.linspace(-2.0, 1.0, len(v))
    d, _ = drop_statistics(v, a, 0.05)
    hit = np.zeros(len(v), np.bool_)
    drop_run(drop_state(), v, a, np.r_[True, np.zeros(len(v) - 1, np.bool_)], 0.05, limit, 1000, hit)
    starts = np.flatnonzero(hit & ~np.r_[False, hit[:-1]])
    assert starts.tolist() == np.flatnonzero(d > limit).tolist()
    assert (v[hit] == 0.0).all()  # on only while the reading is zero


def test_the_alarm_lasts_while_the_reading_is_zero_at_most_its_hold():
    v = np.r_[0.8, np.zeros(10), 0.5]
    hit = np.zeros(len(v), np.bool_)
    drop_run(drop_state(), v, np.zeros(len(v)), np.r_[True, np.zeros(len(v) - 1, np.bool_)], 0.05, 0.05,
             4, hit)
    assert hit.astype(int).tolist() == [0, 1, 1, 1, 1, 0, 0, 0, 0, 0, 0, 0]


@pytest.fixture(scope="module")
def model():
    return simulated_robust_model()


def test_calibrated_on_the_stops_of_the_training_drives(model):
    params = model.alarm_tests["drop"]
    rec = model.training["calibration"]["ukf-mlp/drop"]
    assert params["stops"] > 0 and rec["stops"] == params["stops"]
    assert params["limit"] == pytest.approx(rec["headroom"] * rec["largest"] + rec["noise_z"] * rec["noise_sigma"])
    assert rec["headroom"] == 2.0 and rec["noise_z"] == 4.0
    assert 0.0 < params["limit"] < 1.0
    assert DropTest().problem(params) is None
    assert DropTest().problem({"limit": -1.0, "stops": 3}) is not None
    assert DropTest().problem({"limit": 0.1}) is not None


def test_a_speed_zeroed_at_a_slow_roll_is_caught_and_attack_free_stops_are_not(model):
    tr = simulate("urban", duration=120, seed=72)
    v0 = model.detect(tr)
    assert v0["drop_alarm"].sum() == 0  # the drive's own stops reach zero gradually
    speed = tr["speed"].to_numpy()
    lim = model.alarm_tests["drop"]["limit"]
    slow = np.flatnonzero((speed > lim + 0.3) & (speed < 2.0) & (tr["t"].to_numpy() > 5))
    assert len(slow)
    k = int(slow[len(slow) // 2])
    tr.loc[k:k + 9, "speed"] = 0.0  # a DoS of 0.5 s while the car rolls slowly
    v = model.detect(tr)
    hit = np.flatnonzero(v["drop_alarm"].to_numpy())
    assert len(hit) and hit[0] == k and v["alarm"].iloc[k] == 1
    mon = model.monitor()
    steps = [mon.step(r) for r in tr.to_dict("records")]
    assert [s.alarm for s in steps] == v["alarm"].astype(bool).tolist()
    assert [s.suspect for s in steps] == v["suspect"].tolist()


def test_the_slow_band_has_its_own_limit_and_a_run_is_held_to_the_most_lenient():
    n = 20
    readings = np.column_stack([np.full(n, 1.0), np.zeros(n), np.r_[0.3, np.zeros(n - 1)]])
    resets = np.r_[True, np.zeros(n - 1, bool)]
    out = np.zeros(n, dtype=np.int64)
    slow = np.full(n, 1.0)  # rolling at 1 m/s: the slow band
    stuck_run(stuck_state(), np.array([3.0, 0.0, 3.0, 0.0, 0.0, 6.0]), slow, readings, resets, out)
    assert np.flatnonzero(out == 4)[0] == 7  # the accelerometer's slow limit: 6 repeats of sample 1
    assert not (out & 1).any()  # the speed has no slow-band test: it rests there
    stuck_run(stuck_state(), np.array([3.0, 0.0, 3.0]), slow, readings, resets, out)
    assert not out.any()  # a model file from before the slow band: no evidence below walking pace
    mixed = np.r_[np.full(5, 1.0), np.full(n - 5, 10.0)]  # starts slow, then moves on
    stuck_run(stuck_state(), np.array([3.0, 0.0, 3.0, 0.0, 0.0, 8.0]), mixed, readings, resets, out)
    assert np.flatnonzero(out == 4)[0] == 9  # held to the slow band's 8, not the moving band's 3


def test_training_records_both_bands_and_the_file_keeps_them(model, tmp_path):
    rec = model.training["calibration"]["ukf-mlp/stuck"]
    assert {"speed", "accel", "accel slow", "yaw_rate slow"} <= set(rec)
    assert len(model.stuck_limits) == 6 and model.stuck_limits[3] == 0  # speed: the drop test's there
    model.save(tmp_path / "m.vids")
    back = vids.load_model(tmp_path / "m.vids")
    assert back.stuck_limits == model.stuck_limits and back.alarm_tests["drop"] == model.alarm_tests["drop"]


@pytest.mark.parametrize("seconds,has_band", [(90.0, True), (30.0, False)])
def test_the_slow_band_gets_limits_only_from_enough_slow_driving(seconds, has_band):
    import pandas as pd

    from vids.detect.stuck import MIN_SLOW_S, stuck_limits

    dt, rng = 0.05, np.random.default_rng(3)
    n_slow, n_fast = int(seconds / dt), 20000
    speed = np.r_[np.full(n_slow, 1.0), np.full(n_fast, 12.0)]
    noisy = lambda n: np.round(rng.normal(0.0, 0.05, n), 2)  # noqa: E731 (quantised: it repeats now and then)
    tr = pd.DataFrame({"speed": speed + np.r_[np.zeros(n_slow), noisy(n_fast)], "yaw_rate": noisy(len(speed)),
                       "accel": noisy(len(speed))})
    limits, rec = stuck_limits([tr], dt, 1.0)
    assert (seconds >= MIN_SLOW_S) == has_band
    assert limits[3] == 0  # never the speed: the drop test's
    assert (limits[5] > 0) == has_band and (limits[4] > 0) == has_band
    assert rec["accel slow"]["moving_samples"] == n_slow and limits[2] > 0
