"""The catalogue of simulated vehicles: one registry, name -> (car, sensors, description).

Each entry has its own powertrain, mass, aerodynamics, tyres and sensor noise.
``simulate(..., vehicle="van")`` and ``vids simulate --vehicle van`` look a name up
here; ``sedan`` is the default (the defaults of :class:`VehicleParams` and
:class:`SensorParams`).  A new vehicle is one more entry in :data:`VEHICLES`.

The figures are those of typical cars of each kind (kerb weight plus driver, Cd and
frontal area, torque curves, gear ratios, tyre sizes); the electric car follows a
BMW i3 (125 kW / 250 N m motor, one 9.665 reduction, rear drive, 155/70 R19 tyres,
one-pedal regeneration of up to about 1.7 m/s^2).  Their 0-100 km/h times, top
speeds, coast-down, step steer (against CommonRoad) and regeneration are checked in
``tests/test_simulate_vehicles.py``.

Examples
--------
>>> list(VEHICLES)
['sedan', 'van', 'ev', 'towing']
>>> car, sensors = resolve_vehicle("ev")
>>> car.powertrain, car.gear_ratios, round(car.mass)
('electric', (9.665,), 1350)
>>> resolve_vehicle(None) == (VehicleParams(), SensorParams())
True
>>> resolve_vehicle("bus")
Traceback (most recent call last):
...
vids.errors.SpecError: unknown vehicle 'bus' (choose from sedan, van, ev, towing, or drawn:N)
"""

from __future__ import annotations

import dataclasses
import math
from typing import NamedTuple

from vids.errors import SpecError
from vids.simulate.params import SensorParams, VehicleParams


class Vehicle(NamedTuple):
    """One catalogue entry."""

    params: VehicleParams
    sensors: SensorParams
    description: str


def electric_torque_curve(torque: float, power: float, top_rpm: float,
                          step_rpm: float = 250.0) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """Full-pedal motor torque: constant ``torque`` up to the base speed, then constant ``power``.

    ``T(n) = min(T_max, P / omega)``, ``omega = 2 pi n / 60``, sampled every
    ``step_rpm`` in the constant-power range (so the plant's linear interpolation of
    ``1/omega`` is within 0.1 %), falling to 0 over the last 200 rpm before ``top_rpm``
    (the speed limiter).  Returns ``(rpm, torque)`` for ``torque_rpm`` / ``torque_max``.

    >>> rpm, tq = electric_torque_curve(250.0, 125e3, 11300.0)
    >>> rpm[0], round(rpm[1]), tq[:2]     # base speed P / T = 500 rad/s
    (0.0, 4775, (250.0, 250.0))
    >>> round(tq[-2] * rpm[-2] * 2 * math.pi / 60), tq[-1]
    (125000, 0.0)
    """
    base = power / torque * 60.0 / (2.0 * math.pi)
    knee = top_rpm - 200.0
    rpm = [0.0, base]
    n = base + step_rpm
    while n < knee:
        rpm.append(n)
        n += step_rpm
    rpm.append(knee)
    tq = [torque] + [power / (r * 2.0 * math.pi / 60.0) for r in rpm[1:]]
    tq[1] = torque
    return tuple(rpm) + (top_rpm,), tuple(tq) + (0.0,)


_SEDAN = VehicleParams()

_VAN = VehicleParams(
    mass=2500.0, yaw_inertia=5200.0, cg_to_front=1.45, cg_to_rear=1.60, cg_height=0.75,
    wheel_radius=0.36, wheel_inertia=6.0,
    drag_area=1.15, rolling_coeff=0.013,  # Cd 0.36 x 3.2 m^2; all-season tyres
    # 3.5 l V6: 305 N m at 4000 rpm, 140 kW at 5000 rpm
    torque_rpm=(800, 1000, 1500, 2000, 2500, 3000, 4000, 4500, 5000, 5500, 6000, 6500),
    torque_max=(150, 180, 230, 265, 285, 300, 305, 295, 280, 255, 215, 0),
    drag_torque_base=18.0, drag_torque_per_rpm=0.012, engine_inertia=0.25,
    lock_rpm=1100.0, stall_rpm=2300.0, converter_ratio=2.0, creep_torque=16.0, redline_rpm=6000.0,
    gear_ratios=(2.84, 1.57, 1.00, 0.80), final_drive=3.9, driveline_efficiency=0.88,
    upshift_rpm=(1700.0, 5500.0), downshift_rpm=(900.0, 2300.0), shift_time=0.45, min_shift_interval=1.2,
    brake_force_max=21000.0, friction=0.9,
    max_steer_angle=0.58, steering_ratio=17.0, steer_rate_max=0.6,
    throttle_lag=0.18, brake_lag=0.1, steer_lag=0.08,
    cornering_front=9.0, cornering_rear=13.0, tyre_shape=1.35,
)

