"""Calibrating the tests that compare the readings with each other or with what an attack does.

The kinematic test (:mod:`vids.detect.isolate`), the stuck-reading test (:mod:`vids.detect.stuck`),
automatic drive (:mod:`vids.detect.automatic`) and the alarm tests of :mod:`vids.pipeline.alarms` (the
step test, :mod:`vids.detect.step`) need no model of the vehicle: each is set from the attack-free
training drives alone, after the learned parts are fitted (:func:`vids.pipeline.training.train`).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from vids.pipeline.response import WARMUP_S

#: headroom of the kinematic test over its calibration on the training drives (it is not cross-fitted)
KINEMATIC_HEADROOM = 1.5


def with_reading_tests(model, loaded, dt, det_cfg, settings, calibration: dict, say=lambda msg: None,
                       kernel_runs=None, piece_traces=()):
    """``model`` with the tests that ``settings`` switch on calibrated on the attack-free ``loaded`` drives;
    their calibration records go into ``calibration``.  ``kernel_runs``: the window test's calibration runs
    per method (:meth:`vids.pipeline.alarms.CalibrationData.kernel_outputs`), over the traces
    ``piece_traces``."""
    headroom = float(settings.get("kinematic_headroom", KINEMATIC_HEADROOM))
    if settings.get("kinematic"):
        model = _with_kinematic_test(model, loaded, dt, det_cfg, headroom, calibration)
        say(f"kinematic test: threshold {model.kinematic_threshold:.4g} m/s^2")
    if settings.get("automatic"):
        from vids.detect.automatic import automatic_torque

        model = replace(model, automatic_torque=automatic_torque([tr for _, tr in loaded]))
        if np.isfinite(model.automatic_torque):
            say(f"automatic drive: a released pedal with more than {model.automatic_torque:.3g} N m of motor "
                "torque (cruise control) pauses the pedal-based tests")
    if settings.get("standstill"):
        from vids.detect.standstill import STOP_SPEED

        model = replace(model, stop_speed=STOP_SPEED)
    if settings.get("unseen_brake"):
        model = replace(model, unseen_brake=True)
        if "brake" not in model.channels:
            say("unseen brake: no brake channel, so a released pedal's deceleration beyond the prediction "
                "is left out of the window and Page tests")
    from vids.pipeline.alarms import ALARM_TESTS, CalibrationData

    for name, test in ALARM_TESTS.items():  # the tests behind the alarm-test seam, where the profile has them on
        if test.wanted(settings):
            data = CalibrationData(model, [tr for _, tr in loaded], dt, det_cfg, calibration, settings,
                                   dict(kernel_runs or {}), list(piece_traces))
            params = dict(test.calibrate(data))
            model = replace(model, alarm_tests={**model.alarm_tests, name: params})
            say(test.summary(params))
    if settings.get("stuck"):
        from vids.detect.stuck import READINGS, stuck_limits

        watched = [c for c in READINGS if c != "yaw_rate" or c in model.channels]  # an absent one reads 0
        limits, record = stuck_limits([tr for _, tr in loaded], dt, det_cfg.false_alarms_per_hour, watched)
        calibration["ukf-mlp/stuck"] = record
        model = replace(model, stuck_limits=tuple(float(v) for v in limits))
        say("stuck-reading test: limits %s samples; rolling slowly %s" % tuple(
            ", ".join(f"{n} {int(v)}" for n, v in zip(READINGS, part)) for part in (limits[:3], limits[3:])))
    return model


def _with_kinematic_test(model, loaded, dt, det_cfg, headroom: float, calibration: dict):
    """The model with the kinematic test (:mod:`vids.detect.isolate`) calibrated on the attack-free segments:
    :math:`|\\kappa - b|` after each segment's warm-up, the false-alarms-per-hour rule times ``headroom``,
    never under the check's noise limit."""
    from vids.detect.isolate import kinematic_statistics
    from vids.pipeline.alarms import CalibrationData

    window, limit = model.isolation()
    data = CalibrationData(model, [tr for _, tr in loaded], dt, det_cfg, calibration)
    pieces = [kinematic_statistics(seg, resets, dt, window, limit)[warm:]
              for seg, resets, warm in data.segments(WARMUP_S, least=window + 1)]
    cal = data.rule(pieces)
    calibration["ukf-mlp/kinematic"] = {**cal.to_dict(), "headroom": headroom}
    return replace(model, kinematic_threshold=max(headroom * cal.threshold, limit))
