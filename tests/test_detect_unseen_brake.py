"""The unseen brake: without a brake channel, a released pedal explains a car that slows more than predicted."""

from __future__ import annotations

import json
import zipfile
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from _plant import drive
import vids
from vids.detect.unseen_brake import explained, new_state, page_accel, page_accel_step, unseen_step


@pytest.fixture(scope="module")
def brakeless():
    """A robust model trained on drives whose logs have no brake channel (the brake is used, unseen)."""
    return vids.train([drive(150.0, seed=s).drop(columns=["brake"]) for s in (1, 2, 3)], seed=0, epochs=60,
                      profile="robust")


def hard_stop(seed: int, zero_accel: bool = False):
    """A drive that ends in a hard stop with the pedal released (-5 m/s^2, beyond what the training drives
    did); ``zero_accel``: the accelerometer is zeroed for the middle second of it (a DoS)."""
    tr = drive(32.5, seed=seed).drop(columns=["brake"])
    t = tr["t"].to_numpy()
    stop = t >= 30.0
    v0 = float(tr.loc[np.flatnonzero(stop)[0], "speed"])
    assert v0 > 5 * 2.5
    tr.loc[stop, "throttle"] = 0.0
    tr.loc[stop, "speed"] = v0 - 5.0 * (t[stop] - 30.0)
    tr.loc[stop, "accel"] = -5.0
    if zero_accel:
        tr.loc[(t >= 31.0) & (t < 32.0), "accel"] = 0.0
    return tr, stop


def test_a_hard_stop_with_the_pedal_released_is_explained_and_batch_equals_stream(brakeless):
    assert brakeless.unseen_brake and brakeless.unseen_brake_for("ukf-mlp")
    assert not brakeless.unseen_brake_for("kf-physics")
    tr, stop = hard_stop(41)
    v = brakeless.detect(tr)
    off = replace(brakeless, unseen_brake=False).detect(tr)
    t1 = brakeless.threshold()
    # without the rule the stop is an anomaly of the window or the Page test; with it, neither fires
    assert (np.abs(off.loc[stop, "s1"]) > t1).any() or off.loc[stop, "page_alarm"].any()
    assert not (np.abs(v.loc[stop, "s1"]) > t1).any() and not v.loc[stop, "page_alarm"].any()
    assert (v.loc[~stop, "s1"] == off.loc[~stop, "s1"]).sum() > 0.5 * (~stop).sum()
    mon = brakeless.monitor()
    stream = [mon.step(r) for r in tr.to_dict("records")]
    assert [s.alarm for s in stream] == v["alarm"].astype(bool).tolist()
    assert [s.s1 for s in stream] == v["s1"].tolist()
    assert [s.page for s in stream] == v["page"].tolist()


def test_a_zeroed_accelerometer_in_the_hard_stop_is_still_found_by_the_window_or_page_test(brakeless):
    tr, stop = hard_stop(41, zero_accel=True)
    t = tr["t"].to_numpy()
    v = brakeless.detect(tr)
    dos = (t >= 31.0) & (t < 32.0)
    assert (np.abs(v.loc[dos, "s1"]) > brakeless.threshold()).any() or v.loc[dos, "page_alarm"].any()
    assert v.loc[dos, "alarm"].any()


def test_a_model_with_a_brake_channel_is_unchanged():
    from _plant import trained_model

    robust = trained_model(profile="robust")
    assert robust.unseen_brake and not robust.unseen_brake_for("ukf-mlp")  # the brake is logged: no rule


@settings(max_examples=60, deadline=None)
@given(st.lists(st.tuples(st.floats(-3.0, 3.0), st.sampled_from([0.0, 0.01, 0.5, np.nan]), st.booleans(),
                          st.booleans()), min_size=1, max_size=40), st.integers(1, 4))
def test_the_explained_share_is_the_window_sum_of_released_negative_innovations(rows, window):
    r = np.array([x[0] for x in rows])
    throttle = np.array([x[1] for x in rows])
    resets = np.array([x[2] for x in rows])
    updated = np.array([x[3] for x in rows])
    res = np.column_stack([np.zeros(len(r)), np.zeros(len(r)), r])
    res[~updated] = np.nan
    got = explained(res, throttle, resets, window)
    # reference: the last `window` updated samples since the last reset, released and negative
    expect, pushed = [], []
    for k in range(len(r)):
        if resets[k]:
            pushed = []
        if updated[k]:
            pushed.append(min(r[k], 0.0) if throttle[k] <= 0.02 else 0.0)
        expect.append(sum(pushed[-window:]))
    assert np.allclose(got, expect, atol=1e-12)
    assert (got <= 0.0).all()
    ring, st_ = new_state(window)
    stream = [unseen_step(ring, st_, res[k, 2], throttle[k] <= 0.02, resets[k], bool(updated[k]))
              for k in range(len(r))]
    assert stream == got.tolist()
    clipped = page_accel(r, throttle)
    assert clipped.tolist() == [page_accel_step(a, b) for a, b in zip(r, throttle)]
    assert (clipped >= np.where(throttle <= 0.02, 0.0, r)).all()


def test_a_model_file_without_the_switch_loads_it_off(brakeless, tmp_path):
    path = tmp_path / "m.vids"
    brakeless.save(path)
    loaded = vids.load_model(path)
    assert loaded.unseen_brake and brakeless.response is None and loaded.lateral is not None
    tr, _ = hard_stop(42)  # the lateral test alone (no brake, no motor torque) survives the round trip
    assert loaded.detect(tr).equals(brakeless.detect(tr))
    with zipfile.ZipFile(path) as zf:
        parts = {n: zf.read(n) for n in zf.namelist()}
    header = json.loads(parts["header.json"])
    del header["unseen_brake"]  # as files before the rule were written
    parts["header.json"] = json.dumps(header).encode()
    old = tmp_path / "old.vids"
    with zipfile.ZipFile(old, "w") as zf:
        for name, data in parts.items():
            zf.writestr(name, data)
    assert not vids.load_model(old).unseen_brake
    header["unseen_brake"] = "yes"
    parts["header.json"] = json.dumps(header).encode()
    bad = tmp_path / "bad.vids"
    with zipfile.ZipFile(bad, "w") as zf:
        for name, data in parts.items():
            zf.writestr(name, data)
    with pytest.raises(vids.ModelFileError, match="unseen_brake must be true or false"):
        vids.load_model(bad)
