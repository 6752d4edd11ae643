"""The model file's header fields: each one read and checked (:mod:`vids.pipeline.modelfile` writes them).

Every reader takes the file's path (for the one-line error), the parsed header and, where it needs them, the
arrays; it returns the field's value or raises :class:`~vids.errors.ModelFileError` naming the file and the
field.  Fields that older files lack have their older meaning (each reader says which).

>>> positive_or_off("m.vids", {}, "blocked_threshold"), decimation("m.vids", {"decimation": 3})
(inf, 3)
>>> integer("m.vids", {"lead_steps": 1.5}, "lead_steps")
Traceback (most recent call last):
...
vids.errors.ModelFileError: m.vids: header field 'lead_steps' must be an integer, got 1.5
"""

from __future__ import annotations

import math

import numpy as np

from vids.detect.seam import is_number
from vids.errors import ModelFileError
from vids.pipeline.registry import METHODS

#: the command-response model's per-feature vectors in the header
RESPONSE_VECTORS = ("low", "high", "mean", "scale")


def coverage_gaps(src, header) -> tuple:
    """The training coverage's gaps (:mod:`vids.model.coverage`): ``[pedal, low, high or null]`` each."""
    gaps = header.get("coverage_gaps", [])
    ok = isinstance(gaps, list) and all(
        isinstance(g, list) and len(g) == 3 and g[0] in ("throttle", "brake") and is_number(g[1]) and g[1] >= 0
        and (g[2] is None or (is_number(g[2]) and g[2] > g[1]))
        for g in gaps)
    if not ok:
        fail(src, f"coverage_gaps must be a list of [pedal, low, high or null] with 0 <= low < high, got {gaps!r}")
    return tuple((g[0], float(g[1]), float("inf") if g[2] is None else float(g[2])) for g in gaps)


def alarm_tests(src, header) -> dict:
    """The alarm tests' parameters (:mod:`vids.pipeline.alarms`), each checked by its test; a file written
    before the seam records the step test as ``step_threshold``."""
    from vids.pipeline.alarms import ALARM_TESTS

    if "alarm_tests" not in header:
        h = positive_or_off(src, header, "step_threshold")
        tests = {"step": {"threshold": h}} if math.isfinite(h) else {}
    else:
        tests = header["alarm_tests"]
    if not isinstance(tests, dict):
        fail(src, f"alarm_tests must be a mapping from test names to parameters, got {tests!r}")
    page = old_page(src, header)
    if page is not None and "page" not in tests:
        tests = {"page": page, **tests}
    for name, params in tests.items():
        if name not in ALARM_TESTS:
            fail(src, f"alarm test {name!r} is not one of this vids's ({', '.join(ALARM_TESTS)})")
        why = ALARM_TESTS[name].problem(params) if isinstance(params, dict) else f"got {params!r}"
        if why is not None:
            fail(src, f"alarm test {name!r}: {why}")
    return {name: dict(params) for name, params in tests.items()}


def old_page(src, header) -> dict | None:
    """The Page test's parameters from a file written before it moved behind the seam (a ``page`` mapping of
    ``drift``, ``weights``, ``headroom`` and each method's ``page_threshold``), or None."""
    ph = header.get("page")
    if ph is None:
        return None
    if not isinstance(ph, dict):
        fail(src, f"page must be a mapping, got {ph!r}")
    if not (is_number(ph.get("drift")) and ph["drift"] > 0):
        return None  # the test was off
    return {"drift": ph["drift"], "weights": ph.get("weights"), "headroom": ph.get("headroom"),
            "thresholds": {name: header["methods"][name].get("page_threshold") for name in METHODS}}


def positive_or_off(src, header, key: str) -> float:
    """A positive setting that may be null or absent (files before it): inf = off."""
    h = header.get(key)
    if h is None:
        return float("inf")
    if not is_number(h) or h <= 0:
        fail(src, f"{key} must be a positive number or null, got {h!r}")
    return float(h)


def flag(src, header, key: str) -> bool:
    """A switch that may be absent (files before it): off."""
    v = header.get(key, False)
    if not isinstance(v, bool):
        fail(src, f"{key} must be true or false, got {v!r}")
    return v


def off_zero(value: float) -> float:
    """A setting whose "off" is 0 rather than inf."""
    return 0.0 if np.isinf(value) else value


def stuck_limits(src, header) -> tuple:
    """The stuck-reading test's limits (empty: off; null or absent in the header, as files before it)."""
    v = header.get("stuck_limits")
    if v is None:
        return ()
    if (not isinstance(v, list) or len(v) not in (3, 6)  # 3: a file from before the slow band
            or not all(isinstance(x, int) and not isinstance(x, bool) and 0 <= x <= 100000 for x in v)):
        fail(src, f"stuck_limits must be a list of 3 or 6 integers from 0 to 100000 or null, got {v!r}")
    return tuple(float(x) for x in v)


def kinematic(src, header) -> float:
    """The kinematic test's threshold (inf: off; null in the header, which format version 3 must have)."""
    if header["format_version"] < 3:
        return float("inf")
    if "kinematic_threshold" not in header:
        fail(src, "header field 'kinematic_threshold' is missing (format version 3 has it, null when off)")
    return positive_or_off(src, header, "kinematic_threshold")


