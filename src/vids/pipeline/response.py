"""Fitting, calibrating and running the command-response test (robust profile).

Model: :mod:`vids.model.response`; test: :mod:`vids.detect.response`.

Fitting (:func:`fit_response`): feature rows of every attack-free, complete,
non-outlier sample after the first second of its segment; per trace, the first
80 % train and the last 20 % validate (chronological, as the paper's MLP); the
mean network first, then the scale network on :math:`\\log(|e| + \\epsilon)` of
*out-of-fold* residuals (:math:`\\epsilon` = a tenth of their median): each half of every
drive's training rows predicted by a mean network fitted on the other halves
(:func:`_out_of_fold`), so that the scale is the error the model makes on driving it has not
seen; then ``c``, so that the median of :math:`|e| / (c \\hat\\sigma)` over those residuals is
that of a unit normal.

Calibration (:func:`calibrate_response`): the Page statistic of the attack-free
training drives gives a threshold by the false-alarms-per-hour rule
(:mod:`vids.detect.calibrate`), times ``headroom``.  The drives a model was fitted
on look better to it than new ones, so the rule is also applied to *held-out*
statistics: the model is refitted on the first half of every drive and run on the
second halves, and the other way round (cross-fitting); ``h`` is the larger of the
two.  docs/results.md measures what each gives on new drives.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
import pandas as pd

from vids.detect.calibrate import calibrate_false_alarms_per_hour
from vids.detect.blocked import STATE_SIZE as BLOCKED_STATE
from vids.detect.blocked import BANK, blocked_config
from vids.detect.response import (STATE_SIZE, flat_layout, response_config, response_run, response_step_flat,
                                  scratch_size)

#: columns of a runner's output
OUT_SIZE = 9
from vids.model.features import segments, usable_rows
from vids.model.net import fit_net, input_major, net_predict
from vids.model.response import MAX_GEARS, ResponseModel, bin_samples, trace_features

#: folds of the out-of-fold residuals the scale network learns from (the halves of each drive)
SCALE_FOLDS = 2
#: the most epochs of a fold's network (the cross-fitted calibration's, too)
FOLD_EPOCHS = 150
#: warm-up after a reset that calibration leaves out (seconds)
WARMUP_S = 1.0


@dataclass(frozen=True)
class ResponseConfig:
    """Settings of the response test: ``enabled``; ``drift`` :math:`\\nu` and ``gate`` in units of
    :math:`\\hat\\sigma`; ``tau`` the offset tracker's time constant (s); ``headroom`` over the
    calibrated threshold; ``hidden`` units of the mean network (the scale network has half)."""

    enabled: bool = False
    drift: float = 1.0
    tau: float = 3.0
    gate: float = 3.0
    headroom: float = 1.5
    hidden: int = 32
    max_epochs: int = 300
    cross_fit: bool = True

    def problem(self) -> str | None:
        for name in ("drift", "tau", "gate"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not (np.isfinite(v) and v > 0):
                return f"response {name} must be a finite number > 0, got {v!r}"
        if not (isinstance(self.headroom, (int, float)) and np.isfinite(self.headroom) and self.headroom >= 1):
            return f"response headroom must be a finite number >= 1, got {self.headroom!r}"
        if isinstance(self.hidden, bool) or not isinstance(self.hidden, (int, np.integer)) or not 2 <= self.hidden <= 512:
            return f"response hidden must be an integer from 2 to 512, got {self.hidden!r}"
        return None


#: the command history of a response model for logs without a brake pedal: the drivetrain's torque.
#: Without the brake the pedals do not say what the car should do (an unlogged brake reads as less
#: acceleration than commanded, another pedal map or a cruise control as more); the torque the motor
#: delivers does, up to the friction brake, which the one-sided test leaves aside (docs/results.md,
#: "Round 4").  A blocked pedal is then not seen by this test: the torque follows what the motor got.
TORQUE_COMMAND = "motor_torque"


def torque_command(traces) -> bool:
    """Whether these attack-free ``traces`` can drive a response model by the motor torque: every trace
    logs it, finite in at least 99 % of its samples (a missing sample repeats the last command)."""
    return bool(traces) and all(TORQUE_COMMAND in tr.columns
                                and np.isfinite(tr[TORQUE_COMMAND].to_numpy(dtype=float)).mean() >= 0.99
                                for tr in traces)


def response_samples(trace: pd.DataFrame, target: str = "accel", command: str = "pedals",
                     speed: np.ndarray | None = None) -> np.ndarray:
    """``(n, 6)`` rows ``command A, command B, steer, speed, target, gear`` (gear NaN when absent).

    ``target="accel"`` (the longitudinal response): A, B = throttle, brake, or with
    ``command="motor_torque"`` the motor torque and 0 (:data:`TORQUE_COMMAND`).  ``target="yaw_rate"``
    (the lateral response, the same model and test on the yaw rate): A, B = steer, steer x speed, no gear.
    ``speed``: the speed to use instead of the reading (detection takes the filter's, which the innovation
    gate keeps when the reading is attacked)."""
    n = len(trace)
    steer = trace["steer"].to_numpy(dtype=float)
    speed = trace["speed"].to_numpy(dtype=float) if speed is None else np.asarray(speed, dtype=float)
    if target == "yaw_rate":
        cols = [steer, steer * speed, steer, speed, trace["yaw_rate"].to_numpy(dtype=float), np.full(n, np.nan)]
    else:
        gear = trace["gear"].to_numpy(dtype=float) if "gear" in trace.columns else np.full(n, np.nan)
        if command == TORQUE_COMMAND:
            a, b = trace[TORQUE_COMMAND].to_numpy(dtype=float), np.zeros(n)
        else:
            a, b = trace["throttle"].to_numpy(dtype=float), trace["brake"].to_numpy(dtype=float)
        cols = [a, b, steer, speed, trace["accel"].to_numpy(dtype=float), gear]
    return np.ascontiguousarray(np.column_stack(cols))


def _resets(trace: pd.DataFrame, dt: float, max_gap: float) -> np.ndarray:
    t = trace["t"].to_numpy(dtype=float)
    r = np.ones(len(t), dtype=bool)
    r[1:] = np.diff(t) > max_gap
    return r


def _rows(trace: pd.DataFrame, dt: float, model_bins, n_gears, max_gap, target="accel", command="pedals"):
    """Features, targets and the usable rows of one attack-free trace."""
    samples = response_samples(trace, target, command)
    phi, ok = trace_features(model_bins, n_gears, samples[:, [0, 1, 2, 3, 5]], _resets(trace, dt, max_gap))
    use = ok & usable_rows(trace) & np.isfinite(samples[:, 4])
    seg = segments(trace, dt)
    warm = int(round(WARMUP_S / dt))
    start = np.r_[True, seg[1:] != seg[:-1]]
    since = np.arange(len(seg)) - np.maximum.accumulate(np.where(start, np.arange(len(seg)), 0))
    use &= since >= warm
    return phi, samples[:, 4], use


def fit_response(traces: list[pd.DataFrame], dt: float, max_gap: float, config: ResponseConfig,
                 rng: np.random.Generator, use_gear: bool, target: str = "accel",
                 command: str = "pedals") -> ResponseModel:
    """Fit the mean and scale networks on attack-free ``traces`` (module docstring); ``target`` and
    ``command`` as in :func:`response_samples`."""
    bins = bin_samples(dt)
    n_gears = 0
    if use_gear:
        top = max(np.nanmax(tr["gear"].to_numpy(dtype=float)) for tr in traces)
        n_gears = int(min(max(top, 0) + 2, MAX_GEARS))  # 0 .. top, and one slot beyond
    parts = [_rows(tr, dt, bins, n_gears, max_gap, target, command) for tr in traces]
    tr_x, tr_y, va_x, va_y = [], [], [], []
    for phi, a, use in parts:
        idx = np.flatnonzero(use)
        cut = int(0.8 * len(idx))
        tr_x.append(phi[idx[:cut]]); tr_y.append(a[idx[:cut]])
        va_x.append(phi[idx[cut:]]); va_y.append(a[idx[cut:]])
    x, y = np.vstack(tr_x), np.concatenate(tr_y)
    xv, yv = np.vstack(va_x), np.concatenate(va_y)
    if len(x) < 200:
        raise ValueError(f"only {len(x)} usable samples for the response model")
    lo, hi = x.min(axis=0), x.max(axis=0)
    mu, sd = x.mean(axis=0), x.std(axis=0)
    sd = np.where(sd > 1e-9, sd, 1.0)
    ym, ys = float(y.mean()), float(y.std()) or 1.0
    zx, zv = (np.clip(x, lo, hi) - mu) / sd, (np.clip(xv, lo, hi) - mu) / sd
    mean_fit = fit_net(zx, (y - ym) / ys, zv, (yv - ym) / ys, config.hidden, rng, max_epochs=config.max_epochs)
    y_lo, y_hi = float(min(y.min(), yv.min())), float(max(y.max(), yv.max()))

    def predict(theta, z):
        return np.clip(net_predict(theta, mean_fit.n_in, mean_fit.hidden, z) * ys + ym, y_lo, y_hi)

    e = y - predict(mean_fit.theta, zx)
    ev = yv - predict(mean_fit.theta, zv)
    e = _out_of_fold(e, zx, y, zv, yv, [len(a) for a in tr_y], ym, ys, predict, config, rng)
    eps = 0.1 * float(np.median(np.abs(e))) + 1e-6
    hs = max(config.hidden // 2, 2)
    scale_fit = fit_net(zx, np.log(np.abs(e) + eps), zv, np.log(np.abs(ev) + eps), hs, rng,
                        max_epochs=config.max_epochs)
    s_hat = np.exp(net_predict(scale_fit.theta, scale_fit.n_in, scale_fit.hidden, zx))
    c = float(np.median(np.abs(e) / s_hat)) / 0.6745
    # the scale network may extrapolate to tiny values outside the training envelope: never below
    # half the typical scale (a robust standard deviation of the residuals)
    floor = 0.5 * float(np.median(np.abs(e))) / 0.6745
    return ResponseModel(bins, n_gears, lo, hi, mu, sd, mean_fit.theta, mean_fit.hidden, scale_fit.theta,
                         scale_fit.hidden, np.array([ym, ys, c, floor, y_lo, y_hi]), command)


def _out_of_fold(e, zx, y, zv, yv, lengths, ym, ys, predict, config: ResponseConfig, rng) -> np.ndarray:
    """The residuals ``e`` of the training rows, each replaced by that of a mean network fitted without it.

    The rows of each drive (``lengths``, in order) are cut into :data:`SCALE_FOLDS` consecutive parts;
    fold :math:`k` is every drive's :math:`k`-th part, predicted by a network fitted on the other folds
    (early stopping on the common validation rows ``zv``, ``yv``).  The scale network then learns the
    error of a model on driving it has not seen: the fitted network's own residuals are smallest exactly
    where it overfits (few samples, a regime of its own), and there a new drive raised false alarms
    (docs/results.md, "Round 7")."""
    fold = np.concatenate([np.arange(n) * SCALE_FOLDS // max(n, 1) for n in lengths])
    out = np.array(e, dtype=np.float64, copy=True)
    for k in range(SCALE_FOLDS):
        fit_on, held = fold != k, fold == k
        if fit_on.sum() < 100 or not held.any():
            continue  # too few rows to refit: those keep the fitted network's residuals
        f = fit_net(zx[fit_on], (y[fit_on] - ym) / ys, zv, (yv - ym) / ys, config.hidden, rng,
                    max_epochs=min(config.max_epochs, FOLD_EPOCHS))
        out[held] = y[held] - predict(f.theta, zx[held])
    return out


class ResponseRunner:
    """The response test's state for one stream (or one trace): batch :meth:`run`, streaming :meth:`step`."""

    def __init__(self, model: ResponseModel, config: ResponseConfig, threshold: float, dt: float,
                 one_sided: bool = False, restart: bool = False, blocked: float | None = None, bank=BANK,
                 weak: float = np.inf):
        """``blocked``: the blocked-command test's threshold (:mod:`vids.detect.blocked`; inf: its
        statistic only, for calibration; None: no such test, as for the lateral one); ``bank``: its
        hypotheses; ``weak``: the threshold of its weak group (inf: the statistic only, or none)."""
        self.model = model
        self.cfg = response_config(config.drift, config.tau, config.gate, threshold, dt, one_sided=one_sided,
                                   restart=restart)
        self.gcfg = blocked_config(np.inf if blocked is None else blocked, dt, enabled=blocked is not None, bank=bank,
                                   weak_threshold=weak)
        m = model
        d = m.n_in
        # the networks' first layers input-major (vids.model.net.net_forward_t: the same outputs, vectorised)
        theta_mean = input_major(m.theta_mean, d, m.hidden_mean)
        theta_scale = input_major(m.theta_scale, d, m.hidden_scale)
        self._fixed = (m.bins, m.n_gears, m.low, m.high, m.mean, m.scale, theta_mean, m.hidden_mean,
                       theta_scale, m.hidden_scale, m.target, self.cfg, self.gcfg)
        # streaming: the state's parts are views of one flat array, the model's constants one more
        # (vids.detect.response.response_step_flat: fewer arguments for numba to type on every sample)
        sizes = (2, STATE_SIZE, d, scratch_size(d, max(m.hidden_mean, m.hidden_scale)), BLOCKED_STATE, OUT_SIZE)
        parts = (m.low, m.high, m.mean, m.scale, theta_mean, theta_scale, m.target, self.cfg, self.gcfg)
        self._model = np.ascontiguousarray(np.concatenate([np.asarray(p, dtype=np.float64) for p in parts]))
        self._layout = flat_layout(m.n_gears, m.hidden_mean, m.hidden_scale, sizes, [len(p) for p in parts])
        self._bins = np.ascontiguousarray(m.bins, dtype=np.float64)
        self._flat = np.zeros(sum(sizes))
        bounds = self._layout[3:10]
        (self.head_count, self.state, self.phi, self.scratch, self.blocked_state, self.out) = (
            self._flat[a:b] for a, b in zip(bounds[:-1], bounds[1:]))
        self.reset()

    def reset(self) -> None:
        self.ring = self.model.new_state()[0]
        self._flat[:] = 0.0
        self.blocked_state[-1] = 1e9

    def run(self, samples: np.ndarray, resets: np.ndarray, pauses: np.ndarray | None = None) -> np.ndarray:
        """``(n, 9)``: ``e, sigma, z, p, alarm, G, blocked alarm, G weak, weak alarm`` per row of ``(n, 6)``
        samples; where ``pauses`` the test abstains (:func:`vids.detect.response.response_step`)."""
        out = np.empty((len(samples), OUT_SIZE))
        pauses = np.zeros(len(samples), dtype=np.bool_) if pauses is None else pauses
        response_run(self.ring, self.head_count, self.state, self.phi, self.scratch, *self._fixed,
                     self.blocked_state, np.ascontiguousarray(samples, dtype=np.float64),
                     np.ascontiguousarray(resets, dtype=np.bool_), np.ascontiguousarray(pauses, dtype=np.bool_), out)
        return out

    def step(self, throttle, brake, steer, speed, accel, gear, reset, pause: bool = False) -> np.ndarray:
        response_step_flat(self.ring, self._bins, self._flat, self._model, self._layout, throttle, brake, steer,
                           speed, accel, gear, reset, pause)
        return self.out


