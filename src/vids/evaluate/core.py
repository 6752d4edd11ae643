"""Evaluation of a detector run over one or many traces: the JSON result.

Result schema ``vids.evaluation/1`` (all rates are per sample, pooled over the
traces; ``null`` where a denominator is zero)::

    {
      "schema": "vids.evaluation/1",
      "method": str, "gamma": float, "threshold": float,   # t1 the detector ran with
      "traces": [{"name": str, "samples": int, "attacked": int, "changed": int}],
      "samples": int, "attacked_samples": int, "changed_samples": int,
      "at_threshold": Confusion,            # tp, fp, tn, fn, tp_rate, fn_rate, fp_rate, tn_rate, precision, f1
      "events": Events,                     # pulses, observable_pulses, detected_observable_pulses,
                                            # detected_fraction, median_delay_s, false_alarms,
                                            # attack_free_hours, false_alarms_per_hour
      "oracle": Confusion,                  # alarm == the samples the attack changed
      "oracle_f1": float | null,
      "sweep": {"thresholds": [...], "tp_rate": [...], "fn_rate": [...],
                "fp_rate": [...], "tn_rate": [...], "f1": [...]},
      "optimal": {"threshold": float, "confusion": Confusion, "events": Events},
      "always_alarm_f1": float | null,      # F1 of an alarm on every sample: the floor any F1 must beat
      "best_at_fp_5pct": {"threshold": float | null, "confusion": Confusion | null}
                                            # the best F1 of the sweep with fp_rate <= 5 %
    }
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Mapping, Sequence

import numpy as np
import pandas as pd

from vids.evaluate.events import Pulse, false_alarms, pulse_events, summarise, FalseAlarms
from vids.evaluate.metrics import Confusion
from vids.evaluate.oracle import changed_samples
from vids.evaluate.sweep import Sweep, auto_thresholds, sweep

SCHEMA = "vids.evaluation/1"


@dataclass(frozen=True)
class Run:
    """One trace and the detector's verdicts on it."""

    name: str
    trace: pd.DataFrame
    verdicts: pd.DataFrame


@dataclass
class Evaluation:
    method: str
    gamma: float
    threshold: float
    per_trace: list[dict]
    at_threshold: Confusion
    events: dict
    oracle: Confusion
    sweep: Sweep
    optimal_events: dict

    @property
    def oracle_f1(self) -> float:
        return self.oracle.f1

    @property
    def optimal(self) -> Confusion:
        return self.sweep.confusion(self.sweep.best)

    @property
    def optimal_threshold(self) -> float:
        return float(self.sweep.thresholds[self.sweep.best])

    def _always_alarm_f1(self) -> float | None:
        pos = self.oracle.tp + self.oracle.fn
        n = pos + self.oracle.fp + self.oracle.tn
        return 2 * pos / (pos + n) if pos else None

    def _best_at_fp(self, max_fp: float) -> dict:
        sw = self.sweep
        neg = sw.fp + sw.tn
        with np.errstate(invalid="ignore", divide="ignore"):
            ok = np.flatnonzero((neg > 0) & (sw.fp / np.maximum(neg, 1) <= max_fp))
        if ok.size == 0:
            return {"threshold": None, "confusion": None}
        f1 = np.nan_to_num(sw.f1[ok], nan=-1.0)
        k = int(ok[np.flatnonzero(f1 == f1.max())[-1]])
        return {"threshold": float(sw.thresholds[k]), "confusion": sw.confusion(k).to_dict()}

    def to_dict(self) -> dict:
        of1 = self.oracle.f1
        return {
            "schema": SCHEMA,
            "method": self.method,
            "gamma": self.gamma,
            "threshold": self.threshold,
            "traces": self.per_trace,
            "samples": sum(p["samples"] for p in self.per_trace),
            "attacked_samples": sum(p["attacked"] for p in self.per_trace),
            "changed_samples": sum(p["changed"] for p in self.per_trace),
            "at_threshold": self.at_threshold.to_dict(),
            "events": self.events,
            "oracle": self.oracle.to_dict(),
            "oracle_f1": None if np.isnan(of1) else of1,
            "sweep": self.sweep.to_dict(),
            "optimal": {
                "threshold": self.optimal_threshold,
                "confusion": self.optimal.to_dict(),
                "events": self.optimal_events,
            },
            "always_alarm_f1": self._always_alarm_f1(),
            "best_at_fp_5pct": self._best_at_fp(0.05),
        }


