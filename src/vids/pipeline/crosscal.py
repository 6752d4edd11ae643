"""Cross-fitted calibration: thresholds that hold on drives the model has not seen.

A model looks better on the drives it was fitted on than on new ones, so a
threshold calibrated on its own training drives is optimistic: on the TUM i3
drives the robust profile's own calibration for 1 false alarm per hour gave
tens per hour on held-out trips (docs/real-data.md).  Cross-fitting removes the
optimism: the training drives are split into :data:`FOLDS` folds (whole drives dealt out in turn when there
are six or more; otherwise the consecutive parts of every drive, :func:`folds`), a model is trained on the other
folds of each *with the same settings* and its test statistics are computed on that fold, and every
threshold (the window test's ``t1``, the response tests' ``h``, and those of the alarm tests that say how:
the Page test's ``h``, :mod:`vids.pipeline.alarms`) is calibrated by the same false-alarms-per-hour rule on those held-out
statistics: every training sample is held out once.  The final model, trained on everything, keeps for each
test the larger of its own and the held-out threshold (with folds of parts of drives, the latter
counted up to :data:`MAX_RAISE` times the former); both calibrations are recorded in
``model.training["calibration"]``.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from vids.detect.calibrate import calibrate
from vids.detect.cusum import alarm_margin
from vids.model.features import attack_free_pieces
from vids.pipeline.alarms import active

#: a held-out threshold counts up to this multiple of the model's own: a fold model trained on parts of the
#: drives can extrapolate wildly on the part it did not see (a learned response far outside its envelope), which
#: says more about the fold than about the final model
MAX_RAISE = 3.0
#: seconds after each segment's start left out (the filter settling)
WARMUP_S = 1.0
#: from this many training drives on, folds are whole drives (else: parts of every drive)
MIN_DRIVES_TO_ALTERNATE = 6
#: the shortest fold worth fitting (seconds of driving)
MIN_FOLD_S = 300.0
#: how many folds by default (``vids train``'s setting ``cross_folds``).  Four (each fold model sees three
#: quarters of the data, not half) found 1.2 percentage points more of the actuator DoS pulses on thirty new cars
#: and doubled their false alarms (6 -> 13 in 30 h; docs/results.md, "Round 18"): two stays
FOLDS = 2


def folds(loaded, dt: float, k: int = FOLDS):
    """Up to ``k`` (fit, test) folds of ``(name, trace)`` pairs, or [] when there is too little data.

    Each test fold holds at least :data:`MIN_FOLD_S` of driving (fewer folds where the data is short; two at
    least).  With :data:`MIN_DRIVES_TO_ALTERNATE` drives or more, whole drives, dealt out in turn; otherwise
    the ``k`` consecutive parts of every drive, so that each fold holds every kind of driving the training has
    (four drives of four road types split by drive would test each fold on roads it never saw).  The more
    folds, the more of the data each fold model sees, and the closer its held-out statistics are to the final
    model's on new drives (the bias of ``k``-fold cross-validation falls with ``k``: Hastie, Tibshirani &
    Friedman, *The Elements of Statistical Learning*, 2nd ed., 7.10.1).

    >>> import pandas as pd
    >>> drives = [(f"d{i}", pd.DataFrame({"t": np.arange(6000) * 0.05})) for i in range(4)]
    >>> fit, test = folds(drives, 0.05, k=2)[0]
    >>> [name for name, _ in fit], len(test[0][1])
    (['d0[part 1/2]', 'd1[part 1/2]', 'd2[part 1/2]', 'd3[part 1/2]'], 3000)
    >>> len(folds(drives, 0.05, k=4)), len(folds(drives, 0.05, k=8))  # 1200 s in all: four of 300 s at most
    (4, 4)
    >>> folds(drives[:1], 0.05, k=4)  # 300 s: too little for two folds
    []
    """
    whole = len(loaded) >= MIN_DRIVES_TO_ALTERNATE
    k = min(int(k), int(sum(len(tr) for _, tr in loaded) * dt // MIN_FOLD_S), len(loaded) if whole else int(k))
    if k < 2:
        return []
    if whole:
        parts = [loaded[j::k] for j in range(k)]
    else:
        parts = [[] for _ in range(k)]
        for name, tr in loaded:
            edges = np.linspace(0, len(tr), k + 1).round().astype(int)
            for j in range(k):
                parts[j].append((f"{name}[part {j + 1}/{k}]", tr.iloc[edges[j]:edges[j + 1]].reset_index(drop=True)))
    if min(sum(len(t) for _, t in f) for f in parts) * dt < MIN_FOLD_S:
        return []
    order = [(j + 1) % k for j in range(k)]  # k = 2: (first, second), (second, first), as before k was a setting
    return [([p for i, part in enumerate(parts) if i != j for p in part], parts[j]) for j in order]


def _pieces(trace, dt):
    """Row ranges of the attack-free, complete segments of a trace, and the warm-up left out of each."""
    warm = int(round(WARMUP_S / dt))
    for rows in attack_free_pieces(trace, dt, warm):
        yield rows, warm


def held_out_statistics(sub, tests, dt: float):
    """Per method: window margins, Page and response statistics of ``sub`` on the ``tests`` drives."""
    from vids.pipeline.registry import METHODS
    from vids.pipeline.response import ResponseRunner, _resets, response_samples

    # per method: statistic -> pieces; an alarm test's under "alarm/<name>"
    stats = {m: {"window": [], "response": [], "lateral": [], "blocked": [], "weak": []} for m in METHODS}
    for _, tr in tests:
        for rows, warm in _pieces(tr, dt):
            piece = tr.iloc[rows].reset_index(drop=True)
            for method in METHODS:
                v = sub.detect(piece, method=method)
                s = stats[method]
                s["window"].append(alarm_margin(v["s1"].to_numpy(), v["s2"].to_numpy(), sub.detector.gamma)[warm:])
                for name, test, params in active(sub, method):  # the alarm tests that are cross-fitted (Page)
                    held = test.held_out(sub, params, v, method)
                    if held is not None:
                        s.setdefault("alarm/" + name, []).append(held[warm:])
                runner = sub.response_runner(method)
                if runner is not None:
                    runner = ResponseRunner(sub.response, sub.response_config, np.inf, dt, "brake" not in sub.channels,
                                            blocked=np.inf if np.isfinite(sub.blocked_threshold) else None,
                                            bank=sub.blocked_bank, weak=np.inf)
                    res = runner.run(response_samples(piece, command=sub.response.command),
                                     _resets(piece, dt, sub.max_gap))
                    s["response"].append(res[warm:, 3])
                    if np.isfinite(sub.blocked_threshold):
                        s["blocked"].append(res[warm:, 5])
                    if np.isfinite(sub.weak_threshold):
                        s["weak"].append(res[warm:, 7])
                if sub.response_runner(method, lateral=True) is not None:
                    runner = ResponseRunner(sub.lateral, sub.response_config, np.inf, dt)
                    res = runner.run(response_samples(piece, "yaw_rate"), _resets(piece, dt, sub.max_gap))
                    s["lateral"].append(res[warm:, 3])
    return stats


def cross_calibrated(model, loaded, train_fold, say=lambda msg: None, k: int = FOLDS):
    """``model`` with each threshold raised to its held-out calibration (module docstring).

    ``train_fold(traces)`` trains a model with the same settings on a fold (without cross-fitting)."""
    dt = model.sample_interval
    pairs = folds(loaded, dt, k)
    # folds of whole drives are the honest test of new drives: trusted in full; folds of parts of drives
    # may extrapolate (each fold model sees only parts of every road), so their raise is capped
    raise_cap = np.inf if len(loaded) >= MIN_DRIVES_TO_ALTERNATE else MAX_RAISE
    if not pairs:
        say("cross-fitted calibration skipped: too little training driving for two folds")
        return model
    merged = None
    for fit_on, test_on in pairs:
        sub = train_fold([tr for _, tr in fit_on])
        st = held_out_statistics(sub, test_on, dt)
        if merged is None:
            merged = st
        else:
            for m in merged:
                for k, pieces in st[m].items():
                    merged[m].setdefault(k, []).extend(pieces)
    d = model.detector
    target, rate = d.false_alarms_per_hour, d.false_alarm_rate
    methods = dict(model.methods)
    record = dict(model.training.get("calibration", {}))
    for m, fit in model.methods.items():
        cal = calibrate(merged[m]["window"], [np.ones_like(x) for x in merged[m]["window"]], 0.0, dt, target, rate)
        t1 = max(fit.threshold, min(cal.threshold, raise_cap * fit.threshold))
        record[m + "/held_out"] = cal.to_dict()
        methods[m] = replace(fit, threshold=float(t1))
    tests = dict(model.alarm_tests)
    for m in model.methods:
        for name, test, _ in active(model, m):
            pieces = merged[m].get("alarm/" + name)
            if pieces:
                acal = calibrate(pieces, [np.ones_like(x) for x in pieces], 0.0, dt, target, rate)
                tests[name] = test.raised(tests[name], m, acal.threshold, raise_cap)
                record[f"{m}/{name}/held_out"] = acal.to_dict()
    out = replace(model, methods=methods, alarm_tests=tests)
    for name in ("response", "lateral", "blocked", "weak"):  # the response tests: one rule
        held = merged["ukf-mlp"][name]
        if (model.response if name in ("blocked", "weak") else getattr(model, name)) is None or not held:
            continue
        if name in ("blocked", "weak") and not np.isfinite(getattr(model, name + "_threshold")):
            continue
        cal = calibrate(held, [np.ones_like(x) for x in held], 0.0, dt, target, rate)
        record[f"ukf-mlp/{name}/held_out"] = cal.to_dict()
        own = getattr(model, name + "_threshold")
        # the blocked-command test's own calibration is the most optimistic of all (its model knows the
        # training drives' transitions; on the sedan: 17 own, 123 held out, 85 the largest on a new hour):
        # its held-out calibration is trusted in full
        cap = np.inf if name in ("blocked", "weak") else raise_cap
        out = replace(out, **{name + "_threshold": float(max(own, min(cal.threshold, cap * own)))})
    say(f"cross-fitted thresholds ({len(pairs)} folds): " + ", ".join(
        f"{m} t1 {f.threshold:.4g}" + (f" page {out.page_threshold(m):.4g}" if "page" in out.alarm_tests else "")
        for m, f in out.methods.items()) + (f", response {out.response_threshold:.4g}" if out.response else "")
        + (f", lateral {out.lateral_threshold:.4g}" if out.lateral else "")
        + (f", blocked {out.blocked_threshold:.4g}" if np.isfinite(out.blocked_threshold) else "")
        + (f", weak {out.weak_threshold:.4g}" if np.isfinite(out.weak_threshold) else ""))
    return replace(out, training={**model.training, "calibration": record, "cross_fitted": True,
                                  "cross_folds": len(pairs)})