def _statistics(model: ResponseModel, config: ResponseConfig, traces, dt: float, max_gap: float,
                one_sided: bool = False, target: str = "accel", columns=(3,)):
    """Per output column of the runner (3: the Page statistic; 5 and 7: the blocked-command bank's groups), its
    values per attack-free segment after the warm-up (thresholds inf: no cap), from one run."""
    out = [[] for _ in columns]
    bank = any(c in (5, 7) for c in columns)
    warm = int(round(WARMUP_S / dt))
    for tr in traces:
        ok = usable_rows(tr)
        seg = segments(tr, dt)
        for s in np.unique(seg[ok]):
            rows = np.flatnonzero(seg == s)
            if len(rows) <= warm + 1:
                continue
            piece = tr.iloc[rows]
            runner = ResponseRunner(model, config, np.inf, dt, one_sided, blocked=np.inf if bank else None)
            res = runner.run(response_samples(piece, target, model.command), _resets(piece, dt, max_gap))
            for values, c in zip(out, columns):
                values.append(res[warm:, c])
    return out


def bank_statistics(model: ResponseModel, config: ResponseConfig, traces, dt: float, max_gap: float,
                    one_sided: bool = False) -> tuple[list, list]:
    """The blocked-command bank's two statistics, the blocked group's and the weak group's
    (:mod:`vids.detect.blocked`), per attack-free segment of ``traces``: the input of :func:`calibrate_blocked`."""
    blocked, weak = _statistics(model, config, traces, dt, max_gap, one_sided, columns=(5, 7))
    return blocked, weak


