"""Streaming robustness: damaged samples, gaps and hostile values never poison the monitor.

* a missing or non-finite reading (or command) gives a predict-only step for it and a
  verdict marked ``missing``; streaming equals batch on the same damaged drive;
* a time jump up to ``max_gap`` is bridged by predict-only steps (``bridged``), a
  longer one (or time going backwards) re-initialises cleanly (``reset``); the gap
  is a setting of the model;
* whatever finite or non-finite values arrive, the filter state, its covariance
  and the weights stay finite, and the covariance symmetric positive definite;
* the online update is bounded: each weight moves by at most the step's learning
  rate, even when an adversary feeds residuals chosen to steer the weights.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pandas as pd
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from _plant import SIGMA, drive, trained_model
import vids
from vids.pipeline import kernel as K

READINGS = ("speed", "yaw_rate", "accel")
COMMANDS = ("throttle", "brake", "steer")
ROWS = drive(40.0, seed=61).to_dict("records")
SOME = settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])


def _spd(P) -> bool:
    return bool(np.isfinite(P).all() and np.array_equal(P, P.T) and np.linalg.eigvalsh(P).min() > 0.0)


def _healthy(mon, initialised_only: bool = False) -> None:
    """Finite state, SPD covariance, finite weights; ``initialised_only``: the state is checked only
    while the filter holds one (see :func:`test_initialising_on_an_absurd_reading_keeps_the_state_finite`)."""
    if not initialised_only or mon._state.fs[K.F_INIT] != 0.0:
        assert np.isfinite(mon.state).all()
        assert _spd(mon._state.P)  # the kernel's covariance (KernelState.P): see docs/robustness.md
    assert np.isfinite(mon.weights).all()


#: damage -> what the sample carries instead of the value
DAMAGE = {
    "absent": None,  # key left out
    "none": None,
    "nan": math.nan,
    "+inf": math.inf,
    "-inf": -math.inf,
}


@SOME
@given(st.lists(st.tuples(st.sampled_from(READINGS + COMMANDS), st.sampled_from(sorted(DAMAGE))),
                min_size=0, max_size=3), st.integers(0, 2**16), st.sampled_from(["ukf-mlp", "kf-physics"]))
def test_damaged_samples_are_predict_only_and_marked(damage, seed, method):
    rng = np.random.default_rng(seed)
    mon = trained_model().monitor(method=method)
    hits = set(rng.choice(np.arange(20, len(ROWS)), size=60, replace=False).tolist())
    for k, row in enumerate(ROWS[:400]):
        sample = dict(row)
        broken = set()
        if k in hits:
            for col, how in damage:
                broken.add(col)
                if how == "absent":
                    sample.pop(col, None)
                else:
                    sample[col] = DAMAGE[how]
        v = mon.step(sample)
        assert v.missing == bool(broken)
        assert v.reset == (k == 0)
        for col in READINGS:
            assert math.isnan(getattr(v.residual, col)) == (col in broken and k > 0)
        assert math.isfinite(v.s1) and math.isfinite(v.s2)
        assert math.isnan(v.nis) or v.nis >= 0
        _healthy(mon)


@pytest.mark.parametrize("method", ["ukf-mlp", "kf-physics"])
def test_streaming_equals_batch_on_a_damaged_drive(method):
    model = trained_model()
    tr = drive(30.0, seed=62)
    rng = np.random.default_rng(1)
    for col in READINGS:
        tr.loc[rng.random(len(tr)) < 0.05, col] = np.nan  # 5 % of readings lost
    tr = tr.drop(index=[100, 101, 102, 350]).reset_index(drop=True)  # short gaps (bridged)
    tr.loc[400:, "t"] += 2.0  # a long one (reset)
    batch = model.detect(tr, method=method)
    mon = model.monitor(method=method)
    stream = [mon.step({k: v for k, v in r.items() if not (k in READINGS and math.isnan(v))})
              for r in tr.to_dict("records")]  # missing readings as absent keys
    for col, get in (("s1", lambda v: v.s1), ("s2", lambda v: v.s2), ("alarm", lambda v: float(v.alarm)),
                     ("r_speed", lambda v: v.residual.speed), ("r_accel", lambda v: v.residual.accel),
                     ("nis", lambda v: v.nis)):
        assert np.array_equal(batch[col].to_numpy(float), np.array([get(v) for v in stream]), equal_nan=True), col
    assert sum(v.reset for v in stream) == 2 and stream[400].reset
    assert sorted(v.bridged for v in stream if v.bridged) == [1, 3]


@pytest.mark.parametrize("max_gap", [0.3, 1.0, 3.0])
def test_the_gap_limit_is_a_model_setting(max_gap):
    model = replace(trained_model(), max_gap=max_gap)
    steps = int(round(max_gap / model.sample_interval))
    mon = model.monitor()
    for r in ROWS[:100]:
        mon.step(r)
    v = mon.step(ROWS[100 + steps - 1])  # a hole of steps - 1 samples: the gap is exactly max_gap
    assert not v.reset and v.bridged == steps - 1 and abs(v.residual.accel) < 6 * SIGMA["accel"] + 0.3
    _healthy(mon)
    late = {**ROWS[100 + 2 * steps], "t": ROWS[100 + steps - 1]["t"] + max_gap * 1.05}
    v = mon.step(late)  # just over the limit: re-initialised from this sample
    assert v.reset and not v.alarm and v.s1 == 0.0 and v.s2 == 0.0 and v.residual == (0.0, 0.0, 0.0)
    after = [mon.step({**r, "t": late["t"] + (i + 1) * model.sample_interval})
             for i, r in enumerate(ROWS[101 + 2 * steps:161 + 2 * steps])]
    assert not any(a.reset for a in after)
    r = np.array([a.residual.accel for a in after[10:]])
    assert np.isfinite(r).all() and np.std(r) < 0.3
    _healthy(mon)


def test_max_gap_is_trained_saved_and_loaded(tmp_path):
    model = vids.train([drive(120.0, seed=s) for s in (1, 2)], seed=0, epochs=20, max_gap=0.4)
    model.save(tmp_path / "m.vids")
    back = vids.load_model(tmp_path / "m.vids")
    assert back.max_gap == 0.4
    mon = back.monitor()
    for r in ROWS[:50]:
        mon.step(r)
    assert not mon.step(ROWS[57]).reset  # 0.4 s
    assert mon.step(ROWS[66]).reset  # 0.45 s


def test_batch_verdicts_report_gaps_and_missing_readings():
    model = trained_model()
    tr = drive(20.0, seed=63)
    tr.loc[50, "accel"] = np.nan
    tr = tr.drop(index=[100, 101]).reset_index(drop=True)
    tr.loc[200:, "t"] += 5.0
    v = model.detect(tr)
    assert {"missing", "reset", "bridged"} <= set(v.columns)
    assert v["missing"].sum() == 1 and v.loc[50, "missing"] == 1
    assert v.loc[100, "bridged"] == 2 and v["reset"].sum() == 2 and v.loc[200, "reset"] == 1


# -- hostile values ----------------------------------------------------------------------------------------------

hostile = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),  # anything a float can be, 1e308 included
    st.floats(-100, 100),
    st.none(),
)


@SOME
@given(st.lists(st.tuples(hostile, hostile, hostile, hostile, hostile, hostile,
                          st.one_of(st.floats(-2.0, 5.0), st.sampled_from([0.0, 1e-12, 0.05, 1e9]))),
                min_size=1, max_size=80),
       st.sampled_from(["ukf-mlp", "kf-physics"]), st.sampled_from(["paper", "robust"]))
def test_no_input_makes_the_filter_state_non_finite(samples, method, profile):
    model = trained_model(profile=profile)
    mon = model.monitor(method=method)
    for r in ROWS[:30]:
        mon.step(r)
    t = ROWS[29]["t"]
    for th, br, st_, sp, yr, ac, dt in samples:
        t += dt
        v = mon.step({"t": t, "throttle": th, "brake": br, "steer": st_, "speed": sp, "yaw_rate": yr, "accel": ac})
        _healthy(mon, initialised_only=True)
        assert isinstance(v.alarm, bool) and math.isfinite(v.s1)
    after = [mon.step({**r, "t": t + 0.05 * (i + 1)}) for i, r in enumerate(ROWS[30:130])]
    _healthy(mon)
    r = np.array([a.residual.accel for a in after[40:]])
    assert np.isfinite(r).all() and np.std(r) < 0.3  # and the filter recovers


def test_initialising_on_an_absurd_reading_keeps_the_state_finite():
    method = "ukf-mlp"  # the KF clamps on its next step and happens to survive
    """Found by test_no_input_makes_the_filter_state_non_finite (its shrunk example)."""
    mon = trained_model(profile="robust").monitor(method=method)
    for r in ROWS[:30]:
        mon.step(r)
    t = ROWS[29]["t"]
    for th, br, st_, sp, yr, ac, dt in [(None, -5.26e16, None, None, None, -50.0, 0.0),
                                         (4.58e16, None, 0.0, 1.09e41, None, 0.0, 0.0),
                                         (0.0, -6.39e16, None, 0.0, 5.797402038722525e169, 0.0, 0.0),
                                         (1.0, 0.0, -3.62e16, 0.0, 0.0, None, 1.0)]:
        t += dt
        mon.step({"t": t, "throttle": th, "brake": br, "steer": st_, "speed": sp, "yaw_rate": yr, "accel": ac})
    assert np.isfinite(mon.state).all() and np.isfinite(mon._state.P).all()
    assert np.all(np.abs(mon.state) <= np.array([150.0, 10.0, 50.0]))  # the kernel's physical bounds


@pytest.mark.parametrize("profile", ["paper", "robust"])
@pytest.mark.parametrize("value", [1e160, -1e300, 1.7e308])
def test_absurd_readings_keep_statistics_finite_and_alarm(profile, value):
    model = trained_model(profile=profile)
    tr = drive(30.0, seed=64)
    tr.loc[300:340, "accel"] = value
    for method in ("ukf-mlp", "kf-physics"):
        v = model.detect(tr, method=method)
        assert np.isfinite(v[["s1", "s2"]].to_numpy()).all(), method
        assert v["alarm"].iloc[300:302].all(), method  # at least the onset alarms, whatever the profile


def test_moderately_absurd_readings_alarm_and_recover():
    model = trained_model(profile="robust")
    clean = drive(40.0, seed=65)
    for value in (1e3, 1e100):
        tr = clean.copy()
        tr.loc[300:340, "accel"] = value
        for method in ("ukf-mlp", "kf-physics"):
            v = model.detect(tr, method=method)
            ref = model.detect(clean, method=method)
            assert np.isfinite(v[["s1", "s2"]].to_numpy()).all()
            assert v["alarm"].iloc[300:341].mean() > 0.9
            tail = slice(400, None)
            assert np.std(v["r_accel"].iloc[tail]) < 1.5 * np.std(ref["r_accel"].iloc[tail])
            assert v["alarm"].iloc[tail].sum() <= ref["alarm"].iloc[tail].sum() + 2


# -- the online update is bounded --------------------------------------------------------------------------------

@SOME
@given(st.floats(-3.0, 3.0), st.floats(0.0, 1e6), st.sampled_from(["steer", "follow", "alternate", "huge"]),
       st.integers(0, 2**16))
def test_adversarial_residuals_move_each_weight_at_most_the_learning_rate(bias, scale, strategy, seed):
    """An adversary who sees the filter's estimate picks readings to push the MLP in one direction
    (small residuals, so learning is at its fastest) or to blow it up (huge ones)."""
    model = trained_model()  # paper profile: adaptation at lr 1e-3
    mon = model.monitor(adapt=True)
    rng = np.random.default_rng(seed)
    total = 0.0
    prev = mon.weights
    for k, r in enumerate(ROWS[:300]):
        sample = dict(r)
        if k >= 50:
            est = mon.state[2]
            if strategy == "steer":
                sample["accel"] = est + bias * 0.05
            elif strategy == "follow":
                sample["accel"] = est + rng.normal(0, 0.01) + (bias if k % 40 == 0 else 0.0)
            elif strategy == "alternate":
                sample["accel"] = est + (bias if k % 2 else -bias)
            else:
                sample["accel"] = scale * (1 if k % 3 else -1) + bias
        v = mon.step(sample)
        w = mon.weights
        assert np.isfinite(w).all()
        step = np.abs(w - prev).max()
        assert step <= v.learning_rate * (1 + 1e-9) + 1e-15 * max(1.0, np.abs(prev).max())
        assert v.learning_rate <= model.adapt.learning_rate / 2 + 1e-18
        total += v.learning_rate
        prev = w
    assert np.abs(mon.weights - model.theta).max() <= total * (1 + 1e-9) + 1e-12
    assert total <= 300 * model.adapt.learning_rate / 2
