"""Training the command-response tests: the pedal response with its blocked-command bank, and the lateral one.

One step of :func:`vids.pipeline.training.train`, after the filter's thresholds and before the reading tests
(:mod:`vids.pipeline.readings`): fit the command-response model (:mod:`vids.model.response`) on the training
drives, calibrate its Page test (:mod:`vids.detect.response`) and the blocked-command bank's two groups
(:mod:`vids.detect.blocked`) for the false-alarm target, and the lateral model and its test where the logs have
the steering and the yaw rate.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from vids.detect.blocked import WEAK
from vids.errors import InputError
from vids.pipeline.response import (TORQUE_COMMAND, bank_statistics, calibrate_blocked, calibrate_response,
                                    fit_response, torque_command)

#: headroom of the lateral response test over its own calibration
LATERAL_HEADROOM = 6.0
#: headroom of the blocked-command test over its calibration on the training drives (then cross-fitted)
BLOCKED_HEADROOM = 1.5
#: and of its weak group: the model's errors look like a weaker actuator more often than like a blocked one, so
#: its tail is the heavier (docs/results.md, "Round 12")
WEAK_HEADROOM = 2.0


def with_response_tests(model, loaded, dt: float, max_gap: float, channels, resp_cfg, det_cfg, settings,
                        calibration: dict, seed: int, say=lambda msg: None):
    """``model`` with its command-response and lateral tests fitted and calibrated on ``loaded`` (``(name,
    trace)`` pairs of attack-free drives); ``calibration`` gains their records.  ``resp_cfg`` is the
    :class:`~vids.pipeline.response.ResponseConfig`; ``settings`` the profile's switches (``blocked``,
    ``lateral``, ``response_gear``)."""
    rng = np.random.default_rng([int(seed), 7])
    clean = [tr for _, tr in loaded]
    # without a brake channel the pedals do not say what the car should do: an unlogged brake reads as
    # less acceleration than commanded and another pedal map (a drive mode) as more (docs/results.md,
    # "Round 4"). With the motor torque logged, the model runs on what drives the car instead; else no test.
    command = TORQUE_COMMAND if "brake" not in channels and torque_command(clean) else "pedals"
    if resp_cfg.enabled and "brake" not in channels and command == "pedals":
        say("command-response test: off (the training logs have neither a brake channel nor the motor torque)")
    elif resp_cfg.enabled:
        # the gear as a one-hot input only when asked for: a drive that combines a gear with a command the
        # training drives never did (coasting in first gear) is then extrapolated with a confident scale,
        # and each such stretch is a false alarm (docs/results.md, "Round 5")
        use_gear = bool(settings.get("response_gear")) and all(
            "gear" in tr.columns and np.isfinite(tr["gear"].to_numpy(dtype=float)).all() for _, tr in loaded)
        try:
            resp = fit_response(clean, dt, max_gap, resp_cfg, rng, use_gear, command=command)
        except ValueError as exc:
            raise InputError(f"cannot fit the command-response model: {exc}; give longer or more traces") from None
        h, record = calibrate_response(resp, resp_cfg, clean, dt, max_gap, det_cfg.false_alarms_per_hour, rng,
                                       use_gear, one_sided="brake" not in channels)
        calibration["ukf-mlp/response"] = record
        model = replace(model, response=resp, response_config=resp_cfg, response_threshold=h,
                        channels=model.channels + (("gear",) if use_gear else ()))
        say(f"command-response test: {resp.n_in} inputs{' (with gear)' if use_gear else ''}"
            f"{' (on the motor torque)' if command != 'pedals' else ''}, threshold h {h:.4g}")
        if settings.get("blocked") and "brake" in channels:
            blocked, weak = bank_statistics(resp, resp_cfg, clean, dt, max_gap)
            hb, rec = calibrate_blocked(blocked, dt, det_cfg.false_alarms_per_hour, BLOCKED_HEADROOM)
            calibration["ukf-mlp/blocked"] = rec
            model = replace(model, blocked_threshold=hb)
            say(f"blocked-command test: threshold {hb:.4g}")
            if any(hyp[2] == WEAK for hyp in model.blocked_bank):
                hw, rec = calibrate_blocked(weak, dt, det_cfg.false_alarms_per_hour, WEAK_HEADROOM)
                calibration["ukf-mlp/weak"] = rec
                model = replace(model, weak_threshold=hw)
                say(f"its weak group (half the throttle or the brake): threshold {hw:.4g}")
    if resp_cfg.enabled and settings.get("lateral") and "steer" in channels and "yaw_rate" in channels:
        lat = fit_response(clean, dt, max_gap, resp_cfg, rng, False, "yaw_rate")
        # the lateral model's tails are heavier (tyre nonlinearity in tight urban turns): more headroom
        lat_cfg = replace(resp_cfg, headroom=max(resp_cfg.headroom, LATERAL_HEADROOM))
        hl, rec = calibrate_response(lat, lat_cfg, clean, dt, max_gap, det_cfg.false_alarms_per_hour, rng, False,
                                     signal="yaw_rate")
        calibration["ukf-mlp/lateral"] = rec
        model = replace(model, lateral=lat, lateral_threshold=hl, response_config=resp_cfg)
        say(f"lateral response test: threshold h {hl:.4g}")
    return model
