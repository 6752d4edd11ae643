"""The detector's own rate (vids.pipeline.rate): traces faster than 25 Hz run on every m-th sample."""

from dataclasses import replace

import numpy as np
import pandas as pd
import pytest
from hypothesis import given, settings, strategies as st

import vids
from vids.attack import parse_attacks
from vids.pipeline.rate import DESIGN_INTERVAL_S, NATIVE_MAX_HZ, Decimated, decimate, decimation, expand
from vids.simulate import simulate


@given(st.floats(5.0, 100.0))
def test_the_detector_never_runs_above_20_hz_nor_below_10_hz_once_decimated(rate):
    m = decimation(1.0 / rate)
    if rate <= NATIVE_MAX_HZ * 1.01:  # a log at 25.2 Hz is a 25 Hz log
        assert m == 1
    else:
        assert 1.0 / DESIGN_INTERVAL_S * 0.5 <= rate / m <= 1.0 / DESIGN_INTERVAL_S + 1e-9
    assert decimation(1.0 / rate, None) == 1


@settings(deadline=None)
@given(st.integers(1, 60), st.integers(1, 7))
def test_expanding_a_decimated_table_gives_each_row_the_last_detector_row_at_or_before_it(n, m):
    trace = pd.DataFrame({"t": np.arange(n) * 0.01, "attack": np.arange(n) % 2, "x": np.arange(n, dtype=float)})
    small = decimate(trace, m)
    assert small["x"].tolist() == list(range(0, n, m))
    table = small.assign(verdict=small["x"] * 10)
    out = expand(table, trace, m)
    assert len(out) == n and out["t"].tolist() == trace["t"].tolist()
    assert out["attack"].tolist() == trace["attack"].tolist()  # each row's own truth
    assert out["verdict"].tolist() == [10.0 * (i // m * m) for i in range(n)]


@pytest.fixture(scope="module")
def fast():
    """A robust model trained on 50 Hz drives and an attacked 50 Hz drive."""
    train = [simulate(p, 150.0, 40 + i, rate_hz=50.0) for i, p in enumerate(("urban", "highway"))]
    model = vids.train(train, seed=0, epochs=5)
    att = parse_attacks("dos-actuator:throttle+brake@10s,period=2s,duty=0.5;dos-sensor:speed@22s,period=2s,duty=0.5")
    return model, simulate("suburban", 34.0, 7, attack=att, rate_hz=50.0)


def test_a_50_hz_model_runs_its_detector_at_16_7_hz(fast):
    model, drive = fast
    assert model.decimation == 3 and model.sample_interval == pytest.approx(0.06)
    assert model.input_interval == pytest.approx(0.02) and model.lead == 1
    with pytest.raises(vids.InputError, match="trained at 50 Hz"):
        model.detect(simulate("urban", 20.0, 3))  # a 20 Hz trace for a 50 Hz model


def test_its_verdicts_are_those_of_every_third_sample_spread_over_the_rows(fast):
    model, drive = fast
    got = model.detect(drive)
    assert len(got) == len(drive) and np.array_equal(got["t"], drive["t"])
    native = replace(model, decimation=1).detect(decimate(drive, 3))
    pd.testing.assert_frame_equal(got, expand(native, drive, 3))
    attacked = drive["attack"].to_numpy() != 0
    # the attack is found (speed DoS at the first zeroed detector sample), and not before it begins
    assert got["alarm"].to_numpy()[attacked].mean() > 0.3 and not got["alarm"].to_numpy()[:400].any()


def test_streaming_a_50_hz_drive_equals_batch(fast):
    model, drive = fast
    batch = model.detect(drive)
    mon = model.monitor()
    assert isinstance(mon, Decimated) and mon.threshold == model.threshold()
    cols = ["t", "throttle", "brake", "steer", "speed", "yaw_rate", "accel"]
    stream = [mon.step(r) for r in drive[cols].to_dict("records")]
    assert [v.t for v in stream] == batch["t"].tolist()
    assert [int(v.alarm) for v in stream] == batch["alarm"].tolist()
    assert [v.suspect for v in stream] == batch["suspect"].tolist()
    np.testing.assert_allclose([v.residual.accel for v in stream], batch["r_accel"], rtol=1e-12, equal_nan=True)
    mon.reset()
    again = [mon.step(r) for r in drive[cols].iloc[:50].to_dict("records")]
    assert [int(v.alarm) for v in again] == batch["alarm"].tolist()[:50]
    with pytest.raises(vids.InputError, match="not a number"):
        mon.step({"t": None})  # a sample between detector samples is still checked


def test_the_fleet_and_the_model_file_keep_the_rate(fast, tmp_path):
    from vids.fleet import detect_fleet

    model, drive = fast
    path = tmp_path / "m.vids"
    model.save(path)
    back = vids.load_model(path)
    assert back.decimation == 3
    batch = model.detect(drive)
    pd.testing.assert_frame_equal(back.detect(drive), batch)
    [fleet] = detect_fleet([(back, drive)])
    pd.testing.assert_frame_equal(fleet, batch)


def test_the_paper_profile_keeps_the_traces_rate_and_a_bad_native_max_hz_is_refused():
    tr = simulate("mixed", 120.0, 3, rate_hz=50.0)
    model = vids.train([tr], epochs=3, profile="paper")
    assert model.decimation == 1 and model.sample_rate == pytest.approx(50.0)
    with pytest.raises(vids.SpecError, match="native_max_hz"):
        vids.train([tr], epochs=3, native_max_hz=-1.0)
