"""Alarm tests behind one seam: a test that raises an alarm of its own is one module plus one line here.

An alarm test (:class:`~vids.detect.seam.AlarmTest`) reads the trace's readings, the estimator's outputs (the
kernel's ``out`` rows, :mod:`vids.pipeline.kernel`) and the :class:`~vids.detect.seam.Evidence` the verdicts
hand it (the innovations the pedal-based tests see, the restarts, where the pedal is not in command), and says,
per sample, whether it alarms.  Registering it in :data:`ALARM_TESTS` is all that the rest of vids needs:

* ``vids train`` accepts its switch (``--<name> on|off``, the setting ``name``) and its ``options``; it
  (:func:`vids.pipeline.readings.with_reading_tests`) calls its ``calibrate`` with a :class:`CalibrationData`
  of the attack-free training drives where ``wanted(settings)``, and keeps the parameters it returns in
  ``Model.alarm_tests[name]``;
* the cross-fitted calibration (:mod:`vids.pipeline.crosscal`) raises its thresholds with ``held_out`` and
  ``raised`` (a test that returns None there is not cross-fitted);
* the model file stores them under ``alarm_tests`` and checks them with the test's ``problem``
  (:mod:`vids.pipeline.modelfile`);
* :meth:`vids.Model.detect` and the fleet (:func:`vids.pipeline.verdicts.verdicts`) run its ``run`` over
  a whole trace and add its columns and ``<name>_alarm``; :class:`vids.pipeline.monitor.Monitor` runs
  the ``stream`` it returns sample by sample (a test shows the two agree bit for bit);
* ``alarm`` is the OR of every test's alarm, and the suspect rule (:mod:`vids.detect.isolate`) sees it.

The tests run in the order of the registry, after the command-response test (whose residual :class:`Evidence`
hands them: the Page test reads it) and before the joint, lateral and suspect rules (docs/design.md, "Verdicts").
What changes other tests' inputs (the abstain masks, the unseen brake, the suspect codes) is wired in
:mod:`vids.pipeline.verdicts` by hand.  The window CUSUM stays inside the fused
kernel (:mod:`vids.pipeline.kernel`): its statistic is computed in the same loop as the filter step.

>>> list(ALARM_TESTS)
['page', 'step', 'drop', 'still']
>>> ALARM_TESTS["step"].methods
('ukf-mlp',)
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Iterator, Mapping

import numpy as np
import pandas as pd

from vids.plugin import resolve
from vids.detect.seam import AlarmResult, AlarmStream, AlarmTest, Defaults, Evidence  # noqa: F401 (the seam's types)


@dataclass
class CalibrationData:
    """What a test is calibrated on: the attack-free training drives and the model fitted so far.

    ``record`` collects calibration records (``model.training["calibration"]``); :meth:`segments` gives
    every attack-free, complete, contiguous stretch with a reset at its first sample, :meth:`kernel_outputs`
    the estimator's outputs over the window test's calibration segments, and :meth:`rule` the
    false-alarms-per-hour threshold (:func:`vids.detect.calibrate.calibrate`) of per-sample statistics.
    """

    model: object
    drives: list
    dt: float
    detector: object
    record: dict = field(default_factory=dict)
    #: the training settings (profile and overrides), for a test's own options
    settings: Mapping = field(default_factory=dict)
    #: method -> ``(out, keep)`` per calibration segment of the window test (:func:`vids.train`): the
    #: kernel's outputs over it and the samples its calibration counts; :meth:`kernel_outputs`
    pieces: Mapping = field(default_factory=dict)
    #: the attack-free trace of each of those segments, in the same order (:meth:`response_residuals`)
    piece_traces: list = field(default_factory=list)

    def kernel_outputs(self, method: str) -> list[tuple[np.ndarray, np.ndarray]]:
        """``(out, keep)`` for every segment the window test's ``t1`` is calibrated on (training hands them
        over): a test calibrated on the same kernel runs gets the thresholds of the same samples."""
        if method not in self.pieces:
            raise ValueError(f"no kernel runs of {method!r} to calibrate on (vids.train hands them over)")
        return self.pieces[method]

    def response_residuals(self, method: str) -> list[np.ndarray] | None:
        """The command-response model's acceleration residuals :math:`e` over each segment of
        :meth:`kernel_outputs` (at the filter's speed, restarting where the filter does, as
        :func:`vids.pipeline.verdicts.response_test` runs it), or None where the model has no such test."""
        from vids.pipeline import kernel as K
        from vids.pipeline.response import response_samples

        out = []
        for (run, _), tr in zip(self.kernel_outputs(method), self.piece_traces):
            runner = self.model.response_runner(method)  # a fresh state per segment
            if runner is None:
                return None
            samples = response_samples(tr, "accel", runner.model.command, speed=run[:, K.O_X])
            out.append(runner.run(samples, run[:, K.O_RESET] != 0.0)[:, 0])
        return out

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

    def rule(self, pieces: list):
        """The calibration result of the statistics ``pieces`` (an alarm where a statistic exceeds it)."""
        from vids.detect.calibrate import calibrate

        return calibrate(pieces, [np.ones_like(p) for p in pieces], 0.0, self.dt,
                         self.detector.false_alarms_per_hour, self.detector.false_alarm_rate)


#: name -> test, in the order they run; an explicit registry, never a subclass scan
ALARM_TESTS: dict[str, AlarmTest] = {
    "page": resolve("vids.detect.page:PageTest")(),
    "step": resolve("vids.detect.step:StepTest")(),
    "drop": resolve("vids.detect.drop:DropTest")(),
    "still": resolve("vids.detect.still:StillTest")(),
}


def active(model, method: str) -> list[tuple[str, AlarmTest, Mapping]]:
    """``(name, test, params)`` of the model's alarm tests that run for ``method``, in registry order."""
    on = model.alarm_tests
    return [(name, test, on[name]) for name, test in ALARM_TESTS.items() if name in on and method in test.methods]
