r"""Coming to a stop: the pedal-based tests abstain at the stop itself.

The last fraction of a second of a stop is a jerk that no model driven by the pedals
follows: the brakes (or the regeneration) hold the car, the speed is clamped at 0 and
the body pitches back.  On the BMW i3's drives the accelerometer goes from
:math:`-2.7` to :math:`+0.7\ \mathrm{m/s^2}` within 0.3 s as the speed reaches 0, and the
window test (which watches the acceleration innovation) fired at 6 of the held-out
trips' stops; that log has no brake pedal.  With neither pedal pressed (as far as the log
tells) and the filter's speed below :data:`STOP_SPEED`:

.. math::
    \mathrm{stop}_k = \big[\, T_k \le u_{rest} \;\wedge\; B_k \le u_{rest} \;\wedge\; \hat v_k < v_{stop} \,\big]

(a log without a brake pedal reads :math:`B = 0`: there the brake that holds the car is unseen)

the window and Page tests abstain and the Page sums restart, and the command-response test pauses
(its state waits, as in automatic drive, :mod:`vids.detect.automatic`): standing on a slope, the
accelerometer reads the slope (-0.67 m/s^2 at one of the i3's stops), which the response test's
offset tracker learned as the moving car's offset and, after the launch, held beyond its gate (23
false alarms in one trip).  The filter's speed :math:`\hat v` is used rather than the
reading, so that a speed reading zeroed by an attack does not mute the tests: the filter
does not follow a reading its gate rejects, and the stuck-reading and step tests watch
the reading itself.  A logged brake that holds the car is in command, and the tests go on
(a blocked brake lets the car roll or creep: on the simulated sedan, masking the stops
regardless of the brake lost 11 of the paper protocol's 590 actuator pulses).  What is given
up: a blocked or zeroed accelerator at a standstill is seen by the command-response test
(the pedal is then pressed, so the rule does not hold); an accelerometer bias that begins
while the car stands is left to the kinematic, step and stuck-reading tests (on the i3's
drives, 15 of 65 such windows were found).

Examples
--------
>>> stopping_mask(np.array([0.0, 0.0, 0.5, 0.0, 0.0]), np.array([0.0, 0.0, 0.0, 0.0, 0.3]),
...               np.array([5.0, 0.4, 0.4, np.nan, 0.4])).tolist()
[False, True, False, False, False]
"""

from __future__ import annotations

import numpy as np

from vids.detect.automatic import PEDAL_REST

#: below this filter speed (m/s), with the accelerator released, the car is coming to a stop or stopped
STOP_SPEED = 1.0


def stopping(throttle: float, brake: float, speed: float, stop_speed: float = STOP_SPEED) -> bool:
    """:math:`\\mathrm{stop}_k` for one sample (``speed`` the filter's; NaN throttle or speed: no; NaN brake:
    not pressed)."""
    return throttle <= PEDAL_REST and not brake > PEDAL_REST and speed < stop_speed


def stopping_mask(throttle: np.ndarray, brake: np.ndarray, speed: np.ndarray,
                  stop_speed: float = STOP_SPEED) -> np.ndarray:
    """:math:`\\mathrm{stop}_k` over a trace (NaN throttle or speed: no; NaN brake: not pressed)."""
    with np.errstate(invalid="ignore"):
        return (throttle <= PEDAL_REST) & ~(brake > PEDAL_REST) & (speed < stop_speed)
