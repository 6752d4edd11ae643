"""Window CUSUM (Algorithm 1) against the direct formula; alarms, sweeps, calibration."""

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from vids.detect import (
    WindowCusum, alarm_counts, alarm_margin, alarms, alarms_for_thresholds, brute_force_stats, calibrate_threshold,
)


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 2**31 - 1), st.integers(1, 25), st.integers(1, 200))
def test_running_sums_equal_brute_force(seed, window, n):
    rng = np.random.default_rng(seed)
    r = rng.normal(size=(n, 3)) * [0.1, 0.01, 0.5] + rng.normal(size=3) * 3
    w1 = rng.normal(size=3)
    w2 = rng.normal(size=(3, 3))
    s1, s2 = WindowCusum(window, w1=w1, w2=w2).run(r)
    b1, b2 = brute_force_stats(r, window, w1, w2)
    np.testing.assert_allclose(s1, b1, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(s2, b2, rtol=1e-9, atol=1e-9)


def test_no_drift_over_long_runs():
    """Large offsets and a million steps: exact recomputation each lap keeps the sums exact."""
    rng = np.random.default_rng(0)
    r = rng.normal(size=(1_000_000, 3)) * 0.1 + [30.0, 0.0, -20.0]
    s1, s2 = WindowCusum(10).run(r)
    b1, b2 = brute_force_stats(r[-50:], 10)
    np.testing.assert_allclose(s1[-41:], b1[-41:], rtol=0, atol=1e-9)
    np.testing.assert_allclose(s2[-41:], b2[-41:], rtol=0, atol=1e-9)


def test_paper_weights_focus_on_accel():
    r = np.zeros((5, 3))
    r[:, 0] = 100.0  # speed residual: weight 0
    s1, s2 = WindowCusum(5).run(r)
    assert np.all(s1 == 0) and np.all(s2 == 0)
    r[:, 2] = [0, 0, 1, 1, 1]
    s1, s2 = WindowCusum(5).run(r)
    assert s1[-1] == pytest.approx(3.0) and s2[-1] == pytest.approx(5 * 0.6 * 0.4)


def test_alarm_rule_and_sweep_helpers_agree():
    rng = np.random.default_rng(1)
    s1, s2 = rng.normal(size=500) * 3, rng.exponential(size=500)
    th = np.linspace(0, 8, 33)
    grid = alarms_for_thresholds(s1, s2, th, gamma=0.04)
    for k, t in enumerate(th):
        ref = (np.abs(s1) > t) & (s2 > 0.04 * t)
        assert np.array_equal(grid[:, k], ref)
        assert np.array_equal(alarms(s1, s2, t, 0.04), ref)
    np.testing.assert_array_equal(alarm_counts(s1, s2, th, 0.04), grid.sum(axis=0))
    assert np.all(np.diff(grid.sum(axis=0)) <= 0)  # fewer alarms as t1 rises


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 2**31 - 1), st.sampled_from([0.0, 0.001, 0.01, 0.1]))
def test_calibration_meets_rate(seed, rate):
    rng = np.random.default_rng(seed)
    s1, s2 = rng.normal(size=3000), rng.exponential(size=3000)
    t1 = calibrate_threshold(s1, s2, 0.04, rate)
    m = alarm_margin(s1, s2, 0.04)
    assert np.mean(m > t1) <= rate
    assert np.mean(m >= t1) > rate  # any lower threshold would exceed the rate: t1 is the smallest


def test_calibration_rejects_bad_rate():
    with pytest.raises(ValueError):
        calibrate_threshold([1.0], [1.0], 0.04, 1.5)
