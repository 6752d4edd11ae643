"""Metrics against hand-computed confusion matrices, sweep monotonicity, event delays."""

from __future__ import annotations

import numpy as np
import pandas as pd
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from vids.evaluate import (
    Confusion, Run, changed_samples, evaluate_runs, false_alarms, parse_range, pulse_events, sweep,
)


def test_confusion_hand_computed():
    labels = [1, 1, 1, 1, 0, 0, 0, 0, 0, 0]
    alarms = [1, 1, 1, 0, 1, 0, 0, 0, 0, 1]
    c = Confusion.from_arrays(labels, alarms)
    assert (c.tp, c.fp, c.tn, c.fn) == (3, 2, 4, 1)
    assert c.tp_rate == 0.75 and c.fn_rate == 0.25
    assert c.fp_rate == 2 / 6 and c.tn_rate == 4 / 6
    assert c.precision == 3 / 5
    assert c.f1 == 6 / 9  # 2TP / (2TP + FP + FN)
    # harmonic mean of precision and recall, the textbook definition
    assert np.isclose(c.f1, 2 * c.precision * c.tp_rate / (c.precision + c.tp_rate))


def test_rates_are_nan_not_zero_without_positives():
    c = Confusion.from_arrays([0, 0, 0], [0, 1, 0])
    assert np.isnan(c.tp_rate) and c.fp_rate == 1 / 3
    assert c.to_dict()["tp_rate"] is None


@settings(max_examples=60, deadline=None)
@given(
    arrays(np.int8, st.integers(5, 200), elements=st.integers(0, 1)),
    st.integers(0, 2**32 - 1),
)
def test_sweep_rates_fall_as_threshold_rises(labels, seed):
    rng = np.random.default_rng(seed)
    s1 = rng.normal(size=labels.size) * 5 + labels * 3
    s2 = np.abs(rng.normal(size=labels.size)) * 3
    th = np.sort(rng.uniform(0, 10, size=15))
    sw = sweep(labels, s1, s2, th, gamma=0.04)
    assert np.all(np.diff(sw.tp) <= 0) and np.all(np.diff(sw.fp) <= 0)
    assert np.all(sw.tp + sw.fn == labels.sum()) and np.all(sw.fp + sw.tn == labels.size - labels.sum())
    # brute force at one threshold
    k = int(rng.integers(th.size))
    alarm = (np.abs(s1) > th[k]) & (s2 > 0.04 * th[k])
    assert sw.confusion(k) == Confusion.from_arrays(labels, alarm)


def test_parse_range():
    assert parse_range("0.5:1:0.25").tolist() == [0.5, 0.75, 1.0]


def test_pulse_delay_and_detection_on_crafted_sequences():
    t = np.arange(40) * 0.05
    attack = np.zeros(40, int)
    attack[10:20] = 1  # pulse 1: 0.50 .. 0.95 s
    attack[30:34] = 1  # pulse 2: 1.50 .. 1.65 s
    changed = attack.astype(bool).copy()
    changed[10:12] = False  # first changed sample of pulse 1 is at 0.60 s
    alarm = np.zeros(40, int)
    alarm[15] = 1  # 0.75 s -> delay 0.15 s
    alarm[38] = 1  # 1.90 s: 0.25 s after pulse 2 ends at 1.65 -> still detected, delay 0.40 s
    ev = pulse_events(t, attack, changed, alarm)
    assert [p.detected for p in ev] == [True, True]
    assert np.isclose(ev[0].delay, 0.15) and np.isclose(ev[1].delay, 0.40)
    alarm[38] = 0
    alarm[39] = 1  # 1.95 s: too late
    assert not pulse_events(t, attack, changed, alarm)[1].detected


def test_unobservable_pulse():
    t = np.arange(10) * 0.05
    attack = np.array([0, 1, 1, 1, 0, 0, 0, 0, 0, 0])
    changed = np.array([0, 1, 0, 0, 0, 0, 0, 0, 0, 0], bool)
    (p,) = pulse_events(t, attack, changed, np.zeros(10))
    assert p.changed == 1 and not p.observable and not p.detected and p.delay is None


def test_false_alarms_skip_pulse_tails():
    t = np.arange(200) * 0.05  # 10 s
    attack = np.zeros(200, int)
    attack[40:60] = 1  # 2.0 .. 2.95 s; tail to 3.95 s
    alarm = np.zeros(200, int)
    alarm[70:75] = 1  # 3.5 s: inside the 1 s tail -> not false
    alarm[100:103] = 1  # 5.0 s: false
    alarm[150] = 1  # 7.5 s: false
    fa = false_alarms(t, attack, alarm)
    assert fa.count == 2
    protected = 20 + 20  # pulse + tail samples (2.95 + 1.0 -> 3.95 s)
    assert np.isclose(fa.hours, (200 - protected) * 0.05 / 3600)


def test_oracle_uses_applied_and_clean_columns():
    tr = pd.DataFrame(
        {
            "throttle": [0.4, 0.4, 0.02, 0.4],
            "applied_throttle": [0.4, 0.0, 0.0, 0.4],
            "speed": [10.0, 10, 0.0, 10],
            "clean_speed": [10.0, 10, 0.1, 10],
            "attack": [0, 1, 1, 0],
        }
    )
    ch = changed_samples(tr, sigmas={"speed": 0.05, "yaw_rate": 0.005, "accel": 0.1})
    assert ch.tolist() == [False, True, False, False]


def test_evaluate_runs_perfect_detector_scores_one():
    n = 400
    t = np.arange(n) * 0.05
    attack = ((t >= 5) & (((t - 5) % 2) < 1)).astype(int)
    s1 = np.where(attack == 1, 10.0, 0.1)
    verdicts = pd.DataFrame({"t": t, "alarm": attack, "s1": s1, "s2": s1})
    trace = pd.DataFrame({"t": t, "attack": attack})
    ev = evaluate_runs([Run("a", trace, verdicts)], gamma=0.04, threshold=1.0, method="x")
    d = ev.to_dict()
    assert d["at_threshold"]["f1"] == 1.0 and d["oracle_f1"] == 1.0
    assert d["optimal"]["confusion"]["f1"] == 1.0
    assert d["events"]["detected_fraction"] == 1.0 and d["events"]["median_delay_s"] == 0.0
    assert 0.1 < d["optimal"]["threshold"] < 10.0  # the peak lies inside the sweep
