"""Streaming monitor: one sample in, one :class:`Verdict` out, one numba call per step.

Examples
--------
>>> import numpy as np
>>> from vids.pipeline.monitor import _toy_model
>>> mon = _toy_model().monitor()
>>> v = mon.step({"t": 0.0, "throttle": 0.2, "brake": 0.0, "steer": 0.0,
...               "speed": 10.0, "yaw_rate": 0.0, "accel": 0.1})
>>> v.reset, v.alarm, v.residual.accel
(True, False, 0.0)
>>> v = mon.step({"t": 0.05, "throttle": 0.2, "brake": 0.0, "steer": 0.0, "speed": 10.0, "yaw_rate": 0.0})
>>> v.missing, bool(np.isnan(v.residual.accel)), bool(np.isfinite(v.residual.speed))
(True, True, True)
"""

from __future__ import annotations

import math
from typing import Mapping, NamedTuple

import numpy as np

from vids.errors import InputError
from vids.estimate.gating import gated_names
from vids.detect.isolate import KINEMATIC as _KINEMATIC
from vids.detect.isolate import suspect_from_row, suspect_names, with_lateral
from vids.detect.automatic import PEDAL_REST, automatic_step
from vids.detect.automatic import new_state as new_auto_state
from vids.detect.automatic import hold_samples as automatic_hold
from vids.detect.standstill import stopping
from vids.detect.unseen_brake import new_state as new_unseen_state
from vids.detect.unseen_brake import page_accel_step, unseen_step
from vids.detect.stuck import stuck_state, stuck_step
from vids.detect.joint import TESTS as JOINT_TESTS
from vids.detect.joint import joint_config, joint_state, joint_step
from vids.model.features import seconds_to_samples
from vids.pipeline import kernel as K
from vids.pipeline.alarms import active

_NAN = float("nan")
#: gated bitmask -> channel names (precomputed: the step stays allocation-light)
_GATED = tuple(gated_names(b) for b in range(8))
_SUSPECT = tuple(suspect_names(b) for b in range(64))
#: where the suspect rule reads the kernel's output row: residuals, their variances, gated, reset
_ROW_OFFSETS = np.array([K.O_R, K.O_S, K.O_GATED, K.O_RESET], dtype=np.int64)


class Residual(NamedTuple):
    """Innovation per sensor (NaN where the reading was missing)."""

    speed: float
    yaw_rate: float
    accel: float


class Verdict(NamedTuple):
    """One step's result.

    ``missing``: some reading or command was absent or non-finite (readings left
    out of the update; no reading at all: predict only).  ``reset``: the filter
    was (re)initialised at this sample (first sample, time jump beyond
    ``max_gap``, or a non-finite state).  ``bridged``: predict-only steps
    inserted for missing samples before this one.  ``learning_rate``: the online
    adaptation rate used (0 when off or skipped).  ``gated``: the readings the
    innovation gate left out of this update (names; empty with the gate off,
    :mod:`vids.estimate.gating`); their residuals are still reported.
    ``page``: the Page CUSUM statistic (:mod:`vids.detect.page`; 0 when that
    test is off); ``alarm`` is the window test's alarm or ``page`` above its
    threshold.  ``response``: the command-response test's statistic (:mod:`vids.detect.response`; 0
    when off); its alarm also sets ``alarm``.  ``suspect``: the channel(s) held responsible while
``alarm`` is on (:mod:`vids.detect.isolate`), empty otherwise.
    """

    t: float
    alarm: bool
    s1: float
    s2: float
    residual: Residual
    nis: float
    missing: bool
    reset: bool
    bridged: int
    learning_rate: float
    gated: tuple = ()
    page: float = 0.0
    response: float = 0.0
    suspect: str = ""


def sample_time(sample: Mapping) -> float:
    """The sample's ``t`` as a float; an :class:`InputError` when it is absent, not a number or not finite."""
    t = sample.get("t")
    try:
        t = float(t)
    except (TypeError, ValueError):
        raise InputError(f"sample time {t!r} is not a number", column="t") from None
    if not math.isfinite(t):
        raise InputError(f"sample time {t!r} is not finite", column="t")
    return t


