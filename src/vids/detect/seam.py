"""The protocol of an alarm test (:mod:`vids.pipeline.alarms` registers them): what a test is handed, what it
returns, and the parts a test may leave to :class:`Defaults`.

>>> r = AlarmResult(np.array([False, True]))
>>> r.alarm.tolist(), dict(r.columns)
([False, True], {})
>>> [is_number(v) for v in (1, 2.5, True, float("inf"), "1")]
[True, True, False, False, False]
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Mapping, Protocol

import math

import numpy as np
import pandas as pd


def is_number(v) -> bool:
    """Whether ``v`` is a finite int or float, not a bool: what a test's ``problem`` asks of a parameter read from
    a model file."""
    return not isinstance(v, bool) and isinstance(v, (int, float)) and math.isfinite(v)


@dataclass(frozen=True)
class Evidence:
    """What the verdicts hand every test beside the trace and the kernel outputs (batch).

    ``residuals``: the ``(n, 3)`` innovations ``[speed, yaw_rate, accel]`` the pedal-based tests see (without a
    brake channel, a released pedal's negative acceleration innovation is left out:
    :mod:`vids.detect.unseen_brake`); ``restart``: the filter (re)initialised; ``abstain``: the pedal is not in
    command (automatic drive, a stop, a gap of the training coverage; None: never); ``response``: the
    command-response model's acceleration residual :math:`e` in m/s^2 (:mod:`vids.detect.response`; NaN where
    that test pauses; None: the model has no such test)."""

    method: str
    residuals: np.ndarray
    restart: np.ndarray
    abstain: np.ndarray | None
    response: np.ndarray | None = None


@dataclass(frozen=True)
class AlarmResult:
    """One test's verdict over a trace: ``alarm`` per sample, ``columns`` (name -> per-sample values) that
    go into the verdict table before its ``<name>_alarm`` column (its statistic, for instance), and ``suspect``:
    per sample the channels it blames where it alarms (a :mod:`vids.detect.isolate` bitmask; 0 or None: it
    names none and the suspect rule decides)."""

    alarm: np.ndarray
    columns: Mapping[str, np.ndarray] = field(default_factory=dict)
    suspect: np.ndarray | None = None


class AlarmStream(Protocol):
    """One test's state for one stream of samples."""

    #: the statistic of the last sample (0.0 for a test that has none)
    statistic: float
    #: the channels the last alarm blames (:class:`AlarmResult`'s ``suspect``; a stream without it names none)
    suspect: int

    def step(self, values: tuple, out: list, restart: bool, abstain: bool, r_accel: float,
             e_response: float = math.nan) -> bool:
        """This sample's alarm: ``values`` = throttle, brake, steer, speed, yaw_rate, accel as read (NaN:
        missing), ``out`` the kernel's output row, ``restart`` whether the filter (re)initialised, ``abstain``,
        ``r_accel`` and ``e_response`` the sample of :class:`Evidence`'s ``abstain``, acceleration residual and
        command-response residual."""
        ...

    def reset(self) -> None:
        """Forget everything seen."""
        ...


class AlarmTest(Protocol):
    """A test with an alarm of its own (module docstring); :class:`Defaults` gives the optional parts."""

    #: the profile setting that switches it on, its key in the model file, its verdict column's prefix
    name: str
    #: one line for ``vids train --help`` (its switch ``--<name> on|off``)
    description: str
    #: the methods it runs for (:data:`vids.pipeline.registry.METHODS`)
    methods: tuple
    #: its own training settings (key -> default), accepted by :func:`vids.train` and the profiles
    options: Mapping

    def wanted(self, settings: Mapping) -> bool:
        """Whether the training ``settings`` switch it on."""
        ...

    def settings_problem(self, settings: Mapping) -> str | None:
        """Why its options in ``settings`` cannot run, or None."""
        ...

    def calibrate(self, data: "CalibrationData") -> Mapping:
        """Its parameters (a JSON-able mapping), set on the attack-free training drives (records go into
        ``data.record``)."""
        ...

    def problem(self, params: Mapping) -> str | None:
        """Why ``params`` (read from a model file) cannot run, or None."""
        ...

    def run(self, model, params: Mapping, trace: pd.DataFrame, out: np.ndarray, evidence: Evidence) -> AlarmResult:
        """Its verdict over a whole checked trace and its kernel outputs."""
        ...

    def stream(self, model, params: Mapping, method: str) -> AlarmStream:
        """A fresh streaming state."""
        ...

    def summary(self, params: Mapping) -> str:
        """One line for ``vids train``'s report."""
        ...

    def held_out(self, model, params: Mapping, verdicts: pd.DataFrame, method: str) -> np.ndarray | None:
        """Its statistic on the verdicts of a drive the (fold) model did not see, for the cross-fitted
        calibration (:mod:`vids.pipeline.crosscal`); None: the test is not cross-fitted."""
        ...

    def raised(self, params: Mapping, method: str, threshold: float, cap: float) -> Mapping:
        """``params`` with ``method``'s threshold raised to the held-out calibration ``threshold`` (counted up
        to ``cap`` times its own)."""
        ...


class Defaults:
    """The optional parts of :class:`AlarmTest`: no options of its own, on where the setting of its name is,
    not cross-fitted, no statistic in the stream."""

    options: Mapping = {}

    def wanted(self, settings: Mapping) -> bool:
        return bool(settings.get(self.name))

    def settings_problem(self, settings: Mapping) -> str | None:
        return None

    def held_out(self, model, params, verdicts, method):
        return None

    def raised(self, params, method, threshold, cap):
        return params
