"""Where the pedal-based tests abstain (automatic drive, coming to a stop) and the bounded response model."""

from __future__ import annotations

import json
import zipfile
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from _plant import drive, trained_model
import vids
from vids.detect.automatic import PEDAL_REST, automatic_mask
from vids.evaluate.core import fixed_alarms, window_alarms


@pytest.fixture(scope="module")
def robust():
    return trained_model(profile="robust")


def test_automatic_drive_latches_through_the_cruise_controls_regeneration(robust):
    model = replace(robust, automatic_torque=5.0)
    tr = drive(40.0, seed=36)
    tr["motor_torque"] = 40.0 * tr["throttle"] - 10.0
    t = tr["t"].to_numpy()
    cruise = (t >= 15.0) & (t < 30.0)
    tr.loc[cruise, "throttle"] = 0.0
    tr.loc[cruise, "motor_torque"] = np.where(t[cruise] < 20.0, 25.0, -30.0)  # drives, then regenerates
    blip = (t >= 5.0) & (t < 5.2)  # a lift-off whose torque lingers for less than a second: no latch
    tr.loc[blip, "throttle"] = 0.0
    tr.loc[blip, "motor_torque"] = 25.0
    auto = automatic_mask(tr, 5.0, model.sample_interval)
    assert auto[(t >= 16.1) & (t < 30.0)].all()  # latched 1 s after the evidence began, through the regeneration
    assert not auto[t < 15.0].any()
    pressed = np.flatnonzero((t >= 30.0) & (tr["throttle"].to_numpy() > PEDAL_REST))
    assert len(pressed) and t[pressed[0]] < 36.0  # the driver presses again ...
    assert not auto[t > t[pressed[0]] + 3.1].any()  # ... which ends it, after the hold
    v = model.detect(tr)
    assert (v["automatic"].to_numpy() == auto).all()
    assert (v.loc[auto, "response"] == 0.0).all()  # the command-response test abstains while it holds
    assert v.loc[auto, "page_alarm"].sum() == 0
    mon = model.monitor()
    stream = [mon.step(r) for r in tr.to_dict("records")]
    assert [s.alarm for s in stream] == v["alarm"].astype(bool).tolist()
    assert [s.response for s in stream] == v["response"].tolist()


def test_the_window_and_page_tests_abstain_at_a_stop_in_batch_and_stream(robust):
    assert robust.stop_speed > 0.0
    tr = drive(60.0, seed=37)
    t = tr["t"].to_numpy()
    brake = (t >= 25.0) & (t < 30.0)  # the driver brakes to a stop and waits
    stop = (t >= 30.0) & (t < 40.0)
    v0 = float(tr.loc[np.flatnonzero(brake)[0], "speed"])
    tr.loc[brake | stop, "throttle"] = 0.0
    tr.loc[brake, "brake"] = 0.3
    tr.loc[stop, "brake"] = 0.0  # released at the standstill (or a log without the brake)
    tr.loc[brake, "speed"] = v0 * (30.0 - t[brake]) / 5.0
    tr.loc[brake, "accel"] = -v0 / 5.0
    tr.loc[stop, "speed"] = 0.0
    tr.loc[stop, "accel"] = np.where(t[stop] < 30.3, 1.5, 0.0)  # the body pitches back as the car stops
    v = robust.detect(tr)
    stopping = v["stopping"].to_numpy().astype(bool)
    moving = brake & (tr["speed"].to_numpy() > 0.3)
    assert stopping[(t >= 30.0) & (t < 40.0)].all() and not stopping[moving].any()  # the brake is in command
    assert (tr.loc[stopping, "throttle"] <= PEDAL_REST).all()
    assert (v.loc[stopping, "page"] == 0.0).all()
    # the window test (what the model file's t1 would flag) is silent there; what alarms is another test's
    t1, gamma = robust.threshold(), robust.gamma()
    window = window_alarms(v, t1, gamma) & ~fixed_alarms(v)
    assert not window[stopping].any()
    assert (v["alarm"].to_numpy().astype(bool)[stopping] == fixed_alarms(v)[stopping]).all()
    off = replace(robust, stop_speed=0.0).detect(tr)
    assert "stopping" not in off and (np.abs(off["s1"].to_numpy()[stopping]) > 0).any()
    mon = robust.monitor()
    assert [mon.step(r).alarm for r in tr.to_dict("records")] == v["alarm"].astype(bool).tolist()


