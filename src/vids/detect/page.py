"""Two-sided Page CUSUM on a weighted residual: sustained one-sided deviations.

Symbols: ``r`` residual ``[speed, yaw_rate, accel]``, ``w`` channel weights,
``nu`` the drift (allowance), :math:`g^\\pm` the two cumulative sums.

.. math::

    x_k = w^T r_k, \\qquad
    g^+_k = \\max(0,\\; g^+_{k-1} + x_k - \\nu), \\qquad
    g^-_k = \\max(0,\\; g^-_{k-1} - x_k - \\nu), \\qquad
    p_k = \\max(g^+_k, g^-_k)

and the test alarms when :math:`p_k > h` (Page 1954, *Continuous inspection
schemes*, Biometrika 41).  It complements the paper's window test: a blocked
throttle leaves the acceleration residual on one side for the whole pulse, so
:math:`g^-` grows steadily, while a gear-shift torque dip is followed by its
recovery and the sum falls back -- on the embedded simulator, 62-67 % of the
largest window statistics of attack-free driving sit at gear shifts
(docs/results.md).  The sums restart at 0 when the filter re-initialises; a
non-finite weighted residual (a missing reading) leaves them unchanged; each
``x_k`` is clamped to :data:`CLAMP` so that absurd readings cannot overflow them,
and each sum is held below :data:`CAP_FACTOR` times the alarm threshold so the
alarm clears soon after any anomaly ends.

Examples
--------
>>> import numpy as np
>>> r = np.zeros((6, 3)); r[2:5, 2] = -1.0
>>> page_statistic(r, np.zeros(6, bool), PageConfig(drift=0.25)).tolist()
[0.0, 0.0, 0.75, 1.5, 2.25, 2.0]
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

from vids.detect.seam import AlarmResult, is_number as _is_number

#: the largest |w . r| one sample may add (keeps the sums finite under absurd readings)
CLAMP = 1e6
#: the sums are held at most at this multiple of the alarm threshold
CAP_FACTOR = 2.0


@dataclass(frozen=True)
class PageConfig:
    """``drift`` :math:`\\nu` (0 = test off), channel ``weights`` :math:`w`, and
    ``headroom``: the calibrated threshold is ``headroom`` times what the
    false-alarm rule finds on the training drives (:func:`vids.train`).

    The headroom exists because the rule sees the residuals of the very drives
    the MLP was fitted on, whose tails are lighter than a new drive's; attacks
    drive the sums far beyond it (the measurements: docs/results.md, "Evidence
    moved out of the code").
    """

    drift: float = 0.0
    weights: tuple = (0.0, 0.0, 1.0)
    headroom: float = 3.0

    @property
    def enabled(self) -> bool:
        return self.drift > 0.0

    def problem(self) -> str | None:
        """Why these settings cannot run, or None."""
        w = np.asarray(self.weights, dtype=float)
        if w.shape != (3,) or not np.isfinite(w).all():
            return f"page weights must be 3 finite numbers, got {self.weights!r}"
        if not (np.isfinite(self.drift) and self.drift >= 0):
            return f"page drift must be a finite number >= 0, got {self.drift!r}"
        if not (np.isfinite(self.headroom) and self.headroom >= 1):
            return f"page headroom must be a finite number >= 1, got {self.headroom!r}"
        return None


@njit(cache=True, error_model="numpy")
def page_step(g, r0, r1, r2, w0, w1, w2, drift, reset, cap):
    """Advance ``g = [g+, g-]`` (mutated) by one residual; return :math:`p_k`.

    Each sum is held at most at ``cap`` (:data:`CAP_FACTOR` times the alarm
    threshold in :class:`~vids.pipeline.model.Model`), so that once an anomaly
    ends the alarm clears within ``(cap - h) / drift`` samples, however large
    the anomaly was."""
    if reset:
        g[0] = 0.0
        g[1] = 0.0
    x = w0 * r0 + w1 * r1 + w2 * r2
    if np.isfinite(x):
        if x > CLAMP:
            x = CLAMP
        elif x < -CLAMP:
            x = -CLAMP
        a = g[0] + x - drift
        b = g[1] - x - drift
        g[0] = min(a, cap) if a > 0.0 else 0.0
        g[1] = min(b, cap) if b > 0.0 else 0.0
    return g[0] if g[0] > g[1] else g[1]


@njit(cache=True, error_model="numpy", nogil=True)
def page_run(g, residuals, resets, w, drift, cap, out):
    """:func:`page_step` over a whole ``(n, 3)`` residual array into ``out``."""
    for k in range(residuals.shape[0]):
        out[k] = page_step(g, residuals[k, 0], residuals[k, 1], residuals[k, 2],
                           w[0], w[1], w[2], drift, resets[k], cap)


def page_cap(threshold: float) -> float:
    """The ceiling of the sums for an alarm threshold ``h``: :data:`CAP_FACTOR` ``h`` (inf if h is)."""
    return CAP_FACTOR * threshold if np.isfinite(threshold) else np.inf


def page_statistic(residuals, resets, config: PageConfig, cap: float = np.inf) -> np.ndarray:
    """:math:`p_k` for every row of ``residuals`` (restarting where ``resets``)."""
    r = np.ascontiguousarray(residuals, dtype=np.float64)
    out = np.empty(len(r))
    page_run(np.zeros(2), r, np.ascontiguousarray(resets, dtype=np.bool_),
             np.asarray(config.weights, dtype=np.float64), float(config.drift), float(cap), out)
    return out


#: the methods the Page test runs for (both estimators of :data:`vids.pipeline.registry.METHODS`)
METHODS = ("ukf-mlp", "kf-physics")


def _config(params) -> PageConfig:
    return PageConfig(float(params["drift"]), tuple(float(w) for w in params["weights"]), float(params["headroom"]))


class PageTest:
    """The Page test behind the alarm-test seam (:mod:`vids.pipeline.alarms`).

    Parameters: ``drift``, ``weights``, ``headroom`` (:class:`PageConfig`) and ``thresholds``, the alarm
    threshold ``h`` per method.  Training options ``page_drift`` (0: off), ``page_weights`` and
    ``page_headroom``; on wherever the drift is positive, unless the setting ``page`` switches it off.
    It runs on the innovations the pedal-based tests see, restarts where the filter re-initialises or the
    pedal is not in command, and reports no statistic (0) where it abstains.
    """

    name = "page"
    description = "the Page CUSUM on the acceleration innovation (vids.detect.page)"
    methods = METHODS
    options = {"page_drift": 0.0, "page_weights": (0.0, 0.0, 1.0), "page_headroom": 3.0}

    def _settings(self, settings) -> PageConfig:
        """The :class:`PageConfig` of the training ``settings`` (TypeError or ValueError when malformed)."""
        o = {k: settings.get(k, v) for k, v in self.options.items()}
        return PageConfig(float(o["page_drift"]), tuple(o["page_weights"]), float(o["page_headroom"]))

    def wanted(self, settings) -> bool:
        return bool(settings.get(self.name, True)) and self._settings(settings).enabled

    def settings_problem(self, settings) -> str | None:
        """
        >>> PageTest().settings_problem({"page_drift": "x"})
        "page drift and headroom must be numbers and page weights 3 numbers, got 'x', 3.0, (0.0, 0.0, 1.0)"
        >>> PageTest().settings_problem({"page_drift": 0.2, "page_headroom": 0.5})
        'page headroom must be a finite number >= 1, got 0.5'
        """
        try:
            cfg = self._settings(settings)
            return cfg.problem()
        except (TypeError, ValueError):
            o = [settings.get(k, v) for k, v in self.options.items()]
            return (f"page drift and headroom must be numbers and page weights 3 numbers, got "
                    f"{o[0]!r}, {o[2]!r}, {o[1]!r}")

    def calibrate(self, data) -> dict:
        """The false-alarms-per-hour rule on :math:`p_k` over the kernel runs of the window test's
        calibration (gamma 0: the margin is :math:`p_k` itself), times the headroom, per method."""
        from vids.pipeline.kernel import O_R, O_RESET

        cfg = self._settings(data.settings)
        thresholds = {}
        for method in self.methods:
            pieces = [page_statistic(out[:, O_R:O_R + 3], out[:, O_RESET] != 0.0, cfg)[keep]
                      for out, keep in data.kernel_outputs(method)]
            cal = data.rule(pieces)
            data.record[method + "/page"] = cal.to_dict()
            thresholds[method] = float(cfg.headroom * cal.threshold)
        return {"drift": cfg.drift, "weights": [float(w) for w in cfg.weights], "headroom": cfg.headroom,
                "thresholds": thresholds}

    def problem(self, params) -> str | None:
        if not isinstance(params, dict) or set(params) != {"drift", "weights", "headroom", "thresholds"}:
            return f"the Page test takes drift, weights, headroom and thresholds, got {params!r}"
        w = params["weights"]
        if not isinstance(w, (list, tuple)) or len(w) != 3 or not all(_is_number(v) for v in w):
            return f"page weights must be 3 finite numbers, got {w!r}"
        if not all(_is_number(params[k]) for k in ("drift", "headroom")):
            return f"page drift and headroom must be finite numbers, got {params!r}"
        why = _config(params).problem()
        if why is None and not _config(params).enabled:
            why = f"page drift must be positive where the test is on, got {params['drift']!r}"
        h = params["thresholds"]
        if why is None and (not isinstance(h, dict) or set(h) != set(self.methods)
                            or not all(_is_number(v) and v >= 0 for v in h.values())):
            why = f"page thresholds must map {', '.join(self.methods)} to finite numbers >= 0, got {h!r}"
        return why

    def run(self, model, params, trace, out, evidence):
        h = float(params["thresholds"][evidence.method])
        stat = page_statistic(evidence.residuals, evidence.restart if evidence.abstain is None
                              else evidence.restart | evidence.abstain, _config(params), page_cap(h))
        if evidence.abstain is not None:
            stat[evidence.abstain] = 0.0  # abstains: no statistic (the sums restart), no alarm
        return AlarmResult(stat > h, {"page": stat})

    def stream(self, model, params, method) -> "PageStream":
        return PageStream(_config(params), float(params["thresholds"][method]))

    def summary(self, params) -> str:
        return "Page CUSUM thresholds h: " + ", ".join(f"{m} {h:.4g}" for m, h in params["thresholds"].items())

    def held_out(self, model, params, verdicts, method) -> np.ndarray:
        """:math:`p_k` of the verdicts' residuals (missing ones count 0), uncapped."""
        r = verdicts[["r_speed", "r_yaw_rate", "r_accel"]].to_numpy()
        r = np.where(np.isfinite(r), r, 0.0)
        return page_statistic(r, verdicts["reset"].to_numpy() != 0, _config(params))

    def raised(self, params, method, threshold, cap) -> dict:
        own = float(params["thresholds"][method])
        return {**params, "thresholds": {**params["thresholds"], method: float(max(own, min(threshold, cap * own)))}}


class PageStream:
    """The Page test sample by sample (:func:`page_step`); ``statistic`` is the last :math:`p_k`."""

    def __init__(self, config: PageConfig, threshold: float):
        from vids.pipeline.kernel import O_R

        self._r = O_R  # the speed and yaw-rate innovations in the kernel's output row
        self._g = np.zeros(2)
        self._args = (*(float(w) for w in config.weights), float(config.drift))
        self._h = threshold
        self._cap = float(page_cap(threshold))
        self.statistic = 0.0

    def reset(self) -> None:
        self._g[:] = 0.0
        self.statistic = 0.0

    def step(self, values, out, restart, abstain, r_accel) -> bool:
        p = page_step(self._g, out[self._r], out[self._r + 1], r_accel, *self._args, restart or abstain, self._cap)
        self.statistic = 0.0 if abstain else p  # abstains (as in batch): no statistic, no alarm
        return self.statistic > self._h

