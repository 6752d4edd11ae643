"""Streaming robustness: missing readings, gaps, resets, extreme inputs never poison the filter."""

import math

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from _plant import drive, trained_model
from vids.errors import InputError

ROWS = drive(60.0, seed=31).to_dict("records")


def _feed(mon, rows):
    return [mon.step(r) for r in rows]


def _covariance(mon):
    return mon._state.P


@pytest.mark.parametrize("method", ["ukf-mlp", "kf-physics"])
@pytest.mark.parametrize("blank", [
    lambda r: {k: v for k, v in r.items() if k not in ("speed", "yaw_rate", "accel")},  # absent keys
    lambda r: {**r, "speed": math.nan, "yaw_rate": math.nan, "accel": math.nan},
    lambda r: {**r, "speed": math.inf, "yaw_rate": -math.inf, "accel": None},
])
def test_missing_readings_predict_only(method, blank):
    mon = trained_model().monitor(method=method)
    _feed(mon, ROWS[:100])
    before = mon._state.acc.copy()
    v = mon.step(blank(ROWS[100]))
    assert v.missing and not v.reset
    assert all(math.isnan(x) for x in v.residual)
    assert np.array_equal(mon._state.acc, before)  # the window did not advance
    assert np.isfinite(mon.state).all()
    after = _feed(mon, ROWS[101:200])
    assert not any(x.missing for x in after)
    assert np.isfinite([x.residual.accel for x in after]).all()


def test_partial_reading_updates_the_rest():
    mon = trained_model().monitor()
    _feed(mon, ROWS[:50])
    v = mon.step({**ROWS[50], "accel": math.nan})
    assert v.missing and math.isnan(v.residual.accel) and math.isfinite(v.residual.speed)


def test_short_gap_is_bridged_long_gap_resets():
    model = trained_model()
    mon = model.monitor()
    _feed(mon, ROWS[:100])
    v = mon.step(ROWS[104])  # samples 100..103 never arrived
    assert v.bridged == 4 and not v.reset and abs(v.residual.accel) < 1.0
    v = mon.step({**ROWS[105], "t": ROWS[105]["t"] + model.max_gap + 0.5})
    assert v.reset and v.s1 == 0.0 and v.s2 == 0.0 and not v.alarm
    v = mon.step({**ROWS[106], "t": ROWS[106]["t"] + model.max_gap + 0.5})
    assert not v.reset and v.bridged == 0


def test_time_going_backwards_resets():
    mon = trained_model().monitor()
    _feed(mon, ROWS[:20])
    assert mon.step(ROWS[5]).reset


def test_extreme_inputs_do_not_poison_later_estimates():
    model = trained_model()
    clean = _feed(model.monitor(), ROWS)
    mon = model.monitor()
    _feed(mon, ROWS[:200])
    rng = np.random.default_rng(0)
    for r in ROWS[200:260]:
        mon.step({**r, "speed": 80.0, "accel": float(rng.choice([-30.0, 30.0])), "yaw_rate": 3.0,
                  "throttle": 5.0, "brake": -2.0, "steer": 9.0})
        assert np.isfinite(mon.state).all() and np.isfinite(_covariance(mon)).all()
    tail = _feed(mon, ROWS[260:])
    r_tail = np.array([v.residual.accel for v in tail[-400:]])
    r_clean = np.array([v.residual.accel for v in clean[-400:]])
    assert np.isfinite(r_tail).all()
    assert np.std(r_tail) < 1.5 * np.std(r_clean)
    assert np.abs(mon.weights - model.theta).max() < 0.5  # adaptation bounded throughout


@settings(max_examples=25, deadline=None)
@given(st.lists(st.tuples(st.floats(-1e6, 1e6), st.floats(-1e3, 1e3), st.floats(-1e6, 1e6),
                          st.floats(-10, 10), st.booleans(), st.floats(0.001, 3.0)), min_size=5, max_size=60),
       st.sampled_from(["ukf-mlp", "kf-physics"]))
def test_any_finite_or_missing_input_keeps_state_finite(samples, method):
    mon = trained_model().monitor(method=method)
    t = 0.0
    for speed, yaw, accel, cmd, drop, dt in samples:
        t += dt
        sample = {"t": t, "throttle": cmd, "brake": -cmd, "steer": cmd, "speed": speed, "yaw_rate": yaw,
                  "accel": math.nan if drop else accel}
        v = mon.step(sample)
        P = _covariance(mon)
        assert np.isfinite(mon.state).all() and np.isfinite(P).all()
        assert np.array_equal(P, P.T)
        assert np.linalg.eigvalsh(P).min() > -1e-9 * max(np.abs(P).max(), 1.0)
        assert math.isfinite(v.s1) and math.isfinite(v.s2)


def test_bad_sample_values_are_input_errors():
    mon = trained_model().monitor()
    with pytest.raises(InputError, match="'speed'"):
        mon.step({**ROWS[0], "speed": "fast"})
    with pytest.raises(InputError, match="'t'"):
        mon.step({"speed": 1.0})
    with pytest.raises(InputError, match="not finite"):
        mon.step({**ROWS[0], "t": math.nan})
