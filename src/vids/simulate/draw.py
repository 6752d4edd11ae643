"""Drawn vehicles: plausible cars that nobody tuned a detector to, one per seed.

The catalogue (:mod:`vids.simulate.vehicles`) holds the cars vids was developed on, and every
setting of the detector has seen them.  A detector that only holds up there is tuned, not
general.  :func:`draw_vehicle` draws a new passenger car from the ranges that real cars span,
so a benchmark or a user can ask the question a fleet asks of a car nobody has seen:

* the kind: combustion (4 to 10 gears, petrol or diesel torque curve) or electric (one
  reduction, one-pedal regeneration from none to strong), front or rear drive;
* mass 1.0-2.6 t, and what follows from it with some spread: wheelbase, yaw inertia
  ``I_z ~ m a b``, frontal area, wheel inertia ``~ m r^2``, braking force ``m (8..10) m/s^2``;
* specific power 45-130 W/kg (petrol), 40-95 (diesel) or 50-160 (electric), the peak torque set so
  that ``max_n T(n) omega(n)`` is that power;
* gears spread geometrically between a first ratio of 2.8-4.8 and a top ratio of 0.6-1.0,
  the final drive set for 1,900-3,000 rpm at 36 m/s in top; shift points kept a margin
  apart so that no shift is followed by the opposite one at the same speed, and a coasting
  engine shifted down above its idle;
* actuator lags, tyres and sensor noise each in the span of the catalogue and beyond it
  (noisier sensors than any catalogue car are allowed).

Draws are named ``drawn:N`` (N a non-negative integer, the seed of the draw), anywhere a vehicle
name is accepted: ``simulate(..., vehicle="drawn:7")``, ``vids simulate --vehicle drawn:7``.
The same N gives the same car on every machine.

>>> a, b = draw_vehicle(np.random.default_rng(7)), drawn_vehicle("drawn:7")
>>> a == b and a.params.mass == b.params.mass
True
>>> drawn_vehicle("drawn:x")
Traceback (most recent call last):
...
vids.errors.SpecError: vehicle 'drawn:x': N of drawn:N must be a non-negative integer
"""

from __future__ import annotations

import math

import numpy as np

from vids.errors import SpecError
from vids.simulate.params import SensorParams, VehicleParams
from vids.simulate.vehicles import DRAWN_PREFIX, Vehicle, electric_torque_curve

#: the lowest engine speed of every drawn torque curve, rpm
IDLE_RPM = 800.0
#: the speed at which the top gear's engine speed is set (130 km/h)
_CRUISE = 36.0


def _uniform(rng: np.random.Generator, lo: float, hi: float) -> float:
    return float(rng.uniform(lo, hi))


def _engine_curve(rng: np.random.Generator, power: float, diesel: bool) -> tuple[tuple, tuple, float]:
    """A combustion engine's full-throttle torque curve with peak power ``power`` (W).

    Piecewise linear in the torque's fraction of its peak: a part at idle, a rise to a plateau
    (diesel: early and short; petrol: later and wide), a fall to a fraction at the redline and
    zero 300 rpm above it.  Returns ``(rpm, torque, redline)``.
    """
    if diesel:
        redline = _uniform(rng, 4300.0, 5000.0)
        start, width, idle, top = _uniform(rng, 1500, 2000), _uniform(rng, 500, 1200), _uniform(rng, 0.3, 0.45), 0.5
    else:
        redline = _uniform(rng, 5800.0, 7200.0)
        start, width, idle, top = _uniform(rng, 2000, 4000), _uniform(rng, 800, 2500), _uniform(rng, 0.45, 0.62), 0.75
    end = min(start + width, redline - 800.0)
    rpm = np.array([IDLE_RPM, 1000.0, start, end, redline, redline + 300.0])
    shape = np.array([idle, idle + 0.1 * (1 - idle), 1.0, 1.0, top, 0.0])
    grid = np.linspace(IDLE_RPM, redline + 300.0, 12)
    frac = np.interp(grid, rpm, shape)
    peak = power / float(np.max(frac * grid * 2.0 * math.pi / 60.0))
    return tuple(float(round(n)) for n in grid), tuple(float(round(peak * f, 1)) for f in frac), float(round(redline))


