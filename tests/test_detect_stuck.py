"""The stuck-reading test (vids.detect.stuck): calibration, kernel, and its place in the verdicts."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from _plant import drive, trained_model
from vids.detect.stuck import MAX_HOLD_S, MIN_LIMIT, repeat_runs, stuck_limit, stuck_run, stuck_state


@given(st.lists(st.integers(0, 3), min_size=1, max_size=200))
@settings(max_examples=60, deadline=None)
def test_runs_add_up_to_the_repeats(values):
    v = np.array(values, dtype=float)
    runs = repeat_runs(v, np.ones(len(v), bool))
    assert runs.sum() == int((v[1:] == v[:-1]).sum())
    assert (runs >= 1).all()


def test_limit_follows_the_geometric_tail_and_stays_beyond_the_longest_run():
    rng = np.random.default_rng(0)
    q = 0.4  # a run goes on with probability q
    runs = rng.geometric(1 - q, size=20000)
    n = 72000
    lim = stuck_limit(runs, n, 0.05, 1.0)
    assert lim >= runs.max() + 2
    # the modelled alarms per hour at that limit are within the budget, one sample less is not
    lam = len(runs) / n
    per_hour = lambda L: 3600 / 0.05 * lam * q ** (L - 1)  # noqa: E731
    assert per_hour(lim) <= 0.1 * 1.5  # q estimated from the sample: some slack
    assert stuck_limit(np.array([], dtype=int), n, 0.05, 1.0) == MIN_LIMIT
    # a signal that holds its value for seconds by design gets no test
    assert stuck_limit(np.full(100, int(MAX_HOLD_S / 0.05) + 5), n, 0.05, 1.0) == 0


def test_kernel_counts_only_while_moving_and_forgets_at_a_reset():
    n = 30
    readings = np.column_stack([10 + 0.1 * np.arange(n), np.zeros(n), np.r_[np.linspace(0, 1, 10), np.zeros(20)]])
    speed_hat = np.full(n, 10.0)
    speed_hat[20:] = 0.5  # parked from sample 20: no evidence
    resets = np.zeros(n, bool)
    resets[0] = True
    out = np.zeros(n, dtype=np.int64)
    stuck_run(stuck_state(), np.array([3.0, 0.0, 3.0]), speed_hat, readings, resets, out)
    assert (out[:13] == 0).all() and (out[13:20] == 4).all() and (out[20:] == 0).all()
    resets[16] = True
    stuck_run(stuck_state(), np.array([3.0, 0.0, 3.0]), speed_hat, readings, resets, out)
    assert (out[16:19] == 0).all() and out[19] == 4


@pytest.mark.parametrize("spec,name", [({"sensor_attack": ("accel",)}, "accel"),
                                       ({"sensor_attack": ("speed",)}, "speed")])
def test_a_zeroed_reading_is_caught_named_and_streams_as_batch(spec, name):
    model = trained_model(profile="robust")
    assert model.stuck_limits[0] > 0 and model.stuck_limits[2] > 0
    tr = drive(40.0, seed=32, pwm={"start": 10.0}, **spec)
    v = model.detect(tr)
    hit = v["stuck_alarm"] == 1
    moving = tr["true_speed"].to_numpy() > 2.0
    on = (v["attack"] == 1).to_numpy()
    assert hit[~on].sum() == 0  # never outside the attack
    assert hit[on & moving].mean() > 0.5  # most of each moving pulse, after the limit
    assert (v.loc[hit, "suspect"] == name).all()
    mon = model.monitor()
    steps = [mon.step(r) for r in tr.to_dict("records")]
    assert [s.suspect for s in steps] == v["suspect"].tolist()
    assert [s.alarm for s in steps] == v["alarm"].astype(bool).tolist()


def test_saved_model_keeps_its_limits(tmp_path):
    from vids.pipeline import load_model

    model = trained_model(profile="robust")
    model.save(tmp_path / "m.vids")
    assert load_model(tmp_path / "m.vids").stuck_limits == model.stuck_limits
    assert trained_model().stuck_limits == ()  # the paper's profile has no such test


def test_a_speed_step_is_caught_at_its_onset_by_the_step_test():
    model = trained_model(profile="robust")
    assert np.isfinite(model.alarm_tests["step"]["threshold"])
    tr = drive(40.0, seed=33)
    v0 = model.detect(tr)
    assert v0["step_alarm"].sum() == 0
    on = tr["t"].to_numpy() >= 20.0
    tr.loc[on, "speed"] += 1.0  # a spoofed 1 m/s offset switched on at 20 s
    v = model.detect(tr)
    first = v["t"].to_numpy()[v["step_alarm"].to_numpy() == 1]
    assert len(first) and 20.0 <= first[0] <= 20.3
    assert "speed" in v.loc[v["step_alarm"] == 1, "suspect"].iloc[0]
    mon = model.monitor()
    assert [mon.step(r).alarm for r in tr.to_dict("records")] == v["alarm"].astype(bool).tolist()


def test_automatic_drive_pauses_the_pedal_based_tests_in_batch_and_stream():
    from dataclasses import replace

    from vids.detect.automatic import automatic_mask

    model = replace(trained_model(profile="robust"), automatic_torque=5.0)
    tr = drive(40.0, seed=34, actuator_attack=("throttle", "brake"), pwm={"start": 5.0})
    tr["motor_torque"] = 40.0 * tr["throttle"] - 10.0  # a torque log that follows the pedal ...
    cruise = (tr["t"] >= 20.0) & (tr["t"] < 30.0)
    tr.loc[cruise, "throttle"] = 0.0  # ... but from 20 s to 30 s the pedal rests while the motor drives
    tr.loc[cruise, "motor_torque"] = 25.0
    auto = automatic_mask(tr, 5.0, model.sample_interval)
    latched = (tr["t"] >= 21.0) & (tr["t"] < 30.0)  # 1 s of the evidence latches it
    assert auto[latched.to_numpy()].all() and not auto[tr["t"].to_numpy() < 19.9].any()
    v = model.detect(tr)
    assert (v["automatic"].to_numpy() == auto).all()
    assert v.loc[auto, "page_alarm"].sum() == 0
    assert v.loc[~auto, "alarm"].sum() > 0  # the blocked pedal outside the cruise is still seen
    mon = model.monitor()
    assert [mon.step(r).alarm for r in tr.to_dict("records")] == v["alarm"].astype(bool).tolist()
    assert model.detect(tr.drop(columns="motor_torque"))["alarm"].sum() >= v["alarm"].sum() - 5


def test_blocked_command_test_sees_a_blocked_pedal_and_nothing_where_the_commands_rest():
    import numpy as np

    from vids.detect.blocked import BANK, blocked_config, blocked_state, blocked_update

    model = trained_model(profile="robust")
    assert np.isfinite(model.blocked_threshold)
    tr = drive(40.0, seed=35, actuator_attack=("throttle", "brake"), pwm={"start": 10.0})
    v = model.detect(tr)
    on = v["attack"].to_numpy() == 1
    assert v.loc[on, "blocked_alarm"].sum() > 0
    assert v.loc[v["t"] < 10.0, "blocked_alarm"].sum() == 0
    assert (v.loc[v["blocked_alarm"] == 1, "suspect"] == "throttle+brake").mean() > 0.9
    # where both hypotheses predict the same (commands at rest) the sums only decay
    st = blocked_state()
    cfg = blocked_config(threshold=5.0)
    g = [blocked_update(st, cfg, np.zeros(len(BANK)), 10.0)[0] for _ in range(50)]
    assert max(g) == 0.0
    # below the smallest speed no evidence counts
    assert blocked_update(st, cfg, np.full(len(BANK), 100.0), 1.0) == (0.0, False, 0.0, False)


@settings(max_examples=50, deadline=None)
@given(st.lists(st.floats(-50.0, 1e6), min_size=1, max_size=40))
def test_no_sample_adds_more_than_the_bounded_likelihood_ratio(ratios):
    from vids.detect.blocked import BANK, DRIFT, MAX_LLR, blocked_config, blocked_state, blocked_update

    state = blocked_state()
    cfg = blocked_config(threshold=np.inf)  # the statistic alone: no alarm, no restart
    before = (0.0, 0.0)
    for r in ratios:
        g, _, g_weak, _ = blocked_update(state, cfg, np.full(len(BANK), r), 10.0)
        assert g - before[0] <= MAX_LLR - DRIFT + 1e-9 and g_weak - before[1] <= MAX_LLR - DRIFT + 1e-9
        before = (g, g_weak)


def test_the_weak_group_sees_a_scaled_throttle_and_leaves_the_blocked_group_as_it_was():
    """The bank's weak group (vids.detect.blocked.BANK: half the throttle, half the brake) explains a throttle that
    delivers a fraction of its command, with a sum and threshold of its own; the blocked group is unchanged."""
    from dataclasses import replace

    import numpy as np

    from _plant import simulated_robust_model
    from vids.detect.blocked import BANK, LEGACY_BANK
    from vids.simulate import simulate

    model = simulated_robust_model()
    assert model.blocked_bank == BANK and np.isfinite(model.blocked_threshold)
    tr = simulate("urban", duration=60, seed=5, attack="scale-actuator:throttle@20s,end=40s,value=0.4")
    on = tr["attack"].to_numpy() == 1
    assert np.isfinite(model.weak_threshold)
    v = model.detect(tr)
    old = replace(model, blocked_bank=LEGACY_BANK, weak_threshold=np.inf).detect(tr)
    assert "weak" not in old.columns and np.array_equal(old["blocked"], v["blocked"])
    assert v.loc[on, "weak_alarm"].sum() > 0 and v.loc[v["t"] < 20.0, "weak_alarm"].sum() == 0
    clean = model.detect(simulate("urban", duration=60, seed=5))
    assert clean["weak_alarm"].sum() == 0 and clean["blocked_alarm"].sum() == 0
    assert v.loc[on, "weak"].max() > 2.0 * clean["weak"].max()


def test_a_model_file_keeps_its_bank_and_older_files_the_three_blocked_hypotheses(tmp_path):
    import json
    import zipfile
    from dataclasses import replace

    import numpy as np
    import pytest

    import vids
    from _plant import simulated_robust_model
    from vids.detect.blocked import LEGACY_BANK, bank_problem

    model = simulated_robust_model()
    model.save(tmp_path / "m.vids")
    assert vids.load_model(tmp_path / "m.vids").blocked_bank == model.blocked_bank
    replace(model, blocked_bank=LEGACY_BANK, weak_threshold=np.inf).save(tmp_path / "old.vids")
    with zipfile.ZipFile(tmp_path / "old.vids") as zf:
        header, blob = json.loads(zf.read("header.json")), zf.read("arrays.npz")
    for bank, ok in ((None, True), ([[0.0, 1.0, 0], [2.0, 1.0, 0]], False), ([[1.0, 1.0, 1]], False), ([], False),
                     ([[True, 0.0, 0]], False), ([[0.5, 1.0, 2]], False), ([[0.5, 1.0]], False), ("x", False)):
        h = {k: v for k, v in header.items() if k not in ("blocked_bank", "weak_threshold")}
        if bank is not None:
            h["blocked_bank"] = bank
        with zipfile.ZipFile(tmp_path / "e.vids", "w") as zf:
            zf.writestr("header.json", json.dumps(h))
            zf.writestr("arrays.npz", blob)
        if ok:
            assert vids.load_model(tmp_path / "e.vids").blocked_bank == LEGACY_BANK
        else:
            with pytest.raises(vids.ModelFileError, match="blocked_bank"):
                vids.load_model(tmp_path / "e.vids")
    assert bank_problem([[0.5, 1.0, 1]]) is None and bank_problem([[0.5, 1.0, 1]] * 7) is not None
