"""The step test (vids.detect.step): a reading that jumps, and the offset its step leaves."""

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

import vids.pipeline  # noqa: F401 (the registry imports the step test; import the pipeline first)
from vids.detect.isolate import SPEED
from vids.detect.step import EVIDENCE, NONE, OFFSET, STATE_SIZE, StepStream, step_run

DT, W, LIMIT, H, HOLD, MAX_HOLD = 0.05, 6, 0.2, 1.5, 10, 600


def _codes(speed, accel, filter_speed=None):
    """The step test's codes; the filter's speed is the true one (``speed`` without its offsets) by default."""
    n = len(speed)
    codes = np.zeros(n, np.int8)
    fs = 12 + 0.05 * np.arange(n) if filter_speed is None else filter_speed
    step_run(np.zeros((W + 1, 2)), np.zeros(STATE_SIZE), np.asarray(speed, float), np.asarray(accel, float),
             np.asarray(fs, float), np.r_[True, np.zeros(n - 1, np.bool_)], DT, W, LIMIT, H, HOLD, MAX_HOLD, codes)
    return codes


def test_an_offset_holds_the_alarm_until_it_steps_back():
    n = 400
    speed = 12 + 0.05 * np.arange(n)  # accelerating at 1 m/s^2
    speed[100:300] += 1.0  # a spoofed +1 m/s for 10 s
    codes = _codes(speed, np.ones(n))
    assert not codes[:100].any()
    assert (codes[100:300] != NONE).all() and (codes[130:300] == OFFSET).all()
    assert (codes[300:316] == EVIDENCE).all() and not codes[316:].any()  # the step back arms nothing


def test_a_reading_that_returns_to_the_filters_speed_arms_no_hold():
    n = 400
    truth = 12 + 0.05 * np.arange(n)
    speed = truth.copy()
    speed[100:200] = speed[100]  # frozen for 5 s: the filter, trusting the accelerometer, keeps the truth
    codes = _codes(speed, np.ones(n), filter_speed=truth)
    assert codes[200:215].any()  # the jump back to the truth is a step ...
    assert not (codes == OFFSET).any()  # ... towards the filter's speed: no offset switched on
    codes = _codes(speed, np.ones(n), filter_speed=speed)  # a filter that followed the frozen reading
    assert codes[200:215].any() and not (codes == OFFSET).any()  # a frozen reading that thaws: no offset either


def test_a_jolt_of_the_accelerometer_arms_no_hold():
    n = 400
    speed = 12 + 0.05 * np.arange(n)
    accel = np.ones(n)
    accel[100:103] += 15.0  # a pothole: the accelerometer jolts, the speed does not jump
    codes = _codes(speed, accel)
    assert codes[100:110].any()  # the kinematic check sees it
    assert not (codes == OFFSET).any()  # but the reading made no step: no offset to hold


def test_the_hold_ends_when_the_reference_drifts_and_after_the_longest_hold():
    n = 1000
    speed = 12 + 0.05 * np.arange(n)
    speed[100:] += 1.0  # an offset that never switches off ...
    accel = np.ones(n)
    accel[300:] += 0.2  # ... until the accelerometer reads 0.2 m/s^2 more: the reference drifts off it
    codes = _codes(speed, accel)
    held = np.flatnonzero(codes == OFFSET)
    assert held[0] < 140 and 300 < held[-1] < 300 + 0.5 / 0.2 / DT + 5
    codes = _codes(speed, np.ones(n))
    assert np.flatnonzero(codes == OFFSET)[-1] <= 100 + MAX_HOLD + 1


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 2**32 - 1))
def test_the_stream_equals_the_batch(seed):
    rng = np.random.default_rng(seed)
    n = 600
    speed = np.clip(10 + np.cumsum(rng.normal(0, 0.02, n)), 0, None) + rng.normal(0, 0.05, n)
    for _ in range(3):  # offsets switched on and off at random
        a, b = sorted(rng.integers(0, n, 2))
        speed[a:b] += rng.choice([-1.5, -0.8, 0.8, 1.5])
    accel = rng.normal(0, 0.1, n)
    codes = _codes(speed, accel)
    stream = StepStream(DT, W, LIMIT, H, HOLD, MAX_HOLD)
    from vids.pipeline.kernel import O_X

    got, named = [], []
    row = np.zeros(O_X + 1)
    for k in range(n):
        row[O_X] = 12 + 0.05 * k
        got.append(stream.step((0, 0, 0, speed[k], 0, accel[k]), row, k == 0, False, 0.0))
        named.append(stream.suspect)
    assert got == (codes != NONE).tolist()
    assert named == np.where(codes == OFFSET, SPEED, 0).tolist()
