"""``vids.train``: fit both methods' dynamics and calibrate their thresholds.

Steps (paper "Data Preprocessing" and "Parameters", plus what the paper leaves open):

1. Read/validate the traces; they must share one sample rate; the 50 ms lead in
   samples follows from it (:func:`vids.model.features.lead_steps`).
2. Keep attack-free, complete, non-outlier samples and cut them into contiguous
   segments; split each segment chronologically 80/20 (train/validation).
3. MLP 5-20-1 on the training pairs, early stopping on the validation pairs
   (:func:`vids.model.mlp.fit_mlp`); yaw model and physics model by least squares
   on the training pairs.
4. Noise: ``R`` from second differences, ``Q`` per method from one-step model
   errors (:mod:`vids.estimate.noise`); ``P0 = R``.
5. Thresholds: each method's kernel runs over every attack-free segment (with its
   default adaptation and gating); ``s1``/``s2`` after the first second of each
   segment (``calibration_data="all"``, the default) or on its validation part
   only (last 20 %, ``"held_out"``) calibrate ``t1`` for the target false alarms
   per hour (default 1), or for a per-sample ``false_alarm_rate`` when one is
   given (:mod:`vids.detect.calibrate`); the rule and its inputs go into
   ``model.training["calibration"]``.  All the data, because the 1-per-hour
   tail needs every excursion it can get, and the residuals of the 141-weight
   MLP on its own training rows are no smaller than on held-out rows
   (docs/results.md, "Evidence moved out of the code"; docs/performance.md).

Settings come from a profile (:mod:`vids.pipeline.profiles`: ``"paper"``, the
default, or ``"robust"``) with the keywords given to :func:`train` on top.
"""

from __future__ import annotations

import os
import sys
from dataclasses import fields, replace

import numpy as np
import pandas as pd

from vids.detect.calibrate import calibrate
from vids.detect.joint import LEVEL as JOINT_LEVEL
from vids.errors import InputError, SpecError
from vids.estimate.gating import GatingConfig
from vids.estimate.noise import measurement_covariance, process_covariance
from vids.estimate.sigma import MerwePoints
from vids.model.adapt import AdaptConfig
from vids.model.coverage import coverage
from vids.model.features import (
    Normaliser, Pairs, chronological_split, lead_steps, seconds_to_samples, segments, supervised_pairs, usable_rows,
)
from vids.model.inputs import I_ACCEL, I_SPEED, I_STEER, I_YAW
from vids.model.mlp import MlpConfig, fit_mlp, predict
from vids.model.physics import PhysicsModel
from vids.model.yaw import YawModel
from vids.pipeline import kernel as K
from vids.pipeline.alarms import ALARM_TESTS
from vids.pipeline.model import MAX_GAP_S, DetectorConfig, MethodFit, Model, run_trace, settings_problem
from vids.pipeline.profiles import DEFAULT_PROFILE, profile_settings
from vids.pipeline.rate import decimate, decimation
from vids.pipeline.readings import with_reading_tests
from vids.pipeline.registry import METHODS
from vids.pipeline.response import ResponseConfig
from vids.pipeline.responsetests import with_response_tests