def fixed_alarms(verdicts: pd.DataFrame) -> np.ndarray:
    """Alarms that do not depend on the window threshold t1: every other test's, i.e. every ``<test>_alarm``
    column of the verdicts (docs/design.md, "Verdicts"), else False.

    >>> fixed_alarms(pd.DataFrame({"alarm": [1, 1, 0], "page_alarm": [1, 0, 0], "stuck_alarm": [0, 0, 1]})).tolist()
    [True, False, True]
    """
    out = np.zeros(len(verdicts), bool)
    for col in verdicts.columns:
        if str(col).endswith("_alarm"):
            out |= verdicts[col].to_numpy().astype(bool)
    return out


def window_alarms(verdicts: pd.DataFrame, t1: float, gamma: float) -> np.ndarray:
    """The detector's alarms had the window test run at ``t1`` (the other tests unchanged; the window test
    abstains where the verdicts mark ``automatic`` drive or ``stopping``)."""
    return _window_only(verdicts, t1, gamma) | fixed_alarms(verdicts)


def _window_only(verdicts: pd.DataFrame, t1: float, gamma: float) -> np.ndarray:
    return (np.abs(window_s1(verdicts)) > t1) & (verdicts["s2"].to_numpy(float) > gamma * t1)


def window_s1(verdicts: pd.DataFrame) -> np.ndarray:
    """``s1`` as the window test sees it: 0 where the verdicts mark ``automatic`` drive or ``stopping`` (it
    abstains there)."""
    s1 = verdicts["s1"].to_numpy(float)
    for col in ("automatic", "stopping"):
        if col in verdicts:
            s1 = np.where(verdicts[col].to_numpy().astype(bool), 0.0, s1)
    return s1


def _labels(trace: pd.DataFrame) -> np.ndarray:
    return trace["attack"].to_numpy().astype(bool) if "attack" in trace else np.zeros(len(trace), bool)


def _events(runs: Sequence[Run], alarms: Sequence[np.ndarray], changed: Sequence[np.ndarray]) -> dict:
    pulses: list[Pulse] = []
    fa = FalseAlarms(0, 0.0)
    for run, alarm, ch in zip(runs, alarms, changed):
        t = run.trace["t"].to_numpy(float)
        lab = _labels(run.trace)
        pulses += pulse_events(t, lab, ch, alarm)
        f = false_alarms(t, lab, alarm)
        fa = FalseAlarms(fa.count + f.count, fa.hours + f.hours)
    return summarise(pulses, fa).to_dict()


def evaluate_runs(
    runs: Sequence[Run],
    gamma: float,
    threshold: float,
    method: str = "",
    thresholds: np.ndarray | None = None,
    sigmas: Mapping[str, float] | None = None,
) -> Evaluation:
    """Pool per-sample and event metrics over ``runs``; sweep ``t1``.

    ``threshold`` is the t1 the verdicts' ``alarm`` column was computed with;
    the sweep recomputes alarms from ``s1``/``s2`` (they do not depend on t1),
    OR-ed with ``page_alarm`` where the verdicts have it (that test keeps its
    own calibrated threshold).
    """
    if not runs:
        raise ValueError("nothing to evaluate")
    labels = [_labels(r.trace) for r in runs]
    changed = [changed_samples(r.trace, sigmas) if lab.any() else np.zeros(len(lab), bool) for r, lab in zip(runs, labels)]
    alarms = [r.verdicts["alarm"].to_numpy().astype(bool) for r in runs]
    y = np.concatenate(labels)
    s1 = np.concatenate([window_s1(r.verdicts) for r in runs])
    s2 = np.concatenate([r.verdicts["s2"].to_numpy(float) for r in runs])
    fixed = np.concatenate([fixed_alarms(r.verdicts) for r in runs])
    th = auto_thresholds(y, s1, s2, gamma, fixed_alarm=fixed) if thresholds is None else np.asarray(thresholds, float)
    sw = sweep(y, s1, s2, th, gamma, fixed)
    t_best = float(sw.thresholds[sw.best])
    best_alarms = [window_alarms(r.verdicts, t_best, gamma) for r in runs]
    per_trace = [
        {"name": r.name, "samples": len(r.trace), "attacked": int(lab.sum()), "changed": int(ch.sum())}
        for r, lab, ch in zip(runs, labels, changed)
    ]
    return Evaluation(
        method=method,
        gamma=float(gamma),
        threshold=float(threshold),
        per_trace=per_trace,
        at_threshold=Confusion.from_arrays(y, np.concatenate(alarms)),
        events=_events(runs, alarms, changed),
        oracle=Confusion.from_arrays(y, np.concatenate(changed)),
        sweep=sw,
        optimal_events=_events(runs, best_alarms, changed),
    )
