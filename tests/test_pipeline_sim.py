"""On the embedded simulator: train on 30 min of attack-free driving, then detect PWM DoS.

Statistical checks over several drives (no golden indices): the learned-dynamics
UKF flags actuator and sensor DoS, the physics KF baseline is clearly weaker,
the robust profile catches every speed-DoS pulse at its calibrated threshold
while new attack-free drives raise about one false alarm per hour at most,
online adaptation tracks a heavier car and barely moves during an attack.
"""

import dataclasses

import numpy as np
import pytest

simulate_mod = pytest.importorskip("vids.simulate")
from vids.evaluate import Run, evaluate_runs, false_alarms  # noqa: E402
from vids.pipeline.training import train  # noqa: E402

SCENARIOS = ("urban", "suburban", "highway", "mixed")
SEEDS = (900, 901, 902)
PWM = "@20s,period=2s,duty=0.5"


@pytest.fixture(scope="module")
def drives():
    return [simulate_mod.simulate(s, duration=450.0, seed=10 + i) for i, s in enumerate(SCENARIOS)]


@pytest.fixture(scope="module")
def model(drives):
    return train(drives, seed=0, profile="robust", page_drift=0.0, response=False, cross_calibrate=False,
                 kinematic=False)  # the window test and gating alone (the Page test: tests/test_detect_page.py)


@pytest.fixture(scope="module")
def paper_model(drives):
    return train(drives, seed=0, profile="paper")


def _evaluate(model, attack, method="ukf-mlp"):
    runs = []
    for seed in SEEDS:
        tr = simulate_mod.simulate("mixed", duration=120.0, seed=seed, attack=attack)
        runs.append(Run(str(seed), tr, model.detect(tr, method=method)))
    return evaluate_runs(runs, gamma=model.gamma(method), threshold=model.threshold(method), method=method)


def test_ukf_mlp_flags_actuator_dos_and_beats_the_baseline(model):
    """Best per-sample F1 over thresholds (the paper's Table 3 criterion)."""
    attack = "dos-actuator:throttle+brake" + PWM
    ukf, kf = _evaluate(model, attack), _evaluate(model, attack, "kf-physics")
    assert ukf.optimal.f1 > 0.55
    assert ukf.optimal.f1 > kf.optimal.f1 + 0.1


def test_gated_speed_dos_is_plain_for_both_methods(model):
    """With the gate a zeroed speed leaves a residual of about -speed whatever the dynamics model."""
    attack = "dos-sensor:speed" + PWM
    ukf, kf = _evaluate(model, attack), _evaluate(model, attack, "kf-physics")
    assert ukf.optimal.f1 > 0.85 and kf.optimal.f1 > 0.85
    assert ukf.optimal.f1 > kf.optimal.f1 - 0.02


def test_accel_dos_is_found_where_it_changes_the_reading(model):
    """Accel DoS changes only readings far from zero (oracle F1 ~0.4); the alarm follows them."""
    ev = _evaluate(model, "dos-sensor:accel" + PWM)
    assert ev.optimal_events["detected_fraction"] > 0.9
    assert ev.oracle_f1 < 0.6


def test_robust_catches_speed_dos_pulses_at_the_calibrated_threshold(model):
    ev = _evaluate(model, "dos-sensor:speed" + PWM)
    assert ev.events["detected_fraction"] > 0.9
    assert ev.events["median_delay_s"] <= 0.25
    assert ev.at_threshold.f1 > 0.85 and ev.at_threshold.fp_rate < 0.1


def test_gating_fixes_the_state_following_a_zeroed_speed(model):
    """Same model without the gate: the state follows the zeroed reading and the F1 falls.  Both without the
    drop test, which flags a speed zeroed at a crawl whatever the state does."""
    model = dataclasses.replace(model, alarm_tests={k: v for k, v in model.alarm_tests.items() if k != "drop"})
    ungated = dataclasses.replace(model, gating=dataclasses.replace(model.gating, gate=0.0))
    attack = "dos-sensor:speed" + PWM
    assert _evaluate(model, attack).optimal.f1 > _evaluate(ungated, attack).optimal.f1 + 0.1


@pytest.mark.parametrize("profile", ["robust", "paper"])
def test_calibrated_false_alarms_on_fresh_attack_free_drives(model, paper_model, profile):
    """Calibrated for 1 false alarm per hour: 40 min of new normal driving raise at most a few."""
    m = model if profile == "robust" else paper_model
    count, hours = 0, 0.0
    for i, s in enumerate(SCENARIOS):
        tr = simulate_mod.simulate(s, duration=600.0, seed=300 + i)
        fa = false_alarms(tr["t"].to_numpy(), np.zeros(len(tr)), m.detect(tr)["alarm"].to_numpy())
        count, hours = count + fa.count, hours + fa.hours
    assert hours == pytest.approx(40 / 60, rel=0.01)
    assert count <= 4  # Poisson(0.67) exceeds 4 with probability < 0.1 %; a 1 %-per-sample rule gave ~700


def test_paper_profile_keeps_the_paper_settings(paper_model):
    d = paper_model.detector
    assert (paper_model.profile, d.gamma, paper_model.adapt.learning_rate) == ("paper", 0.04, 1e-3)
    assert tuple(d.w1) == (0.0, 0.01, 1.0) and not paper_model.gating.enabled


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
