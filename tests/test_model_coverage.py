"""The training-coverage report: where a pedal was never pressed at a speed, said before detection relies on it."""

import numpy as np
import pandas as pd
from hypothesis import given, settings
from hypothesis import strategies as st

from _plant import trained_model
from vids.model.coverage import MIN_BAND_S, MIN_USE_S, PRESSED, SPEED_BANDS, coverage
from vids.simulate import simulate


def test_a_driver_who_never_brakes_at_speed_is_reported_and_one_who_does_is_not():
    """The catalogue's ev slows on regeneration alone (docs/results.md, "Round 9"); the sedan brakes at speed."""
    ev = coverage([simulate("suburban", 300.0, 1000, vehicle="ev")], 0.05)
    assert [g.pedal for g in ev.gaps] == ["brake"]
    assert ev.gaps[0].low >= 5.0 and ev.gaps[0].band_s >= MIN_BAND_S and ev.gaps[0].used_s < MIN_USE_S
    assert "brake" in ev.warnings()[0] and "m/s" in ev.warnings()[0]
    sedan = coverage([simulate("urban", 300.0, 1000, vehicle="sedan")], 0.05)
    assert not [g for g in sedan.gaps if g.pedal == "brake" and g.low < 15.0]


@settings(max_examples=50, deadline=None)
@given(st.lists(st.tuples(st.floats(0.0, 45.0), st.floats(0.0, 1.0), st.floats(0.0, 1.0)), min_size=1, max_size=12),
       st.integers(200, 3000))
def test_the_seconds_add_up_and_every_gap_is_an_unused_pedal_in_driven_bands(pieces, n):
    """Each band's seconds are the samples in it; a gap spans bands where its pedal stayed under MIN_USE_S."""
    speed = np.concatenate([np.full(n, v) for v, _, _ in pieces])
    throttle = np.concatenate([np.full(n, a) for _, a, _ in pieces])
    brake = np.concatenate([np.full(n, b) for _, _, b in pieces])
    cov = coverage([pd.DataFrame({"speed": speed, "throttle": throttle, "brake": brake})], 0.05)
    assert np.isclose(sum(cov.seconds), len(speed) * 0.05)
    edges = np.r_[SPEED_BANDS, np.inf]
    for g in cov.gaps:
        used = {"throttle": throttle, "brake": brake}[g.pedal]
        inside = (speed >= g.low) & (speed < g.high)
        assert np.isclose(np.count_nonzero(inside) * 0.05, g.band_s) and g.band_s >= MIN_BAND_S
        assert np.isclose(np.count_nonzero(inside & (used > PRESSED)) * 0.05, g.used_s)
        for lo, hi in zip(edges[:-1], edges[1:]):  # no band inside it has the pedal in use
            if g.low <= lo and hi <= g.high:
                assert np.count_nonzero((speed >= lo) & (speed < hi) & (used > PRESSED)) * 0.05 < MIN_USE_S


def test_training_keeps_the_report_with_the_model():
    cov = trained_model().training["coverage"]
    assert cov["speed_bands"] == list(SPEED_BANDS) and isinstance(cov["gaps"], list)
    assert np.isclose(sum(cov["seconds"]), 3 * 150.0, atol=1.0)


def _never_brakes_at_speed(tr):
    """The same drive with every brake above 5 m/s lifted: a training driver who slows on the throttle alone."""
    tr = tr.copy()
    tr.loc[tr["speed"] > 5.0, "brake"] = 0.0
    return tr


def test_the_tests_abstain_where_the_training_never_pressed_that_pedal_and_stream_agrees(tmp_path):
    """Trained without a brake above 5 m/s, the model abstains (``coverage_gap``, no alarm) while the driver
    brakes at speed and for 1 s after; streaming gives the same verdicts; the model file keeps the gaps."""
    import vids

    drives = [_never_brakes_at_speed(simulate(p, 240.0, 1000 + i, vehicle="sedan"))
              for i, p in enumerate(("urban", "suburban"))]
    model = vids.train(drives, seed=0, cross_calibrate=False)  # the default profile: coverage_abstain on
    assert [(p, lo) for p, lo, _ in model.coverage_gaps] == [("brake", 5.0)]
    drive = simulate("urban", 120.0, 77, vehicle="sedan")
    braking = (drive["brake"].to_numpy() > PRESSED) & (drive["speed"].to_numpy() > 6.0)
    assert braking.sum() > 20  # the new drive brakes at speed
    v = model.detect(drive)
    gap = v["coverage_gap"].to_numpy().astype(bool)
    assert gap[braking].mean() > 0.9 and not v["alarm"].to_numpy()[gap].any()
    # and nowhere else: more than the hold (1 s) after any brake at speed, the tests judge again
    pressed = (drive["brake"].to_numpy() > PRESSED) & (drive["speed"].to_numpy() > 4.5)  # the filter's speed ~
    near = np.convolve(pressed.astype(float), np.ones(21), mode="full")[:len(pressed)] > 0
    assert not gap[~near].any() and (~near).sum() > 1000
    mon = model.monitor()
    stream = np.array([mon.step(r).alarm for r in drive.to_dict("records")])
    assert np.array_equal(stream, v["alarm"].to_numpy().astype(bool))
    path = tmp_path / "m.vids"
    model.save(path)
    assert vids.load_model(path).coverage_gaps == model.coverage_gaps
    assert trained_model(profile="paper").coverage_gaps == ()