def calibrate_blocked(pieces, dt: float, target: float, headroom: float) -> tuple[float, dict]:
    """A threshold of the blocked-command bank (one group's ``pieces`` of :func:`bank_statistics`): the
    false-alarms-per-hour rule on the attack-free drives, times ``headroom`` (the cross-fitted calibration
    may raise it), and never below :func:`lorden_threshold`."""
    own = calibrate_false_alarms_per_hour(pieces, dt, target)
    floor = lorden_threshold(dt, target)
    h = max(headroom * own.threshold, floor)
    return float(h), {"own": own.to_dict(), "headroom": headroom, "floor": floor, "threshold": float(h)}


def lorden_threshold(dt: float, false_alarms_per_hour: float) -> float:
    """The least threshold (in nats) of a CUSUM of log-likelihood ratios for ``false_alarms_per_hour``:
    :math:`h = \\ln(\\text{samples per hour} / \\text{target})`, so that the mean time between false
    alarms, at least :math:`e^h` samples for exact likelihoods (Lorden 1971), is an hour over the target.

    The blocked-command statistic is zero almost everywhere (its evidence needs a command and speed),
    so half an hour of calibration holds only a handful of excursions, and the rule can land just above
    the largest of them (docs/results.md, "Round 6").

    >>> round(lorden_threshold(0.05, 1.0), 2)
    11.18
    """
    return float(np.log(3600.0 / (dt * false_alarms_per_hour)))


