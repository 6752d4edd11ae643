"""On the embedded simulator: train on 30 min of attack-free driving, then detect PWM DoS.

Statistical checks over several drives (no golden indices): the learned-dynamics
UKF flags actuator and sensor DoS, the physics KF baseline is clearly weaker,
online adaptation tracks a heavier car and barely moves during an attack.
"""

import dataclasses

import numpy as np
import pytest

simulate_mod = pytest.importorskip("vids.simulate")
from vids.pipeline.training import train  # noqa: E402

SCENARIOS = ("urban", "suburban", "highway", "mixed")
SEEDS = (900, 901, 902)


@pytest.fixture(scope="module")
def model():
    drives = [simulate_mod.simulate(s, duration=450.0, seed=10 + i) for i, s in enumerate(SCENARIOS)]
    return train(drives, seed=0)


def _f1(v):
    a, y = v["alarm"].to_numpy() != 0, v["attack"].to_numpy() != 0
    tp = np.sum(a & y)
    return 2 * tp / (2 * tp + np.sum(a & ~y) + np.sum(~a & y))


@pytest.mark.parametrize("attack,ukf_min", [
    ("dos-actuator:throttle+brake@20s,period=2s,duty=0.5", 0.55),
    ("dos-sensor:accel@20s,period=2s,duty=0.5", 0.3),
    ("dos-sensor:speed@20s,period=2s,duty=0.5", 0.35),
])
def test_ukf_mlp_flags_dos_and_beats_the_baseline(model, attack, ukf_min):
    ukf, kf = [], []
    for seed in SEEDS:
        tr = simulate_mod.simulate("mixed", duration=120.0, seed=seed, attack=attack)
        ukf.append(_f1(model.detect(tr)))
        kf.append(_f1(model.detect(tr, method="kf-physics")))
    assert np.mean(ukf) > ukf_min
    assert np.mean(ukf) > np.mean(kf) + 0.2
    assert min(u - k for u, k in zip(ukf, kf)) > 0


def test_calibrated_false_alarms_on_fresh_attack_free_drives(model):
    """The held-out calibration transfers: attack-free alarm fraction near the 1 % target."""
    fractions = [model.detect(simulate_mod.simulate(s, duration=300.0, seed=300 + i))["alarm"].mean()
                 for i, s in enumerate(SCENARIOS)]
    assert np.mean(fractions) < 3 * model.detector.false_alarm_rate


def test_adaptation_tracks_a_heavier_car(model):
    """+20 % mass, attack-free: the adapting model's residual falls below the frozen one's."""
    base = simulate_mod.VehicleParams()
    heavy = dataclasses.replace(base, mass=1.2 * base.mass)
    gains = []
    for seed in (950, 951):
        tr = simulate_mod.simulate("mixed", duration=600.0, seed=seed, vehicle=heavy)
        half = len(tr) // 2
        adapted = model.detect(tr, adapt=True)["r_accel"].to_numpy()[half:]
        frozen = model.detect(tr, adapt=False)["r_accel"].to_numpy()[half:]
        gains.append(np.nanmean(frozen**2) - np.nanmean(adapted**2))
    assert min(gains) > 0


def test_adaptation_barely_moves_during_an_attack(model):
    tr = simulate_mod.simulate("mixed", duration=120.0, seed=951, attack="dos-actuator:throttle+brake@20s")
    mon = model.monitor()
    prev, moves = mon.weights, []
    for row in tr.to_dict("records"):
        mon.step(row)
        w = mon.weights
        moves.append(np.abs(w - prev).sum())
        prev = w
    moves = np.array(moves)
    changed = ((np.abs(tr["throttle"] - tr["applied_throttle"]) > 0.05)
               | (np.abs(tr["brake"] - tr["applied_brake"]) > 0.05)).to_numpy()
    clean = (tr["attack"].to_numpy() == 0) & (tr["t"].to_numpy() > 5.0)
    assert moves[changed].mean() < 0.35 * moves[clean].mean()
    drift = np.abs(mon.weights - model.theta)
    assert np.linalg.norm(drift) < 0.01 * np.linalg.norm(model.theta)