MIN_TRAIN_PAIRS = 200
#: training rows must vary at least this much (std of speed m/s, of accel m/s^2): a parked car
#: gives thresholds ~0, so every later sample would alarm
MIN_SPEED_STD, MIN_ACCEL_STD = 0.1, 0.01
#: seconds at the start of each segment left out of the calibration (the filter settling from P0)
WARMUP_S = 1.0
#: keyword -> (config group, field) accepted by :func:`train`
_KEYS = {
    "epochs": ("mlp", "max_epochs"), "max_epochs": ("mlp", "max_epochs"), "hidden": ("mlp", "hidden"),
    "learning_rate": ("mlp", "learning_rate"), "batch_size": ("mlp", "batch_size"),
    "patience": ("mlp", "patience"),
    "window": ("detector", "window"), "gamma": ("detector", "gamma"), "w1": ("detector", "w1"),
    "w2": ("detector", "w2"), "false_alarm_rate": ("detector", "false_alarm_rate"),
    "false_alarms_per_hour": ("detector", "false_alarms_per_hour"),
    "calibration_data": ("detector", "calibration_data"),
    "gate": ("gating", "gate"), "gate_release": ("gating", "release"),
    "adapt": ("adapt", "enabled"), "adapt_learning_rate": ("adapt", "learning_rate"),
    "s_rate": ("adapt", "s_rate"), "grad_clip": ("adapt", "grad_clip"),
    "alpha": ("points", "alpha"), "beta": ("points", "beta"), "kappa": ("points", "kappa"),
    "max_gap": ("max_gap", None), "window_s": ("window_s", None), "cross_calibrate": ("cross_calibrate", None),
    "cross_folds": ("cross_calibrate", None),
    "response": ("response", "enabled"), "response_drift": ("response", "drift"),
    "response_tau": ("response", "tau"), "response_gate": ("response", "gate"),
    "response_headroom": ("response", "headroom"), "response_hidden": ("response", "hidden"),
    "response_epochs": ("response", "max_epochs"), "response_cross_fit": ("response", "cross_fit"),
    "kinematic": ("kinematic", None), "kinematic_headroom": ("kinematic", None), "lateral": ("kinematic", None),
    "stuck": ("kinematic", None), "automatic": ("kinematic", None),
    "standstill": ("kinematic", None), "response_gear": ("kinematic", None),
    "unseen_brake": ("kinematic", None), "native_max_hz": ("kinematic", None),
    "blocked": ("kinematic", None), "coverage_abstain": ("kinematic", None), "joint": ("kinematic", None),
    **{name: ("kinematic", None) for name in ALARM_TESTS},  # each alarm test's switch (vids.pipeline.alarms)
    **{key: ("kinematic", None) for test in ALARM_TESTS.values() for key in test.options},  # and its options
}


def _folds_problem(k) -> str | None:
    """Why ``cross_folds`` = ``k`` cannot run (None: it can, or it is not set).

    >>> _folds_problem(4) is None, _folds_problem(1)
    (True, 'cross_folds must be an integer of at least 2 (each fold model is tested on one fold), got 1')
    """
    if k is None or (isinstance(k, int) and not isinstance(k, bool) and k >= 2):
        return None
    return f"cross_folds must be an integer of at least 2 (each fold model is tested on one fold), got {k!r}"


def _configs(config: dict):
    groups = {"mlp": MlpConfig(), "detector": DetectorConfig(), "adapt": AdaptConfig(), "points": MerwePoints(3),
              "gating": GatingConfig(), "response": ResponseConfig()}
    max_gap = MAX_GAP_S
    if "window" in config and "window_s" in config:  # an explicit window in samples overrides the profile's
        config = {k: v for k, v in config.items() if k != "window_s"}
    for key, value in config.items():
        if key not in _KEYS:
            raise SpecError(f"unknown training option {key!r}; known: {', '.join(sorted(_KEYS))}")
        group, name = _KEYS[key]
        if group in ("window_s", "cross_calibrate", "kinematic"):
            continue  # converted to samples once the rate is known (_window_samples)
        if group == "max_gap":
            max_gap = float(value)
        else:
            try:
                groups[group] = replace(groups[group], **{name: value})
            except (TypeError, ValueError) as exc:
                raise SpecError(f"training option {key}: {exc}") from None
    problems = [groups["response"].problem(), _folds_problem(config.get("cross_folds"))]
    problems += [test.settings_problem(config) for test in ALARM_TESTS.values()]
    for problem in problems:
        if problem:
            raise SpecError(f"training option: {problem}")
    d = groups["detector"]
    if int(d.window) < 2:
        raise SpecError(f"window must be at least 2 samples (the variance s2 of one sample is 0, so "
                        f"s2 > gamma t1 never holds), got {d.window}")
    try:
        problem = settings_problem(int(d.window), groups["adapt"], groups["points"])
    except TypeError as exc:
        raise SpecError(f"training option: {exc}") from None
    if problem:
        raise SpecError(problem)
    if d.false_alarm_rate is not None and not 0.0 <= float(d.false_alarm_rate) < 1.0:
        raise SpecError(f"false-alarm rate must be in [0, 1), got {d.false_alarm_rate}")
    if d.calibration_data not in ("all", "held_out"):
        raise SpecError(f"calibration_data must be 'all' or 'held_out', got {d.calibration_data!r}")
    if not float(d.false_alarms_per_hour) > 0:
        raise SpecError(f"false alarms per hour must be positive, got {d.false_alarms_per_hour}")
    g = groups["gating"]
    gates, release = g.gates(), g.releases()
    if not np.all(gates >= 0):
        raise SpecError(f"gate must be >= 0 standard deviations (0: off), got {g.gate}")
    if not np.all(release > 0):
        raise SpecError(f"gate_release must be positive (seconds), got {g.release}")
    if int(groups["mlp"].max_epochs) < 1:
        raise SpecError(f"epochs must be at least 1, got {groups['mlp'].max_epochs}")
    if not float(d.gamma) >= 0:
        raise SpecError(f"gamma must be >= 0, got {d.gamma}")
    if not max_gap > 0:
        raise SpecError(f"max_gap must be positive, got {max_gap}")
    return groups, max_gap


