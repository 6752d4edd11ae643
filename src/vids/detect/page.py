"""Two-sided Page CUSUM on a weighted residual: sustained one-sided deviations.

Symbols: ``r`` residual ``[speed, yaw_rate, accel]``, ``w`` channel weights,
``nu`` the drift (allowance), :math:`g^\\pm` the two cumulative sums.

.. math::

    x_k = w^T r_k, \\qquad
    g^+_k = \\max(0,\\; g^+_{k-1} + x_k - \\nu), \\qquad
    g^-_k = \\max(0,\\; g^-_{k-1} - x_k - \\nu), \\qquad
    p_k = \\max(g^+_k, g^-_k)

and the test alarms while :math:`p_k > h` (Page 1954, *Continuous inspection
schemes*, Biometrika 41) *and* the evidence still pushes that sum: the residual's recent level
:math:`e_k = e_{k-1} + \\alpha (x_k - e_{k-1})`, :math:`\\alpha = \\Delta t / \\tau` with
:math:`\\tau` = :data:`PUSH_TAU_S`, is beyond the drift on the side of the sum that is over
:math:`h` (:math:`e_k > \\nu` for :math:`g^+`, :math:`e_k < -\\nu` for :math:`g^-`), within the last
:data:`HOLD_S`.  The sums themselves decay by only :math:`\\nu` per sample, so that without this rule
the alarm stayed on for up to :math:`(c - 1) h / \\nu` samples after an attack had ended (about 10 s
after every window of a brake bias, docs/results.md "Round 15"): the verdicts follow the attack,
and the sum stays high for the next pulse of a PWM attack.  It complements the paper's window test: a blocked
throttle leaves the acceleration residual on one side for the whole pulse, so
:math:`g^-` grows steadily, while a gear-shift torque dip is followed by its
recovery and the sum falls back -- on the embedded simulator, 62-67 % of the
largest window statistics of attack-free driving sit at gear shifts
(docs/results.md).  The sums restart at 0 when the filter re-initialises; a
non-finite weighted residual (a missing reading) leaves them unchanged; each
``x_k`` is clamped to :data:`CLAMP` so that absurd readings cannot overflow them,
and each sum is held below :data:`CAP_FACTOR` times the alarm threshold so the
alarm clears soon after any anomaly ends.

*What the command-response model confirms* (``explain_tau`` > 0): the acceleration input is the share of the
innovation that the command-response model's residual shares (:mod:`vids.detect.confirm`), so that a launch
the 5-input MLP under-predicts, and the response model predicts, is not evidence.

Examples
--------
>>> import numpy as np
>>> r = np.zeros((6, 3)); r[2:5, 2] = -1.0
>>> page_statistic(r, np.zeros(6, bool), PageConfig(drift=0.25)).tolist()
[0.0, 0.0, 0.75, 1.5, 2.25, 2.0]

At ``h = 1`` (sums capped at 2), 20 Hz and a small drift the sum stays over ``h`` for 40 samples after the
residual has returned to 0; the alarm releases 28 samples after it (the recent level's decay and the hold):

>>> r = np.zeros((60, 3)); r[2:6, 2] = -1.0
>>> stat, alarm = page_alarms(r, np.zeros(60, bool), PageConfig(drift=0.025), 1.0, 0.05)
>>> int(np.flatnonzero(stat > 1.0)[-1]), int(np.flatnonzero(alarm)[-1])
(45, 33)
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

from vids.detect.confirm import explain_step, explained
from vids.detect.seam import AlarmResult, is_number as _is_number

#: the largest |w . r| one sample may add (keeps the sums finite under absurd readings)
CLAMP = 1e6
#: the sums are held at most at this multiple of the alarm threshold
CAP_FACTOR = 2.0
#: the time constant of the residual's recent level that must push a sum over ``h`` for the alarm (s)
PUSH_TAU_S = 0.15
#: the alarm holds this long after that level last pushed (s): one event is one alarm (a launch in first gear
#: left a residual that wobbled across the drift for 2 s, and a hold of 0.15 s made one false alarm nine),
#: and a PWM attack's gap of 1 s is not a release (docs/results.md, "Round 15")
HOLD_S = 1.0
#: the alarm state beside the sums: the recent level, samples since it last pushed
ALARM_STATE = 4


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
    #: :math:`\tau_e` (s) of the command-response residual's level whose share of the acceleration innovation
    #: the sums read (:mod:`vids.detect.confirm`); 0: the innovation as it is
    explain_tau: float = 0.0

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
        if not (np.isfinite(self.explain_tau) and self.explain_tau >= 0):
            return f"page explain tau must be a finite number >= 0, got {self.explain_tau!r}"
        return None


@njit(cache=True, error_model="numpy")
def _page_input(r0, r1, r2, w0, w1, w2):
    """:math:`x_k = w \\cdot r_k`, clamped to :data:`CLAMP` (NaN stays NaN: no evidence)."""
    x = w0 * r0 + w1 * r1 + w2 * r2
    return max(-CLAMP, min(x, CLAMP)) if np.isfinite(x) else x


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
    x = _page_input(r0, r1, r2, w0, w1, w2)
    if np.isfinite(x):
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


@njit(cache=True, error_model="numpy")
def page_alarm_step(g, r0, r1, r2, w0, w1, w2, drift, reset, cap, h, alpha, hold):
    """:func:`page_step` and the alarm (module docstring): ``g = [g+, g-, e, samples since e pushed]``
    (mutated); returns ``(p, alarm)``."""
    if reset:
        g[2] = 0.0
        g[3] = 1e9
    p = page_step(g, r0, r1, r2, w0, w1, w2, drift, reset, cap)
    x = _page_input(r0, r1, r2, w0, w1, w2)
    if np.isfinite(x):
        g[2] += alpha * (x - g[2])
    if (g[0] > h and g[2] > drift) or (g[1] > h and g[2] < -drift):
        g[3] = 0.0
    else:
        g[3] += 1.0
    return p, p > h and g[3] <= hold


@njit(cache=True, error_model="numpy", nogil=True)
def page_alarm_run(g, residuals, resets, w, drift, cap, h, alpha, hold, out, alarm):
    """:func:`page_alarm_step` over a whole ``(n, 3)`` residual array into ``out`` and ``alarm``."""
    if g.shape[0] != ALARM_STATE:  # the kernels index without bounds checks
        raise ValueError("page_alarm_run: the state must hold ALARM_STATE values")
    for k in range(residuals.shape[0]):
        out[k], alarm[k] = page_alarm_step(g, residuals[k, 0], residuals[k, 1], residuals[k, 2], w[0], w[1], w[2],
                                           drift, resets[k], cap, h, alpha, hold)


def push_settings(dt: float) -> tuple[float, int]:
    """``(alpha, hold)`` of the alarm rule at sample interval ``dt``.

    >>> alpha, hold = push_settings(0.05); round(alpha, 4), hold
    (0.3333, 20)
    """
    from vids.model.features import seconds_to_samples

    return min(dt / PUSH_TAU_S, 1.0), seconds_to_samples(HOLD_S, dt)


def page_alarms(residuals, resets, config: PageConfig, threshold: float, dt: float):
    """``(p, alarm)`` for every row of ``residuals`` at threshold ``h`` (capped sums, restarting where
    ``resets``)."""
    r = np.ascontiguousarray(residuals, dtype=np.float64)
    out, alarm = np.empty(len(r)), np.zeros(len(r), dtype=np.bool_)
    alpha, hold = push_settings(dt)
    page_alarm_run(np.zeros(ALARM_STATE), r, np.ascontiguousarray(resets, dtype=np.bool_),
                   np.asarray(config.weights, dtype=np.float64), float(config.drift), float(page_cap(threshold)),
                   float(threshold), alpha, float(hold), out, alarm)
    return out, alarm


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
    return PageConfig(float(params["drift"]), tuple(float(w) for w in params["weights"]), float(params["headroom"]),
                      float(params.get("explain_tau", 0.0)))  # older model files: the innovation as it is


def _explains(cfg: PageConfig, response) -> bool:
    """Whether the acceleration input is the share the command-response residuals ``response`` confirm."""
    return cfg.explain_tau > 0.0 and response is not None


class PageTest:
    """The Page test behind the alarm-test seam (:mod:`vids.pipeline.alarms`).

    Parameters: ``drift``, ``weights``, ``headroom`` (:class:`PageConfig`) and ``thresholds``, the alarm
    threshold ``h`` per method.  Training options ``page_drift`` (0: off), ``page_weights`` and
    ``page_headroom``, ``page_explain_tau``; on wherever the drift is positive, unless the setting ``page``
    switches it off.  It runs on the innovations the pedal-based tests see (with ``explain_tau``, the share the
    command-response residual confirms), restarts where the filter re-initialises or the pedal is not in command,
    and reports no statistic (0) where it abstains.
    """

    name = "page"
    description = "the Page CUSUM on the acceleration innovation (vids.detect.page)"
    methods = METHODS
    options = {"page_drift": 0.0, "page_weights": (0.0, 0.0, 1.0), "page_headroom": 3.0, "page_explain_tau": 0.0}

    def _settings(self, settings) -> PageConfig:
        """The :class:`PageConfig` of the training ``settings`` (TypeError or ValueError when malformed)."""
        o = {k: settings.get(k, v) for k, v in self.options.items()}
        return PageConfig(float(o["page_drift"]), tuple(o["page_weights"]), float(o["page_headroom"]),
                          float(o["page_explain_tau"]))

    def wanted(self, settings) -> bool:
        return bool(settings.get(self.name, True)) and self._settings(settings).enabled

    def settings_problem(self, settings) -> str | None:
        """
        >>> PageTest().settings_problem({"page_drift": "x"})
        "page drift, headroom, explain tau must be numbers, page weights 3 numbers, got 'x', 3.0, 0.0, (0.0, 0.0, 1.0)"
        >>> PageTest().settings_problem({"page_drift": 0.2, "page_headroom": 0.5})
        'page headroom must be a finite number >= 1, got 0.5'
        """
        try:
            cfg = self._settings(settings)
            return cfg.problem()
        except (TypeError, ValueError):
            o = [settings.get(k, v) for k, v in self.options.items()]
            return (f"page drift, headroom, explain tau must be numbers, page weights 3 numbers, got "
                    f"{o[0]!r}, {o[2]!r}, {o[3]!r}, {o[1]!r}")

    def calibrate(self, data) -> dict:
        """The false-alarms-per-hour rule on :math:`p_k` over the kernel runs of the window test's
        calibration (gamma 0: the margin is :math:`p_k` itself), times the headroom, per method; with
        ``explain_tau``, on the share of the innovations the command-response residuals of the same segments
        confirm (:meth:`~vids.pipeline.alarms.CalibrationData.response_residuals`)."""
        from vids.pipeline.kernel import O_R, O_RESET

        cfg = self._settings(data.settings)
        thresholds = {}
        for method in self.methods:
            runs = data.kernel_outputs(method)
            explain = data.response_residuals(method) if cfg.explain_tau > 0.0 else None
            pieces = []
            for j, (out, keep) in enumerate(runs):
                resets, r = out[:, O_RESET] != 0.0, out[:, O_R:O_R + 3]
                if explain is not None:
                    r = explained(r, explain[j], resets, cfg.explain_tau, data.dt)
                pieces.append(page_statistic(r, resets, cfg)[keep])
            cal = data.rule(pieces)
            data.record[method + "/page"] = cal.to_dict()
            thresholds[method] = float(cfg.headroom * cal.threshold)
        return {"drift": cfg.drift, "weights": [float(w) for w in cfg.weights], "headroom": cfg.headroom,
                "explain_tau": cfg.explain_tau, "thresholds": thresholds}

    def problem(self, params) -> str | None:
        keys = {"drift", "weights", "headroom", "thresholds"}
        if not isinstance(params, dict) or set(params) not in (keys, keys | {"explain_tau"}):
            return f"the Page test takes drift, weights, headroom, explain_tau and thresholds, got {params!r}"
        w = params["weights"]
        if not isinstance(w, (list, tuple)) or len(w) != 3 or not all(_is_number(v) for v in w):
            return f"page weights must be 3 finite numbers, got {w!r}"
        if not all(_is_number(params[k]) for k in ("drift", "headroom")) or not _is_number(
                params.get("explain_tau", 0.0)):
            return f"page drift, headroom and explain tau must be finite numbers, got {params!r}"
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
        cfg, dt = _config(params), model.sample_interval
        resets = evidence.restart if evidence.abstain is None else evidence.restart | evidence.abstain
        r = evidence.residuals
        if _explains(cfg, evidence.response):
            r = explained(r, evidence.response, resets, cfg.explain_tau, dt)
        stat, alarm = page_alarms(r, resets, cfg, h, dt)
        if evidence.abstain is not None:
            stat[evidence.abstain] = 0.0  # abstains: no statistic (the sums restart), no alarm
            alarm[evidence.abstain] = False
        return AlarmResult(alarm, {"page": stat})

    def stream(self, model, params, method) -> "PageStream":
        return PageStream(_config(params), float(params["thresholds"][method]), model.sample_interval,
                          model.response_runner(method) is not None)

    def summary(self, params) -> str:
        return "Page CUSUM thresholds h: " + ", ".join(f"{m} {h:.4g}" for m, h in params["thresholds"].items())

    def held_out(self, model, params, verdicts, method) -> np.ndarray:
        """:math:`p_k` of the verdicts' residuals (missing ones count 0; with ``explain_tau``, the share their
        ``r_response`` confirms), uncapped."""
        cfg = _config(params)
        r = verdicts[["r_speed", "r_yaw_rate", "r_accel"]].to_numpy()
        r = np.where(np.isfinite(r), r, 0.0)
        resets = verdicts["reset"].to_numpy() != 0
        e = verdicts["r_response"].to_numpy(dtype=np.float64) if "r_response" in verdicts else None
        if _explains(cfg, e):
            r = explained(r, e, resets, cfg.explain_tau, model.sample_interval)
        return page_statistic(r, resets, cfg)

    def raised(self, params, method, threshold, cap) -> dict:
        own = float(params["thresholds"][method])
        return {**params, "thresholds": {**params["thresholds"], method: float(max(own, min(threshold, cap * own)))}}


class PageStream:
    """The Page test sample by sample (:func:`page_step`); ``statistic`` is the last :math:`p_k`."""

    def __init__(self, config: PageConfig, threshold: float, dt: float, response: bool = False):
        from vids.pipeline.kernel import O_R

        self._r = O_R  # the speed and yaw-rate innovations in the kernel's output row
        self._g = np.zeros(ALARM_STATE)
        self._ex = np.zeros(1)  # the command-response residual's recent level (m/s^2)
        # the share of the innovation that residual confirms, where the model has that test (as in batch)
        self._alpha_ex = min(dt / config.explain_tau, 1.0) if config.explain_tau > 0.0 and response else 0.0
        self._args = (*(float(w) for w in config.weights), float(config.drift))
        alpha, hold = push_settings(dt)
        self._rule = (float(page_cap(threshold)), float(threshold), alpha, float(hold))
        self.reset()

    def reset(self) -> None:
        self._g[:] = 0.0
        self._g[3] = 1e9
        self._ex[0] = 0.0
        self.statistic = 0.0

    def step(self, values, out, restart, abstain, r_accel, e_response=np.nan) -> bool:
        if self._alpha_ex > 0.0:
            r_accel = explain_step(self._ex, r_accel, e_response, self._alpha_ex, restart or abstain)
        p, alarm = page_alarm_step(self._g, out[self._r], out[self._r + 1], r_accel, *self._args, restart or abstain,
                                   *self._rule)
        self.statistic = 0.0 if abstain else p  # abstains (as in batch): no statistic, no alarm
        return bool(alarm) and not abstain

