"""The model file: a zip holding ``header.json`` and ``arrays.npz``; never pickle.

``header.json`` (format ``vids-model``, :data:`FORMAT_VERSION`) carries every
setting in words and numbers: vids version, the settings profile, default
method and per-method thresholds ``t1``, ``gamma``, window, ``W_r1``, ``W_r2``,
the calibration target (``false_alarms_per_hour``, or ``false_alarm_rate`` per
sample when that rule was used; the rule's inputs are in ``training``), the
innovation gate (``gating``: ``gate`` in standard deviations, 0 = off,
``release`` in seconds), the alarm tests (``alarm_tests``: name -> parameters, e.g. the Page CUSUM's
``drift``, ``weights``, ``headroom`` and per-method ``thresholds``; files written before the Page test moved
there kept a ``page`` mapping and per-method ``page_threshold``, read into it), feature normalisation,
the trained sample rate and lead, training columns, adaptation parameters,
sigma-point parameters, the yaw and physics fits, the training report, the
shape of every array and the SHA-256 of ``arrays.npz``.  ``arrays.npz``
(``allow_pickle=False``) holds the MLP weights and each method's ``Q``, ``R``,
``P0``.

Loading verifies the zip itself (local headers agree with the central
directory; members no larger than :data:`MEMBER_LIMITS`, checked before
reading), the checksum, the format version, every shape, that every number is a
finite number (not a string or a boolean) within its range
(:func:`vids.pipeline.model.settings_problem`), and that the columns, features,
state, activation, layers, sample rate and default method are this vids's; any
problem (a damaged zip included) is a :class:`vids.errors.ModelFileError`
naming the file.  Writing is atomic (:func:`vids.trace.atomic_path`).

Versions: 3 added ``channels`` (the optional trace channels the model was trained with) and
``response`` (the command-response test, :mod:`vids.pipeline.response`).  2 added ``profile``, ``false_alarms_per_hour``, ``calibration_data`` and ``gating``
(``false_alarm_rate`` may be null).  Version-1 files still load: gating off,
profile ``"custom"``, their per-sample calibration target kept.
"""

from __future__ import annotations

import hashlib
import io
import json
import math
import os
import struct
import zipfile
from dataclasses import asdict

import numpy as np

from vids import __version__
from vids.detect.calibrate import FALSE_ALARMS_PER_HOUR
from vids.detect.seam import is_number as _is_number
from vids.errors import ModelFileError, VidsError
from vids.estimate.gating import GatingConfig
from vids.estimate.sigma import STATE_DIM, MerwePoints
from vids.model.adapt import AdaptConfig
from vids.model.features import FEATURES, Normaliser, lead_steps
from vids.model.mlp import n_params
from vids.model.physics import PhysicsModel
from vids.model.yaw import YawModel
from vids.pipeline import modelfields as F
from vids.pipeline.model import DetectorConfig, MethodFit, Model, settings_problem
from vids.pipeline.registry import DEFAULT_METHOD, METHODS
from vids.trace.schema import ABSENT_OK

FORMAT = "vids-model"
FORMAT_VERSION = 3
READABLE_VERSIONS = (1, 2, 3)
TRAINING_COLUMNS = ("t", "throttle", "brake", "steer", "speed", "yaw_rate", "accel")
_MATS = ("Q", "R", "P0")
STATE = ("speed", "yaw_rate", "accel")
ACTIVATION = "relu"
#: largest member sizes (uncompressed bytes) a model file may declare
MEMBER_LIMITS = {"header.json": 1 << 20, "arrays.npz": 64 << 20}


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


_CHANNELS = ("brake", "steer", "yaw_rate", "gear")