def _window_samples(config: dict, dt: float):
    """The window in samples: ``window`` as given, else the profile's ``window_s`` at this rate (at least 2)."""
    if "window_s" not in config or "window" in config:
        return None
    w = config["window_s"]
    if isinstance(w, bool) or not isinstance(w, (int, float)) or not np.isfinite(w) or w <= 0:
        raise SpecError(f"window_s must be a positive number of seconds, got {w!r}")
    return seconds_to_samples(w, dt, least=2)


def _channels(loaded) -> tuple[str, ...]:
    """The optional core channels the traces share; traces that differ are an :class:`InputError`."""
    from vids.trace import ABSENT_OK

    first_name, first = loaded[0]
    channels = tuple(c for c in ABSENT_OK if c in first.columns)
    for name, tr in loaded[1:]:
        mine = tuple(c for c in ABSENT_OK if c in tr.columns)
        if mine != channels:
            odd = sorted(set(mine) ^ set(channels))[0]
            raise InputError(f"{'has' if odd in mine else 'lacks'} column {odd!r} unlike {first_name}; all training "
                             "traces need the same channels", file=name, column=odd)
    return channels


def _load(traces, progress: bool = False) -> list[tuple[str, pd.DataFrame]]:
    from vids.progress import bar_enabled, progress_bar
    from vids.trace import read_trace, validate_trace

    if isinstance(traces, (pd.DataFrame, str, os.PathLike)):
        traces = [traces]
    traces = list(traces)
    out = []
    with progress_bar(len(traces), "reading traces", bar_enabled(progress), unit="trace") as bar:
        for i, tr in enumerate(traces):
            if isinstance(tr, (str, os.PathLike)):
                out.append((str(tr), read_trace(tr)))
            else:
                out.append((f"trace {i}", validate_trace(tr, source=f"trace {i}")))
            bar.update(1)
    if not out:
        raise InputError("no training traces given")
    return out


def _native_max_hz(value) -> float | None:
    """The ``native_max_hz`` option: None (every rate runs natively) or a rate in Hz."""
    if value is None:
        return None
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not np.isfinite(value) or value <= 0:
        raise SpecError(f"training option native_max_hz must be a positive number of Hz or None, got {value!r}")
    return float(value)


def _common_interval(loaded) -> float:
    from vids.trace import sample_interval

    dts = []
    for name, tr in loaded:
        if len(tr) < 2:
            raise InputError("a training trace needs at least 2 samples", file=name)
        dts.append(sample_interval(tr))
    ref = dts[0]
    for (name, _), dt in zip(loaded, dts):
        if abs(dt / ref - 1.0) > 0.01:
            raise InputError(f"sampled every {dt:.6g} s but {loaded[0][0]} every {ref:.6g} s; "
                             "all training traces need one rate", file=name, column="t")
    return float(np.median(dts))


_STATE = [I_SPEED, I_YAW, I_ACCEL]


