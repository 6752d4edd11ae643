"""Evaluate: per-sample rates, F1, oracle F1, threshold sweeps and event metrics."""

from vids.evaluate.core import SCHEMA, Evaluation, Run, evaluate_runs, fixed_alarms, window_alarms
from vids.evaluate.events import Pulse, false_alarms, pulse_events, runs, summarise
from vids.evaluate.metrics import Confusion, rates_for_thresholds
from vids.evaluate.oracle import changed_samples
from vids.evaluate.sweep import Sweep, auto_thresholds, parse_range, sweep

__all__ = [
    "SCHEMA", "Confusion", "Evaluation", "Pulse", "Run", "Sweep", "auto_thresholds", "changed_samples",
    "evaluate", "evaluate_runs", "false_alarms", "parse_range", "pulse_events", "rates_for_thresholds",
    "runs", "summarise", "sweep", "fixed_alarms", "window_alarms",
]


def evaluate(model, traces, method: str = "ukf-mlp", threshold: float | None = None, thresholds=None, names=None):
    """Run ``model`` on each trace and evaluate the verdicts (see :func:`evaluate_runs`)."""
    traces = list(traces)
    names = list(names) if names is not None else [f"trace{i}" for i in range(len(traces))]
    for name, tr in zip(names, traces):  # a trace at another rate: an InputError naming it, before any work
        if hasattr(tr, "columns") and "t" in tr.columns:
            model.check_rate(tr, name)
    runs_ = [Run(n, tr, model.detect(tr, method=method, threshold=threshold)) for n, tr in zip(names, traces)]
    t1 = threshold if threshold is not None else model.threshold(method)
    return evaluate_runs(runs_, gamma=model.gamma(method), threshold=t1, method=method, thresholds=thresholds)