def model_arrays(model: Model) -> dict[str, np.ndarray]:
    arrays = {"mlp_theta": np.asarray(model.theta, dtype=np.float64),
              # the channels again, under the checksum: an edited header cannot change what a trace must hold
              "channel_mask": np.array([c in model.channels for c in _CHANNELS], dtype=np.float64)}
    if model.lateral is not None:
        arrays["lateral_theta_mean"] = np.asarray(model.lateral.theta_mean, dtype=np.float64)
        arrays["lateral_theta_scale"] = np.asarray(model.lateral.theta_scale, dtype=np.float64)
    if model.response is not None:
        arrays["response_theta_mean"] = np.asarray(model.response.theta_mean, dtype=np.float64)
        arrays["response_theta_scale"] = np.asarray(model.response.theta_scale, dtype=np.float64)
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
        "methods": {name: {"threshold": fit.threshold,
                           "adapt": bool(model.adapt.enabled and METHODS[name].adapts),
                           "description": METHODS[name].description}
                    for name, fit in model.methods.items()},
        "sample_interval": model.sample_interval,
        "sample_rate_hz": model.sample_rate,
        "lead_steps": model.lead,
        "decimation": int(model.decimation),
        "training_columns": list(TRAINING_COLUMNS),
        "channels": list(model.channels),
        "features": list(FEATURES),
        "state": list(STATE),
        "normalisation": {
            "input_mean": nz.input_mean.tolist(), "input_scale": nz.input_scale.tolist(),
            "input_low": nz.input_low.tolist(), "input_high": nz.input_high.tolist(),
            "target_mean": nz.target_mean, "target_scale": nz.target_scale,
        },
        "mlp": {"hidden": model.hidden, "layers": [len(FEATURES), model.hidden, 1], "activation": ACTIVATION},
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
        "response": _response_header(model),
        "lateral": _response_header(model, lateral=True),
        "kinematic_threshold": model.kinematic_threshold,
        "blocked_threshold": model.blocked_threshold if np.isfinite(model.blocked_threshold) else None,
        "blocked_bank": [[float(a), float(b), int(g)] for a, b, g in model.blocked_bank],
        "weak_threshold": model.weak_threshold if np.isfinite(model.weak_threshold) else None,
        "joint_level": model.joint_level if np.isfinite(model.joint_level) else None,
        "automatic_torque": model.automatic_torque if np.isfinite(model.automatic_torque) else None,
        "stop_speed": model.stop_speed if model.stop_speed > 0 else None,
        "unseen_brake": bool(model.unseen_brake),
        "alarm_tests": {name: dict(params) for name, params in model.alarm_tests.items()},
        "coverage_gaps": [[p, lo, hi if math.isfinite(hi) else None] for p, lo, hi in model.coverage_gaps],
        "stuck_limits": [int(v) for v in model.stuck_limits] if len(model.stuck_limits) in (3, 6) else None,
        "arrays": {k: list(v.shape) for k, v in arrays.items()},
        "arrays_sha256": arrays_sha256,
    })


def _response_header(model: Model, lateral: bool = False):
    r = model.lateral if lateral else model.response
    if r is None:
        return None
    return {"config": asdict(model.response_config),
            "threshold": model.lateral_threshold if lateral else model.response_threshold,
            "bins": r.bins.tolist(), "n_gears": r.n_gears, "hidden_mean": r.hidden_mean,
            "hidden_scale": r.hidden_scale, "target": r.target.tolist(), "command": r.command,
            **{k: getattr(r, k).tolist() for k in F.RESPONSE_VECTORS}}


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


def _check_local_headers(src, zf: zipfile.ZipFile) -> None:
    """Each member's local header must agree with the central directory on compression and flags
    (zipfile reads the central copy only; a file vids wrote has both the same)."""
    with open(src, "rb") as f:
        for name in MEMBER_LIMITS:
            info = zf.getinfo(name)
            f.seek(info.header_offset)
            local = f.read(30)
            if len(local) < 30 or local[:4] != b"PK\x03\x04":
                F.fail(src, f"damaged zip: no local header for {name}")
            flags, method = struct.unpack("<HH", local[6:10])
            if method != info.compress_type or flags != info.flag_bits:
                F.fail(src, f"damaged zip: local header of {name} disagrees with the central directory "
                           f"(compression {method} vs {info.compress_type}, flags {flags:#x} vs {info.flag_bits:#x})")


def _read_member(src, zf: zipfile.ZipFile, name: str) -> bytes:
    """A member's bytes, never more than its limit (the declared size may lie)."""
    limit = MEMBER_LIMITS[name]
    with zf.open(name) as f:
        data = f.read(limit + 1)
    if len(data) > limit:
        F.fail(src, f"member {name} too large (more than {limit} bytes); not a vids model file")
    return data