def test_standing_with_the_brake_held_pauses_the_tests_and_a_creeping_car_resumes_them(robust):
    """Standing on a 3 % slope, the accelerometer reads g sin(theta), which no command explains."""
    tr = drive(60.0, seed=38)
    t = tr["t"].to_numpy()
    brake = (t >= 25.0) & (t < 30.0)
    stand = (t >= 30.0) & (t < 40.0)
    creep = t >= 40.0  # the brake still logged as pressed, but blocked: the car creeps away
    v0 = float(tr.loc[np.flatnonzero(brake)[0], "speed"])
    tr.loc[brake | stand | creep, ["throttle", "steer", "yaw_rate"]] = 0.0  # straight ahead
    tr.loc[brake | stand | creep, "brake"] = 0.3
    tr.loc[brake, "speed"] = v0 * (30.0 - t[brake]) / 5.0
    tr.loc[brake, "accel"] = -v0 / 5.0
    tr.loc[stand, "speed"] = 0.0
    tr.loc[stand, "accel"] = 9.81 * 0.03
    tr.loc[creep, "speed"] = 0.4 * (t[creep] - 40.0)
    tr.loc[creep, "accel"] = 0.4
    v = robust.detect(tr)
    stopping = v["stopping"].to_numpy().astype(bool)
    standing = stand & (t >= 30.5)  # the filter has settled at 0
    assert stopping[standing].all()
    assert (v.loc[standing, "response"] == 0.0).all() and v.loc[standing, "response_alarm"].sum() == 0
    assert v.loc[standing, "alarm"].sum() == 0
    moving = (tr["speed"].to_numpy() > 0.3) & ~creep
    assert not stopping[moving].any()
    rolling = creep & (t > 41.0)  # moving against the logged brake: the window and Page tests are back
    assert not stopping[rolling].any()
    # the command-response test pauses in the last metres of any stop, and is back past STOP_SPEED
    past = creep & (tr["speed"].to_numpy() > 1.2)
    assert np.isfinite(v.loc[past, "r_response"]).all()
    assert np.isnan(v.loc[creep & (tr["speed"].to_numpy() < 0.8) & (t > 41.0), "r_response"]).all()
    mon = robust.monitor()
    stream = [mon.step(r) for r in tr.to_dict("records")]
    assert [s.alarm for s in stream] == v["alarm"].astype(bool).tolist()
    assert [s.response for s in stream] == v["response"].tolist()


def test_the_response_test_pauses_when_the_wheels_read_a_stop_that_the_filter_does_not_yet_believe(robust):
    """The last metres of a stop as real i3 drives log them: the wheels read 0.9 -> 0.05 m/s while the body
    pitches back and the accelerometer reads +1.8 m/s^2, which keeps the filter's speed up."""
    tr = drive(40.0, seed=39)
    t = tr["t"].to_numpy()
    stop = (t >= 25.0) & (t < 26.0)
    rest = t >= 26.0
    v0 = float(tr.loc[np.flatnonzero(stop)[0], "speed"])
    tr.loc[stop | rest, ["throttle", "brake", "steer", "yaw_rate"]] = 0.0
    tr.loc[stop, "speed"] = np.minimum(v0, 0.9) * (26.0 - t[stop])
    tr.loc[stop, "accel"] = 1.8
    tr.loc[rest, ["speed", "accel"]] = 0.0
    v = robust.detect(tr)
    wheels_stopping = stop & (tr["speed"].to_numpy() < 0.85)
    assert np.isnan(v.loc[wheels_stopping, "r_response"]).all()
    assert v.loc[stop | rest, "response_alarm"].sum() == 0
    filtered = np.full(len(tr), 2.0)  # a filter speed over the stop speed throughout
    last = robust.last_metres(tr, filtered)
    assert last[wheels_stopping].all() and not last[t < 25.0][tr.loc[t < 25.0, "throttle"] > 0.05].any()
    mon = robust.monitor()
    assert [mon.step(r).response for r in tr.to_dict("records")] == v["response"].tolist()