def _learned_errors(pairs: Pairs, theta, hidden, nz: Normaliser, yaw: YawModel, dt: float, lead: int):
    x, f = pairs.inputs, pairs.future
    a_lead = nz.untarget(predict(theta, hidden, nz.inputs(x)))
    pred = np.column_stack([
        x[:, I_SPEED] + dt * x[:, I_ACCEL],
        yaw.predict(x[:, I_YAW], x[:, I_SPEED], x[:, I_STEER]),
        x[:, I_ACCEL] + (a_lead - x[:, I_ACCEL]) / lead,
    ])
    return f[:, _STATE] - pred


def _physics_errors(pairs: Pairs, throttle, brake, phys: PhysicsModel, dt: float):
    x, f = pairs.inputs, pairs.future
    pred = np.column_stack([x[:, I_SPEED] + dt * x[:, I_ACCEL], x[:, I_YAW], phys.predict_accel(throttle, brake)])
    return f[:, _STATE] - pred


def train(traces, seed: int = 0, progress: bool = False, profile: str = DEFAULT_PROFILE, **config) -> Model:
    """Fit a :class:`~vids.pipeline.model.Model` on attack-free driving.

    Parameters
    ----------
    traces : DataFrame, path, or iterable of them
        Training drives; rows with ``attack == 1`` are left out.
    seed : int
        Seeds the MLP's initial weights and minibatch order (deterministic).
    progress : bool
        Print progress to stderr.
    profile : {"paper", "robust"}
        Settings profile (:mod:`vids.pipeline.profiles`); ``config`` overrides it.
    **config
        ``epochs``, ``hidden``, ``learning_rate``, ``batch_size``, ``patience``
        (MLP); ``window``, ``gamma``, ``w1``, ``w2`` (window CUSUM);
        ``false_alarms_per_hour`` (calibration target, default 1) or
        ``false_alarm_rate`` (per sample, replaces it), ``calibration_data``
        (``"all"`` attack-free samples, default, or ``"held_out"``); ``adapt``,
        ``adapt_learning_rate``, ``s_rate``, ``grad_clip`` (online adaptation);
        ``gate`` (innovation gate in standard deviations, 0 = off),
        ``gate_release`` (seconds); ``page_drift`` (the Page CUSUM's drift on the
        weighted residual, 0 = off; :mod:`vids.detect.page`), ``page_weights``, ``page_headroom``; ``alpha``, ``beta``, ``kappa`` (sigma
        points); ``max_gap`` (seconds).

    Examples
    --------
    >>> import vids
    >>> model = vids.train(vids.simulate(duration=60.0, seed=1), epochs=5)  # doctest: +SKIP
    """
    from vids.trace import complete_channels

    settings = profile_settings(profile, **config)
    groups, max_gap = _configs(settings)
    say = (lambda msg: print(msg, file=sys.stderr, flush=True)) if progress else (lambda msg: None)
    loaded = _load(traces, progress)
    dt = _common_interval(loaded)
    lead_steps(dt, source=loaded[0][0])  # the traces' own rate must be one vids supports
    m = decimation(dt, _native_max_hz(settings.get("native_max_hz")))
    if m > 1:  # the detector runs on every m-th sample (vids.pipeline.rate), in training as in detection
        loaded = [(name, decimate(tr, m)) for name, tr in loaded]
        say(f"traces at {1 / dt:.4g} Hz: the detector runs on one sample in {m} ({1 / (m * dt):.4g} Hz)")
        dt = float(np.round(m * dt, 9))
    lead = lead_steps(dt, source=loaded[0][0])
    channels = _channels(loaded)
    loaded = [(name, complete_channels(tr)) for name, tr in loaded]
    window = _window_samples(settings, dt)
    if window is not None:
        groups["detector"] = replace(groups["detector"], window=window)
    mlp_cfg, det_cfg, adapt_cfg, points = groups["mlp"], groups["detector"], groups["adapt"], groups["points"]

    pairs, one_step, cmds, pieces = [], [], [], [[], [], []]
    for name, tr in loaded:
        p = supervised_pairs(tr, dt, lead)
        p1 = p if lead == 1 else supervised_pairs(tr, dt, 1)
        pairs.append(p)
        one_step.append(p1)
        cmds.append(tr[["throttle", "brake"]].to_numpy(dtype=float)[p1.rows])
        ok = usable_rows(tr)
        seg = segments(tr, dt)
        for s in np.unique(seg[ok]):
            rows = np.flatnonzero(ok & (seg == s))
            for j, col in enumerate(("speed", "yaw_rate", "accel")):
                pieces[j].append(tr[col].to_numpy(dtype=float)[rows])
    cover = coverage([tr for _, tr in loaded], dt, ("throttle", "brake") if "brake" in channels else ("throttle",))
    masks = [chronological_split(p) for p in pairs]
    masks1 = [chronological_split(p) for p in one_step]
    train_pairs = Pairs.concat([p.select(m) for p, m in zip(pairs, masks)])
    val_pairs = Pairs.concat([p.select(~m) for p, m in zip(pairs, masks)])
    if len(train_pairs.rows) < MIN_TRAIN_PAIRS:
        raise InputError(f"only {len(train_pairs.rows)} usable attack-free training samples "
                         f"(need at least {MIN_TRAIN_PAIRS}); give longer or more traces",
                         file=loaded[0][0] if len(loaded) == 1 else None)
    speed_all, accel_all = np.concatenate(pieces[0]), np.concatenate(pieces[2])
    if np.std(speed_all) < MIN_SPEED_STD or np.std(accel_all) < MIN_ACCEL_STD:
        raise InputError(f"the usable training rows barely vary (std of speed {np.std(speed_all):.3g} m/s, of "
                         f"accel {np.std(accel_all):.3g} m/s^2; need at least {MIN_SPEED_STD} and {MIN_ACCEL_STD}): "
                         "a parked or constant-speed car cannot teach the detector; give real driving",
                         file=loaded[0][0] if len(loaded) == 1 else None)
    say(f"training on {len(train_pairs.rows)} samples, validating on {len(val_pairs.rows)} "
        f"({1 / dt:.4g} Hz, lead {lead} sample(s))")

    nz = Normaliser.fit(train_pairs.inputs, train_pairs.targets)
    fit = fit_mlp(nz.inputs(train_pairs.inputs), nz.target(train_pairs.targets),
                  nz.inputs(val_pairs.inputs), nz.target(val_pairs.targets),
                  np.random.default_rng(seed), mlp_cfg)
    rep = fit.report
    say(f"MLP: {'early stopping' if rep.stopped_early else 'epoch cap'} after {rep.epochs_run} epochs "
        f"(best epoch {rep.best_epoch}, validation MSE {rep.val_loss:.4g} normalised) in {rep.seconds:.1f} s")

    tr1 = Pairs.concat([p.select(m) for p, m in zip(one_step, masks1)])
    cm1 = np.concatenate([c[m] for c, m in zip(cmds, masks1)])
    yaw = YawModel.fit(tr1.inputs[:, I_SPEED], tr1.inputs[:, I_STEER], tr1.inputs[:, I_YAW], tr1.future[:, I_YAW])
    phys = PhysicsModel.fit(cm1[:, 0], cm1[:, 1], tr1.future[:, I_ACCEL])
    R = measurement_covariance(pieces)
    q_ukf = process_covariance(_learned_errors(tr1, fit.theta, fit.hidden, nz, yaw, dt, lead), R, dt, yaw.alpha)
    q_kf = process_covariance(_physics_errors(tr1, cm1[:, 0], cm1[:, 1], phys, dt), R, dt, 1.0)
    methods = {"ukf-mlp": MethodFit(q_ukf, R, R.copy(), np.inf), "kf-physics": MethodFit(q_kf, R, R.copy(), np.inf)}
    model = Model(dt, lead, fit.theta, fit.hidden, nz, yaw, phys, methods, det_cfg, adapt_cfg, points, max_gap,
                  gating=groups["gating"], profile=str(profile), channels=channels, decimation=m)

    thresholds, calibration, kernel_runs = {}, {}, {}
    for method in METHODS:
        runs, piece_traces = _calibration_runs(model, method, loaded, pairs, masks, dt, det_cfg.calibration_data)
        s1, s2 = [out[keep, K.O_S1] for out, keep in runs], [out[keep, K.O_S2] for out, keep in runs]
        cal = calibrate(s1, s2, det_cfg.gamma, dt, det_cfg.false_alarms_per_hour, det_cfg.false_alarm_rate)
        thresholds[method] = cal.threshold
        calibration[method] = cal.to_dict()
        kernel_runs[method] = runs  # the alarm tests calibrated on the same kernel runs (Page) take them
    model = with_response_tests(model, loaded, dt, max_gap, channels, groups["response"], det_cfg, settings,
                                calibration, seed, say)
    model = with_reading_tests(model, loaded, dt, det_cfg, settings, calibration, say, kernel_runs, piece_traces)
    calib_n = cal.samples
    target = (f"false-alarm rate {det_cfg.false_alarm_rate:g} per sample" if det_cfg.false_alarm_rate is not None
              else f"{det_cfg.false_alarms_per_hour:g} false alarm(s) per hour")
    say("calibrated thresholds t1 (%s, on %d %sattack-free samples = %.1f min): %s" % (
        target, calib_n, "held-out " if det_cfg.calibration_data == "held_out" else "", calib_n * dt / 60,
        ", ".join(f"{m} {t:.4g}" for m, t in thresholds.items())))
    training = {
        "seed": int(seed), "samples": int(len(train_pairs.rows)), "validation_samples": int(len(val_pairs.rows)),
        "traces": [name for name, _ in loaded], "epochs_run": rep.epochs_run, "best_epoch": rep.best_epoch,
        "stopped_early": rep.stopped_early, "train_loss": rep.train_loss, "val_loss": rep.val_loss,
        "train_seconds": rep.seconds, "calibration_samples": int(calib_n), "profile": str(profile),
        "calibration": calibration,
        "mlp_config": {f.name: getattr(mlp_cfg, f.name) for f in fields(mlp_cfg)},
        "coverage": cover.to_dict(),
    }
    model = replace(model.with_thresholds(**thresholds), training=training)
    if settings.get("coverage_abstain"):  # the pedal-based tests abstain where the models would extrapolate
        model = replace(model, coverage_gaps=cover.ranges())
    if settings.get("cross_calibrate"):
        from vids.pipeline.crosscal import FOLDS, cross_calibrated

        fold_config = {**config, "cross_calibrate": False, "response_cross_fit": False}
        model = cross_calibrated(model, loaded, lambda trs: train(trs, seed, False, profile, **fold_config), say,
                                 k=settings.get("cross_folds", FOLDS))
    # on the final thresholds (vids.detect.joint); both models' tests must be there, or its statistic is always 0
    if settings.get("joint") and model.response is not None and np.isfinite(model.page_threshold()):
        model = replace(model, joint_level=JOINT_LEVEL)
        say(f"joint test: the Page and command-response tests past {JOINT_LEVEL:g} of their thresholds at once")
    return model


