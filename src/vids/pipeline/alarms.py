"""Alarm tests behind one seam: a test that raises an alarm of its own is one module plus one line here.

An alarm test (:class:`AlarmTest`) reads the trace's readings and the estimator's outputs (the kernel's
``out`` rows, :mod:`vids.pipeline.kernel`) and says, per sample, whether it alarms.  Registering it in
:data:`ALARM_TESTS` is all that the rest of vids needs:

* ``vids train`` (:func:`vids.pipeline.readings.with_reading_tests`) calls its ``calibrate`` with a
  :class:`CalibrationData` of the attack-free training drives when the profile setting of its ``name`` is on,
  and keeps the parameters it returns (a mapping of numbers) in ``Model.alarm_tests[name]``;
* the model file stores them under ``alarm_tests`` and checks them with the test's ``problem``
  (:mod:`vids.pipeline.modelfile`);
* :meth:`vids.Model.detect` and the fleet (:func:`vids.pipeline.verdicts.verdicts`) run its ``run`` over
  a whole trace and add the verdict column ``<name>_alarm``; :class:`vids.pipeline.monitor.Monitor` runs
  the ``stream`` it returns sample by sample (a test shows the two agree bit for bit);
* ``alarm`` is the OR of every test's alarm, and the suspect rule (:mod:`vids.detect.isolate`) sees it.

The tests run in the order of the registry, after the command-response tests and before the suspect rule
(docs/design.md, "Verdicts").  Tests that change other tests' inputs (the abstain masks, the suspect
codes) are wired in :mod:`vids.pipeline.verdicts` by hand.

>>> sorted(ALARM_TESTS)
['step']
>>> ALARM_TESTS["step"].methods
('ukf-mlp',)
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Iterator, Mapping, Protocol

import numpy as np
import pandas as pd

from vids.detect.step import StepTest


class AlarmStream(Protocol):
    """One test's state for one stream of samples."""

    def step(self, values: tuple, out: list, reset: bool) -> bool:
        """This sample's alarm: ``values`` = throttle, brake, steer, speed, yaw_rate, accel as read (NaN:
        missing), ``out`` the kernel's output row, ``reset`` whether the filter (re)initialised."""
        ...

    def reset(self) -> None:
        """Forget everything seen."""
        ...


class AlarmTest(Protocol):
    """A test with an alarm of its own (module docstring)."""

    #: the profile setting that switches it on, its key in the model file, its verdict column's prefix
    name: str
    #: one line for ``vids train --help`` (its switch ``--<name> on|off``)
    description: str
    #: the methods it runs for (:data:`vids.pipeline.registry.METHODS`)
    methods: tuple

    def calibrate(self, data: "CalibrationData") -> Mapping[str, float]:
        """Its parameters, set on the attack-free training drives (records go into ``data.record``)."""
        ...

    def problem(self, params: Mapping) -> str | None:
        """Why ``params`` (read from a model file) cannot run, or None."""
        ...

    def run(self, model, params: Mapping, trace: pd.DataFrame, out: np.ndarray) -> np.ndarray:
        """The alarm per sample (bool) over a whole checked trace and its kernel outputs."""
        ...

    def stream(self, model, params: Mapping) -> AlarmStream:
        """A fresh streaming state."""
        ...

    def summary(self, params: Mapping) -> str:
        """One line for ``vids train``'s report."""
        ...


@dataclass
class CalibrationData:
    """What a test is calibrated on: the attack-free training drives and the model fitted so far.

    ``record`` collects calibration records (``model.training["calibration"]``); :meth:`segments` gives
    every attack-free, complete, contiguous stretch with a reset at its first sample, :meth:`outputs` the
    estimator's outputs over one, and :meth:`rule` the false-alarms-per-hour threshold (:func:`vids.detect.calibrate.calibrate`) of per-sample statistics.
    """

    model: object
    drives: list
    dt: float
    detector: object
    record: dict = field(default_factory=dict)
    #: the training settings (profile and overrides), for a test's own options
    settings: Mapping = field(default_factory=dict)

    def segments(self, warmup_s: float, least: int = 0) -> Iterator[tuple[pd.DataFrame, np.ndarray, int]]:
        """``(segment, resets, warm)`` for every attack-free contiguous stretch longer than the warm-up:
        ``warm`` the samples a test leaves out at its start (``warmup_s``, at least ``least``)."""
        from vids.model.features import attack_free_pieces

        warm = max(int(round(warmup_s / self.dt)), least)
        for tr in self.drives:
            for rows in attack_free_pieces(tr, self.dt, warm):
                resets = np.zeros(len(rows), bool)
                resets[0] = True
                yield tr.iloc[rows], resets, warm

    def outputs(self, segment: pd.DataFrame, method: str = "ukf-mlp") -> np.ndarray:
        """The kernel's outputs (:mod:`vids.pipeline.kernel`) over one segment, from a fresh state."""
        from vids.pipeline.model import run_trace

        cfg, mats = self.model.kernel_config(method, threshold=0.0)  # the window test's t1 may not be set yet
        return run_trace(self.model.new_state(), cfg, mats, segment)

    def rule(self, pieces: list):
        """The calibration result of the statistics ``pieces`` (an alarm where a statistic exceeds it)."""
        from vids.detect.calibrate import calibrate

        return calibrate(pieces, [np.ones_like(p) for p in pieces], 0.0, self.dt,
                         self.detector.false_alarms_per_hour, self.detector.false_alarm_rate)


#: name -> test, in the order they run; an explicit registry, never a subclass scan
ALARM_TESTS: dict[str, AlarmTest] = {
    "step": StepTest(),
}


def active(model, method: str) -> list[tuple[str, AlarmTest, Mapping]]:
    """``(name, test, params)`` of the model's alarm tests that run for ``method``, in registry order."""
    on = model.alarm_tests
    return [(name, test, on[name]) for name, test in ALARM_TESTS.items() if name in on and method in test.methods]