@settings(max_examples=60, deadline=None)
@given(st.lists(st.floats(-50.0, 50.0), min_size=1, max_size=1), st.integers(0, 2**31 - 1))
def test_the_response_prediction_never_leaves_the_training_range(scale, seed):
    from vids.model.net import input_major
    from vids.model.response import predict_step

    r = trained_model(profile="robust").response
    lo, hi = r.target[4], r.target[5]
    assert lo < hi
    rng = np.random.default_rng(seed)
    phi = r.mean + scale[0] * r.scale * rng.standard_normal(len(r.mean))
    d = len(phi)
    a, sigma = predict_step(phi, r.low, r.high, r.mean, r.scale, input_major(r.theta_mean, d, r.hidden_mean),
                            r.hidden_mean, input_major(r.theta_scale, d, r.hidden_scale), r.hidden_scale, r.target,
                            np.zeros(d), np.zeros(max(r.hidden_mean, r.hidden_scale)))
    assert lo <= a <= hi and sigma > 0


def test_a_model_file_without_the_response_bounds_loads_unbounded(robust, tmp_path):
    path = tmp_path / "m.vids"
    robust.save(path)
    with zipfile.ZipFile(path) as zf:
        parts = {n: zf.read(n) for n in zf.namelist()}
    header = json.loads(parts["header.json"])
    assert len(header["response"]["target"]) == 6
    header["response"]["target"] = header["response"]["target"][:4]  # as files before the bound were written
    parts["header.json"] = json.dumps(header).encode()
    old = tmp_path / "old.vids"
    with zipfile.ZipFile(old, "w") as zf:
        for n, b in parts.items():
            zf.writestr(n, b)
    m = vids.load_model(old)
    assert m.response.target[4] < -1e8 and m.response.target[5] > 1e8
    np.testing.assert_array_equal(m.response.target[:4], robust.response.target[:4])



def _pause_after(robust, push):
    """Run the response test over a drive whose acceleration reads ``push`` m/s^2 more than commanded over
    10-15 s, then pause it 15-20 s: ``(statistic before, state before, state after the pause, runner)``."""
    from vids.pipeline.response import _resets, response_samples

    tr = drive(40.0, seed=41)
    t = tr["t"].to_numpy()
    tr.loc[(t >= 10.0) & (t < 15.0), "accel"] += push
    runner = robust.response_runner()
    samples = response_samples(tr, "accel", runner.model.command)
    resets = _resets(tr, robust.sample_interval, robust.max_gap)
    k_pause, k_resume = int(np.searchsorted(t, 15.0)), int(np.searchsorted(t, 20.0))
    before = runner.run(samples[:k_pause], resets[:k_pause])
    state = runner.state.copy()
    paused = runner.run(samples[k_pause:k_resume], resets[k_pause:k_resume], np.ones(k_resume - k_pause, bool))
    assert np.isnan(paused[:, 0]).all() and (paused[:, 3] == 0.0).all() and (paused[:, 4] == 0.0).all()
    return before[-1, 3], state, runner.state.copy()


def test_a_pause_restarts_a_response_sum_over_h_and_keeps_one_under_it(robust):
    """An event reported before a stop is not a new one at the launch after it: a sum over ``h`` restarts
    at the pause; a sum under it is evidence still to be completed and waits, as the offset does."""
    h = robust.response_threshold
    high, before, after = _pause_after(robust, 2.0)  # far more acceleration than commanded: over h
    assert high > h and after[2] == 0.0 and after[3] == 0.0 and after[0] == before[0]
    for push in (0.2, 0.15, 0.1, 0.07, 0.05):  # a smaller push leaves the sum between 0 and h
        low, before, after = _pause_after(robust, push)
        if 0.0 < low < h:
            break
    assert 0.0 < low < h
    np.testing.assert_array_equal(after[:4], before[:4])  # offset, count and both sums wait


def test_the_blocked_threshold_is_never_below_lordens_bound(robust):
    """ln(samples per hour / target): the least a CUSUM of log-likelihood ratios needs for its target."""
    from vids.pipeline.response import lorden_threshold

    floor = lorden_threshold(robust.sample_interval, robust.detector.false_alarms_per_hour)
    assert np.isclose(floor, np.log(3600.0 / robust.sample_interval))
    assert np.isfinite(robust.blocked_threshold) and robust.blocked_threshold >= floor
    assert robust.training["calibration"]["ukf-mlp/blocked"]["floor"] == floor