def load_model(path) -> Model:
    """Read and verify a model file (see the module docstring)."""
    src = os.fspath(path)
    if not os.path.exists(src):
        F.fail(src, "no such model file")
    try:
        with zipfile.ZipFile(src) as zf:
            names = set(zf.namelist())
            if not {"header.json", "arrays.npz"} <= names:
                F.fail(src, "not a vids model file (header.json or arrays.npz missing)")
            for name, limit in MEMBER_LIMITS.items():  # before reading: a zip bomb is refused unread
                size = zf.getinfo(name).file_size
                if size > limit:
                    F.fail(src, f"member {name} too large ({size} bytes, at most {limit}); not a vids model file")
            _check_local_headers(src, zf)
            raw_header = _read_member(src, zf, "header.json")
            blob = _read_member(src, zf, "arrays.npz")
    except ModelFileError:
        raise
    except Exception as exc:  # zipfile raises many types for damaged files (zlib.error, NotImplementedError, ...)
        msg = str(exc).replace("\n", " ")[:60]
        F.fail(src, f"not a vids model file, damaged or truncated ({type(exc).__name__}: {msg})")
    try:
        header = json.loads(raw_header.decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        F.fail(src, f"corrupt header ({str(exc)[:60]})")
    if not isinstance(header, dict) or header.get("format") != FORMAT:
        F.fail(src, "not a vids model file (wrong format tag)")
    version = header.get("format_version")
    if isinstance(version, bool) or version not in READABLE_VERSIONS:
        F.fail(src, f"model file format version {version!r}; this vids ({__version__}) reads versions "
                   f"{', '.join(map(str, READABLE_VERSIONS))}")
    if hashlib.sha256(blob).hexdigest() != header.get("arrays_sha256"):
        F.fail(src, "arrays checksum mismatch (corrupt or altered file)")
    try:
        with np.load(io.BytesIO(blob), allow_pickle=False) as npz:
            arrays = {k: np.array(npz[k]) for k in npz.files}
    except Exception as exc:  # numpy raises several types for broken archives
        F.fail(src, f"unreadable arrays ({type(exc).__name__})")
    try:
        return _build(src, header, arrays)
    except ModelFileError:
        raise
    except (KeyError, TypeError, ValueError, AttributeError, IndexError, OverflowError, ZeroDivisionError,
            VidsError) as exc:
        msg = str(exc).replace("\n", " ")[:80]
        F.fail(src, f"malformed header ({type(exc).__name__}: {msg})")


def _build(src, header, arrays) -> Model:
    F.same(src, header, "training_columns", list(TRAINING_COLUMNS), "training columns (trained on other columns?)")
    F.same(src, header, "features", list(FEATURES), "MLP features")
    F.same(src, header, "state", list(STATE), "filter state")
    F.same(src, header, "default_method", DEFAULT_METHOD, "default method")
    if not isinstance(header["methods"], dict) or set(header["methods"]) != set(METHODS):
        F.fail(src, f"methods {header['methods']!r} differ from this vids's {sorted(METHODS)}")
    mlp = header["mlp"]
    hidden = mlp["hidden"]
    if isinstance(hidden, bool) or not isinstance(hidden, int) or hidden < 1:
        F.fail(src, f"mlp hidden size must be a positive integer, got {hidden!r}")
    dt = F.number(src, header, "sample_interval", positive=True)
    response, response_config, response_h, response_shapes = F.response(src, header, arrays, dt)
    lateral, lateral_config, lateral_h, lateral_shapes = F.response(src, header, arrays, dt, "lateral")
    if response_config is None:  # a log without the brake and the motor torque: the lateral test alone
        response_config = lateral_config
    expected = {"mlp_theta": (n_params(hidden),), **response_shapes, **lateral_shapes}
    if header["format_version"] >= 3:
        expected["channel_mask"] = (len(_CHANNELS),)
    else:  # older formats had no mask (and all channels)
        arrays = {k: v for k, v in arrays.items() if k != "channel_mask"}
    for name in METHODS:
        for mat in _MATS:
            expected[_key(name, mat)] = (3, 3)
    if set(arrays) != set(expected):
        F.fail(src, f"arrays {sorted(arrays)} do not match the expected {sorted(expected)}")
    for k, shape in expected.items():
        a = arrays[k]
        if a.dtype != np.float64 or a.shape != shape:
            F.fail(src, f"array {k!r} has shape {a.shape} ({a.dtype}); expected {shape} float64")
        if not np.isfinite(a).all():
            F.fail(src, f"array {k!r} holds non-finite values")
    shapes = header["arrays"]
    if header["format_version"] < 3 and isinstance(shapes, dict):
        shapes = {k: v for k, v in shapes.items() if k != "channel_mask"}
    if not isinstance(shapes, dict) or set(shapes) != set(expected) or any(
            shapes[k] != list(s) or any(isinstance(v, bool) for v in shapes[k]) for k, s in expected.items()):
        F.fail(src, "array shapes in the header do not match the arrays")
    if mlp["activation"] != ACTIVATION:
        F.fail(src, f"mlp activation {mlp['activation']!r} is not this vids's {ACTIVATION!r}")
    layers = mlp["layers"]
    if (not isinstance(layers, list) or any(isinstance(v, bool) or not isinstance(v, int) for v in layers)
            or layers != [len(FEATURES), hidden, 1]):
        F.fail(src, f"mlp layers {layers!r} do not match {len(FEATURES)} inputs, hidden {hidden}, 1 output")
    lead = F.integer(src, header, "lead_steps")
    try:
        expected_lead = lead_steps(dt)
    except VidsError as exc:
        F.fail(src, f"sample_interval {dt!r}: {str(exc).replace(chr(10), ' ')}")
    if lead != expected_lead:
        F.fail(src, f"lead_steps {lead!r} does not match the sample interval {dt}")
    rate = F.number(src, header, "sample_rate_hz", positive=True)
    if abs(rate * dt - 1.0) > 1e-9:
        F.fail(src, f"sample_rate_hz {rate!r} does not match sample_interval {dt!r} ({1 / dt:.6g} Hz)")
    nzh = header["normalisation"]
    nz = Normaliser(
        F.finite_vector(src, nzh["input_mean"], len(FEATURES), "input_mean"),
        F.finite_vector(src, nzh["input_scale"], len(FEATURES), "input_scale"),
        F.number(src, nzh, "target_mean"), F.number(src, nzh, "target_scale", positive=True),
        F.finite_vector(src, nzh["input_low"], len(FEATURES), "input_low"),
        F.finite_vector(src, nzh["input_high"], len(FEATURES), "input_high"))
    if np.any(nz.input_scale <= 0) or np.any(nz.input_low > nz.input_high):
        F.fail(src, "normalisation scales must be positive and low <= high")
    window = header["window"]
    if isinstance(window, bool) or not isinstance(window, int) or window < 1:
        F.fail(src, f"window must be a positive integer, got {window!r}")
    w1 = F.finite_vector(src, header["W_r1"], 3, "W_r1")
    w2 = F.finite_matrix(src, header["W_r2"], 3, "W_r2")
    gamma = F.number(src, header, "gamma")
    if gamma < 0:
        F.fail(src, f"gamma must be >= 0, got {gamma}")
    v2 = header["format_version"] >= 2
    rate = header.get("false_alarm_rate")
    if rate is not None or not v2:
        rate = F.number(src, header, "false_alarm_rate")
        if not 0.0 <= rate < 1.0:
            F.fail(src, f"false_alarm_rate must be in [0, 1), got {rate}")
    per_hour = F.number(src, header, "false_alarms_per_hour", positive=True) if v2 else FALSE_ALARMS_PER_HOUR
    data = header["calibration_data"] if v2 else "held_out"
    if data not in ("all", "held_out"):
        F.fail(src, f"calibration_data must be 'all' or 'held_out', got {data!r}")
    detector = DetectorConfig(window, tuple(w1), tuple(map(tuple, w2)), gamma, rate, per_hour, data)
    gating, profile = GatingConfig(), "custom"
    if v2:
        gh = header["gating"]
        gate, release = F.finite_vector(src, gh["gate"], 3, "gate"), F.finite_vector(src, gh["release"], 3, "release")
        if np.any(gate < 0) or np.any(release <= 0):
            F.fail(src, f"gating needs gates >= 0 and releases > 0, got {gh!r}")
        gating = GatingConfig(tuple(gate.tolist()), tuple(release.tolist()))
        profile = header["profile"]
        if not isinstance(profile, str):
            F.fail(src, f"profile must be a name, got {profile!r}")
    methods = {}
    for name in METHODS:
        t1 = header["methods"][name]["threshold"]
        if not _is_number(t1) or t1 < 0:
            F.fail(src, f"threshold of {name} must be a finite number >= 0, got {t1!r}")
        methods[name] = MethodFit(*(arrays[_key(name, m)] for m in _MATS), float(t1))
    ad = header["adaptation"]
    if not isinstance(ad["enabled"], bool):
        F.fail(src, f"adaptation.enabled must be true or false, got {ad['enabled']!r}")
    adapt = AdaptConfig(ad["enabled"], *(F.number(src, ad, k) for k in
                                         ("learning_rate", "s_rate", "grad_clip", "beta1", "beta2", "eps")))
    sp = header["sigma_points"]
    points = MerwePoints(STATE_DIM, F.number(src, sp, "alpha", positive=True), F.number(src, sp, "beta"),
                         F.number(src, sp, "kappa"))
    problem = settings_problem(window, adapt, points)
    if problem:
        F.fail(src, problem)
    y = header["yaw_model"]
    yaw = YawModel(F.number(src, y, "alpha"), F.number(src, y, "gain"), F.number(src, y, "understeer"))
    p = header["physics"]
    phys = PhysicsModel(*(F.number(src, p, k) for k in ("throttle_gain", "brake_gain", "resistance_accel",
                                                      "travel_resistance")))
    training = header.get("training")
    if training is not None and not isinstance(training, dict):
        F.fail(src, f"training report must be a mapping, got {training!r}")
    # version 3 records the channels (and may hold a response model); files of versions 1-2 had them all
    channels = header["channels"] if header["format_version"] >= 3 else list(ABSENT_OK)
    known = (*ABSENT_OK, "gear")
    if not isinstance(channels, list) or not all(c in known for c in channels) or len(set(channels)) != len(channels):
        F.fail(src, f"channels must be a list of distinct names among {', '.join(known)}, got {channels!r}")
    if header["format_version"] >= 3 and arrays["channel_mask"].tolist() != [float(c in channels) for c in _CHANNELS]:
        F.fail(src, f"channels {channels!r} differ from those the model's arrays record")
    if ("gear" in channels) != bool(response is not None and response.n_gears > 0):
        F.fail(src, "channels list 'gear' exactly when the response model uses the gear")
    return Model(dt, lead, arrays["mlp_theta"], hidden, nz, yaw, phys, methods, detector, adapt, points,
                 F.number(src, header, "max_gap", positive=True), dict(training or {}),
                 gating=gating, profile=profile, channels=tuple(c for c in known if c in channels),
                 response=response, response_config=response_config, response_threshold=response_h,
                 kinematic_threshold=F.kinematic(src, header), lateral=lateral, lateral_threshold=lateral_h,
                 stuck_limits=F.stuck_limits(src, header),
                 alarm_tests=F.alarm_tests(src, header), coverage_gaps=F.coverage_gaps(src, header),
                 automatic_torque=F.positive_or_off(src, header, "automatic_torque"),
                 stop_speed=F.off_zero(F.positive_or_off(src, header, "stop_speed")),
                 unseen_brake=F.flag(src, header, "unseen_brake"),
                 blocked_threshold=F.positive_or_off(src, header, "blocked_threshold"),
                 blocked_bank=F.blocked_bank(src, header),
                 weak_threshold=F.positive_or_off(src, header, "weak_threshold"),
                 joint_level=F.positive_or_off(src, header, "joint_level"),
                 decimation=F.decimation(src, header))
