"""Settings profiles of :func:`vids.train`: ``paper`` (the default) and ``robust``.

A profile is a named set of training keywords; keywords given to
:func:`vids.train` override it.  The profile's name is stored in the model file.

``paper`` -- the paper's settings, every one (Section "Parameters" and Table 2):
  :math:`\\gamma = 0.04` (eq. 20); :math:`W_{r1} = [1, 0.01, 0]^T`,
  :math:`W_{r2} = \\mathrm{diag}(1, 0.01, 0)` with the paper's weight 1 on the
  acceleration residual, i.e. ``[0, 0.01, 1]`` over our ``[speed, yaw_rate,
  accel]`` (:mod:`vids.detect.cusum`); online adaptation with Adam at the
  training rate 1e-3 and the rate rule of eq. 14; no innovation gating.  What
  the paper leaves open is vids's choice in both profiles: window ``N = 4``,
  ``S_rate = 10``, the MLP's early stopping (epoch cap 1000 = the paper's), the
  threshold calibration.

``robust`` -- vids's deployable profile and the default of :func:`vids.train`
  (docs/results.md, "Detection beyond the protocol"):

  * innovation gating of speed and yaw rate at 8 standard deviations, 2.5 s
    release (:mod:`vids.estimate.gating`): a DoS-zeroed speed reading is
    predicted through instead of followed, so its residual lasts the whole
    pulse and vanishes when it ends.  Acceleration is not gated: it jumps
    legitimately (gear-shift torque interruptions, coming to a stop), and a
    gated acceleration then locks the state onto the MLP's open-loop guess;
  * :math:`W_{r1} = [0.5, 0.01, 1]` over ``[speed, yaw_rate, accel]``: the
    speed residual counts (:math:`W_{r2}` as the paper).  A larger speed weight
    catches more speed-DoS pulses at the calibrated threshold, a smaller one
    serves the acceleration DoS (whose speed and acceleration residuals have
    opposite signs and partly cancel in :math:`s_1`);
  * window ``N = 2`` (0.1 s): less smearing of each pulse into the off phase;
  * ``gamma = 0``: the variance test suppresses DoS alarms (a zeroed reading is
    noise-free, a blocked actuator a steady offset);
  * adaptation at 1e-4: at 1e-3 single-sample steps learn the attacks;
  * a second test, a two-sided Page CUSUM on the acceleration residual with
    drift 0.2 m/s^2 (:mod:`vids.detect.page`), calibrated by the same rule: a
    blocked pedal keeps the residual on one side for the whole pulse, which the
    short window cannot tell from a gear shift at 1 false alarm per hour; it counts only
    the share of that residual the command-response model confirms (``page_explain_tau``
    0.2 s: a launch the 5-input MLP under-predicts is not evidence), headroom 4
    (docs/results.md, "Round 19");
  * the command-response test (:mod:`vids.pipeline.response`): acceleration predicted from
    the commands of the last second and the speed, never from the measured acceleration (the gear
    only with ``response_gear=True``: as an input it made the model confident in gear-and-command
    combinations the training drives never had); a Page CUSUM on its normalised residual (without a brake channel, an
    unlogged brake and another pedal map look like attacks: the model then runs on the logged motor
    torque, what drives the car, and is off when there is none);
  * the blocked-command test (:mod:`vids.detect.blocked`): the same model with the commands zeroed;
    a likelihood ratio says when the car moves as if it got no commands;
  * the joint test (:mod:`vids.detect.joint`): the Page test and the strongest of the command-response tests past
    0.7 of their thresholds at once (geometric mean): two models that agree, where each alone stays under its own;
  * the kinematic test (:mod:`vids.detect.isolate`): speed and accelerometer must agree;
  * the step test (:mod:`vids.detect.step`): the kinematic check over 0.3 s, for a reading that jumps;
  * the drop test (:mod:`vids.detect.drop`): a speed reading that falls to zero from a speed no attack-free
    stop left from (below walking pace, where the other reading tests stand aside);
  * the still test (:mod:`vids.detect.still`): an accelerometer that changes while the car stands still with the
    accelerator released (where every other test stands aside);
  * automatic drive (:mod:`vids.detect.automatic`): with a motor-torque channel, a released pedal
    with driving torque (cruise control) pauses the pedal-based tests until the accelerator is pressed;
  * coming to a stop (:mod:`vids.detect.standstill`): with neither pedal pressed below 1 m/s, or
    standing (below 0.15 m/s) with the accelerator released, the pedal-based tests abstain;
  * a pedal where the training drives never pressed it at that speed (:mod:`vids.model.coverage`):
    the pedal-based tests abstain while it is pressed and for 1 s after (``coverage_abstain``);
  * the unseen brake (:mod:`vids.detect.unseen_brake`): without a brake channel, a released pedal's
    deceleration beyond the prediction (a negative acceleration innovation) is left out of the window
    and Page tests: the driver may be braking;
  * the stuck-reading test (:mod:`vids.detect.stuck`): a reading that repeats one value exactly
    for longer than attack-free driving ever did, while the car moves;
  * thresholds cross-fitted on held-out folds (:mod:`vids.pipeline.crosscal`);
  * traces sampled faster than 25 Hz run on every ``m``-th sample, so that the detector never runs above
    20 Hz, where its per-sample settings were measured (:mod:`vids.pipeline.rate`);
  * the lateral response test (the same model and test on the yaw rate from the steering, when the
    logs have both): headroom 6 over its calibration, and its sums restart once an alarm has ended;
    on the sedan and the van it found a 0.05 rad/s yaw-rate bias in 8 and 6 of 8 windows and a 0.06
    steering bias in 8 of 8, with no false alarm in 2 h of attack-free driving each (at headroom 3
    and without the restart: 1.5 per hour on the sedan, docs/results.md).

Both calibrate ``t1`` for 1 false alarm per hour of attack-free driving
(:mod:`vids.detect.calibrate`).

Examples
--------
>>> sorted(PROFILES)
['paper', 'robust']
>>> PROFILES["paper"].settings["gamma"], PROFILES["paper"].settings["adapt_learning_rate"]
(0.04, 0.001)
>>> profile_settings("robust", gamma=0.01)["gamma"]
0.01
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Mapping

from vids.detect.cusum import PAPER_GAMMA, W_R1, W_R2, WINDOW
from vids.errors import SpecError

DEFAULT_PROFILE = "robust"


@dataclass(frozen=True)
class Profile:
    """A named set of :func:`vids.train` keywords."""

    name: str
    description: str
    settings: Mapping[str, object]


PROFILES: dict[str, Profile] = {
    "paper": Profile("paper", "the paper's settings: gamma 0.04, W_r1/W_r2 on accel and yaw rate, "
                              "adaptation lr 1e-3, no gating", {
                         "window_s": WINDOW * 0.05, "gamma": PAPER_GAMMA, "w1": W_R1, "w2": W_R2,
                         "adapt": True, "adapt_learning_rate": 1e-3, "gate": 0.0, "page_drift": 0.0,
                     }),
    "robust": Profile("robust", "deployable: speed/yaw-rate innovation gating, speed residual weighted, "
                                "window 2, gamma 0, adaptation lr 1e-4, Page CUSUM on accel", {
                          "window_s": 0.1, "gamma": 0.0, "w1": (0.5, 0.01, 1.0), "w2": W_R2,
                          "adapt": True, "adapt_learning_rate": 1e-4, "gate": (8.0, 8.0, 0.0), "gate_release": 2.5,
                          "page": True, "page_drift": 0.2, "page_weights": (0.0, 0.0, 1.0),
                          "page_explain_tau": 0.2, "page_headroom": 4.0,
                          "response": True, "response_cross_fit": False, "cross_calibrate": True,
                          "kinematic": True, "lateral": True, "stuck": True, "step": True, "drop": True, "still": True, "automatic": True, "blocked": True, "joint": True,
                          "standstill": True, "unseen_brake": True, "coverage_abstain": True,
                          "native_max_hz": 25.0,
                      }),
}


def get_profile(name: str) -> Profile:
    """The profile ``name``; a :class:`~vids.errors.SpecError` names the choices otherwise."""
    try:
        return PROFILES[name]
    except (KeyError, TypeError):
        raise SpecError(f"unknown profile {name!r}; choose one of {', '.join(PROFILES)}") from None


def profile_settings(name: str, **overrides) -> dict:
    """The profile's keywords with ``overrides`` on top."""
    return {**get_profile(name).settings, **overrides}