def _value(sample: Mapping, name: str) -> float:
    v = sample.get(name)
    if v is None:
        return _NAN
    try:
        return float(v)
    except (TypeError, ValueError):
        raise InputError(f"sample value {v!r} is not a number", column=name) from None


class Monitor:
    """Streaming detector over a :class:`~vids.pipeline.model.Model` (see :meth:`Model.monitor`).

    The monitor owns private copies of the MLP weights (adapted online when
    adaptation is on) and of every filter and window state.
    """

    def __init__(self, model, method: str, threshold: float | None = None, adapt: bool | None = None):
        self.model = model
        self.method = method
        self._cfg, self._mats = model.kernel_config(method, threshold, adapt)
        self._state = model.new_state()
        self._out = np.zeros(K.OUT_SIZE)
        s = self._state
        self._args = (*s.arrays(), self._cfg, self._mats, self._out)
        # a channel the model was trained without runs as constant 0 (Model.prepare), and is reported as NaN
        self._fill = tuple(_NAN if c in model.channels else 0.0 for c in ("brake", "steer", "yaw_rate"))
        self._has_yaw = "yaw_rate" in model.channels
        self._response = model.response_runner(method)
        self._response_column = model.response_column  # None: the pedals drive the response model
        #: the joint test's settings (None when it does not run), its state and this sample's statistics
        self._joint = joint_config(model, method)
        self._joint_state = joint_state()
        self._joint_stats = np.zeros(len(JOINT_TESTS))
        self._lateral = model.response_runner(method, lateral=True)
        from vids.detect.isolate import STATE_SIZE as _ISO

        self._iso_window, self._iso_limit = model.isolation(method)
        self._kin_h = model.kinematic_for(method)
        self._iso_ring = np.zeros((self._iso_window + 1, 2))
        self._iso_state = np.zeros(_ISO)
        self._stuck_limits = model.stuck_for(method)
        self._auto_on = method == "ukf-mlp" and math.isfinite(model.automatic_torque)
        self._auto_h = float(model.automatic_torque)
        self._auto_samples = automatic_hold(model.sample_interval)
        self._auto = new_auto_state()
        self._stop_speed = float(model.stop_speed) if method == "ukf-mlp" else 0.0
        self._gap = None
        if method == "ukf-mlp" and model.coverage_gaps:
            from vids.model.coverage import HOLD_S, GapStream

            self._gap = GapStream(model.coverage_gaps, seconds_to_samples(HOLD_S, model.sample_interval))
        self._unseen = model.unseen_brake_for(method)
        self._unseen_ring, self._unseen_state = new_unseen_state(model.detector.window)
        self._w_accel = float(model.detector.w1[2])
        streams = {name: test.stream(model, params, method) for name, test, params in active(model, method)}
        self._alarm_streams = list(streams.values())
        #: the stream whose statistic the verdicts report as ``page`` (None: the Page test is off)
        self._page = streams.get("page")
        self._stuck = stuck_state()

    @property
    def threshold(self) -> float:
        return float(self._cfg[K.C_T1])

    @property
    def weights(self) -> np.ndarray:
        """A copy of the current (possibly adapted) MLP parameter vector."""
        return self._state.theta.copy()

    @property
    def state(self) -> np.ndarray:
        """Current filter mean ``[speed, yaw_rate, accel]`` (copy)."""
        return self._state.fs[K.F_X:K.F_X + 3].copy()

    @property
    def state_mean(self) -> np.ndarray:
        """Current filter mean ``[speed, yaw_rate, accel]`` (copy; the same as :attr:`state`)."""
        return self._state.fs[K.F_X:K.F_X + 3].copy()

    @property
    def covariance(self) -> np.ndarray:
        """Current filter covariance (3 x 3, copy); always finite and symmetric positive definite."""
        return self._state.P.copy()

    def reset(self) -> None:
        """Forget everything seen (weights back to the model's)."""
        fresh = self.model.new_state()
        for name in ("fs", "P", "acc", "ring", "theta", "opt", "featq"):
            getattr(self._state, name)[...] = getattr(fresh, name)
        if self._response is not None:
            self._response.reset()
        if self._lateral is not None:
            self._lateral.reset()
        self._iso_ring[:] = 0.0
        self._iso_state[:] = 0.0
        self._stuck[:] = stuck_state()
        self._auto[:] = new_auto_state()
        if self._gap is not None:
            self._gap.reset()
        self._joint_state[:] = joint_state()
        self._unseen_ring[:] = 0.0
        self._unseen_state[:] = 0.0
        for stream in self._alarm_streams:
            stream.reset()

    def step(self, sample: Mapping[str, float]) -> Verdict:
        """Process one sample: a mapping with ``t`` and any of the trace columns.

        Absent or non-finite readings are missing (predict-only for them).
        """
        g = sample.get
        t = sample_time(sample)
        try:
            fb, fs, fy = self._fill
            values = (float(g("throttle", _NAN)), float(g("brake", fb)), float(g("steer", fs)),
                      float(g("speed", _NAN)), float(g("yaw_rate", fy)), float(g("accel", _NAN)))
        except (TypeError, ValueError):  # None (missing) or a bad value: the slow, checking path
            values = tuple(_value(sample, n) for n in ("throttle", "brake", "steer", "speed", "yaw_rate", "accel"))
            values = tuple(f if (n in ("brake", "steer", "yaw_rate") and f == 0.0 and math.isnan(v)) else v
                           for n, v, f in zip(("throttle", "brake", "steer", "speed", "yaw_rate", "accel"), values,
                                              (_NAN, *self._fill[:2], _NAN, self._fill[2], _NAN)))
        K.step(*self._args, t, *values)
        o = self._out.tolist()
        alarm = o[K.O_ALARM] != 0.0
        restart = o[K.O_RESET] != 0.0
        s1, r_page = o[K.O_S1], o[K.O_R + 2]
        if self._unseen:  # no brake channel: braking explains a car slower than predicted (as in batch)
            share = unseen_step(self._unseen_ring, self._unseen_state, o[K.O_R + 2], values[0] <= PEDAL_REST,
                                restart, math.isfinite(o[K.O_R]) or math.isfinite(o[K.O_R + 1])
                                or math.isfinite(o[K.O_R + 2]))
            s1 = o[K.O_S1] - self._w_accel * share
            if share != 0.0:
                alarm = bool(abs(s1) > self._cfg[K.C_T1] and o[K.O_S2] > self._cfg[K.C_T2])
            r_page = page_accel_step(o[K.O_R + 2], values[0])
        auto = False
        if self._auto_on:
            tq = g("motor_torque", _NAN)
            auto = automatic_step(self._auto, values[0], _NAN if tq is None else float(tq), self._auto_h,
                                  *self._auto_samples)
        stopped = self._stop_speed > 0.0 and stopping(values[0], values[1], o[K.O_X], self._stop_speed)
        abstain = auto or stopped
        if self._gap is not None:  # a pedal where the training drives never pressed it (as in batch)
            abstain = self._gap.step(values[0], values[1], o[K.O_X]) or abstain
        if abstain:
            alarm = False  # the pedal is not in command: the pedal-based tests abstain and restart
        response = 0.0
        s_response = z_response = e_response = _NAN
        res = None
        if self._response is not None:  # first: the Page test reads its residual (as in batch)
            gear = g("gear", _NAN)
            a, b = values[0], values[1]
            if self._response_column is not None:  # the response model runs on the drivetrain's torque
                tq = g(self._response_column, _NAN)
                a, b = (_NAN if tq is None else float(tq)), 0.0
            pause = stopped if self._response_column is not None else abstain
            # and in the last metres of any stop, braked or not, at the filter's speed or the reading's,
            # whichever is lower (as in batch: vids.pipeline.model.Model.last_metres)
            pause = pause or (self._stop_speed > 0.0 and stopping(values[0], 0.0, _lower(o[K.O_X], values[3]),
                                                                  self._stop_speed))
            res = self._response.step(a, b, values[2], o[K.O_X], values[5],
                                      _NAN if gear is None else float(gear), restart, pause)
            alarm = alarm or float(res[4]) != 0.0 or float(res[6]) != 0.0 or float(res[8]) != 0.0
            response = float(res[3])
            s_response, z_response, e_response = float(res[1]), float(res[2]), float(res[0])
        named = 0
        for stream in self._alarm_streams:  # the alarm tests (vids.pipeline.alarms), as in batch
            if stream.step(values, o, restart, abstain, r_page, e_response):
                alarm = True
                named |= getattr(stream, "suspect", 0)
        page = 0.0 if self._page is None else self._page.statistic
        if res is not None and self._joint is not None:  # both models part of the way at once (as in batch)
            stats, cfg = self._joint_stats, self._joint
            stats[0], stats[1], stats[2], stats[3] = page, res[3], res[5], res[7]
            alarm = joint_step(self._joint_state, stats, cfg.thresholds, cfg.level, cfg.hold,
                               pause or abstain) or alarm
        longitudinal = alarm  # every test so far: the pedals and the acceleration (as in batch)
        code = suspect_from_row(self._iso_ring, self._iso_state, bool(alarm), self._out, _ROW_OFFSETS, values[3],
                                values[5], s_response, z_response, self.model.sample_interval, self._iso_window,
                                self._iso_limit, self._kin_h)
        if self._lateral is not None:
            lat = self._lateral.step(values[2], values[2] * o[K.O_X], values[2], o[K.O_X], values[4], _NAN,
                                     o[K.O_RESET] != 0.0)
            if float(lat[4]) != 0.0:
                code = with_lateral(code, True, bool(longitudinal))
                alarm = True
        if named:  # a test that says which reading it saw wrong names it (as in batch)
            code = (code & _KINEMATIC) | named
        if self._stuck_limits is not None:
            stuck = stuck_step(self._stuck, self._stuck_limits, o[K.O_X], values[3], values[4], values[5],
                               o[K.O_RESET] != 0.0)
            if stuck:
                code = (code & _KINEMATIC) | stuck
                alarm = True
        if code & _KINEMATIC:
            alarm = True
            code &= ~_KINEMATIC
        return Verdict(t, alarm, s1, o[K.O_S2],
                       Residual(o[K.O_R], o[K.O_R + 1] if self._has_yaw else _NAN, o[K.O_R + 2]), o[K.O_NIS],
                       o[K.O_MISSING] != 0.0, o[K.O_RESET] != 0.0, int(o[K.O_BRIDGED]), o[K.O_LR],
                       _GATED[int(o[K.O_GATED])], page, response, _SUSPECT[code])