def _gears(rng: np.random.Generator, count: int) -> tuple[float, ...]:
    """``count`` ratios between a first and a top ratio, the steps shrinking a little towards the top."""
    first = _uniform(rng, 2.8, 3.4) if count <= 4 else _uniform(rng, 3.4, 4.8)
    top = _uniform(rng, 0.8, 1.0) if count <= 4 else _uniform(rng, 0.6, 0.85)
    x = np.linspace(0.0, 1.0, count) ** _uniform(rng, 0.8, 0.95)  # < 1: larger steps low down
    return tuple(float(round(first * (top / first) ** xi, 3)) for xi in x)


def _shift_points(rng: np.random.Generator, gears: tuple[float, ...], redline: float) -> tuple[tuple, tuple]:
    """Up- and downshift engine speeds (closed, full throttle) with a margin past each ratio step.

    A coasting engine is shifted down above its idle (``IDLE_RPM`` and a margin), and shifted up only where
    the next gear keeps it 25 % above that, as a gearbox's controller does.
    """
    step = max(a / b for a, b in zip(gears, gears[1:]))
    down_closed = max(_uniform(rng, 0.15, 0.19) * redline, IDLE_RPM + _uniform(rng, 100.0, 300.0))
    up = (max(_uniform(rng, 0.27, 0.34) * redline, 1.25 * step * down_closed), _uniform(rng, 0.86, 0.93) * redline)
    down = (down_closed, min(_uniform(rng, 0.33, 0.42) * redline, 0.8 * up[1] / step))
    return tuple(float(round(u)) for u in up), tuple(float(round(d)) for d in down)


def _body(rng: np.random.Generator, mass: float) -> dict:
    heavy = (mass - 1000.0) / 1600.0  # 0 for the lightest, 1 for the heaviest
    wheelbase = 2.35 + 0.9 * heavy + _uniform(rng, -0.12, 0.12)
    front = _uniform(rng, 0.40, 0.52)  # share of the wheelbase from the front axle to the centre of mass
    a, b = front * wheelbase, (1.0 - front) * wheelbase
    radius = 0.29 + 0.1 * heavy + _uniform(rng, -0.02, 0.02)
    return dict(
        mass=mass, yaw_inertia=round(mass * a * b * _uniform(rng, 0.95, 1.2)), cg_to_front=round(a, 3),
        cg_to_rear=round(b, 3), cg_height=round(0.48 + 0.35 * heavy + _uniform(rng, -0.04, 0.04), 3),
        wheel_radius=round(radius, 3), wheel_inertia=round(0.025 * mass * radius ** 2 * _uniform(rng, 0.85, 1.2), 2),
        drag_area=round(0.55 + 0.6 * heavy + _uniform(rng, -0.05, 0.1), 3),
        rolling_coeff=round(_uniform(rng, 0.009, 0.015), 4),
        brake_force_max=round(mass * _uniform(rng, 8.0, 10.0), -2), friction=round(_uniform(rng, 0.85, 1.05), 3),
        max_steer_angle=round(_uniform(rng, 0.5, 0.62), 3), steer_rate_max=round(_uniform(rng, 0.55, 0.85), 3),
        brake_lag=round(_uniform(rng, 0.06, 0.11), 3), steer_lag=round(_uniform(rng, 0.05, 0.09), 3),
        cornering_front=round(_uniform(rng, 8.5, 13.0), 2), tyre_shape=round(_uniform(rng, 1.2, 1.45), 3),
        driven_axle="rear" if rng.random() < 0.35 else "front")


def _combustion(rng: np.random.Generator, mass: float) -> tuple[dict, str]:
    diesel = bool(rng.random() < 0.3)
    # most cars are modest, a few are quick: 45-130 W/kg (diesel 40-95), skewed to the low end
    power = mass * (40.0 + 55.0 * rng.random() ** 1.5 if diesel else 45.0 + 85.0 * rng.random() ** 1.5)
    rpm, torque, redline = _engine_curve(rng, power, diesel)
    count = int(rng.choice([4, 5, 6, 6, 7, 8, 8, 9, 10]))
    gears = _gears(rng, count)
    up, down = _shift_points(rng, gears, redline)
    kind = f"{'diesel' if diesel else 'petrol'}, {power / 1e3:.0f} kW, {count}-speed"
    return dict(torque_rpm=rpm, torque_max=torque, redline_rpm=redline, gear_ratios=gears, upshift_rpm=up,
                downshift_rpm=down,
                drag_torque_base=round(_uniform(rng, 8.0, 25.0), 1),
                drag_torque_per_rpm=round(_uniform(rng, 0.006, 0.014), 4),
                engine_inertia=round(_uniform(rng, 0.1, 0.35), 3),
                stall_rpm=round(_uniform(rng, 1800.0, 2800.0)), creep_torque=round(_uniform(rng, 8.0, 16.0), 1),
                driveline_efficiency=round(_uniform(rng, 0.86, 0.93), 3),
                shift_time=round(_uniform(rng, 0.15, 0.45), 2),
                min_shift_interval=round(_uniform(rng, 0.6, 1.2), 2),
                throttle_lag=round(_uniform(rng, 0.1, 0.25), 3)), kind