_EV_RPM, _EV_TORQUE = electric_torque_curve(250.0, 125e3, 11300.0)
_EV = VehicleParams(
    mass=1350.0, yaw_inertia=2000.0, cg_to_front=1.36, cg_to_rear=1.21, cg_height=0.52,
    wheel_radius=0.345, wheel_inertia=3.2,
    drag_area=0.69, rolling_coeff=0.009,  # Cd 0.29 x 2.38 m^2; narrow low-resistance tyres
    torque_rpm=_EV_RPM, torque_max=_EV_TORQUE, engine_inertia=0.04, redline_rpm=11300.0,
    gear_ratios=(9.665,), final_drive=1.0, driveline_efficiency=0.95,
    powertrain="electric", driven_axle="rear",
    regen_pedal=0.22, regen_torque=75.0, regen_power=50e3, regen_fade_speed=2.5,
    brake_force_max=12000.0, friction=0.95,
    max_steer_angle=0.62, steering_ratio=14.5, steer_rate_max=0.75,
    throttle_lag=0.08, brake_lag=0.08, steer_lag=0.06,
    cornering_front=11.0, cornering_rear=16.0, tyre_shape=1.3,
)

_TOWING = dataclasses.replace(
    _SEDAN, mass=1.3 * _SEDAN.mass, yaw_inertia=1.5 * _SEDAN.yaw_inertia,
    cg_to_front=1.30, cg_to_rear=1.40,  # the hitch load moves the centre of mass back
    drag_area=_SEDAN.drag_area + 0.45, rolling_coeff=0.014,  # a box trailer behind and its tyres
    brake_force_max=1.2 * _SEDAN.brake_force_max,  # the trailer's overrun brake helps a little
    cornering_rear=16.0,  # the loaded rear tyres give less side force per newton of load
)

#: the catalogue: name -> (vehicle, sensors, description); the first is the default
VEHICLES: dict[str, Vehicle] = {
    "sedan": Vehicle(_SEDAN, SensorParams(),
                     "mid-size petrol car, 1.5 t, 6-speed automatic, front drive (the default)"),
    "van": Vehicle(_VAN, SensorParams(speed_sigma=0.06, speed_scale_sigma=0.004, yaw_rate_sigma=0.006,
                                      yaw_rate_bias_sigma=0.003, accel_sigma=0.14, accel_bias_sigma=0.04),
                   "heavy petrol van/SUV, 2.5 t, 4-speed automatic, high drag, soft all-season tyres"),
    "ev": Vehicle(_EV, SensorParams(speed_sigma=0.04, yaw_rate_sigma=0.004, accel_sigma=0.07,
                                    accel_bias_sigma=0.02),
                  "electric city car like a BMW i3, 1.35 t, single-speed, rear drive, one-pedal regeneration"),
    "towing": Vehicle(_TOWING, SensorParams(yaw_rate_sigma=0.006, accel_sigma=0.13),
                      "the sedan towing a trailer: +30 % mass, more drag, same powertrain"),
}
DEFAULT_VEHICLE = "sedan"
#: the names of drawn cars, ``drawn:N`` (:mod:`vids.simulate.draw`)
DRAWN_PREFIX = "drawn:"


def get_vehicle(name: str) -> Vehicle:
    """The catalogue entry ``name``, or the drawn car ``drawn:N`` (:mod:`vids.simulate.draw`).

    An unknown name is a :class:`vids.errors.SpecError` naming the choices.
    """
    if isinstance(name, str) and name.startswith(DRAWN_PREFIX) and name not in VEHICLES:
        from vids.simulate.draw import drawn_vehicle

        return drawn_vehicle(name)
    if not isinstance(name, str) or name not in VEHICLES:
        raise SpecError(f"unknown vehicle {name!r} (choose from {', '.join(VEHICLES)}, or drawn:N)")
    return VEHICLES[name]


def resolve_vehicle(vehicle: str | VehicleParams | None = None,
                    sensors: SensorParams | None = None) -> tuple[VehicleParams, SensorParams]:
    """The car and sensors a drive uses: a catalogue name, or parameters given directly.

    ``None`` is the default vehicle; a name brings its sensors unless ``sensors`` is
    given; explicit :class:`VehicleParams` come with ``sensors`` or the default ones.
    """
    if vehicle is None:
        vehicle = DEFAULT_VEHICLE
    if isinstance(vehicle, VehicleParams):
        return vehicle, sensors or SensorParams()
    entry = get_vehicle(vehicle)
    return entry.params, sensors or entry.sensors
