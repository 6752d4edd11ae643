r"""Coming to a stop: the pedal-based tests abstain at the stop itself.

The last fraction of a second of a stop is a jerk that no model driven by the pedals
follows: the brakes (or the regeneration) hold the car, the speed is clamped at 0 and
the body pitches back: the accelerometer swings by a few m/s^2 within a few tenths of a
second as the speed reaches 0, which the window test (it watches the acceleration
innovation) reads as an anomaly on a log without a brake pedal (docs/results.md, "Round
4").  With neither pedal pressed (as far as the log tells) and the filter's speed below
:data:`STOP_SPEED`:

.. math::
    \mathrm{stop}_k = \big[\, T_k \le u_{rest} \;\wedge\; \hat v_k < v_{stop} \;\wedge\;
        (B_k \le u_{rest} \,\vee\, \hat v_k < v_{stand}) \,\big]

(a log without a brake pedal reads :math:`B = 0`: there the brake that holds the car is unseen;
:math:`v_{stand}` = :data:`STAND_SPEED`: a car that stands, brake held or not, with the accelerator
released)

the window and Page tests abstain and the Page sums restart, and the command-response test pauses
(its state waits, as in automatic drive, :mod:`vids.detect.automatic`): standing on a slope, the
accelerometer reads the slope, which the response test's offset tracker would learn as the moving
car's offset and, after the launch, hold beyond its gate.  The filter's speed :math:`\hat v` is used rather than the
reading, so that a speed reading zeroed by an attack does not mute the tests: the filter
does not follow a reading its gate rejects, and the stuck-reading and step tests watch
the reading itself.  A logged brake that slows the car is in command, and the tests go on
until the car stands: standing, the accelerometer reads the slope (:math:`g \sin\theta`, which a
moving car's accelerometer does not feel), which no command explains, and on a 3 % slope the response
test raised an alarm at every stop (docs/results.md, "Round 5").  The command-response test alone also
pauses in the last metres of a braked stop (the rule with :math:`B = 0`: accelerator released, filter
speed below :data:`STOP_SPEED`): there the regeneration fades, the friction brake grabs and the speed
is clamped at 0: on a small electric car that brakes to every stop, the car slowed 0.5-0.9 m/s^2 more
than the model predicted, and the test alarmed (docs/results.md, "Round 7").  A blocked brake that lets
the car creep is then seen by that test once the car passes :data:`STOP_SPEED`, by the others from
:data:`STAND_SPEED`.  A blocked brake lets the car roll or
creep, and the tests resume as soon as it moves (:data:`STAND_SPEED`).  What is given up: a blocked or zeroed
accelerator at a standstill is seen by the command-response test (the pedal is then
pressed, so the rule does not hold); an accelerometer bias that begins while the car
stands is left to the kinematic, step and stuck-reading tests, which find few of them.

Examples
--------
>>> stopping_mask(np.array([0.0, 0.0, 0.5, 0.0, 0.0, 0.0]), np.array([0.0, 0.0, 0.0, 0.0, 0.3, 0.3]),
...               np.array([5.0, 0.4, 0.4, np.nan, 0.4, 0.05])).tolist()
[False, True, False, False, False, True]

(the last: standing with the brake held)
"""

from __future__ import annotations

import numpy as np

from vids.detect.automatic import PEDAL_REST

#: below this filter speed (m/s), with the accelerator released, the car is coming to a stop or stopped
STOP_SPEED = 1.0
#: below this filter speed (m/s), with the accelerator released, the car stands, whatever the brake
#: (the filter's speed of a standing car stays within about 0.1 m/s of 0; a car that creeps at
#: 0.4 m/s^2 passes it within 0.4 s)
STAND_SPEED = 0.15


def stopping(throttle: float, brake: float, speed: float, stop_speed: float = STOP_SPEED) -> bool:
    """:math:`\\mathrm{stop}_k` for one sample (``speed`` the filter's; NaN throttle or speed: no; NaN brake:
    not pressed)."""
    return throttle <= PEDAL_REST and speed < stop_speed and (not brake > PEDAL_REST or speed < STAND_SPEED)


def stopping_mask(throttle: np.ndarray, brake: np.ndarray, speed: np.ndarray,
                  stop_speed: float = STOP_SPEED) -> np.ndarray:
    """:math:`\\mathrm{stop}_k` over a trace (NaN throttle or speed: no; NaN brake: not pressed)."""
    with np.errstate(invalid="ignore"):
        return (throttle <= PEDAL_REST) & (speed < stop_speed) & (~(brake > PEDAL_REST) | (speed < STAND_SPEED))
