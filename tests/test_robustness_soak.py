"""Numerical safety at scale: a million samples, extreme segments, adaptation on.

The soak runs one monitor state over about 1,000,000 samples (10 simulated mixed
drives of ~100,000 samples, with actuator DoS, sensor DoS, lost readings, short
gaps and long ones, glued into one stream so that every join is a jump in the
state) for both methods, with online adaptation on, and checks after every chunk
of 2,000 samples that the filter covariance ``P`` (:attr:`KernelState.P`) is
finite, exactly symmetric and positive definite; then that every statistic is
finite, that the filter re-initialised exactly where the stream has a gap over
``max_gap`` (a non-finite state would re-initialise it anywhere), that the NIS of
attack-free samples is about the measurement dimension, and that no weight moved
more than the sum of the per-step learning rates.
"""

from __future__ import annotations

import numpy as np
import pytest

from _plant import drive, trained_model
import vids
from vids.attack import parse_attack
from vids.pipeline import kernel as K
from vids.pipeline.model import trace_samples
from vids.simulate import simulate

CHUNK = 2_000
SENSOR_VARIANTS = (None, "dos-sensor:accel@50s,period=2s,duty=0.5", "dos-sensor:speed@50s,period=3s,duty=0.25",
                   "dos-sensor:all@300s,period=10s,duty=0.2", "lossy")


def _lossy(trace, rng):
    """2 % of readings lost, 300 short holes (1-9 samples) and 5 long ones (3 s)."""
    tr = trace.copy()
    for col in ("speed", "yaw_rate", "accel"):
        tr.loc[rng.random(len(tr)) < 0.02, col] = np.nan
    keep = np.ones(len(tr), bool)
    for start in rng.integers(0, len(tr) - 50, 300):
        keep[start:start + rng.integers(1, 10)] = False
    for start in rng.integers(0, len(tr) - 100, 5):
        keep[start:start + 60] = False
    return tr[keep].reset_index(drop=True)


@pytest.fixture(scope="module")
def soak():
    model = vids.train([simulate("mixed", duration=120.0, seed=s) for s in (1, 2)], seed=0, epochs=60)
    bases = [
        simulate("mixed", duration=5050.0, seed=11,
                 attack=[parse_attack("dos-actuator:throttle+brake@20s,period=2s,duty=0.5,end=2500s")]),
        simulate("mixed", duration=5050.0, seed=12, attack=[parse_attack("dos-actuator:brake+steer@100s,period=7s,duty=0.3")]),
    ]
    rng = np.random.default_rng(5)
    parts, labels, offset = [], [], 0.0
    for base in bases:
        for variant in SENSOR_VARIANTS:
            tr = _lossy(base, rng) if variant == "lossy" else (parse_attack(variant).apply(base) if variant else base)
            s = trace_samples(tr)
            s[:, 0] += offset - s[0, 0]  # drives follow each other: alternately at once and after 5 s
            offset = s[-1, 0] + (0.05 if len(parts) % 2 == 0 else 5.0)
            parts.append(s)
            labels.append(tr["attack"].to_numpy())
    samples = np.ascontiguousarray(np.concatenate(parts))
    return model, samples, np.concatenate(labels)


@pytest.mark.parametrize("method", ["ukf-mlp", "kf-physics"])
def test_a_million_samples_keep_the_filter_sound(soak, method):
    model, samples, attack = soak
    assert len(samples) >= 1_000_000
    cfg, mats = model.kernel_config(method, adapt=True)
    state = model.new_state()
    theta0 = state.theta.copy()
    out = np.empty((len(samples), K.OUT_SIZE))
    worst = np.inf
    for a in range(0, len(samples), CHUNK):
        K.run(*state.arrays(), cfg, mats, samples[a:a + CHUNK], out[a:a + CHUNK])
        P = state.P
        assert np.isfinite(P).all() and np.array_equal(P, P.T), a
        low = np.linalg.eigvalsh(P).min()
        assert low > 0.0, (a, P)
        worst = min(worst, low)
        assert np.isfinite(state.fs[K.F_X:K.F_X + 3]).all() and np.isfinite(state.theta).all()
    assert np.isfinite(out[:, [K.O_S1, K.O_S2, K.O_ALARM]]).all()
    S = out[:, K.O_S:K.O_S + 3]
    assert (S[np.isfinite(S)] > 0).all()  # innovation variances
    # re-initialised exactly at the first sample and after every gap over max_gap: never because of a bad state
    gaps = np.flatnonzero(np.diff(samples[:, 0]) > model.max_gap) + 1
    assert np.array_equal(np.flatnonzero(out[:, K.O_RESET]), np.concatenate([[0], gaps]))
    # NIS ~ chi-square with 3 degrees of freedom on complete attack-free samples, away from the joins
    complete = np.isfinite(samples[:, 4:7]).all(axis=1)
    settled = np.ones(len(samples), bool)
    for j in np.concatenate([[0], gaps, np.flatnonzero(np.abs(np.diff(samples[:, 4])) > 5.0) + 1]):
        settled[j:j + 100] = False
    nis = out[complete & settled & (attack == 0), K.O_NIS]
    assert np.isfinite(nis).all() and (nis >= 0).all()
    assert 1.0 < np.median(nis) < 10.0
    # the online update never moved a weight by more than the sum of its step sizes
    rates = out[:, K.O_LR]
    assert (rates >= 0).all() and rates.max() <= model.adapt.learning_rate / 2
    drift = np.abs(state.theta - theta0).max()
    assert drift <= rates.sum() * (1 + 1e-9)
    assert drift < 2.0  # and no divergence: measured 0.55 after a million samples at lr 1e-3
    assert (rates.sum() > 0) == (method == "ukf-mlp")


@pytest.mark.parametrize("profile", ["paper", "robust"])
@pytest.mark.parametrize("method", ["ukf-mlp", "kf-physics"])
def test_extreme_segment_does_not_poison_later_estimates(profile, method):
    """10 s at 80 m/s, +-30 m/s^2, a wild yaw rate and saturated commands, then normal driving again."""
    model = trained_model(profile=profile)
    clean = drive(90.0, seed=66)
    tr = clean.copy()
    seg = slice(600, 799)
    n = 200
    alt = np.where(np.arange(n) % 2 == 0, 1.0, -1.0)
    tr.loc[seg, "speed"] = 80.0
    tr.loc[seg, "accel"] = 30.0 * alt
    tr.loc[seg, "yaw_rate"] = 2.0 * alt
    tr.loc[seg, "throttle"] = 1.0
    tr.loc[seg, "brake"] = 1.0
    tr.loc[seg, "steer"] = -alt
    v = model.detect(tr, method=method)
    ref = model.detect(clean, method=method)
    assert np.isfinite(v[["s1", "s2", "r_speed", "r_yaw_rate", "r_accel", "nis"]].to_numpy()).all()
    assert v["alarm"].iloc[600:800].mean() > 0.3  # the segment itself is noticed
    after = slice(900, None)  # 5 s after the segment
    for col in ("r_speed", "r_yaw_rate", "r_accel"):
        assert np.std(v[col].iloc[after]) < 1.5 * np.std(ref[col].iloc[after]) + 1e-3, col
    assert v["alarm"].iloc[after].sum() <= ref["alarm"].iloc[after].sum() + 2
    if method == "ukf-mlp":
        mon = model.monitor(method=method)
        rates = [mon.step(r).learning_rate for r in tr.to_dict("records")]
        assert np.isfinite(mon.weights).all()
        assert np.abs(mon.weights - model.theta).max() <= sum(rates) * (1 + 1e-9)
