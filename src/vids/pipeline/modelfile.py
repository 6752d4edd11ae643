"""The model file: a zip holding ``header.json`` and ``arrays.npz``; never pickle.

``header.json`` (format ``vids-model``, :data:`FORMAT_VERSION`) carries every
setting in words and numbers: vids version, the settings profile, default
method and per-method thresholds ``t1``, ``gamma``, window, ``W_r1``, ``W_r2``,
the calibration target (``false_alarms_per_hour``, or ``false_alarm_rate`` per
sample when that rule was used; the rule's inputs are in ``training``), the
innovation gate (``gating``: ``gate`` in standard deviations, 0 = off,
``release`` in seconds), feature normalisation,
the trained sample rate and lead, training columns, adaptation parameters,
sigma-point parameters, the yaw and physics fits, the training report, the
shape of every array and the SHA-256 of ``arrays.npz``.  ``arrays.npz``
(``allow_pickle=False``) holds the MLP weights and each method's ``Q``, ``R``,
``P0``.

Loading verifies the checksum, the format version, every shape and that every
number is finite; any problem is a :class:`vids.errors.ModelFileError` naming the
file.  Writing is atomic (:func:`vids.trace.atomic_path`).

Versions: 2 added ``profile``, ``false_alarms_per_hour``, ``calibration_data`` and ``gating``
(``false_alarm_rate`` may be null).  Version-1 files still load: gating off,
profile ``"custom"``, their per-sample calibration target kept.
"""

from __future__ import annotations

import hashlib
import io
import json
import math
import os
import zipfile
from dataclasses import asdict

import numpy as np

from vids import __version__
from vids.detect.calibrate import FALSE_ALARMS_PER_HOUR
from vids.errors import ModelFileError
from vids.estimate.gating import GatingConfig
from vids.estimate.sigma import MerwePoints
from vids.model.adapt import AdaptConfig
from vids.model.features import FEATURES, Normaliser, lead_steps
from vids.model.mlp import n_params
from vids.model.physics import PhysicsModel
from vids.model.yaw import YawModel
from vids.pipeline.model import DetectorConfig, MethodFit, Model
from vids.pipeline.registry import DEFAULT_METHOD, METHODS

FORMAT = "vids-model"
FORMAT_VERSION = 2
READABLE_VERSIONS = (1, 2)
TRAINING_COLUMNS = ("t", "throttle", "brake", "steer", "speed", "yaw_rate", "accel")
_MATS = ("Q", "R", "P0")


def _key(method: str, mat: str) -> str:
    return f"{method.replace('-', '_')}_{mat}"


