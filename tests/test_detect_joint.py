"""The joint test (vids.detect.joint): both models' tests part of the way to their thresholds at once."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from _plant import drive, simulated_robust_model, trained_model
from vids.detect.joint import LEVEL, TESTS, joint_run, joint_state, joint_statistic

_values = st.floats(0.0, 1e6, allow_nan=False)
_thresholds = st.one_of(st.floats(1e-3, 1e6), st.just(math.inf))


@settings(max_examples=300, deadline=None)
@given(st.lists(_values, min_size=4, max_size=4), st.lists(_thresholds, min_size=4, max_size=4),
       st.permutations(range(1, 4)))
def test_the_statistic_pairs_the_page_test_with_the_strongest_of_the_response_family(stats, thresholds, order):
    g, h = np.array(stats), np.array(thresholds)
    ratios = g / h
    j = joint_statistic(g, h)
    assert j == pytest.approx(math.sqrt(ratios[0] * ratios[1:].max()), rel=1e-12, abs=1e-300)
    assert j <= ratios.max() * (1 + 1e-12)  # never above the larger of the two: one test alone cannot raise it
    shuffled = [0, *order]  # the order within the response family does not matter
    assert joint_statistic(g[shuffled], h[shuffled]) == j


def test_one_model_alone_never_makes_the_joint_alarm():
    h = np.array([10.0, 50.0, 20.0, 30.0])
    for i in range(len(TESTS)):
        g = np.zeros(4)
        g[i] = 1e9 * h[i]
        assert joint_statistic(g, h) == 0.0
    assert joint_statistic(np.array([0.0, 45.0, 19.0, 29.0]), h) == 0.0  # the response family is one model
    assert joint_statistic(np.array([9.0, 45.0, 19.0, np.nan]), h) == pytest.approx(math.sqrt(0.9 * 0.95))
    assert joint_statistic(np.array([9.0, 45.0, 19.0, 0.0]), np.array([0.0, np.inf, 20.0, -1.0])) == 0.0


def _run(levels, paused=None, hold=6):
    h = np.array([10.0, 50.0, 20.0, np.inf])
    stats = np.column_stack([levels * h[0], levels * h[1], np.zeros(len(levels)), np.zeros(len(levels))])
    out = np.empty((len(levels), 2))
    joint_run(joint_state(), stats, h, LEVEL, hold, np.zeros(len(levels), bool) if paused is None else paused, out)
    return out


def test_the_run_alarms_above_the_level_while_the_evidence_arrives_and_never_while_paused():
    levels = np.linspace(0.005, 0.995, 21)  # rising, none at the level itself
    out = _run(levels)
    assert np.allclose(out[:, 0], levels)
    assert (out[:, 1] != 0).tolist() == (levels > LEVEL).tolist()
    assert not _run(levels, np.ones(21, bool))[:, 1].any()
    # the sums fall after the pulse: the alarm holds for `hold` samples after the last rise, then releases
    falling = np.r_[0.5, 0.9, np.linspace(0.89, 0.75, 12)]
    alarm = _run(falling, hold=6)[:, 1] != 0
    assert alarm[1:8].all() and not alarm[8:].any()
    with pytest.raises(ValueError, match="state"):
        joint_run(np.zeros(3), np.zeros((2, 4)), np.ones(4), LEVEL, 6, np.zeros(2, bool), np.empty((2, 2)))


def test_the_default_detector_runs_it_and_streams_as_batch():
    model = simulated_robust_model()
    assert model.joint_level == LEVEL
    tr = drive(40.0, seed=31, pwm={"start": 10.0}, actuator_attack=("throttle", "brake"))
    v = model.detect(tr)
    assert {"joint", "joint_alarm"} <= set(v.columns)
    assert v["joint_alarm"].sum() > 0  # the drive exercises the alarm, so that the stream's is compared too
    j = np.nan_to_num(np.column_stack([v["page"], v["response"], v["blocked"], v["weak"]]) / np.array(
        [model.page_threshold(), model.response_threshold, model.blocked_threshold, model.weak_threshold]))
    assert np.allclose(v["joint"], np.sqrt(j[:, 0] * j[:, 1:].max(axis=1)))
    assert ((v["joint_alarm"] == 0) | (v["alarm"] == 1)).all()  # its alarm is in the verdicts' alarm
    mon = model.monitor()
    assert [mon.step(r).alarm for r in tr.to_dict("records")] == (v["alarm"] == 1).tolist()


def test_the_paper_profile_and_the_switch_leave_it_off(tmp_path):
    import vids

    paper = vids.train([drive(150.0, seed=s) for s in (1, 2)], seed=0, epochs=30, profile="paper")
    assert not np.isfinite(paper.joint_level)
    assert "joint_alarm" not in paper.detect(drive(20.0, seed=3)).columns
    off = trained_model(profile="robust", joint=False)  # `vids train --joint off`
    assert not np.isfinite(off.joint_level) and "joint_alarm" not in off.detect(drive(20.0, seed=3)).columns
    model = simulated_robust_model()
    path = tmp_path / "m.vids"
    model.save(path)
    assert vids.load_model(path).joint_level == model.joint_level
