"""The still test (vids.detect.still): an accelerometer that changes while the car stands still."""

from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from _plant import simulated_robust_model
from vids.detect.still import MIN_STILL_S, StillTest, still_run, still_sizes, still_state, still_statistics
from vids.simulate import simulate

DT = 0.05


def _run(speed, throttle, accel, limit):
    hit = np.zeros(len(speed), np.bool_)
    still_run(still_state(), speed, throttle, accel, np.r_[True, np.zeros(len(speed) - 1, np.bool_)],
              still_sizes(DT), limit, np.inf, np.inf, hit)
    return hit


@given(st.floats(-2.0, 2.0), st.floats(0.05, 1.0), st.integers(0, 60), st.integers(40, 120))
@settings(max_examples=60, deadline=None)
def test_a_step_beyond_the_limit_alarms_once_it_has_persisted_until_the_car_moves(slope, limit, onset, n):
    settle, level, window = still_sizes(DT)[:3].astype(int)
    first = settle + level + window - 1  # the first sample with a statistic
    onset = first + onset
    accel = np.full(n, slope)
    accel[onset:] += 1.5 * limit + max(0.0, -slope)  # beyond what rolling off the slope explains
    speed = np.zeros(n)
    speed[n - 5:] = 0.5  # moving off
    hit = _run(speed, np.zeros(n), accel, limit)
    d = np.empty(n)
    still_statistics(still_state(), speed, np.zeros(n), accel, np.r_[True, np.zeros(n - 1, np.bool_)],
                     still_sizes(DT), d, np.empty(n), np.zeros(n, np.bool_))
    assert hit.tolist() == (np.nan_to_num(d) > limit).tolist()  # the alarm is the statistic over its limit
    assert not hit[:max(onset, first)].any() and not hit[n - 5:].any()
    assert not hit[:onset + window - 1].any()  # it must persist
    assert hit[onset + window - 1:n - 5].all()


def test_rolling_off_the_slope_is_explained_a_pressed_accelerator_or_a_moving_car_starts_afresh():
    n = 120
    accel = np.full(n, -0.4)
    accel[50:] = -0.1  # the brake released on a slope: the rolling car reads less of it
    assert not _run(np.zeros(n), np.zeros(n), accel, 0.05).any()
    accel[50:] = 0.3  # beyond zero: a force the log does not show
    assert _run(np.zeros(n), np.zeros(n), accel, 0.2)[60:].all()
    accel = np.zeros(n)
    accel[60:] = 1.0  # the car moving off: the accelerometer reads it before the wheel-speed sensor
    throttle = np.zeros(n)
    throttle[58:] = 0.3
    assert not _run(np.zeros(n), throttle, accel, 0.2).any()
    throttle[:] = 0.0
    assert _run(np.zeros(n), throttle, accel, 0.2)[60:].any()  # the same change with the pedal released
    speed = np.zeros(n)
    speed[59] = 0.1  # a moving sample restarts the settling: no level yet when the reading changes
    assert not _run(speed, throttle, accel, 0.2)[60:60 + int(still_sizes(DT)[0])].any()


@pytest.fixture(scope="module")
def model():
    """The simulated robust model with the still test at a limit of 0.4 m/s^2 (its own 150 s drives stand
    still for under :data:`MIN_STILL_S`, so it calibrates the test off)."""
    m = simulated_robust_model()
    assert m.alarm_tests["still"]["limit"] == 0.0 and m.alarm_tests["still"]["seconds"] < MIN_STILL_S
    return replace(m, alarm_tests={**m.alarm_tests, "still": {"limit": 0.4, "seconds": 60.0}})


def _stop_with_a_bias():
    tr = simulate("urban", duration=150, seed=72)
    still = (tr["speed"].to_numpy() == 0.0) & (tr["throttle"].to_numpy() <= 0.02)
    runs = np.flatnonzero(np.diff(np.r_[0, still.astype(int), 0]))
    starts, ends = runs[::2], runs[1::2]
    k = int(np.argmax(ends - starts))
    a, b = int(starts[k]), int(ends[k])
    assert b - a > 80, "the drive should hold a stop of over 4 s"
    biased = tr.copy()
    biased.loc[a + 50:b - 1, "accel"] += 0.8
    return tr, biased, a + 50, b


def test_a_bias_injected_at_a_stop_is_caught_and_the_drive_itself_is_not(model):
    tr, biased, onset, end = _stop_with_a_bias()
    assert model.detect(tr)["still_alarm"].sum() == 0
    v = model.detect(biased)
    hit = v["still_alarm"].to_numpy() != 0
    assert hit[onset:end].mean() > 0.8 and not hit[:onset].any()
    assert (v["alarm"].to_numpy()[hit] != 0).all()
    assert (v.loc[hit, "suspect"] == "accel").all()  # it names the reading it saw wrong


def test_streaming_equals_batch(model):
    _, biased, _, _ = _stop_with_a_bias()
    batch = model.detect(biased)
    mon = model.monitor()
    cols = ["t", "throttle", "brake", "steer", "speed", "yaw_rate", "accel"]
    stream = [mon.step(r) for r in biased[cols].to_dict("records")]
    assert [int(s.alarm) for s in stream] == batch["alarm"].tolist()


