"""Attacks on the model file: fuzzed bytes, edited headers, pickles and checksums.

The contract (docs/design.md, "Model file"; :mod:`vids.pipeline.modelfile`): loading a
file that is not exactly a model vids wrote gives a :class:`ModelFileError` naming
the file -- never another exception, and never a silently different model; no
code in a model file is ever executed (no pickle); the arrays carry a SHA-256
that loading verifies.

Tests marked ``xfail(strict=True)`` document bugs in the detection core (the
reason says which); they turn into failures the day the bug is fixed, so the mark
is then removed.
"""

from __future__ import annotations

import copy
import hashlib
import io
import json
import pickle
import zipfile

import numpy as np
import pandas as pd
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from _plant import drive, trained_model
import vids
from vids.errors import ModelFileError
from vids.model.inputs import N_IN

pytestmark = pytest.mark.filterwarnings("ignore::hypothesis.errors.HypothesisWarning")  # big reprs of files
FUZZ = settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
PROBE = drive(8.0, seed=4)  # a short trace to compare models by behaviour


@pytest.fixture(scope="module")
def saved(tmp_path_factory):
    """Bytes of a real saved model file, its parts, and the model's behaviour."""
    path = tmp_path_factory.mktemp("mf") / "m.vids"
    model = trained_model()
    model.save(path)
    with zipfile.ZipFile(path) as zf:
        header = json.loads(zf.read("header.json"))
        blob = zf.read("arrays.npz")
    return path.read_bytes(), header, blob, behaviour(vids.load_model(path))


def behaviour(model) -> dict:
    """What a model does, to tell two models apart: thresholds, weights and verdicts of both methods."""
    out = {"theta": model.theta.tobytes(), "dt": model.sample_interval, "max_gap": model.max_gap}
    for method in ("ukf-mlp", "kf-physics"):
        fit = model.methods[method]
        out[method] = (fit.threshold, fit.process_noise.tobytes(), fit.measurement_noise.tobytes(),
                       fit.initial_cov.tobytes(), model.gamma(method),
                       _verdict_bytes(model.detect(PROBE, method=method)))
    return out


def _verdict_bytes(v) -> tuple:
    """Numbers as bytes, and the text column (``suspect``) as its values: object arrays' bytes are pointers."""
    text = [c for c in v.columns if not pd.api.types.is_numeric_dtype(v[c])]
    return v.drop(columns=text).to_numpy(dtype=float).tobytes(), tuple(tuple(v[c]) for c in text)


def write_model(path, header: dict, blob: bytes, *, fix_checksum: bool = True) -> None:
    """A consistently re-zipped model file (valid zip CRCs), as an editor or attacker would make it."""
    header = dict(header)
    if fix_checksum:
        header["arrays_sha256"] = hashlib.sha256(blob).hexdigest()
    with zipfile.ZipFile(path, "w", compression=zipfile.ZIP_DEFLATED) as zf:
        zf.writestr("header.json", json.dumps(header))
        zf.writestr("arrays.npz", blob)


def npz(arrays: dict) -> bytes:
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    return buf.getvalue()


def arrays_of(blob: bytes) -> dict:
    with np.load(io.BytesIO(blob), allow_pickle=False) as f:
        return {k: np.array(f[k]) for k in f.files}


def load_or_error(path):
    """The loaded model, or None for a ModelFileError that names the file; anything else propagates."""
    try:
        return vids.load_model(path)
    except ModelFileError as exc:
        assert str(path) in str(exc) and "\n" not in str(exc)
        return None


# -- fuzz: random damage to a real file ---------------------------------------------------------------------

damage = st.one_of(
    st.tuples(st.just("flip"), st.integers(0, 10**9), st.integers(0, 7)),
    st.tuples(st.just("byte"), st.integers(0, 10**9), st.integers(0, 255)),
    st.tuples(st.just("cut"), st.integers(0, 10**9), st.just(0)),
)