def response(src, header, arrays, dt, key="response"):
    """The command-response model of the header and arrays, checked; (None, None, inf) when absent."""
    from vids.model.net import net_size
    from vids.model.response import MAX_GEARS, ResponseModel, bin_samples, n_features
    from vids.pipeline.response import ResponseConfig

    rh = header.get(key)
    if rh is None:
        return None, None, float("inf"), {}
    if not isinstance(rh, dict):
        fail(src, f"response must be a mapping, got {type(rh).__name__}")
    n_gears = rh["n_gears"]
    if isinstance(n_gears, bool) or not isinstance(n_gears, int) or not 0 <= n_gears <= MAX_GEARS:
        fail(src, f"response n_gears must be an integer from 0 to {MAX_GEARS}, got {n_gears!r}")
    d = n_features(n_gears)
    bins = bin_samples(dt)
    if rh["bins"] != bins.tolist():
        fail(src, f"response lag bins {rh['bins']!r} do not match the sample interval {dt}")
    hm, hs = rh["hidden_mean"], rh["hidden_scale"]
    for name, h in (("hidden_mean", hm), ("hidden_scale", hs)):
        if isinstance(h, bool) or not isinstance(h, int) or not 1 <= h <= 512:
            fail(src, f"response {name} must be an integer from 1 to 512, got {h!r}")
    vec = {k: finite_vector(src, rh[k], d, f"response {k}") for k in RESPONSE_VECTORS}
    if np.any(vec["scale"] <= 0) or np.any(vec["low"] > vec["high"]):
        fail(src, "response scales must be positive and low <= high")
    raw = rh["target"]
    # files written before the prediction was bounded carry 4 numbers: no bound
    target = finite_vector(src, raw, 4 if isinstance(raw, list) and len(raw) == 4 else 6, "response target")
    if len(target) == 4:
        target = np.r_[target, -1e9, 1e9]
    if target[1] <= 0 or target[2] <= 0 or target[3] <= 0:
        fail(src, "response target scale, c and floor must be positive")
    if target[4] > target[5]:
        fail(src, "response target low must be <= high")
    cfg = rh["config"]
    if not isinstance(cfg, dict) or set(cfg) != set(ResponseConfig.__dataclass_fields__):
        fail(src, f"response config must have the fields {sorted(ResponseConfig.__dataclass_fields__)}")
    config = ResponseConfig(**cfg)
    if config.problem():
        fail(src, config.problem())
    h = rh["threshold"]
    if not is_number(h) or h < 0:
        fail(src, f"response threshold must be a finite number >= 0, got {h!r}")
    shapes = {f"{key}_theta_mean": (net_size(d, hm),), f"{key}_theta_scale": (net_size(d, hs),)}
    command = rh.get("command", "pedals")  # files before the torque-driven model: pedals
    if command not in ("pedals", "motor_torque") or (key == "lateral" and command != "pedals"):
        fail(src, f"response command must be 'pedals' or 'motor_torque', got {command!r}")
    model = ResponseModel(bins, n_gears, vec["low"], vec["high"], vec["mean"], vec["scale"],
                          arrays.get(f"{key}_theta_mean"), hm, arrays.get(f"{key}_theta_scale"), hs, target, command)
    return model, config, float(h), shapes


def fail(path, msg):
    raise ModelFileError(f"{path}: {msg}")


def finite_vector(path, value, n, what):
    if not isinstance(value, list) or len(value) != n or not all(is_number(v) for v in value):
        fail(path, f"{what} must be {n} finite numbers")
    return np.asarray(value, dtype=float)


def finite_matrix(path, value, n, what):
    if not isinstance(value, list) or len(value) != n or not all(
            isinstance(row, list) and len(row) == n and all(is_number(v) for v in row) for row in value):
        fail(path, f"{what} must be a finite {n} x {n} matrix")
    return np.asarray(value, dtype=float)


def number(path, header, key, positive=False):
    v = header.get(key)
    if not is_number(v) or (positive and v <= 0):
        fail(path, f"header field {key!r} must be a finite{' positive' if positive else ''} number, got {v!r}")
    return float(v)


def integer(path, header, key):
    v = header.get(key)
    if isinstance(v, bool) or not isinstance(v, int):
        fail(path, f"header field {key!r} must be an integer, got {v!r}")
    return v


def blocked_bank(path, header) -> tuple:
    """The blocked-command test's hypotheses (files from before the half-effective ones: the first three)."""
    from vids.detect.blocked import LEGACY_BANK, bank_problem

    if "blocked_bank" not in header:
        return LEGACY_BANK
    bank = header["blocked_bank"]
    why = bank_problem(bank) if isinstance(bank, list) and all(isinstance(h, list) for h in bank) else (
        f"blocked_bank must be a list of [throttle factor, brake factor, group] triples, got {bank!r}")
    if why:
        fail(path, why)
    return tuple((float(a), float(b), int(g)) for a, b, g in bank)


def decimation(path, header) -> int:
    """The ``decimation`` field (files from before it: 1): an integer 1-20 (vids.pipeline.rate)."""
    if "decimation" not in header:
        return 1
    m = integer(path, header, "decimation")
    if not 1 <= m <= 20:
        fail(path, f"header field 'decimation' must be an integer from 1 to 20, got {m!r}")
    return m


def same(path, header, key, expected, what):
    if header[key] != expected:
        fail(path, f"{what} {header[key]!r} differ from this vids's {expected!r} ({key})")