def _clean(obj):
    """JSON-safe copy: numpy scalars to Python, non-finite floats to None."""
    if isinstance(obj, dict):
        return {str(k): _clean(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_clean(v) for v in obj]
    if isinstance(obj, (np.bool_, bool)):
        return bool(obj)
    if isinstance(obj, (np.integer,)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        return float(obj) if math.isfinite(obj) else None
    return obj


def model_arrays(model: Model) -> dict[str, np.ndarray]:
    arrays = {"mlp_theta": np.asarray(model.theta, dtype=np.float64)}
    for name, fit in model.methods.items():
        for mat, value in zip(_MATS, (fit.process_noise, fit.measurement_noise, fit.initial_cov)):
            arrays[_key(name, mat)] = np.asarray(value, dtype=np.float64)
    return arrays


def model_header(model: Model, arrays_sha256: str, arrays: dict[str, np.ndarray]) -> dict:
    nz = model.normaliser
    d = model.detector
    return _clean({
        "format": FORMAT,
        "format_version": FORMAT_VERSION,
        "vids_version": __version__,
        "profile": model.profile,
        "default_method": DEFAULT_METHOD,
        "methods": {name: {"threshold": fit.threshold, "adapt": bool(model.adapt.enabled and METHODS[name].adapts),
                           "description": METHODS[name].description}
                    for name, fit in model.methods.items()},
        "sample_interval": model.sample_interval,
        "sample_rate_hz": model.sample_rate,
        "lead_steps": model.lead,
        "training_columns": list(TRAINING_COLUMNS),
        "features": list(FEATURES),
        "state": ["speed", "yaw_rate", "accel"],
        "normalisation": {
            "input_mean": nz.input_mean.tolist(), "input_scale": nz.input_scale.tolist(),
            "input_low": nz.input_low.tolist(), "input_high": nz.input_high.tolist(),
            "target_mean": nz.target_mean, "target_scale": nz.target_scale,
        },
        "mlp": {"hidden": model.hidden, "layers": [5, model.hidden, 1], "activation": "relu"},
        "window": int(d.window),
        "W_r1": np.asarray(d.w1, float).tolist(),
        "W_r2": np.asarray(d.w2, float).tolist(),
        "gamma": d.gamma,
        "false_alarm_rate": d.false_alarm_rate,
        "false_alarms_per_hour": d.false_alarms_per_hour,
        "calibration_data": d.calibration_data,
        "gating": {"gate": model.gating.gates().tolist(),
                   "release": model.gating.releases().tolist()},
        "adaptation": asdict(model.adapt),
        "sigma_points": {"alpha": model.points.alpha, "beta": model.points.beta, "kappa": model.points.kappa_},
        "yaw_model": asdict(model.yaw),
        "physics": {**asdict(model.physics), "mass": model.physics.mass},
        "max_gap": model.max_gap,
        "training": dict(model.training),
        "arrays": {k: list(v.shape) for k, v in arrays.items()},
        "arrays_sha256": arrays_sha256,
    })


def save_model(model: Model, path) -> None:
    """Write ``model`` to ``path`` atomically."""
    from vids.trace import atomic_path

    arrays = model_arrays(model)
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    blob = buf.getvalue()
    header = model_header(model, hashlib.sha256(blob).hexdigest(), arrays)
    text = json.dumps(header, indent=1, allow_nan=False)
    with atomic_path(path) as tmp:
        with zipfile.ZipFile(tmp, "w", compression=zipfile.ZIP_DEFLATED) as zf:
            zf.writestr("header.json", text)
            zf.writestr("arrays.npz", blob)


def _fail(path, msg):
    raise ModelFileError(f"{path}: {msg}")


def _finite_vector(path, value, n, what):
    a = np.asarray(value, dtype=float)
    if a.shape != (n,) or not np.isfinite(a).all():
        _fail(path, f"{what} must be {n} finite numbers")
    return a


def _number(path, header, key, positive=False):
    v = header.get(key)
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or (positive and v <= 0):
        _fail(path, f"header field {key!r} must be a finite{' positive' if positive else ''} number, got {v!r}")
    return float(v)


def load_model(path) -> Model:
    """Read and verify a model file (see the module docstring)."""
    src = os.fspath(path)
    if not os.path.exists(src):
        _fail(src, "no such model file")
    try:
        with zipfile.ZipFile(src) as zf:
            names = set(zf.namelist())
            if not {"header.json", "arrays.npz"} <= names:
                _fail(src, "not a vids model file (header.json or arrays.npz missing)")
            raw_header = zf.read("header.json")
            blob = zf.read("arrays.npz")
    except (zipfile.BadZipFile, EOFError, OSError, zipfile.LargeZipFile, ValueError) as exc:
        _fail(src, f"not a vids model file or truncated ({type(exc).__name__}: {str(exc)[:60]})")
    try:
        header = json.loads(raw_header.decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        _fail(src, f"corrupt header ({str(exc)[:60]})")
    if not isinstance(header, dict) or header.get("format") != FORMAT:
        _fail(src, "not a vids model file (wrong format tag)")
    version = header.get("format_version")
    if isinstance(version, bool) or version not in READABLE_VERSIONS:
        _fail(src, f"model file format version {version!r}; this vids ({__version__}) reads versions "
                   f"{', '.join(map(str, READABLE_VERSIONS))}")
    if hashlib.sha256(blob).hexdigest() != header.get("arrays_sha256"):
        _fail(src, "arrays checksum mismatch (corrupt or altered file)")
    try:
        with np.load(io.BytesIO(blob), allow_pickle=False) as npz:
            arrays = {k: np.array(npz[k]) for k in npz.files}
    except Exception as exc:  # numpy raises several types for broken archives
        _fail(src, f"unreadable arrays ({type(exc).__name__})")
    try:
        return _build(src, header, arrays)
    except (KeyError, TypeError, ValueError, AttributeError) as exc:
        _fail(src, f"malformed header ({type(exc).__name__}: {str(exc)[:80]})")


def _build(src, header, arrays) -> Model:
    hidden = header["mlp"]["hidden"]
    if not isinstance(hidden, int) or hidden < 1:
        _fail(src, f"mlp hidden size must be a positive integer, got {hidden!r}")
    expected = {"mlp_theta": (n_params(hidden),)}
    for name in METHODS:
        for mat in _MATS:
            expected[_key(name, mat)] = (3, 3)
    if set(arrays) != set(expected):
        _fail(src, f"arrays {sorted(arrays)} do not match the expected {sorted(expected)}")
    for k, shape in expected.items():
        a = arrays[k]
        if a.dtype != np.float64 or a.shape != shape:
            _fail(src, f"array {k!r} has shape {a.shape} ({a.dtype}); expected {shape} float64")
        if not np.isfinite(a).all():
            _fail(src, f"array {k!r} holds non-finite values")
    if [list(s) for s in expected.values()] != [header["arrays"][k] for k in expected]:
        _fail(src, "array shapes in the header do not match the arrays")
    dt = _number(src, header, "sample_interval", positive=True)
    lead = header["lead_steps"]
    if lead != lead_steps(dt):
        _fail(src, f"lead_steps {lead!r} does not match the sample interval {dt}")
    nzh = header["normalisation"]
    nz = Normaliser(
        _finite_vector(src, nzh["input_mean"], 5, "input_mean"), _finite_vector(src, nzh["input_scale"], 5, "input_scale"),
        _number(src, nzh, "target_mean"), _number(src, nzh, "target_scale", positive=True),
        _finite_vector(src, nzh["input_low"], 5, "input_low"), _finite_vector(src, nzh["input_high"], 5, "input_high"))
    if np.any(nz.input_scale <= 0) or np.any(nz.input_low > nz.input_high):
        _fail(src, "normalisation scales must be positive and low <= high")
    window = header["window"]
    if not isinstance(window, int) or window < 1:
        _fail(src, f"window must be a positive integer, got {window!r}")
    w1 = _finite_vector(src, header["W_r1"], 3, "W_r1")
    w2 = np.asarray(header["W_r2"], dtype=float)
    if w2.shape != (3, 3) or not np.isfinite(w2).all():
        _fail(src, "W_r2 must be a finite 3 x 3 matrix")
    gamma = _number(src, header, "gamma")
    if gamma < 0:
        _fail(src, f"gamma must be >= 0, got {gamma}")
    v2 = header["format_version"] >= 2
    rate = header.get("false_alarm_rate")
    if rate is not None or not v2:
        rate = _number(src, header, "false_alarm_rate")
        if not 0.0 <= rate < 1.0:
            _fail(src, f"false_alarm_rate must be in [0, 1), got {rate}")
    per_hour = _number(src, header, "false_alarms_per_hour", positive=True) if v2 else FALSE_ALARMS_PER_HOUR
    data = header["calibration_data"] if v2 else "held_out"
    if data not in ("all", "held_out"):
        _fail(src, f"calibration_data must be 'all' or 'held_out', got {data!r}")
    detector = DetectorConfig(window, tuple(w1), tuple(map(tuple, w2)), gamma, rate, per_hour, data)
    gating, profile = GatingConfig(), "custom"
    if v2:
        gh = header["gating"]
        gate, release = _finite_vector(src, gh["gate"], 3, "gate"), _finite_vector(src, gh["release"], 3, "release")
        if np.any(gate < 0) or np.any(release <= 0):
            _fail(src, f"gating needs gates >= 0 and releases > 0, got {gh!r}")
        gating = GatingConfig(tuple(gate.tolist()), tuple(release.tolist()))
        profile = header["profile"]
        if not isinstance(profile, str):
            _fail(src, f"profile must be a name, got {profile!r}")
    methods = {}
    for name in METHODS:
        t1 = header["methods"][name]["threshold"]
        if isinstance(t1, bool) or not isinstance(t1, (int, float)) or not math.isfinite(t1) or t1 < 0:
            _fail(src, f"threshold of {name} must be a finite number >= 0, got {t1!r}")
        methods[name] = MethodFit(*(arrays[_key(name, m)] for m in _MATS), float(t1))
    ad = header["adaptation"]
    adapt = AdaptConfig(bool(ad["enabled"]), *(_number(src, ad, k) for k in
                                                ("learning_rate", "s_rate", "grad_clip", "beta1", "beta2", "eps")))
    sp = header["sigma_points"]
    points = MerwePoints(3, _number(src, sp, "alpha", positive=True), _number(src, sp, "beta"), _number(src, sp, "kappa"))
    y = header["yaw_model"]
    yaw = YawModel(_number(src, y, "alpha"), _number(src, y, "gain"), _number(src, y, "understeer"))
    p = header["physics"]
    phys = PhysicsModel(*(_number(src, p, k) for k in ("throttle_gain", "brake_gain", "resistance_accel",
                                                      "travel_resistance")))
    return Model(dt, int(lead), arrays["mlp_theta"], hidden, nz, yaw, phys, methods, detector, adapt, points,
                 _number(src, header, "max_gap", positive=True), dict(header.get("training") or {}),
                 gating=gating, profile=profile)