def damaged(raw: bytes, how) -> bytes:
    kind, pos, arg = how
    if not raw:  # an earlier cut left nothing to damage
        return raw
    b = bytearray(raw)
    i = pos % len(b)
    if kind == "flip":
        b[i] ^= 1 << arg
    elif kind == "byte":
        b[i] = arg
    else:
        b = b[:i]
    return bytes(b)


@FUZZ
@given(st.lists(damage, min_size=1, max_size=3))
def test_fuzzed_model_file_is_rejected_or_identical(saved, tmp_path_factory, hows):
    raw, _, _, ref = saved
    for how in hows:
        raw = damaged(raw, how)
    path = tmp_path_factory.mktemp("fz") / "m.vids"
    path.write_bytes(raw)
    model = load_or_error(path)
    assert model is None or behaviour(model) == ref  # never a silently different model


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(st.integers(0, 10**9))
def test_truncated_model_file_is_always_rejected(saved, tmp_path_factory, cut):
    raw = saved[0]
    path = tmp_path_factory.mktemp("cut") / "m.vids"
    path.write_bytes(raw[: cut % len(raw)])
    assert load_or_error(path) is None


@pytest.mark.parametrize("what", [
    "deflate",
    "method",
    "encrypted",
    "crc",
])
def test_damaged_zip_members_are_model_file_errors(saved, tmp_path, what):
    raw = bytearray(saved[0])
    with zipfile.ZipFile(io.BytesIO(bytes(raw))) as zf:
        info = zf.getinfo("arrays.npz")
    local = info.header_offset
    name_len = int.from_bytes(raw[local + 26:local + 28], "little")
    extra_len = int.from_bytes(raw[local + 28:local + 30], "little")
    data = local + 30 + name_len + extra_len
    if what == "deflate":
        raw[data] ^= 0xFF  # the first byte of the compressed stream: an invalid block type
    elif what == "method":
        raw[local + 8] = 99  # compression method 99 (AES) in the local header
    elif what == "encrypted":
        raw[local + 6] |= 1  # "encrypted" flag bit in the local header ...
        cd = raw.rfind(b"PK\x01\x02")  # ... and in the central directory (arrays.npz is the last entry)
        raw[cd + 8] |= 1
    else:  # the CRC-32 that reading checks: the central directory's (the local header's copy is ignored)
        cd = raw.rfind(b"PK\x01\x02")
        raw[cd + 16] ^= 0xFF
    path = tmp_path / "m.vids"
    path.write_bytes(bytes(raw))
    assert load_or_error(path) is None


# -- consistently edited files ----------------------------------------------------------------------------------

def _paths(obj, prefix=()):
    if isinstance(obj, dict):
        for k, v in obj.items():
            yield prefix + (k,)
            yield from _paths(v, prefix + (k,))
    elif isinstance(obj, list):
        for i, v in enumerate(obj):
            yield prefix + (i,)
            yield from _paths(v, prefix + (i,))


def _kind(v) -> str:
    if isinstance(v, bool):
        return "bool"
    if isinstance(v, (int, float)):
        return "number"
    return type(v).__name__


WRONG_TYPES = [None, True, "1", "x", [], [1.0, 2.0], {}, {"a": 1}]


@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(st.data())
def test_wrongly_typed_header_field_is_rejected_or_harmless(saved, tmp_path_factory, data):
    _, header, blob, ref = saved
    paths = sorted(_paths(header), key=repr)
    path = data.draw(st.sampled_from(paths))
    h = copy.deepcopy(header)
    parent = h
    for k in path[:-1]:
        parent = parent[k]
    old = parent[path[-1]]
    new = data.draw(st.sampled_from([v for v in WRONG_TYPES if _kind(v) != _kind(old)] + ["<delete>"]))
    if new == "<delete>":
        if isinstance(parent, list):
            parent.pop(path[-1])
        else:
            del parent[path[-1]]
    else:
        parent[path[-1]] = new
    p = tmp_path_factory.mktemp("ed") / "m.vids"
    write_model(p, h, blob, fix_checksum=False)
    model = load_or_error(p)
    assert model is None or behaviour(model) == ref


