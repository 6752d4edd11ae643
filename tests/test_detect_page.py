"""The Page CUSUM test: against a brute-force formula, resets, missing residuals, and in the pipeline."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from _plant import simulated_robust_model
import vids
from vids.detect.confirm import explain_step, explained
from vids.detect.page import CLAMP, PageConfig, PageTest, page_statistic
from vids.errors import SpecError
from vids.simulate import simulate


def brute_force(x, drift, resets):
    gp = gn = 0.0
    out = []
    for xi, r in zip(x, resets):
        if r:
            gp = gn = 0.0
        if np.isfinite(xi):
            xi = min(max(xi, -CLAMP), CLAMP)
            gp, gn = max(0.0, gp + xi - drift), max(0.0, gn - xi - drift)
        out.append(max(gp, gn))
    return np.array(out)


@settings(max_examples=60, deadline=None)
@given(arrays(np.float64, st.tuples(st.integers(1, 80), st.just(3)),
              elements=st.floats(-5, 5) | st.just(np.nan)),
       st.floats(0.01, 2.0), st.integers(0, 2**32 - 1))
def test_equals_the_formula(r, drift, seed):
    rng = np.random.default_rng(seed)
    resets = rng.random(len(r)) < 0.05
    w = rng.normal(size=3)
    got = page_statistic(r, resets, PageConfig(drift, tuple(w)))
    x = r @ w  # nan where any weighted channel is nan (a missing reading holds the sums)
    np.testing.assert_allclose(got, brute_force(x, drift, resets), rtol=1e-12, atol=1e-12)
    assert np.all(got >= 0)


def test_sustained_offset_grows_a_dip_and_recovery_does_not():
    n = 40
    sustained = np.zeros((n, 3)); sustained[10:30, 2] = -0.6
    dip = np.zeros((n, 3)); dip[10:14, 2] = -0.6; dip[14:18, 2] = +0.6  # a gear shift: dip, then recovery
    cfg = PageConfig(0.2)
    none = np.zeros(n, bool)
    assert page_statistic(sustained, none, cfg).max() == pytest.approx(20 * 0.4)
    assert page_statistic(dip, none, cfg).max() == pytest.approx(4 * 0.4)


def test_absurd_residuals_stay_finite_and_the_cap_clears_the_alarm():
    r = np.zeros((5, 3)); r[:, 2] = 1e300
    assert np.isfinite(page_statistic(r, np.zeros(5, bool), PageConfig(0.1))).all()
    r = np.zeros((100, 3)); r[:10, 2] = 1e9  # a huge anomaly, then normal residuals
    p = page_statistic(r, np.zeros(100, bool), PageConfig(0.5), cap=10.0)
    assert p.max() == 10.0 and p[10] == 9.5 and p[29] == 0.0  # decays from the cap at the drift per sample


def _pulses(on_s, off_s, n_pulses, level=-1.0, dt=0.05, tail_s=20.0):
    """Acceleration residuals of ``n_pulses`` pulses of ``level`` lasting ``on_s`` with ``off_s`` between them."""
    on, off = int(round(on_s / dt)), int(round(off_s / dt))
    r = np.zeros(((on + off) * n_pulses + int(round(tail_s / dt)), 3))
    for i in range(n_pulses):
        r[i * (on + off):i * (on + off) + on, 2] = level
    return r


def test_the_alarm_follows_the_evidence_and_not_the_sum_s_slow_decay():
    from vids.detect.page import HOLD_S, page_alarms

    dt, h = 0.05, 20.0
    r = _pulses(8.0, 0.0, 1)  # an 8 s window, then normal residuals: the sum decays from 2h at the drift
    stat, alarm = page_alarms(r, np.zeros(len(r), bool), PageConfig(drift=0.2), h, dt)
    end = int(8.0 / dt)
    assert alarm[30:end].all()  # on through the window once over h
    over = np.flatnonzero(stat > h)[-1] - end  # the sum stays over h for (2h - h) / drift samples
    assert abs(over - h / 0.2) <= 2
    last = np.flatnonzero(alarm)[-1] - end
    assert last <= round(HOLD_S / dt) + 5 < over  # the alarm ends within the hold (and the level's decay)
    # a PWM attack's 1 s gaps are within the hold: one alarm from the first pulse's onset to the last's end
    r = _pulses(1.0, 1.0, 10)
    stat, alarm = page_alarms(r, np.zeros(len(r), bool), PageConfig(drift=0.2), h, dt)
    on = np.flatnonzero(alarm)
    assert len(on) == on[-1] - on[0] + 1 and on[-1] - int(19.0 / dt) <= round(HOLD_S / dt) + 5
    # batch equals the streaming step
    from vids.detect.page import ALARM_STATE, page_alarm_step, push_settings

    g = np.zeros(ALARM_STATE); g[3] = 1e9
    alpha, hold = push_settings(dt)
    steps = [page_alarm_step(g, *row, 0.0, 0.0, 1.0, 0.2, k == 0, 2 * h, h, alpha, float(hold))
             for k, row in enumerate(r)]
    assert [bool(a) for _, a in steps] == alarm.tolist() and [p for p, _ in steps] == stat.tolist()


@pytest.fixture(scope="module")
def robust_model():
    return simulated_robust_model()


def test_robust_profile_has_a_calibrated_page_test(robust_model, tmp_path):
    m = robust_model
    page = m.alarm_tests["page"]
    assert np.isfinite(m.page_threshold("ukf-mlp")) and m.page_threshold("ukf-mlp") > 0
    assert page["thresholds"]["ukf-mlp"] == m.page_threshold("ukf-mlp") and page["drift"] == 0.2
    own = m.training["calibration"]["ukf-mlp/page"]["threshold"] * page["headroom"]
    held = m.training["calibration"].get("ukf-mlp/page/held_out", {}).get("threshold", 0.0)
    assert max(own, held) == pytest.approx(m.page_threshold("ukf-mlp"))  # the larger, own or cross-fitted
    path = tmp_path / "m.vids"
    m.save(path)
    back = vids.load_model(path)
    assert back.alarm_tests["page"] == page and back.page_threshold("kf-physics") == m.page_threshold("kf-physics")
    assert page["explain_tau"] == 0.2 and page["headroom"] == 4.0  # the default reads what both models see
    paper = vids.train([simulate("urban", duration=120, seed=3)], seed=0, epochs=5, profile="paper")
    assert "page" not in paper.alarm_tests and "page" not in paper.detect(simulate("urban", duration=10, seed=4))


def test_batch_equals_streaming_with_the_page_test(robust_model):
    trace = simulate("mixed", duration=60, seed=77, attack="dos-actuator:throttle+brake@20s")
    batch = robust_model.detect(trace)
    mon = robust_model.monitor()
    steps = [mon.step(row._asdict()) for row in trace.itertuples(index=False)]
    assert np.array_equal([v.page for v in steps], batch["page"].to_numpy())
    assert np.array_equal([int(v.alarm) for v in steps], batch["alarm"].to_numpy())
    # the test sees the blocked pedal: the Page statistic under attack exceeds anything before it
    pre = batch["page"][batch["t"] < 20].max()
    assert batch["page"][batch["t"] >= 20].max() > 2 * pre


def test_bad_page_options_are_spec_errors():
    with pytest.raises(SpecError, match="page"):
        vids.train([simulate("urban", duration=60, seed=3)], page_drift=-1.0)
    with pytest.raises(SpecError, match="headroom"):
        vids.train([simulate("urban", duration=60, seed=3)], page_drift=0.2, page_headroom=0.5)


@settings(max_examples=200, deadline=None)
@given(st.lists(st.tuples(st.floats(-5, 5), st.floats(-5, 5)), min_size=1, max_size=40), st.floats(0.05, 1.0))
def test_the_confirmed_share_never_exceeds_either_model(pairs, alpha):
    """|r'| <= |r|, r' has the innovation's sign, and no more of it than the response residual's recent level
    on that side: a surplus the response model predicts (its residual 0 or the other way) adds nothing."""
    state, e_bar = np.zeros(1), 0.0
    for r, e in pairs:
        x = explain_step(state, r, e, alpha, False)
        e_bar += alpha * (e - e_bar)
        assert state[0] == pytest.approx(e_bar, abs=1e-12)
        assert abs(x) <= abs(r) and x * r >= 0.0
        assert abs(x) <= max(0.0, np.sign(r) * e_bar) + 1e-12


def test_a_launch_the_response_model_predicts_adds_nothing_a_blocked_pedal_does():
    """Innovation +0.7 m/s^2 for 3 s (the MLP under-predicts a launch) while the response residual stays near
    0: the sum stays at 0; both at -0.7 and -0.9 (a blocked pedal): it grows as before."""
    n, cfg = 60, PageConfig(drift=0.2)
    r = np.zeros((n, 3))
    r[:, 2] = 0.7
    quiet = np.random.default_rng(3).normal(0.0, 0.05, n)
    resets = np.zeros(n, bool)
    assert page_statistic(r, resets, cfg)[-1] == pytest.approx(n * 0.5)
    assert page_statistic(explained(r, quiet, resets, 0.2, 0.05), resets, cfg).max() == 0.0
    blocked = -r
    both = explained(blocked, np.full(n, -0.9), resets, 0.2, 0.05)
    assert page_statistic(both, resets, cfg)[-1] > 0.8 * page_statistic(blocked, resets, cfg)[-1]


def test_older_model_files_run_the_innovation_as_it_is():
    t = PageTest()
    old = {"drift": 0.2, "weights": [0.0, 0.0, 1.0], "headroom": 3.0,
           "thresholds": {"ukf-mlp": 10.0, "kf-physics": 10.0}}
    assert t.problem(old) is None and t.problem({**old, "explain_tau": 0.2}) is None
    assert "explain tau" in t.problem({**old, "explain_tau": -1.0})
    assert "explain_tau" in t.problem({**old, "tau": 0.2})
    assert "explain tau" in t.settings_problem({"page_drift": 0.2, "page_explain_tau": float("nan")})


def test_the_held_out_statistic_reads_the_confirmed_share(robust_model):
    """The cross-fitted calibration sees the input the detector runs on (the default profile's
    ``page_explain_tau``; batch == stream with it: the test above): not the plain innovation's sum."""
    trace = simulate("mixed", duration=60, seed=77, attack="dos-actuator:throttle+brake@20s,period=2s,duty=0.5")
    batch = robust_model.detect(trace)
    resets = batch["reset"].to_numpy() != 0
    r = batch[["r_speed", "r_yaw_rate", "r_accel"]].to_numpy()
    plain = page_statistic(np.where(np.isfinite(r), r, 0.0), resets, PageConfig(drift=0.2))
    ours = PageTest().held_out(robust_model, robust_model.alarm_tests["page"], batch, "ukf-mlp")
    off = PageTest().held_out(robust_model, {**robust_model.alarm_tests["page"], "explain_tau": 0.0}, batch, "ukf-mlp")
    assert np.array_equal(off, plain) and ours.shape == plain.shape and not np.allclose(ours, plain)
