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