def response_floor(dt: float, false_alarms_per_hour: float, drift: float) -> float:
    """The least threshold of the response test's sums :math:`\\sum (z_k - \\nu)`: Lorden's bound
    (:func:`lorden_threshold`) for a shift of :math:`\\delta = 2 \\nu` standard deviations, whose
    log-likelihood ratio per sample is :math:`\\delta (z_k - \\nu)`, so :math:`h \\ge \\ln(N / F) / (2 \\nu)`.

    The own calibration sees the training drives' residuals with a scale learned out of fold
    (:func:`_out_of_fold`), which reads them small; with drives too short to cross-fit, that is all it
    has (docs/results.md, "Round 7").

    >>> round(response_floor(0.05, 1.0, 1.0), 2)
    5.59
    """
    return lorden_threshold(dt, false_alarms_per_hour) / (2.0 * drift)


def calibrate_response(model: ResponseModel, config: ResponseConfig, traces, dt: float, max_gap: float,
                       target: float, rng: np.random.Generator, use_gear: bool,
                       one_sided: bool = False, signal: str = "accel") -> tuple[float, dict]:
    """Threshold ``h`` and the calibration record (module docstring), never below :func:`response_floor`."""
    [pieces] = _statistics(model, config, traces, dt, max_gap, one_sided, signal)
    own = calibrate_false_alarms_per_hour(pieces, dt, target)
    floor = response_floor(dt, target, config.drift)
    h = max(config.headroom * own.threshold, floor)
    record = {"own": own.to_dict(), "headroom": config.headroom, "floor": floor}
    halves = [(tr.iloc[: len(tr) // 2].reset_index(drop=True), tr.iloc[len(tr) // 2:].reset_index(drop=True))
              for tr in traces if len(tr) >= 4 * int(round(60.0 / dt))]
    if config.cross_fit and halves:
        held = []
        quick = replace(config, max_epochs=min(config.max_epochs, FOLD_EPOCHS))
        for fit_on, test_on in ((0, 1), (1, 0)):
            try:
                fold = fit_response([p[fit_on] for p in halves], dt, max_gap, quick, rng, use_gear, signal,
                                    model.command)
            except ValueError:
                held = []
                break
            held += _statistics(fold, config, [p[test_on] for p in halves], dt, max_gap, one_sided, signal)[0]
        if held:
            cross = calibrate_false_alarms_per_hour(held, dt, target)
            record["cross_fit"] = cross.to_dict()
            h = max(h, cross.threshold)
    record["threshold"] = float(h)
    return float(h), record
