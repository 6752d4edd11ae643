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
from vids.estimate.sigma import MerwePoints
from vids.model.adapt import AdaptConfig
from vids.model.features import FEATURES, Normaliser, lead_steps
from vids.model.mlp import n_params
from vids.model.physics import PhysicsModel
from vids.model.yaw import YawModel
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


_RESPONSE_VECTORS = ("low", "high", "mean", "scale")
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
            **{k: getattr(r, k).tolist() for k in _RESPONSE_VECTORS}}


def _coverage_gaps(src, header) -> tuple:
    """The training coverage's gaps (:mod:`vids.model.coverage`): ``[pedal, low, high or null]`` each."""
    gaps = header.get("coverage_gaps", [])
    ok = isinstance(gaps, list) and all(
        isinstance(g, list) and len(g) == 3 and g[0] in ("throttle", "brake") and _is_number(g[1]) and g[1] >= 0
        and (g[2] is None or (_is_number(g[2]) and g[2] > g[1]))
        for g in gaps)
    if not ok:
        _fail(src, f"coverage_gaps must be a list of [pedal, low, high or null] with 0 <= low < high, got {gaps!r}")
    return tuple((g[0], float(g[1]), float("inf") if g[2] is None else float(g[2])) for g in gaps)


def _alarm_tests(src, header) -> dict:
    """The alarm tests' parameters (:mod:`vids.pipeline.alarms`), each checked by its test; a file written
    before the seam records the step test as ``step_threshold``."""
    from vids.pipeline.alarms import ALARM_TESTS

    if "alarm_tests" not in header:
        h = _positive_or_off(src, header, "step_threshold")
        tests = {"step": {"threshold": h}} if math.isfinite(h) else {}
    else:
        tests = header["alarm_tests"]
    if not isinstance(tests, dict):
        _fail(src, f"alarm_tests must be a mapping from test names to parameters, got {tests!r}")
    page = _old_page(src, header)
    if page is not None and "page" not in tests:
        tests = {"page": page, **tests}
    for name, params in tests.items():
        if name not in ALARM_TESTS:
            _fail(src, f"alarm test {name!r} is not one of this vids's ({', '.join(ALARM_TESTS)})")
        why = ALARM_TESTS[name].problem(params) if isinstance(params, dict) else f"got {params!r}"
        if why is not None:
            _fail(src, f"alarm test {name!r}: {why}")
    return {name: dict(params) for name, params in tests.items()}


def _old_page(src, header) -> dict | None:
    """The Page test's parameters from a file written before it moved behind the seam (a ``page`` mapping of
    ``drift``, ``weights``, ``headroom`` and each method's ``page_threshold``), or None."""
    ph = header.get("page")
    if ph is None:
        return None
    if not isinstance(ph, dict):
        _fail(src, f"page must be a mapping, got {ph!r}")
    if not (_is_number(ph.get("drift")) and ph["drift"] > 0):
        return None  # the test was off
    return {"drift": ph["drift"], "weights": ph.get("weights"), "headroom": ph.get("headroom"),
            "thresholds": {name: header["methods"][name].get("page_threshold") for name in METHODS}}


def _positive_or_off(src, header, key: str) -> float:
    """A positive setting that may be null or absent (files before it): inf = off."""
    h = header.get(key)
    if h is None:
        return float("inf")
    if not _is_number(h) or h <= 0:
        _fail(src, f"{key} must be a positive number or null, got {h!r}")
    return float(h)


def _flag(src, header, key: str) -> bool:
    """A switch that may be absent (files before it): off."""
    v = header.get(key, False)
    if not isinstance(v, bool):
        _fail(src, f"{key} must be true or false, got {v!r}")
    return v


def _off_zero(value: float) -> float:
    """A setting whose "off" is 0 rather than inf."""
    return 0.0 if np.isinf(value) else value


