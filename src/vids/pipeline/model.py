"""The trained model: both methods' dynamics, noise, calibrated thresholds; detect and monitor.

A :class:`Model` is immutable.  :meth:`Model.detect` runs the fused kernel over a
whole trace; :meth:`Model.monitor` returns a streaming :class:`Monitor` that runs
the same kernel one sample at a time.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field, replace
from typing import Mapping

import numpy as np
import pandas as pd

from vids.detect.blocked import BANK as BLOCKED_BANK
from vids.detect.calibrate import FALSE_ALARMS_PER_HOUR
from vids.detect.cusum import GAMMA, W_R1, W_R2, WINDOW
from vids.errors import InputError, SpecError
from vids.estimate.gating import GatingConfig
from vids.estimate.sigma import MerwePoints
from vids.model.adapt import AdaptConfig
from vids.model.features import Normaliser, seconds_to_samples
from vids.model.physics import PhysicsModel
from vids.model.transition import norm_array
from vids.model.yaw import YawModel
from vids.pipeline import kernel as K
from vids.pipeline.registry import DEFAULT_METHOD, get_method

#: physical bounds of the filter state: |speed|, |yaw rate|, |accel|
STATE_LIMIT = (150.0, 10.0, 50.0)
P_FLOOR, P_CEILING = 1e-12, 1e4
MAX_GAP_S = 1.0
RATE_TOLERANCE = 0.01
#: the longest CUSUM window a model may have (samples)
MAX_WINDOW = 100_000


def settings_problem(window, adapt: AdaptConfig, points: MerwePoints) -> str | None:
    """Why these detector, adaptation and sigma-point settings cannot run, or None.

    Window ``2 <= N <= MAX_WINDOW``; Adam ``0 <= beta1, beta2 < 1``, ``eps > 0``;
    ``learning_rate >= 0``, ``s_rate >= 0``, ``grad_clip > 0``; sigma points
    ``1e-4 <= alpha <= 1`` and ``n + kappa > 0`` (so ``n + lambda > 0``).

    >>> settings_problem(4, AdaptConfig(), MerwePoints(3)) is None
    True
    >>> settings_problem(4, AdaptConfig(beta1=1.0), MerwePoints(3))
    'adaptation beta1 must be in [0, 1), got 1.0'
    """
    if isinstance(window, bool) or not isinstance(window, (int, np.integer)) or not 2 <= window <= MAX_WINDOW:
        return f"window must be an integer from 2 to {MAX_WINDOW} samples, got {window!r}"
    for name in ("beta1", "beta2"):
        v = getattr(adapt, name)
        if not 0.0 <= v < 1.0:
            return f"adaptation {name} must be in [0, 1), got {v!r}"
    for name, ok in (("eps", adapt.eps > 0), ("learning_rate", adapt.learning_rate >= 0),
                     ("s_rate", adapt.s_rate >= 0), ("grad_clip", adapt.grad_clip > 0)):
        if not (ok and np.isfinite(getattr(adapt, name))):
            rule = "> 0" if name in ("eps", "grad_clip") else ">= 0"
            return f"adaptation {name} must be a finite number {rule}, got {getattr(adapt, name)!r}"
    if not 1e-4 <= points.alpha <= 1.0:
        return f"sigma-point alpha must be in [1e-4, 1], got {points.alpha!r}"
    if not (np.isfinite(points.beta) and np.isfinite(points.kappa_) and points.n + points.kappa_ > 0):
        return f"sigma-point kappa must be finite and > -{points.n}, beta finite; got {points.kappa_!r}, {points.beta!r}"
    return None


@dataclass(frozen=True)
class DetectorConfig:
    """Window CUSUM and calibration settings shared by both methods.

    ``window``, ``w1`` (:math:`W_{r1}`), ``w2`` (:math:`W_{r2}`), ``gamma``: the
    test (:mod:`vids.detect.cusum`; defaults are the paper's).  Calibration
    (:mod:`vids.detect.calibrate`): ``false_alarms_per_hour`` is the target of
    the default rule; a ``false_alarm_rate`` (per sample) replaces it when given;
    ``calibration_data``: which attack-free samples (``"all"`` or ``"held_out"``).
    """

    window: int = WINDOW
    w1: tuple = W_R1
    w2: tuple = W_R2
    gamma: float = GAMMA
    false_alarm_rate: float | None = None
    false_alarms_per_hour: float = FALSE_ALARMS_PER_HOUR
    calibration_data: str = "all"


@dataclass(frozen=True)
class MethodFit:
    """One method's filter noise and calibrated window-test threshold ``t1``."""

    process_noise: np.ndarray
    measurement_noise: np.ndarray
    initial_cov: np.ndarray
    threshold: float


@dataclass(frozen=True)
class Model:
    """Fitted dynamics for both methods plus the detector (see :func:`vids.train`).

    Learned state (``theta`` etc.) is fixed; monitors adapt private copies.
    ``profile`` names the settings profile it was trained with
    (:mod:`vids.pipeline.profiles`); ``gating`` the innovation gate
    (:mod:`vids.estimate.gating`, off in the paper profile).
    """

    sample_interval: float
    lead: int
    theta: np.ndarray
    hidden: int
    normaliser: Normaliser
    yaw: YawModel
    physics: PhysicsModel
    methods: Mapping[str, MethodFit]
    detector: DetectorConfig = DetectorConfig()
    adapt: AdaptConfig = AdaptConfig()
    points: MerwePoints = MerwePoints(3)
    max_gap: float = MAX_GAP_S
    training: Mapping = field(default_factory=dict)
    gating: GatingConfig = GatingConfig()
    profile: str = "paper"
    #: the optional channels (docs/design.md, "Trace") the model was trained with; a trace for it must have
    #: exactly these of ``brake``, ``steer``, ``yaw_rate`` (absent ones run as constant 0, reported as NaN)
    channels: tuple = ("brake", "steer", "yaw_rate")
    #: the command-response test (:mod:`vids.pipeline.response`; None when off) and its threshold ``h``
    response: object = None
    response_config: object = None
    response_threshold: float = float("inf")
    #: the lateral response test (the same model and test on the yaw rate from the steering; None when off)
    lateral: object = None
    lateral_threshold: float = float("inf")
    #: the kinematic test's threshold (m/s^2; inf when off; :mod:`vids.detect.isolate`)
    kinematic_threshold: float = float("inf")
    #: the stuck-reading test's limits (samples, per reading speed, yaw rate, accel while moving, then rolling
    #: slowly; 3 in files from before the slow band; 0: none; empty when off; :mod:`vids.detect.stuck`)
    stuck_limits: tuple = ()
    #: the alarm tests that are on (:mod:`vids.pipeline.alarms`): name -> their calibrated parameters
    alarm_tests: Mapping = field(default_factory=dict)
    #: where the training drives never pressed a pedal, ``(pedal, low, high)`` m/s: the pedal-based tests
    #: abstain there (:mod:`vids.model.coverage`; empty when off)
    coverage_gaps: tuple = ()
    #: driving torque (N m) above which a released pedal means automatic drive (:mod:`vids.detect.automatic`;
    #: inf when off or the training logs had no motor torque)
    automatic_torque: float = float("inf")
    #: below this filter speed (m/s), with neither pedal pressed, the pedal-based tests abstain
    #: (:mod:`vids.detect.standstill`; 0 when off)
    stop_speed: float = 0.0
    #: without a brake channel, a released pedal explains a car that slows more than predicted: the window and
    #: Page tests leave the negative acceleration innovation aside (:mod:`vids.detect.unseen_brake`)
    unseen_brake: bool = False
    #: the blocked-command test's threshold (inf when off; :mod:`vids.detect.blocked`, run with the response test)
    blocked_threshold: float = float("inf")
    #: its hypotheses, (throttle factor, brake factor, group) (:data:`vids.detect.blocked.BANK`; older files: the
    #: blocked group alone) and the threshold of its weak group (inf when off)
    blocked_bank: tuple = BLOCKED_BANK
    weak_threshold: float = float("inf")
    #: the joint test's level (:mod:`vids.detect.joint`; inf when off)
    joint_level: float = float("inf")
    #: the detector runs on every ``decimation``-th sample of the traces (:mod:`vids.pipeline.rate`; 1: all);
    #: ``sample_interval`` is the detector's, :attr:`input_interval` the traces'
    decimation: int = 1

    # -- thresholds -------------------------------------------------------------------------
    def threshold(self, method: str = DEFAULT_METHOD) -> float:
        """Calibrated ``t1`` of ``method``."""
        get_method(method)
        return float(self.methods[method].threshold)

    def gamma(self, method: str = DEFAULT_METHOD) -> float:
        """``t2 = gamma * t1`` (one gamma for both methods)."""
        get_method(method)
        return float(self.detector.gamma)

    def page_threshold(self, method: str = DEFAULT_METHOD) -> float:
        """Calibrated Page CUSUM threshold ``h`` of ``method`` (inf when the test is off; :mod:`vids.detect.page`)."""
        get_method(method)
        page = self.alarm_tests.get("page")
        return float(page["thresholds"][method]) if page is not None else float("inf")

    def with_thresholds(self, **thresholds: float) -> "Model":
        """A copy with new calibrated thresholds, e.g. ``with_thresholds(**{"ukf-mlp": 3.0})``."""
        methods = dict(self.methods)
        for name, t1 in thresholds.items():
            methods[name] = replace(methods[name], threshold=float(t1))
        return replace(self, methods=methods)

    @property
    def sample_rate(self) -> float:
        return 1.0 / self.sample_interval

    @property
    def input_interval(self) -> float:
        """The sample interval of the traces the model takes (``sample_interval / decimation``)."""
        return self.sample_interval / self.decimation

    @property
    def input_rate(self) -> float:
        """The sample rate of the traces the model takes (Hz)."""
        return 1.0 / self.input_interval

    # -- kernel configuration ---------------------------------------------------------------
    def kernel_config(self, method: str = DEFAULT_METHOD, threshold: float | None = None,
                      adapt: bool | None = None) -> tuple[np.ndarray, np.ndarray]:
        """The ``cfg`` and ``mats`` arrays of :func:`vids.pipeline.kernel.step`."""
        spec = get_method(method)
        fit = self.methods[method]
        t1 = fit.threshold if threshold is None else float(threshold)
        if not np.isfinite(t1) or t1 < 0:
            raise SpecError(f"threshold must be a finite number >= 0, got {t1}")
        use_adapt = (self.adapt.enabled and spec.adapts) if adapt is None else (bool(adapt) and spec.adapts)
        cfg = K.pack_cfg(
            method=spec.code, dt=self.sample_interval, lead=self.lead, hidden=self.hidden, max_gap=self.max_gap,
            lam=self.points.lam, Wm=self.points.Wm, Wc=self.points.Wc, norm=norm_array(self.normaliser),
            yaw=self.yaw.to_array(), phys=self.physics.to_array()[:3],  # the kernel has no travel resistance
            w=np.concatenate([np.asarray(self.detector.w1, float), np.asarray(self.detector.w2, float).ravel()]),
            t1=t1, t2=self.detector.gamma * t1, adapt=1.0 if use_adapt else 0.0,
            lr=self.adapt.learning_rate, s_rate=self.adapt.s_rate, grad_clip=self.adapt.grad_clip,
            beta1=self.adapt.beta1, beta2=self.adapt.beta2, eps=self.adapt.eps,
            p_floor=P_FLOOR, p_ceiling=P_CEILING, limit=STATE_LIMIT, gate=self.gating.gates(),
            gate_release=self.gating.release_steps(self.sample_interval))
        mats = np.stack([fit.process_noise, fit.measurement_noise, fit.initial_cov]).astype(np.float64)
        return cfg, np.ascontiguousarray(mats)

    def new_state(self) -> K.KernelState:
        return K.KernelState.new(self.detector.window, self.theta, self.lead)

    # -- running --------------------------------------------------------------------------------
    def check_rate(self, trace: pd.DataFrame, source: str | None = None) -> None:
        """A trace sampled at another rate than the model's is an :class:`InputError`."""
        from vids.trace import sample_interval

        if len(trace) < 2:
            return
        dt = sample_interval(trace)
        if abs(dt / self.input_interval - 1.0) > RATE_TOLERANCE:
            raise InputError(
                f"trace sampled every {dt:.6g} s ({1 / dt:.4g} Hz) but the model was trained at "
                f"{self.input_rate:.4g} Hz; resample the trace or train a model at this rate",
                file=source, column="t")

    def prepare(self, trace: pd.DataFrame, source: str | None = None) -> pd.DataFrame:
        """Check a validated trace against the model (rate, channels); absent core channels as zeros.

        A trace that lacks a channel the model was trained with, or has one of ``brake``, ``steer``,
        ``yaw_rate`` the model was trained without, is an :class:`InputError` naming the column.
        """
        from vids.trace import ABSENT_OK, complete_channels

        self.check_rate(trace, source)
        for c in self.channels:
            if c not in trace.columns:
                raise InputError(f"the model was trained with {c!r} but the trace has no such column; "
                                 f"use a trace with the model's channels ({', '.join(self.channels) or 'none'} "
                                 "besides t, throttle, speed, accel) or train a model without it",
                                 file=source, column=c)
        c = self.response_column
        if c is not None and c not in trace.columns:
            raise InputError(f"the model's command-response test runs on {c!r} (its training logs had no brake "
                             "pedal) but the trace has no such column; use a trace with it or train a model "
                             "without it", file=source, column=c)
        for c in ABSENT_OK:
            if c in trace.columns and c not in self.channels:
                raise InputError(f"the trace has {c!r} but the model was trained without it; drop the column "
                                 "or train a model on traces that have it", file=source, column=c)
        return complete_channels(trace)

    def detect(self, trace, method: str = DEFAULT_METHOD, threshold: float | None = None,
               adapt: bool | None = None) -> pd.DataFrame:
        """Verdicts for every sample of ``trace`` (a DataFrame or a path).

        Returns
        -------
        pandas.DataFrame
            ``t, alarm, s1, s2, r_speed, r_yaw_rate, r_accel, nis, gated,
            missing, reset, bridged`` (+ ``attack`` when the trace has it);
            docs/design.md "Verdicts".  ``gated`` is a bitmask of the readings left
            out of the update by the innovation gate (1 speed, 2 yaw_rate,
            4 accel; always 0 with the gate off); ``nis`` is over the readings
            used in the update.  ``missing``, ``reset``, ``bridged`` are the
            streaming :class:`~vids.pipeline.monitor.Verdict`'s: 1 where a
            reading or command was absent, 1 where the filter was
            (re)initialised, the number of predict-only steps inserted for
            missing samples before this one.  With the Page test on (robust
            profile), also ``page`` (its statistic) and ``page_alarm``, and
            ``alarm`` is the window test's alarm or ``page_alarm``.
        """
        from vids.pipeline.rate import decimate, expand

        full = self.checked_trace(trace)
        trace = decimate(full, self.decimation)
        cfg, mats = self.kernel_config(method, threshold, adapt)
        table = self.verdicts(trace, run_trace(self.new_state(), cfg, mats, trace), method, threshold)
        return expand(table, full, self.decimation)

    def checked_trace(self, trace, source: str | None = None) -> pd.DataFrame:
        """``trace`` (a DataFrame or a path) read, validated and checked against the model (:meth:`prepare`)."""
        from vids.trace import read_trace, validate_trace

        if isinstance(trace, (str, os.PathLike)):
            source = str(trace)
            trace = read_trace(trace)
        else:
            trace = validate_trace(trace, source=source)
        return self.prepare(trace, source)

    def verdicts(self, trace: pd.DataFrame, out: np.ndarray, method: str = DEFAULT_METHOD,
                 threshold: float | None = None) -> pd.DataFrame:
        """The verdict table of the kernel outputs ``out`` over a checked ``trace``: the tests that run on
        what the estimator emitted and the suspect column (:func:`vids.pipeline.verdicts.verdicts`).
        :meth:`detect` and the fleet (:mod:`vids.fleet`) both end here; ``threshold``: the kernel's ``t1``
        when it was not the model's."""
        from vids.pipeline.verdicts import verdicts

        return verdicts(self, trace, out, method, threshold)

    def isolation(self, method: str = DEFAULT_METHOD) -> tuple[int, float]:
        """The kinematic check's window (samples) and limit (m/s^2) of :mod:`vids.detect.isolate`."""
        from vids.detect.isolate import WINDOW_S, kinematic_limit

        window = seconds_to_samples(WINDOW_S, self.sample_interval, least=2)
        return window, kinematic_limit(self.methods[method].measurement_noise, window, self.sample_interval)

    def automatic(self, trace: pd.DataFrame, method: str = DEFAULT_METHOD):
        """The automatic-drive mask (:mod:`vids.detect.automatic`) for ``method`` (learned estimator only), or
        None (off, or the trace has no torque channel)."""
        if method != "ukf-mlp":
            return None
        from vids.detect.automatic import automatic_mask

        return automatic_mask(trace, self.automatic_torque, self.sample_interval)

    @property
    def response_column(self) -> str | None:
        """The logged column the command-response model runs on instead of the pedals (``"motor_torque"``,
        for training logs without a brake pedal; :mod:`vids.pipeline.response`), or None."""
        r = self.response
        return None if r is None or r.command == "pedals" else r.command

    def stopping(self, trace: pd.DataFrame, speed: np.ndarray, method: str = DEFAULT_METHOD,
                 braked: bool = True):
        """The coming-to-a-stop mask (:mod:`vids.detect.standstill`) at the filter's ``speed`` for ``method``
        (learned estimator only), or None (off); ``braked=False``: whatever the brake (the last metres of
        any stop, where the command-response test pauses)."""
        if method != "ukf-mlp" or not self.stop_speed > 0.0:
            return None
        from vids.detect.standstill import stopping_mask

        throttle = trace["throttle"].to_numpy(dtype=np.float64)
        brake = trace["brake"].to_numpy(dtype=np.float64) if braked else np.zeros(len(trace))
        return stopping_mask(throttle, brake, speed, self.stop_speed)

    def last_metres(self, trace: pd.DataFrame, speed: np.ndarray, method: str = DEFAULT_METHOD):
        """The last metres of any stop, braked or not (the accelerator released, below the stop speed), where
        the command-response test pauses: :meth:`stopping` at the filter's ``speed`` or the speed reading,
        whichever is lower.  At a stop a car pitches back and its accelerometer reads up to 1.8 m/s^2
        (real i3 drives, docs/results.md "Round 8"); the filter, which integrates that reading, keeps its
        speed above the stop speed while the wheels read 0.7 m/s and less.  A zeroed speed reading pauses the test
        only with the accelerator released, and is seen by the tests on the readings."""
        return self.stopping(trace, np.fmin(speed, trace["speed"].to_numpy(dtype=np.float64)), method,
                             braked=False)

    def coverage_gap(self, trace: pd.DataFrame, speed: np.ndarray, method: str = DEFAULT_METHOD):
        """Where a pedal pressed at the filter's ``speed`` lies in a gap of the training coverage
        (:func:`vids.model.coverage.gap_mask`) for ``method`` (learned estimator only), or None (off)."""
        if method != "ukf-mlp" or not self.coverage_gaps:
            return None
        from vids.model.coverage import HOLD_S, gap_mask

        return gap_mask(self.coverage_gaps, trace["throttle"].to_numpy(dtype=np.float64),
                        trace["brake"].to_numpy(dtype=np.float64), speed,
                        seconds_to_samples(HOLD_S, self.sample_interval))

    def unseen_brake_for(self, method: str = DEFAULT_METHOD) -> bool:
        """Whether the unseen-brake rule (:mod:`vids.detect.unseen_brake`) applies for ``method``: on, the
        learned estimator, and a model trained without a brake channel."""
        return bool(self.unseen_brake) and method == "ukf-mlp" and "brake" not in self.channels

    def stuck_for(self, method: str = DEFAULT_METHOD):
        """The stuck-reading test's limits for ``method`` (the learned estimator only), or None when off."""
        if method != "ukf-mlp" or len(self.stuck_limits) not in (3, 6) or not any(self.stuck_limits):
            return None
        return np.r_[np.asarray(self.stuck_limits, dtype=np.float64), np.zeros(6 - len(self.stuck_limits))]

    def kinematic_for(self, method: str = DEFAULT_METHOD) -> float:
        """The kinematic test's threshold for ``method`` (the learned estimator only; inf otherwise)."""
        return float(self.kinematic_threshold) if method == "ukf-mlp" else float("inf")

    def response_runner(self, method: str = DEFAULT_METHOD, lateral: bool = False):
        """A fresh :class:`~vids.pipeline.response.ResponseRunner` for ``method`` (the learned estimator
        only: the KF baseline stays the paper's), or None when the model has no such test; ``lateral``:
        the yaw-rate one."""
        model = self.lateral if lateral else self.response
        if model is None or method != "ukf-mlp":
            return None
        from vids.pipeline.response import ResponseRunner

        if lateral:
            return ResponseRunner(model, self.response_config, self.lateral_threshold, self.sample_interval,
                                  restart=True)
        return ResponseRunner(model, self.response_config, self.response_threshold, self.sample_interval,
                              one_sided="brake" not in self.channels,
                              blocked=self.blocked_threshold if np.isfinite(self.blocked_threshold) else None,
                              bank=self.blocked_bank, weak=self.weak_threshold)

    def monitor(self, method: str = DEFAULT_METHOD, threshold: float | None = None,
                adapt: bool | None = None):
        """A streaming :class:`~vids.pipeline.monitor.Monitor` (same kernel as :meth:`detect`; on every
        ``decimation``-th sample, :class:`vids.pipeline.rate.Decimated`)."""
        from vids.pipeline.monitor import Monitor

        monitor = Monitor(self, method, threshold, adapt)
        if self.decimation > 1:
            from vids.pipeline.rate import Decimated

            return Decimated(monitor, self.decimation)
        return monitor

    def save(self, path) -> None:
        """Write the model file atomically (:mod:`vids.pipeline.modelfile`)."""
        from vids.pipeline.modelfile import save_model

        save_model(self, path)


def trace_samples(trace: pd.DataFrame) -> np.ndarray:
    """The ``(n, 7)`` sample matrix of a trace in :data:`kernel.SAMPLE_COLUMNS` order."""
    return np.ascontiguousarray(np.column_stack([trace[c].to_numpy(dtype=np.float64) for c in K.SAMPLE_COLUMNS]))


def run_trace(state: K.KernelState, cfg: np.ndarray, mats: np.ndarray, trace: pd.DataFrame) -> np.ndarray:
    """Run the kernel over a trace from ``state`` (mutated); returns the ``(n, OUT_SIZE)`` outputs."""
    samples = trace_samples(trace)
    out = np.empty((len(samples), K.OUT_SIZE))
    K.run(*state.arrays(), cfg, mats, samples, out)
    return out