def _edit(header, dotted: str, value):
    h = copy.deepcopy(header)
    keys = dotted.split(".")
    parent = h
    for k in keys[:-1]:
        parent = parent[int(k) if isinstance(parent, list) else k]
    parent[keys[-1]] = value
    return h


@pytest.mark.parametrize("field,value,words", [
    ("format_version", 99, "format version"),
    ("format_version", 0, "format version"),
    ("format_version", "2", "format version"),
    ("format_version", None, "format version"),
    ("format", "onnx", "wrong format tag"),
    ("arrays_sha256", "0" * 64, "checksum"),
    ("mlp.hidden", 19, "shape"),
    ("window", 0, "window"),
    ("gamma", -0.1, "gamma"),
    ("sample_interval", 0.0, "sample_interval"),
    ("max_gap", -1.0, "max_gap"),
    ("normalisation.input_scale", [1.0, 1.0, 0.0] + [1.0] * (N_IN - 3), "normalisation"),
    ("W_r2", [[1.0, 0.0], [0.0, 1.0]], "W_r2"),
    ("training_columns", ["t", "throttle", "brake", "steer", "speed", "yaw_rate", "lateral_accel"], "column"),
    ("features", ["a", "b", "c", "d", "e"], "feature"),
    ("mlp.activation", "tanh", "activation"),
    ("mlp.layers", [5, 64, 1], "layers"),
    ("sample_rate_hz", 10.0, "sample"),
    ("sample_interval", 0.03, "sample"),
    ("adaptation.beta1", -1.0, "beta1"),
    ("adaptation.eps", 0.0, "eps"),
    ("sigma_points.alpha", 1e-308, "alpha"),
    ("window", 2**70, "window"),
    ("alarm_tests", [1.0], "alarm_tests must be a mapping"),
    ("alarm_tests", {"nis": {"threshold": 1.0}}, "alarm test 'nis' is not one of"),
    ("alarm_tests", {"step": {"threshold": -1.0}}, "step test takes one positive threshold"),
    ("alarm_tests", {"step": {"threshold": 1.0, "window": 3}}, "step test takes one positive threshold"),
    ("alarm_tests", {"step": 2.0}, "alarm test 'step'"),
    ("alarm_tests", {"page": {"drift": 0.2}}, "Page test takes drift, weights, headroom, explain_tau and thresholds"),
    ("alarm_tests", {"page": {"drift": 0.2, "weights": [0, 0, 1], "headroom": 3.0,
                              "thresholds": {"ukf-mlp": 1.0}}}, "page thresholds must map"),
    ("alarm_tests", {"page": {"drift": 0.0, "weights": [0, 0, 1], "headroom": 3.0,
                              "thresholds": {"ukf-mlp": 1.0, "kf-physics": 1.0}}}, "page drift must be positive"),
    ("alarm_tests", {"drop": {"limit": -1.0, "stops": 2}}, "drop test takes a limit"),
    ("alarm_tests", {"drop": {"limit": 0.3, "stops": 2.5}}, "drop test takes a limit"),
    ("alarm_tests", {"still": {"limit": -1.0, "seconds": 40.0}}, "still test takes a limit"),
    ("alarm_tests", {"still": {"limit": 0.5}}, "still test takes a limit"),
    ("stuck_limits", [5, 5, 5, 0], "stuck_limits must be a list of 3 or 6"),
    ("coverage_gaps", [["clutch", 0.0, 5.0]], "coverage_gaps"),
    ("coverage_gaps", [["brake", 10.0, 5.0]], "coverage_gaps"),
    ("coverage_gaps", [["brake", True, None]], "coverage_gaps"),
    ("coverage_gaps", {"brake": [5.0, None]}, "coverage_gaps"),
    ("decimation", 0, "decimation"),
    ("decimation", 21, "decimation"),
    ("decimation", 2.0, "decimation"),
])
def test_edited_header_is_a_model_file_error(saved, tmp_path, field, value, words):
    _, header, blob, _ = saved
    path = tmp_path / "m.vids"
    write_model(path, _edit(header, field, value), blob, fix_checksum=field != "arrays_sha256")
    with pytest.raises(ModelFileError, match=words) as err:
        vids.load_model(path)
    assert str(path) in str(err.value)


