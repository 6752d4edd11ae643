"""Model: batch == streaming bit for bit; the model file round trip and its failure modes."""

import json
import zipfile

import numpy as np
import pandas as pd
import pytest

from _plant import drive, trained_model
import vids
from vids.errors import InputError, ModelFileError, SpecError
from vids.estimate.gating import GATE_BITS
from vids.pipeline import kernel as K
from vids.pipeline.modelfile import load_model


@pytest.mark.parametrize("method,adapt,profile", [
    ("ukf-mlp", True, "paper"), ("ukf-mlp", False, "paper"), ("kf-physics", None, "paper"),
    ("ukf-mlp", True, "robust"), ("kf-physics", None, "robust"),  # innovation gating on
])
def test_detect_equals_streaming_bit_for_bit(method, adapt, profile):
    model = trained_model(profile=profile)
    tr = drive(40.0, seed=21, actuator_attack=("throttle", "brake"), pwm={"start": 10.0})
    tr.loc[300:303, "accel"] = np.nan  # missing readings go through the same kernel
    tr.loc[500:, "t"] += 0.1  # a short gap (2 missing samples, bridged)
    tr.loc[600:620, "speed"] = 0.0  # a zeroed speed reading: gated in the robust profile
    batch = model.detect(tr, method=method, adapt=adapt)
    mon = model.monitor(method=method, adapt=adapt)
    rows = tr.to_dict("records")
    stream = [mon.step(r) for r in rows]
    got = pd.DataFrame({
        "alarm": [int(v.alarm) for v in stream], "s1": [v.s1 for v in stream], "s2": [v.s2 for v in stream],
        "r_speed": [v.residual.speed for v in stream], "r_yaw_rate": [v.residual.yaw_rate for v in stream],
        "r_accel": [v.residual.accel for v in stream], "nis": [v.nis for v in stream],
        "gated": [sum(GATE_BITS[n] for n in v.gated) for v in stream],
        "missing": [int(v.missing) for v in stream], "reset": [int(v.reset) for v in stream],
        "bridged": [v.bridged for v in stream],
    })
    if "page" in model.alarm_tests:
        got["page"] = [v.page for v in stream]
    if model.response is not None and method == "ukf-mlp":
        got["response"] = [v.response for v in stream]
    for col in got.columns:
        a, b = batch[col].to_numpy(dtype=float), got[col].to_numpy(dtype=float)
        assert np.array_equal(a, b, equal_nan=True), col
    assert batch["alarm"].sum() > 0
    assert any(v.bridged == 2 for v in stream)
    assert (batch["gated"].sum() > 0) == (profile == "robust")
    page = ["page", "page_alarm"] if profile == "robust" else []
    robust_ukf = profile == "robust" and method == "ukf-mlp"
    response = (["r_response", "response", "response_alarm", "blocked", "blocked_alarm", "weak", "weak_alarm",
                 "joint", "joint_alarm", "r_lateral", "lateral",
                 "lateral_alarm"] if robust_ukf else [])
    page = [*page, *(["step_alarm", "drop_alarm", "still_alarm"] if robust_ukf else [])]
    kinematic = ["kinematic_alarm", "stuck_alarm"] if robust_ukf else []
    assert list(batch.columns) == ["t", "alarm", "s1", "s2", "r_speed", "r_yaw_rate", "r_accel", "nis", "gated",
                                   "missing", "reset", "bridged", "suspect", *page, "attack",
                                   *(["stopping"] if robust_ukf else []), *response, *kinematic]
    assert [v.suspect for v in stream] == batch["suspect"].tolist()


def test_adaptation_changes_weights_only_when_on():
    model = trained_model()
    tr = drive(20.0, seed=22)
    for adapt in (True, False):
        mon = model.monitor(adapt=adapt)
        assert mon._cfg[K.C_ADAPT] == float(adapt)  # the kernel's adaptation flag
        for r in tr.to_dict("records"):
            mon.step(r)
        moved = np.abs(mon.weights - model.theta).max()
        assert (moved > 0) == adapt
        assert moved <= len(tr) * model.adapt.learning_rate / 2  # each step moves a weight by <= lr/2


def test_the_baseline_never_adapts():
    """kf-physics has no MLP to adapt: asking for adaptation leaves the kernel's flag off and the weights still."""
    model = trained_model()
    tr = drive(20.0, seed=22)
    mon = model.monitor(method="kf-physics", adapt=True)
    assert mon._cfg[K.C_METHOD] == K.KF_PHYSICS
    assert mon._cfg[K.C_ADAPT] == 0.0
    assert model.kernel_config("kf-physics", adapt=True)[0][K.C_ADAPT] == 0.0
    for r in tr.to_dict("records"):
        mon.step(r)
    assert np.array_equal(mon.weights, model.theta)


def test_the_kernel_config_is_packed_from_named_fields_each_of_its_declared_size():
    """Every slot of the config array comes from a named field: one left out, unknown or mis-sized fails."""
    model = trained_model()
    cfg, _ = model.kernel_config()
    fields = {name: cfg[K.CFG[name]:K.CFG[name] + size] for name, size in K.CFG_FIELDS}
    assert np.array_equal(K.pack_cfg(**fields), cfg)
    assert K.CFG_SIZE == sum(size for _, size in K.CFG_FIELDS) == len(cfg)
    with pytest.raises(ValueError, match="missing fields t2"):
        K.pack_cfg(**{k: v for k, v in fields.items() if k != "t2"})
    with pytest.raises(ValueError, match="unknown fields gain"):
        K.pack_cfg(**fields, gain=1.0)
    with pytest.raises(ValueError, match=f"field norm has {K.NORM_SIZE - 1} values, the kernel takes {K.NORM_SIZE}"):
        K.pack_cfg(**{**fields, "norm": fields["norm"][:-1]})