def test_calibration_and_the_model_file(model, tmp_path):
    rec = simulated_robust_model().training["calibration"]["ukf-mlp/still"]
    assert rec["limit"] == 0.0 and rec["seconds"] < MIN_STILL_S and rec["largest"] > 0.0
    test = StillTest()
    assert test.problem({"limit": 0.4, "seconds": 60.0}) is None
    assert test.problem({"limit": -0.1, "seconds": 60.0}) is not None
    assert test.problem({"limit": 0.4}) is not None
    assert "off" in test.summary(simulated_robust_model().alarm_tests["still"])
    import vids

    model.save(tmp_path / "m.vids")
    assert vids.load_model(tmp_path / "m.vids").alarm_tests["still"] == {"limit": 0.4, "seconds": 60.0}


def _implied_run(speed, throttle, accel, implied_limit, released_limit=None):
    hit = np.zeros(len(speed), np.bool_)
    still_run(still_state(), speed, throttle, accel, np.r_[True, np.zeros(len(speed) - 1, np.bool_)],
              still_sizes(DT), np.inf, implied_limit, implied_limit if released_limit is None else released_limit, hit)
    return hit


def test_with_the_accelerator_released_since_the_level_the_implied_speed_has_its_own_limit():
    n = 120
    accel = np.full(n, 0.4)  # held on a slope
    accel[60:80] = 0.0  # the reading zeroed for 1 s: the car would be rolling back at 0.4 m/s^2
    throttle = np.zeros(n)
    assert not _implied_run(np.zeros(n), throttle, accel, 0.8).any()  # under the launch's limit
    hit = _implied_run(np.zeros(n), throttle, accel, 0.8, 0.2)
    assert not hit[:60].any() and hit[75:80].all()  # over the held car's limit after about 0.6 s
    throttle[40:45] = 0.3  # pressed after the level was taken: a launch may follow, the wider limit
    assert not _implied_run(np.zeros(n), throttle, accel, 0.8, 0.2).any()
    u, pressed = np.empty(n), np.zeros(n, np.bool_)
    still_statistics(still_state(), np.zeros(n), throttle, accel, np.r_[True, np.zeros(n - 1, np.bool_)],
                     still_sizes(DT), np.empty(n), u, pressed)
    assert not pressed[:40].any() and pressed[40:].all()


def test_a_speed_reading_frozen_at_zero_while_the_car_moves_off_contradicts_the_accelerometer():
    n = 120
    accel = np.full(n, -0.2)  # standing on a slight slope
    throttle = np.zeros(n)
    throttle[60:], accel[60:] = 0.4, 1.3  # moving off at 1.5 m/s^2 beyond the level
    speed = np.zeros(n)
    hit = _implied_run(speed, throttle, accel, 0.8)
    assert not hit[:60].any() and hit[75:].all()  # 0.8 m/s implied after about 0.55 s
    assert hit[60:75].sum() <= 5
    speed[64:] = 0.4  # the wheel-speed sensor sees the launch after 0.2 s: within its floor
    assert not _implied_run(speed, throttle, accel, 0.8).any()
    throttle[:] = 0.3  # pressed before the level was taken: no implied speed for this stop
    assert not _implied_run(np.zeros(n), throttle, accel, 0.8).any()


def test_a_frozen_zero_speed_at_a_simulated_launch_is_caught_streaming_as_in_batch(model):
    m = replace(model, alarm_tests={**model.alarm_tests, "still": {"limit": 0.4, "seconds": 60.0, "implied": 0.8}})
    tr = simulate("urban", duration=150, seed=72)
    speed = tr["speed"].to_numpy()
    launches = np.flatnonzero((speed[:-1] == 0.0) & (speed[1:] > 0.0)) + 1
    still_before = [k for k in launches if k > 60 and (speed[k - 60:k] == 0.0).all()]
    assert still_before, "the drive should move off from a stop"
    k = still_before[0]
    frozen = tr.copy()
    frozen.loc[k:k + 60, "speed"] = 0.0  # the reading frozen at 0 for 3 s of the launch
    assert m.detect(tr)["still_alarm"].sum() == 0
    batch = m.detect(frozen)
    assert batch["still_alarm"].to_numpy()[k:k + 61].any()
    assert set(batch.loc[batch["still_alarm"] == 1, "suspect"]) <= {"speed", "accel", "speed+accel"}
    mon = m.monitor()
    cols = ["t", "throttle", "brake", "steer", "speed", "yaw_rate", "accel"]
    stream = [mon.step(r) for r in frozen[cols].to_dict("records")]
    assert [int(s.alarm) for s in stream] == batch["alarm"].tolist()
    assert [s.suspect for s in stream] == batch["suspect"].tolist()
    assert StillTest().problem({"limit": 0.4, "seconds": 60.0}) is None  # files from before the implied speed
    assert StillTest().problem({"limit": 0.4, "seconds": 60.0, "implied": -1.0}) is not None
    assert StillTest().problem({"limit": 0.4, "seconds": 60.0, "implied": 0.8, "implied_released": 0.3}) is None
    assert StillTest().problem({"limit": 0.4, "seconds": 60.0, "implied": 0.8, "implied_released": "x"}) is not None
