"""Calibrating the tests that compare the readings with each other or with what an attack does.

The kinematic and step tests (:mod:`vids.detect.isolate`, :mod:`vids.detect.step`), the
stuck-reading test (:mod:`vids.detect.stuck`) and automatic drive (:mod:`vids.detect.automatic`)
need no model of the vehicle: each is set from the attack-free training drives alone, after the
learned parts are fitted (:func:`vids.pipeline.training.train`).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from vids.detect.calibrate import calibrate
from vids.model.features import segments, usable_rows
from vids.pipeline.response import WARMUP_S

#: headroom of the kinematic test over its calibration on the training drives (it is not cross-fitted)
KINEMATIC_HEADROOM = 1.5


def with_reading_tests(model, loaded, dt, det_cfg, settings, calibration: dict, say=lambda msg: None):
    """``model`` with the tests that ``settings`` switch on calibrated on the attack-free ``loaded`` drives;
    their calibration records go into ``calibration``."""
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
    if settings.get("step"):
        model = _with_kinematic_test(model, loaded, dt, det_cfg, headroom, calibration, step=True)
        say(f"step test: threshold {model.step_threshold:.4g} m/s^2")
    if settings.get("stuck"):
        from vids.detect.stuck import READINGS, stuck_limits

        watched = [c for c in READINGS if c != "yaw_rate" or c in model.channels]  # an absent one reads 0
        limits, record = stuck_limits([tr for _, tr in loaded], dt, det_cfg.false_alarms_per_hour, watched)
        calibration["ukf-mlp/stuck"] = record
        model = replace(model, stuck_limits=tuple(float(v) for v in limits))
        say("stuck-reading test: limits %s samples" % ", ".join(f"{n} {int(v)}" for n, v in zip(READINGS, limits)))
    return model


def _kinematic_pieces(loaded, dt, window: int, limit: float):
    """:math:`|\\kappa - b|` at ``window`` over every attack-free segment, after the warm-up."""
    from vids.detect.isolate import kinematic_statistics

    warm = max(int(round(WARMUP_S / dt)), window + 1)
    pieces = []
    for _, tr in loaded:
        ok = usable_rows(tr)
        seg = segments(tr, dt)
        for s in np.unique(seg[ok]):
            rows = np.flatnonzero(seg == s)
            if len(rows) > warm + 1:
                resets = np.zeros(len(rows), bool)
                resets[0] = True
                pieces.append(kinematic_statistics(tr.iloc[rows], resets, dt, window, limit)[warm:])
    return pieces


def _with_kinematic_test(model, loaded, dt, det_cfg, headroom: float, calibration: dict, step: bool = False):
    """The model with the kinematic test (:mod:`vids.detect.isolate`) calibrated on the attack-free segments;
    ``step``: the step test instead (the same check at the short window, :mod:`vids.detect.step`)."""
    if step:
        from vids.detect.isolate import kinematic_limit
        from vids.detect.step import step_window

        window = step_window(dt)
        limit = kinematic_limit(model.methods["ukf-mlp"].measurement_noise, window, dt)
    else:
        window, limit = model.isolation()
    pieces = _kinematic_pieces(loaded, dt, window, limit)
    cal = calibrate(pieces, [np.ones_like(p) for p in pieces], 0.0, dt, det_cfg.false_alarms_per_hour,
                    det_cfg.false_alarm_rate)
    calibration["ukf-mlp/step" if step else "ukf-mlp/kinematic"] = {**cal.to_dict(), "headroom": headroom}
    h = max(headroom * cal.threshold, limit)
    return replace(model, **{"step_threshold" if step else "kinematic_threshold": h})