def test_save_load_round_trip(tmp_path):
    model = trained_model()
    path = tmp_path / "m.vids"
    model.save(path)
    back = load_model(path)
    assert back.threshold("ukf-mlp") == model.threshold("ukf-mlp")
    assert back.threshold("kf-physics") == model.threshold("kf-physics")
    assert np.array_equal(back.theta, model.theta)
    tr = drive(20.0, seed=23)
    for method in ("ukf-mlp", "kf-physics"):
        pd.testing.assert_frame_equal(back.detect(tr, method=method), model.detect(tr, method=method))
    with zipfile.ZipFile(path) as zf:
        header = json.loads(zf.read("header.json"))
    for key in ("format_version", "vids_version", "normalisation", "window", "W_r1", "W_r2", "gamma",
                "adaptation", "sample_rate_hz", "training_columns", "arrays_sha256", "profile", "gating",
                "false_alarms_per_hour", "false_alarm_rate"):
        assert key in header
    assert header["W_r1"] == [0.0, 0.01, 1.0] and header["profile"] == "paper" and header["gamma"] == 0.04
    assert header["gating"]["gate"] == [0.0, 0.0, 0.0] and header["false_alarm_rate"] is None
    cal = header["training"]["calibration"]["ukf-mlp"]
    assert cal["rule"] == "false_alarms_per_hour" and cal["threshold"] == model.threshold("ukf-mlp")
    assert [p.name for p in tmp_path.iterdir()] == ["m.vids"]  # atomic write leaves no temporary


def test_robust_round_trip_keeps_gating_and_profile(tmp_path):
    model = trained_model(profile="robust")
    path = tmp_path / "r.vids"
    model.save(path)
    back = load_model(path)
    assert back.profile == "robust" and back.gating == model.gating and back.detector == model.detector
    assert back.training["calibration"] == model.training["calibration"]
    tr = drive(20.0, seed=23, sensor_attack=("speed",), pwm={"start": 5.0})
    pd.testing.assert_frame_equal(back.detect(tr), model.detect(tr))


def _as_version_1(h):
    """A header as vids wrote it before profiles, gating and the per-hour calibration."""
    for key in ("profile", "gating", "false_alarms_per_hour", "calibration_data"):
        del h[key]
    h["format_version"], h["false_alarm_rate"] = 1, 0.01
    return h


def test_version_1_files_load_with_gating_off(tmp_path):
    path = tmp_path / "old.vids"
    model = trained_model()
    model.save(path)
    _rewrite(path, header=_as_version_1)
    old = load_model(path)
    assert old.profile == "custom" and not old.gating.enabled and old.detector.false_alarm_rate == 0.01
    assert old.detector.calibration_data == "held_out"  # what version 1 calibrated on
    tr = drive(20.0, seed=26)
    pd.testing.assert_frame_equal(old.detect(tr), model.detect(tr))


def _rewrite(path, header=None, arrays=None):
    with zipfile.ZipFile(path) as zf:
        h = json.loads(zf.read("header.json"))
        blob = zf.read("arrays.npz")
    h = header(h) if header else h
    blob = arrays(blob) if arrays else blob
    with zipfile.ZipFile(path, "w") as zf:
        zf.writestr("header.json", json.dumps(h))
        zf.writestr("arrays.npz", blob)


def _bad_shape(h):
    h["mlp"]["hidden"] = 19
    return h


def _version(h):
    h["format_version"] = 99
    return h


def _nan_threshold(h):
    h["methods"]["ukf-mlp"]["threshold"] = None
    return h


@pytest.mark.parametrize("corrupt,message", [
    (lambda p: p.write_bytes(p.read_bytes()[: len(p.read_bytes()) // 2]), "truncated"),
    (lambda p: p.write_bytes(b"not a zip at all"), "not a vids model file"),
    (lambda p: _rewrite(p, header=_version), "format version 99"),
    (lambda p: _rewrite(p, arrays=lambda b: b[:-40] + bytes(40)), "checksum"),
    (lambda p: _rewrite(p, header=_bad_shape), "shape"),
    (lambda p: _rewrite(p, header=_nan_threshold), "threshold"),
])
def test_bad_model_files(tmp_path, corrupt, message):
    path = tmp_path / "m.vids"
    trained_model().save(path)
    corrupt(path)
    with pytest.raises(ModelFileError, match=message) as err:
        load_model(path)
    assert str(path) in str(err.value)


def test_missing_model_file(tmp_path):
    with pytest.raises(ModelFileError, match="no such"):
        vids.load_model(tmp_path / "none.vids")


def test_wrong_rate_and_method_are_user_errors():
    model = trained_model()
    tr = drive(10.0, seed=24, dt=0.1)
    with pytest.raises(InputError, match="trained at 20 Hz"):
        model.detect(tr)
    with pytest.raises(SpecError, match="unknown method"):
        model.detect(drive(5.0, seed=1), method="lstm")
    with pytest.raises(SpecError, match="unknown training option"):
        vids.train([drive(5.0)], bogus=1)


def test_explicit_threshold_overrides():
    model = trained_model()
    tr = drive(30.0, seed=25, sensor_attack=("accel",), pwm={"start": 5.0})
    low = model.detect(tr, threshold=0.0)["alarm"].sum()
    high = model.detect(tr, threshold=1e9)["alarm"].sum()
    assert high == 0 and low > model.detect(tr)["alarm"].sum() >= 0
