"""Calibration for false alarms per hour (peaks over threshold) and the per-sample rule."""

import numpy as np
import pytest

from vids.detect.calibrate import calibrate, calibrate_false_alarms_per_hour, excursion_peaks
from vids.evaluate.events import runs

DT = 0.05  # 20 Hz
PER_HOUR = 3600 / DT


def _clustered(rng, n, width=3):
    """Exponential noise through a moving maximum: excursions last ``width`` samples (clusters)."""
    e = rng.exponential(size=n + width - 1)
    return np.lib.stride_tricks.sliding_window_view(e, width).max(axis=1)


def test_iid_exponential_meets_the_target_rate():
    """i.i.d. Exp(1) margins: the run rate above t1 is 72,000 e^{-t1} (1 - e^{-t1}) per hour exactly."""
    rates = []
    for seed in range(20):
        held = np.random.default_rng(seed).exponential(size=int(0.5 * PER_HOUR))  # 30 min held out
        t1 = calibrate_false_alarms_per_hour(held, DT, target=1.0, headroom=0.0).threshold
        p = np.exp(-t1)
        rates.append(PER_HOUR * p * (1 - p))
    # each fit rests on ~360 excursions (beta within ~5 %), so one rate is off by a factor ~1.4 (1 sd)
    assert 0.7 < np.exp(np.mean(np.log(rates))) < 1.4
    assert 0.2 < min(rates) and max(rates) < 5.0


@pytest.mark.parametrize("target", [1.0, 10.0])
def test_clustered_excursions_on_fresh_data(target):
    """Runs, not samples, are counted: on fresh data from the same process the run rate is near the target."""
    rng = np.random.default_rng(7)
    cal = calibrate_false_alarms_per_hour(_clustered(rng, int(0.5 * PER_HOUR)), DT, target=target, headroom=0.0)
    fresh_hours = 60.0
    fresh = _clustered(rng, int(fresh_hours * PER_HOUR))
    count = len(runs(fresh > cal.threshold))
    assert target / 2.5 < count / fresh_hours < 2.5 * target
    samples = np.mean(fresh > cal.threshold) * PER_HOUR  # alarmed samples per hour: about 3 per run
    assert samples > 2 * count / fresh_hours


def test_fit_inputs_are_reported():
    rng = np.random.default_rng(3)
    m = rng.exponential(size=int(0.2 * PER_HOUR))
    cal = calibrate_false_alarms_per_hour(m, DT, target=1.0)
    assert cal.rule == "false_alarms_per_hour" and cal.samples == len(m)
    assert cal.hours == pytest.approx(0.2) and cal.u == pytest.approx(np.quantile(m, 0.99))
    peaks = excursion_peaks(m, cal.u)
    assert cal.excursions == len(peaks) == len(runs(m > cal.u))
    assert cal.rate_above_u == pytest.approx(len(peaks) / 0.2)
    assert cal.beta == pytest.approx(np.mean(peaks - cal.u))
    assert cal.fit_threshold == pytest.approx(cal.u + cal.beta * np.log(cal.rate_above_u))
    assert cal.threshold == max(cal.fit_threshold, 1.05 * m.max())
    assert not np.any(m > cal.threshold)  # the held-out data raise no alarm


def test_headroom_floor_and_low_rates():
    m = np.zeros(1000)
    m[500] = 2.0  # one excursion in 50 s: 72 per hour
    cal = calibrate_false_alarms_per_hour(m, DT, target=60.0)  # 0.83 expected in the held-out 50 s: floored
    assert cal.fit_threshold == pytest.approx(2.0 * np.log(72 / 60)) and cal.threshold == pytest.approx(2.1)
    cal = calibrate_false_alarms_per_hour(m, DT, target=100.0)  # R_u < target: t1 = u; 1.4 expected: no floor
    assert cal.fit_threshold == cal.u == cal.threshold == 0.0
    cal = calibrate_false_alarms_per_hour([m[:400], m[400:]], DT, target=1.0)
    assert cal.excursions == 1


def test_pieces_do_not_join_runs():
    a, b = np.array([0.0, 5.0, 6.0]), np.array([7.0, 0.0, 0.0])
    assert excursion_peaks(np.concatenate([a, b]), 1.0).tolist() == [7.0]
    cal = calibrate_false_alarms_per_hour([a, b], DT, quantile=0.5)
    assert cal.excursions == 2


def test_per_sample_rule_when_a_rate_is_given():
    rng = np.random.default_rng(4)
    s1 = [rng.normal(size=3000), rng.normal(size=2000)]
    s2 = [rng.exponential(size=3000), rng.exponential(size=2000)]
    cal = calibrate(s1, s2, 0.04, DT, false_alarm_rate=0.01)
    m = np.minimum(np.abs(np.concatenate(s1)), np.concatenate(s2) / 0.04)
    assert cal.rule == "false_alarm_rate" and np.mean(m > cal.threshold) <= 0.01 < np.mean(m >= cal.threshold)
    assert calibrate(s1, s2, 0.04, DT).rule == "false_alarms_per_hour"


@pytest.mark.parametrize("kwargs", [{"target": 0.0}, {"quantile": 1.0}, {"sample_interval": 0.0}])
def test_bad_arguments(kwargs):
    args = {"margins": np.ones(10), "sample_interval": DT, **kwargs}
    with pytest.raises(ValueError):
        calibrate_false_alarms_per_hour(**args)
    with pytest.raises(ValueError):
        calibrate([np.ones(3)], [np.ones(3)], 0.0, DT, false_alarm_rate=1.5)