def test_a_file_from_before_the_detector_rate_runs_on_every_sample(saved, tmp_path):
    _, header, blob, _ = saved
    path = tmp_path / "old.vids"
    write_model(path, {k: v for k, v in header.items() if k != "decimation"}, blob)
    assert header["decimation"] == 1 and vids.load_model(path).decimation == 1


def test_a_file_from_before_the_alarm_test_seam_keeps_its_step_test(saved, tmp_path):
    """Files written before vids.pipeline.alarms recorded the step test's threshold as ``step_threshold``."""
    _, header, blob, _ = saved
    old = {k: v for k, v in header.items() if k != "alarm_tests"}
    path = tmp_path / "old.vids"
    write_model(path, {**old, "step_threshold": 2.5}, blob)
    assert vids.load_model(path).alarm_tests == {"step": {"threshold": 2.5}}
    write_model(path, {**old, "step_threshold": None}, blob)
    assert vids.load_model(path).alarm_tests == {}


def test_a_file_from_before_the_page_test_moved_behind_the_seam_keeps_it(saved, tmp_path):
    """Files written before the Page test was an alarm test kept ``page`` and each method's ``page_threshold``."""
    _, header, blob, _ = saved
    old = copy.deepcopy(header)
    old["page"] = {"drift": 0.2, "weights": [0.0, 0.0, 1.0], "headroom": 3.0}
    for h, m in zip((4.5, 6.0), ("ukf-mlp", "kf-physics")):
        old["methods"][m]["page_threshold"] = h
    path = tmp_path / "old.vids"
    write_model(path, old, blob)
    model = vids.load_model(path)
    assert model.alarm_tests["page"] == {"drift": 0.2, "weights": [0.0, 0.0, 1.0], "headroom": 3.0,
                                         "thresholds": {"ukf-mlp": 4.5, "kf-physics": 6.0}}
    assert model.page_threshold("kf-physics") == 6.0 and "page_alarm" in model.detect(PROBE).columns
    old["page"]["drift"] = 0.0  # the test was off
    write_model(path, old, blob)
    assert "page" not in vids.load_model(path).alarm_tests
    old["page"], old["methods"]["ukf-mlp"]["page_threshold"] = {"drift": 0.2, "weights": [0, 1], "headroom": 3}, 1
    write_model(path, old, blob)
    with pytest.raises(ModelFileError, match="page weights"):
        vids.load_model(path)


def test_a_file_from_before_the_slow_band_keeps_three_stuck_limits(saved, tmp_path):
    _, header, blob, _ = saved
    old = copy.deepcopy(header)
    old["stuck_limits"] = [5, 4, 5]
    path = tmp_path / "old.vids"
    write_model(path, old, blob)
    model = vids.load_model(path)
    assert model.stuck_limits == (5.0, 4.0, 5.0)
    assert model.stuck_for().tolist() == [5.0, 4.0, 5.0, 0.0, 0.0, 0.0]  # no slow band: it rests there


def test_other_files_posing_as_models(saved, tmp_path):
    _, header, blob, _ = saved
    cases = {
        "npz.vids": blob,  # an .npz is a zip too, but has no header
        "empty-zip.vids": _zip({}),
        "list-header.vids": _zip({"header.json": b"[1, 2]", "arrays.npz": blob}),
        "binary-header.vids": _zip({"header.json": b"\xff\xfe\x00", "arrays.npz": blob}),
        "no-arrays.vids": _zip({"header.json": json.dumps(header).encode()}),
        "arrays-not-npz.vids": _zip({"header.json": json.dumps(
            {**header, "arrays_sha256": hashlib.sha256(b"hello").hexdigest()}).encode(), "arrays.npz": b"hello"}),
    }
    for name, content in cases.items():
        p = tmp_path / name
        p.write_bytes(content)
        assert load_or_error(p) is None, name
    assert load_or_error(tmp_path) is None  # a directory