def _electric(rng: np.random.Generator, mass: float) -> tuple[dict, str]:
    power = mass * _uniform(rng, 50.0, 160.0)
    torque = power / 1e3 * _uniform(rng, 1.8, 2.6)  # N m per kW of the catalogue's motors
    top_rpm = _uniform(rng, 11000.0, 16000.0)
    rpm, tq = electric_torque_curve(round(torque), round(power, -3), round(top_rpm, -2))
    regen = _uniform(rng, 0.0, 0.22)
    regen_torque = torque * _uniform(rng, 0.15, 0.35) * (regen / 0.22 if regen > 0.03 else 0.0)
    kind = f"electric, {power / 1e3:.0f} kW, regeneration below pedal {regen:.2f}"
    return dict(torque_rpm=rpm, torque_max=tq, redline_rpm=rpm[-1], final_drive=1.0, engine_inertia=round(_uniform(rng, 0.03, 0.06), 3),
                driveline_efficiency=round(_uniform(rng, 0.93, 0.96), 3), powertrain="electric",
                regen_pedal=round(regen if regen > 0.03 else 0.0, 3), regen_torque=round(regen_torque, 1),
                regen_power=round(_uniform(rng, 20e3, 80e3), -3), regen_fade_speed=round(_uniform(rng, 2.0, 3.0), 2),
                throttle_lag=round(_uniform(rng, 0.05, 0.1), 3)), kind


def _sensors(rng: np.random.Generator) -> SensorParams:
    return SensorParams(
        speed_sigma=round(_uniform(rng, 0.03, 0.09), 3), speed_scale_sigma=round(_uniform(rng, 0.002, 0.007), 4),
        yaw_rate_sigma=round(_uniform(rng, 0.003, 0.008), 4), yaw_rate_bias_sigma=round(_uniform(rng, 0.001, 0.003), 4),
        accel_sigma=round(_uniform(rng, 0.07, 0.2), 3), accel_bias_sigma=round(_uniform(rng, 0.02, 0.06), 3))


def draw_vehicle(rng: np.random.Generator) -> Vehicle:
    """One plausible passenger car and its sensors, drawn with ``rng`` (see the module's ranges)."""
    mass = round(_uniform(rng, 1000.0, 2600.0), -1)
    electric = bool(rng.random() < 0.3)
    body = _body(rng, mass)
    drive, kind = (_electric if electric else _combustion)(rng, mass)
    body["cornering_rear"] = round(body["cornering_front"] * _uniform(rng, 1.3, 1.6), 2)  # understeer
    radius = body["wheel_radius"]
    if electric:  # one reduction: the motor's top speed at 45-55 m/s
        drive["gear_ratios"] = (round(drive["redline_rpm"] * 2 * math.pi / 60 * radius / _uniform(rng, 45, 55), 3),)
    else:  # the top gear at 1,900-3,000 rpm at 130 km/h
        n_cruise = _uniform(rng, 1900.0, 3000.0) * 2 * math.pi / 60
        drive["final_drive"] = round(n_cruise * radius / (_CRUISE * drive["gear_ratios"][-1]), 3)
    params = VehicleParams(**body, **drive)
    description = f"drawn car, {mass / 1e3:.2f} t, {kind}, {params.driven_axle} drive"
    return Vehicle(params, _sensors(rng), description)


def drawn_vehicle(name: str) -> Vehicle:
    """The car named ``drawn:N``: :func:`draw_vehicle` with ``numpy.random.default_rng(N)``."""
    text = name[len(DRAWN_PREFIX):]
    if not text.isdigit():
        raise SpecError(f"vehicle {name!r}: N of drawn:N must be a non-negative integer")
    return draw_vehicle(np.random.default_rng(int(text)))