def _stuck(src, header) -> tuple:
    """The stuck-reading test's limits (empty: off; null or absent in the header, as files before it)."""
    v = header.get("stuck_limits")
    if v is None:
        return ()
    if (not isinstance(v, list) or len(v) not in (3, 6)  # 3: a file from before the slow band
            or not all(isinstance(x, int) and not isinstance(x, bool) and 0 <= x <= 100000 for x in v)):
        _fail(src, f"stuck_limits must be a list of 3 or 6 integers from 0 to 100000 or null, got {v!r}")
    return tuple(float(x) for x in v)


def _kinematic(src, header) -> float:
    """The kinematic test's threshold (inf: off; null in the header)."""
    if header["format_version"] < 3:
        return float("inf")
    h = header["kinematic_threshold"]
    if h is None:
        return float("inf")
    if not _is_number(h) or h <= 0:
        _fail(src, f"kinematic_threshold must be a positive number or null, got {h!r}")
    return float(h)


def _response(src, header, arrays, dt, key="response"):
    """The command-response model of the header and arrays, checked; (None, None, inf) when absent."""
    from vids.model.net import net_size
    from vids.model.response import MAX_GEARS, ResponseModel, bin_samples, n_features
    from vids.pipeline.response import ResponseConfig

    rh = header.get(key)
    if rh is None:
        return None, None, float("inf"), {}
    if not isinstance(rh, dict):
        _fail(src, f"response must be a mapping, got {type(rh).__name__}")
    n_gears = rh["n_gears"]
    if isinstance(n_gears, bool) or not isinstance(n_gears, int) or not 0 <= n_gears <= MAX_GEARS:
        _fail(src, f"response n_gears must be an integer from 0 to {MAX_GEARS}, got {n_gears!r}")
    d = n_features(n_gears)
    bins = bin_samples(dt)
    if rh["bins"] != bins.tolist():
        _fail(src, f"response lag bins {rh['bins']!r} do not match the sample interval {dt}")
    hm, hs = rh["hidden_mean"], rh["hidden_scale"]
    for name, h in (("hidden_mean", hm), ("hidden_scale", hs)):
        if isinstance(h, bool) or not isinstance(h, int) or not 1 <= h <= 512:
            _fail(src, f"response {name} must be an integer from 1 to 512, got {h!r}")
    vec = {k: _finite_vector(src, rh[k], d, f"response {k}") for k in _RESPONSE_VECTORS}
    if np.any(vec["scale"] <= 0) or np.any(vec["low"] > vec["high"]):
        _fail(src, "response scales must be positive and low <= high")
    raw = rh["target"]
    # files written before the prediction was bounded carry 4 numbers: no bound
    target = _finite_vector(src, raw, 4 if isinstance(raw, list) and len(raw) == 4 else 6, "response target")
    if len(target) == 4:
        target = np.r_[target, -1e9, 1e9]
    if target[1] <= 0 or target[2] <= 0 or target[3] <= 0:
        _fail(src, "response target scale, c and floor must be positive")
    if target[4] > target[5]:
        _fail(src, "response target low must be <= high")
    cfg = rh["config"]
    if not isinstance(cfg, dict) or set(cfg) != set(ResponseConfig.__dataclass_fields__):
        _fail(src, f"response config must have the fields {sorted(ResponseConfig.__dataclass_fields__)}")
    config = ResponseConfig(**cfg)
    if config.problem():
        _fail(src, config.problem())
    h = rh["threshold"]
    if not _is_number(h) or h < 0:
        _fail(src, f"response threshold must be a finite number >= 0, got {h!r}")
    shapes = {f"{key}_theta_mean": (net_size(d, hm),), f"{key}_theta_scale": (net_size(d, hs),)}
    command = rh.get("command", "pedals")  # files before the torque-driven model: pedals
    if command not in ("pedals", "motor_torque") or (key == "lateral" and command != "pedals"):
        _fail(src, f"response command must be 'pedals' or 'motor_torque', got {command!r}")
    model = ResponseModel(bins, n_gears, vec["low"], vec["high"], vec["mean"], vec["scale"],
                          arrays.get(f"{key}_theta_mean"), hm, arrays.get(f"{key}_theta_scale"), hs, target, command)
    return model, config, float(h), shapes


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
    if not isinstance(value, list) or len(value) != n or not all(_is_number(v) for v in value):
        _fail(path, f"{what} must be {n} finite numbers")
    return np.asarray(value, dtype=float)