def _zip(members: dict) -> bytes:
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as zf:
        for k, v in members.items():
            zf.writestr(k, v)
    return buf.getvalue()


def test_oversized_member_is_refused_before_reading(saved, tmp_path):
    _, header, blob, _ = saved
    text = json.dumps(header)
    padded = text[:-1] + " " * (40 << 20) + "}"  # valid JSON, 40 MiB, compresses to ~40 kB
    path = tmp_path / "m.vids"
    with zipfile.ZipFile(path, "w", compression=zipfile.ZIP_DEFLATED) as zf:
        zf.writestr("header.json", padded)
        zf.writestr("arrays.npz", blob)
    assert path.stat().st_size < 1 << 20
    with pytest.raises(ModelFileError, match="large"):
        vids.load_model(path)


# -- security: no pickle, verified checksum ------------------------------------------------------------------

class _Payload:
    """Unpickling this runs code: it creates the file ``marker``."""

    def __init__(self, marker):
        self.marker = str(marker)

    def __reduce__(self):
        return (open, (self.marker, "w"))


def test_pickled_object_array_is_rejected_and_never_run(saved, tmp_path):
    _, header, blob, _ = saved
    marker = tmp_path / "pwned"
    arrays = arrays_of(blob)
    evil = np.empty(1, dtype=object)
    evil[0] = _Payload(marker)
    arrays["mlp_theta"] = evil
    evil_blob = npz(arrays)
    assert b"pwned" in evil_blob  # the payload really is in the file
    path = tmp_path / "m.vids"
    write_model(path, header, evil_blob)  # a consistent checksum: only the loader's own rule can stop it
    with pytest.raises(ModelFileError):
        vids.load_model(path)
    assert not marker.exists()
    np.load(io.BytesIO(evil_blob), allow_pickle=True)["mlp_theta"]  # what would have happened with pickle ...
    assert marker.exists()  # ... the payload runs


def test_loading_never_unpickles(saved, tmp_path, monkeypatch):
    raw = saved[0]
    path = tmp_path / "m.vids"
    path.write_bytes(raw)
    calls = []
    real_load = np.load

    def spy(*args, **kwargs):
        calls.append(kwargs.get("allow_pickle", False))
        return real_load(*args, **kwargs)

    def forbidden(*args, **kwargs):
        raise AssertionError("pickle used while loading a model")

    monkeypatch.setattr(np, "load", spy)
    monkeypatch.setattr(pickle, "load", forbidden)
    monkeypatch.setattr(pickle, "loads", forbidden)
    monkeypatch.setattr(pickle, "Unpickler", forbidden)
    vids.load_model(path)
    assert calls and not any(calls)  # np.load called, always with allow_pickle=False


def test_checksum_covers_every_array_byte(saved, tmp_path):
    _, header, blob, _ = saved
    assert header["arrays_sha256"] == hashlib.sha256(blob).hexdigest()
    arrays = arrays_of(blob)
    for name in sorted(arrays):
        changed = {k: v.copy() for k, v in arrays.items()}
        flat = changed[name].reshape(-1).view(np.uint8)
        flat[len(flat) // 2] ^= 1  # one bit of one number
        path = tmp_path / f"{name}.vids"
        write_model(path, header, npz(changed), fix_checksum=False)  # a valid zip and a valid npz
        with pytest.raises(ModelFileError, match="checksum"):
            vids.load_model(path)


def test_arrays_with_the_wrong_dtype_or_shape_are_rejected(saved, tmp_path):
    _, header, blob, _ = saved
    arrays = arrays_of(blob)
    for name, bad in (("mlp_theta", arrays["mlp_theta"].astype(np.float32)),
                      ("ukf_mlp_Q", np.eye(4)),
                      ("kf_physics_R", np.full((3, 3), np.nan)),
                      ("extra", np.zeros(3))):
        changed = {**arrays, name: bad}
        path = tmp_path / f"{name}.vids"
        write_model(path, header, npz(changed))
        assert load_or_error(path) is None, name
