"""Built-in cars: a DBC from opendbc plus a signal mapping, by name.

:data:`CARS` is an explicit registry ``name -> CarSpec``.  The Toyota mapping was
checked on one real drive of a 2017 RAV4 (comma2k19, see ``docs/real-data.md``):

* ``speed``: mean of the four ``WHEEL_SPEEDS`` (0x0AA, km/h, 83 Hz); this is the
  speed comma's own processing (openpilot's raw ego speed) reports, and it equals
  comma's ``can_speed.csv`` to 1e-6 m/s.  ``SPEED`` (0x0B4) is the speedometer
  value and reads about 2 % higher.
* ``yaw_rate``: ``KINEMATICS.YAW_RATE`` (0x024, deg/s), positive to the left:
  it correlates +0.75 with minus the phone gyro's z (whose axes are forward, right,
  down), and +0.77 with the steering angle.  It carries a bias of about
  -0.4 deg/s against the gyro on this drive.
* ``accel``: ``KINEMATICS.ACCEL_X`` with ``sign = -1``: the raw signal correlates
  -0.85 with the derivative of the wheel speed, so its axis points backwards.
* ``steer``: ``STEER_ANGLE + STEER_FRACTION`` of ``STEER_ANGLE_SENSOR`` (0x025,
  steering-wheel degrees, positive left, as openpilot reads it) over a stated
  maximum of 540 deg (1.5 turns of the wheel), clipped to [-1, 1].
* ``throttle``: ``GAS_PEDAL.GAS_PEDAL`` (0x2C1), the driver's pedal in percent
  (0.5 % a bit) over 100.  Under adaptive cruise the pedal reads 0 while the
  engine drives the car.
* ``brake``: ``BRAKE_MODULE.BRAKE_PRESSED`` (0x224), the pedal switch (0 or 1),
  as openpilot reads it.  ``BRAKE_PRESSURE`` has no documented unit or full scale.

The other names of the ``toyota_new_mc_pt`` family share the database and so the
mapping, but their signs and scales were not checked on a drive (``checked=False``).

Examples
--------
>>> car = find_car("toyota-rav4-2017")
>>> car.dbc, car.mapping.channel, car.checked
('opendbc:toyota_new_mc_pt', 'can0', True)
>>> find_car("toyota-corola-2017")
Traceback (most recent call last):
...
vids.errors.VidsError: unknown car 'toyota-corola-2017' (did you mean toyota-corolla-2017 or toyota-rav4-2017 or toyota-rav4-2018?); see vids ingest-can --help
"""

from __future__ import annotations

import difflib
from dataclasses import dataclass

from vids.can.mapping import Mapping, parse_mapping
from vids.errors import VidsError

#: the steering-wheel angle (deg) that reads as steer = 1
TOYOTA_STEER_FULL_SCALE_DEG = 540.0

TOYOTA_2017_MAPPING: Mapping = parse_mapping(
    {
        "dbc": "opendbc:toyota_new_mc_pt",
        "channel": "can0",
        "checksum": "toyota",
        "stale_after": 1.0,
        "throttle": {"message": "GAS_PEDAL", "signal": "GAS_PEDAL", "unit": "%"},
        "brake": {"message": "BRAKE_MODULE", "signal": "BRAKE_PRESSED", "unit": "1"},
        "steer": {
            "message": "STEER_ANGLE_SENSOR",
            "signals": ["STEER_ANGLE", "STEER_FRACTION"],
            "combine": "sum",
            "unit": "deg",
            "full_scale": TOYOTA_STEER_FULL_SCALE_DEG,
        },
        "speed": {
            "message": "WHEEL_SPEEDS",
            "signals": ["WHEEL_SPEED_FL", "WHEEL_SPEED_FR", "WHEEL_SPEED_RL", "WHEEL_SPEED_RR"],
            "combine": "mean",
            "unit": "km/h",
        },
        "yaw_rate": {"message": "KINEMATICS", "signal": "YAW_RATE", "unit": "deg/s"},
        "accel": {"message": "KINEMATICS", "signal": "ACCEL_X", "unit": "m/s^2", "sign": -1},
    },
    source="built-in toyota_new_mc_pt mapping",
)


@dataclass(frozen=True)
class CarSpec:
    """A built-in car: its database, its mapping, and what was checked."""

    name: str
    description: str
    mapping: Mapping
    checked: bool = False

    @property
    def dbc(self) -> str:
        return self.mapping.dbc


def _toyota(name: str, description: str, checked: bool = False) -> CarSpec:
    return CarSpec(name, description, TOYOTA_2017_MAPPING, checked)


#: car name -> CarSpec (explicit registry)
CARS: dict[str, CarSpec] = {
    c.name: c
    for c in (
        _toyota("toyota-rav4-2017", "Toyota RAV4 2017 (checked on the comma2k19 drive)", checked=True),
        _toyota("toyota-rav4-2016", "Toyota RAV4 2016 (same database)"),
        _toyota("toyota-rav4-2018", "Toyota RAV4 2018 (same database)"),
        _toyota("toyota-corolla-2017", "Toyota Corolla 2017-19 (same database)"),
        _toyota("toyota-prius-v-2017", "Toyota Prius v 2017 (same database)"),
        _toyota("lexus-es-2017", "Lexus ES 2017-18 (same database)"),
        _toyota("lexus-ct-hybrid-2017", "Lexus CT Hybrid 2017-18 (same database)"),
    )
}


def find_car(name: str) -> CarSpec:
    """The :class:`CarSpec` of ``name``; a one-line :class:`VidsError` if unknown."""
    key = name.strip().lower()
    if key in CARS:
        return CARS[key]
    near = difflib.get_close_matches(key, list(CARS), n=3, cutoff=0.6)
    hint = f" (did you mean {' or '.join(near)}?)" if near else ""
    raise VidsError(f"unknown car {name!r}{hint}; see vids ingest-can --help")