def _finite_matrix(path, value, n, what):
    if not isinstance(value, list) or len(value) != n or not all(
            isinstance(row, list) and len(row) == n and all(_is_number(v) for v in row) for row in value):
        _fail(path, f"{what} must be a finite {n} x {n} matrix")
    return np.asarray(value, dtype=float)


def _number(path, header, key, positive=False):
    v = header.get(key)
    if not _is_number(v) or (positive and v <= 0):
        _fail(path, f"header field {key!r} must be a finite{' positive' if positive else ''} number, got {v!r}")
    return float(v)


def _integer(path, header, key):
    v = header.get(key)
    if isinstance(v, bool) or not isinstance(v, int):
        _fail(path, f"header field {key!r} must be an integer, got {v!r}")
    return v


def _blocked_bank(path, header) -> tuple:
    """The blocked-command test's hypotheses (files from before the half-effective ones: the first three)."""
    from vids.detect.blocked import LEGACY_BANK, bank_problem

    if "blocked_bank" not in header:
        return LEGACY_BANK
    bank = header["blocked_bank"]
    why = bank_problem(bank) if isinstance(bank, list) and all(isinstance(h, list) for h in bank) else (
        f"blocked_bank must be a list of [throttle factor, brake factor, group] triples, got {bank!r}")
    if why:
        _fail(path, why)
    return tuple((float(a), float(b), int(g)) for a, b, g in bank)


def _decimation(path, header) -> int:
    """The ``decimation`` field (files from before it: 1): an integer 1-20 (vids.pipeline.rate)."""
    if "decimation" not in header:
        return 1
    m = _integer(path, header, "decimation")
    if not 1 <= m <= 20:
        _fail(path, f"header field 'decimation' must be an integer from 1 to 20, got {m!r}")
    return m


def _same(path, header, key, expected, what):
    if header[key] != expected:
        _fail(path, f"{what} {header[key]!r} differ from this vids's {expected!r} ({key})")


def _check_local_headers(src, zf: zipfile.ZipFile) -> None:
    """Each member's local header must agree with the central directory on compression and flags
    (zipfile reads the central copy only; a file vids wrote has both the same)."""
    with open(src, "rb") as f:
        for name in MEMBER_LIMITS:
            info = zf.getinfo(name)
            f.seek(info.header_offset)
            local = f.read(30)
            if len(local) < 30 or local[:4] != b"PK\x03\x04":
                _fail(src, f"damaged zip: no local header for {name}")
            flags, method = struct.unpack("<HH", local[6:10])
            if method != info.compress_type or flags != info.flag_bits:
                _fail(src, f"damaged zip: local header of {name} disagrees with the central directory "
                           f"(compression {method} vs {info.compress_type}, flags {flags:#x} vs {info.flag_bits:#x})")


def _read_member(src, zf: zipfile.ZipFile, name: str) -> bytes:
    """A member's bytes, never more than its limit (the declared size may lie)."""
    limit = MEMBER_LIMITS[name]
    with zf.open(name) as f:
        data = f.read(limit + 1)
    if len(data) > limit:
        _fail(src, f"member {name} too large (more than {limit} bytes); not a vids model file")
    return data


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
            for name, limit in MEMBER_LIMITS.items():  # before reading: a zip bomb is refused unread
                size = zf.getinfo(name).file_size
                if size > limit:
                    _fail(src, f"member {name} too large ({size} bytes, at most {limit}); not a vids model file")
            _check_local_headers(src, zf)
            raw_header = _read_member(src, zf, "header.json")
            blob = _read_member(src, zf, "arrays.npz")
    except ModelFileError:
        raise
    except Exception as exc:  # zipfile raises many types for damaged files (zlib.error, NotImplementedError, ...)
        msg = str(exc).replace("\n", " ")[:60]
        _fail(src, f"not a vids model file, damaged or truncated ({type(exc).__name__}: {msg})")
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
    except ModelFileError:
        raise
    except (KeyError, TypeError, ValueError, AttributeError, IndexError, OverflowError, ZeroDivisionError,
            VidsError) as exc:
        msg = str(exc).replace("\n", " ")[:80]
        _fail(src, f"malformed header ({type(exc).__name__}: {msg})")