def _calibration_runs(model: Model, method: str, loaded, pairs, masks, dt, data: str):
    """``(out, keep)`` per attack-free segment: the kernel run over it and the samples the calibration counts,
    and the segments' traces (the same for every method).

    ``data="all"``: every sample after the first :data:`WARMUP_S` of the segment;
    ``"held_out"``: the validation rows (the segment's last 20 %) only.  One piece per segment: excursions
    never run across segments."""
    cfg, mats = model.kernel_config(method, threshold=0.0)
    warmup = max(int(round(WARMUP_S / dt)), model.detector.window)
    runs, traces = [], []
    for (name, tr), p, m in zip(loaded, pairs, masks):
        seg = segments(tr, dt)
        for s in np.unique(p.segment):
            rows = np.flatnonzero(seg == s)
            val_rows = p.rows[(p.segment == s) & ~m]
            if len(val_rows) == 0:
                continue
            out = run_trace(model.new_state(), cfg, mats, tr.iloc[rows])
            keep = rows >= val_rows.min() if data == "held_out" else np.arange(len(rows)) >= warmup
            if keep.any():
                runs.append((out, keep))
                traces.append(tr.iloc[rows])
    if not runs:
        raise InputError("no attack-free samples to calibrate the thresholds on")
    return runs, traces