def _toy_model():
    """A small untrained model for examples (zero MLP: predicts the target mean)."""
    from vids.model.features import Normaliser
    from vids.model.mlp import n_params
    from vids.model.physics import PhysicsModel
    from vids.model.yaw import YawModel
    from vids.pipeline.model import MethodFit, Model

    from vids.model.inputs import N_IN

    nz = Normaliser(np.zeros(N_IN), np.ones(N_IN), 0.0, 1.0, np.full(N_IN, -50.0), np.full(N_IN, 50.0))
    fit = MethodFit(np.diag([1e-3, 1e-5, 1e-2]), np.diag([1e-3, 1e-5, 1e-3]), np.diag([1e-3, 1e-5, 1e-3]), 5.0)
    return Model(0.05, 1, np.zeros(n_params(20)), 20, nz, YawModel(0.8, 0.05, 0.0), PhysicsModel(3.0, 6.0, 0.2),
                 {"ukf-mlp": fit, "kf-physics": fit})


def _lower(filtered: float, reading: float) -> float:
    """The lower of the filter's speed and the reading (the filter's where the reading is missing), as
    :func:`numpy.fmin` does over arrays in batch."""
    if math.isnan(reading):
        return filtered
    return reading if math.isnan(filtered) else min(filtered, reading)