def _build(src, header, arrays) -> Model:
    _same(src, header, "training_columns", list(TRAINING_COLUMNS), "training columns (trained on other columns?)")
    _same(src, header, "features", list(FEATURES), "MLP features")
    _same(src, header, "state", list(STATE), "filter state")
    _same(src, header, "default_method", DEFAULT_METHOD, "default method")
    if not isinstance(header["methods"], dict) or set(header["methods"]) != set(METHODS):
        _fail(src, f"methods {header['methods']!r} differ from this vids's {sorted(METHODS)}")
    mlp = header["mlp"]
    hidden = mlp["hidden"]
    if isinstance(hidden, bool) or not isinstance(hidden, int) or hidden < 1:
        _fail(src, f"mlp hidden size must be a positive integer, got {hidden!r}")
    dt = _number(src, header, "sample_interval", positive=True)
    response, response_config, response_h, response_shapes = _response(src, header, arrays, dt)
    lateral, lateral_config, lateral_h, lateral_shapes = _response(src, header, arrays, dt, "lateral")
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
        _fail(src, f"arrays {sorted(arrays)} do not match the expected {sorted(expected)}")
    for k, shape in expected.items():
        a = arrays[k]
        if a.dtype != np.float64 or a.shape != shape:
            _fail(src, f"array {k!r} has shape {a.shape} ({a.dtype}); expected {shape} float64")
        if not np.isfinite(a).all():
            _fail(src, f"array {k!r} holds non-finite values")
    shapes = header["arrays"]
    if header["format_version"] < 3 and isinstance(shapes, dict):
        shapes = {k: v for k, v in shapes.items() if k != "channel_mask"}
    if not isinstance(shapes, dict) or set(shapes) != set(expected) or any(
            shapes[k] != list(s) or any(isinstance(v, bool) for v in shapes[k]) for k, s in expected.items()):
        _fail(src, "array shapes in the header do not match the arrays")
    if mlp["activation"] != ACTIVATION:
        _fail(src, f"mlp activation {mlp['activation']!r} is not this vids's {ACTIVATION!r}")
    layers = mlp["layers"]
    if (not isinstance(layers, list) or any(isinstance(v, bool) or not isinstance(v, int) for v in layers)
            or layers != [len(FEATURES), hidden, 1]):
        _fail(src, f"mlp layers {layers!r} do not match {len(FEATURES)} inputs, hidden {hidden}, 1 output")
    lead = _integer(src, header, "lead_steps")
    try:
        expected_lead = lead_steps(dt)
    except VidsError as exc:
        _fail(src, f"sample_interval {dt!r}: {str(exc).replace(chr(10), ' ')}")
    if lead != expected_lead:
        _fail(src, f"lead_steps {lead!r} does not match the sample interval {dt}")
    rate = _number(src, header, "sample_rate_hz", positive=True)
    if abs(rate * dt - 1.0) > 1e-9:
        _fail(src, f"sample_rate_hz {rate!r} does not match sample_interval {dt!r} ({1 / dt:.6g} Hz)")
    nzh = header["normalisation"]
    nz = Normaliser(
        _finite_vector(src, nzh["input_mean"], len(FEATURES), "input_mean"),
        _finite_vector(src, nzh["input_scale"], len(FEATURES), "input_scale"),
        _number(src, nzh, "target_mean"), _number(src, nzh, "target_scale", positive=True),
        _finite_vector(src, nzh["input_low"], len(FEATURES), "input_low"),
        _finite_vector(src, nzh["input_high"], len(FEATURES), "input_high"))
    if np.any(nz.input_scale <= 0) or np.any(nz.input_low > nz.input_high):
        _fail(src, "normalisation scales must be positive and low <= high")
    window = header["window"]
    if isinstance(window, bool) or not isinstance(window, int) or window < 1:
        _fail(src, f"window must be a positive integer, got {window!r}")
    w1 = _finite_vector(src, header["W_r1"], 3, "W_r1")
    w2 = _finite_matrix(src, header["W_r2"], 3, "W_r2")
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
        if not _is_number(t1) or t1 < 0:
            _fail(src, f"threshold of {name} must be a finite number >= 0, got {t1!r}")
        methods[name] = MethodFit(*(arrays[_key(name, m)] for m in _MATS), float(t1))
    ad = header["adaptation"]
    if not isinstance(ad["enabled"], bool):
        _fail(src, f"adaptation.enabled must be true or false, got {ad['enabled']!r}")
    adapt = AdaptConfig(ad["enabled"], *(_number(src, ad, k) for k in
                                         ("learning_rate", "s_rate", "grad_clip", "beta1", "beta2", "eps")))
    sp = header["sigma_points"]
    points = MerwePoints(3, _number(src, sp, "alpha", positive=True), _number(src, sp, "beta"), _number(src, sp, "kappa"))
    problem = settings_problem(window, adapt, points)
    if problem:
        _fail(src, problem)
    y = header["yaw_model"]
    yaw = YawModel(_number(src, y, "alpha"), _number(src, y, "gain"), _number(src, y, "understeer"))
    p = header["physics"]
    phys = PhysicsModel(*(_number(src, p, k) for k in ("throttle_gain", "brake_gain", "resistance_accel",
                                                      "travel_resistance")))
    training = header.get("training")
    if training is not None and not isinstance(training, dict):
        _fail(src, f"training report must be a mapping, got {training!r}")
    # version 3 records the channels (and may hold a response model); files of versions 1-2 had them all
    channels = header["channels"] if header["format_version"] >= 3 else list(ABSENT_OK)
    known = (*ABSENT_OK, "gear")
    if not isinstance(channels, list) or not all(c in known for c in channels) or len(set(channels)) != len(channels):
        _fail(src, f"channels must be a list of distinct names among {', '.join(known)}, got {channels!r}")
    if header["format_version"] >= 3 and arrays["channel_mask"].tolist() != [float(c in channels) for c in _CHANNELS]:
        _fail(src, f"channels {channels!r} differ from those the model's arrays record")
    if ("gear" in channels) != bool(response is not None and response.n_gears > 0):
        _fail(src, "channels list 'gear' exactly when the response model uses the gear")
    return Model(dt, lead, arrays["mlp_theta"], hidden, nz, yaw, phys, methods, detector, adapt, points,
                 _number(src, header, "max_gap", positive=True), dict(training or {}),
                 gating=gating, profile=profile, channels=tuple(c for c in known if c in channels),
                 response=response, response_config=response_config, response_threshold=response_h,
                 kinematic_threshold=_kinematic(src, header), lateral=lateral, lateral_threshold=lateral_h,
                 stuck_limits=_stuck(src, header),
                 alarm_tests=_alarm_tests(src, header), coverage_gaps=_coverage_gaps(src, header),
                 automatic_torque=_positive_or_off(src, header, "automatic_torque"),
                 stop_speed=_off_zero(_positive_or_off(src, header, "stop_speed")),
                 unseen_brake=_flag(src, header, "unseen_brake"),
                 blocked_threshold=_positive_or_off(src, header, "blocked_threshold"),
                 blocked_bank=_blocked_bank(src, header),
                 weak_threshold=_positive_or_off(src, header, "weak_threshold"),
                 decimation=_decimation(src, header))
