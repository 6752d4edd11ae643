"""Closed-loop simulation of one drive: route, driver, attacks, plant, sensors.

Per sample ``k`` (time ``t_k = k / rate``)::

    x_k (true state) -> driver (sees x delayed by its reaction time) -> command u_k
    -> actuator attacks: a_k = each attack's transform of u_k where active(t_k)
       (freeze, replay, delay read the driver's earlier commands u_0..u_k)
    -> plant integrates [t_k, t_k+1) in substeps of about 2 ms, the actuators
       receiving a delayed by input_delay (50 ms)
    -> sensors read x_k (batch, afterwards) -> sensor attacks transform the readings

The driver reacts to what the attacked car does, so an actuator attack is felt by the
plant and answered by the driver; the trace keeps the driver's commands (what the
bus carries) and logs the plant's inputs in ``applied_*``.

>>> tr = simulate("urban", duration=5.0, seed=3)
>>> len(tr), float(tr["t"].iloc[-1]), int(tr["attack"].sum())
(100, 4.95, 0)
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
import pandas as pd

from vids.attack import CommandLoop, as_attacks
from vids.errors import SpecError
from vids.simulate import plant
from vids.simulate.driver import (
    THROTTLE, DriverContext, DriverProfile, DriverState, LateralPerception, Perception, driver_step, speed_plan,
    throttle_for,
)
from vids.simulate.openloop import car_feel, initial_state, powertrain_columns, sample_times, substeps
from vids.simulate.params import GRAVITY, SensorParams, VehicleParams, pack_vehicle
from vids.simulate.route import KMH, SCENARIOS, Route, Scenario, build_route
from vids.simulate.sensors import measure
from vids.simulate.vehicles import resolve_vehicle
from vids.trace import COMMANDS, MEASUREMENTS, validate_trace

MAX_RATE_HZ = 1000.0
#: the longest drive one call simulates (about 5.8 days at 20 Hz; ~2 GB as a table): longer
#: requests are a SpecError, not an out-of-memory kill
MAX_SAMPLES = 10_000_000

_FEEL_CACHE: dict[VehicleParams, dict[str, list[float]]] = {}


def _feel(vehicle: VehicleParams) -> dict[str, list[float]]:
    if vehicle not in _FEEL_CACHE:
        _FEEL_CACHE.clear()
        _FEEL_CACHE[vehicle] = car_feel(vehicle)
    return _FEEL_CACHE[vehicle]


def _scenario(scenario) -> Scenario:
    if isinstance(scenario, Scenario):
        return scenario
    if scenario not in SCENARIOS:
        raise SpecError(f"unknown scenario {scenario!r} (choose from {', '.join(SCENARIOS)})")
    return SCENARIOS[scenario]


def _check(duration: float, seed: int, rate_hz: float) -> None:
    if not isinstance(duration, (int, float)) or not math.isfinite(duration) or duration <= 0:
        raise SpecError(f"duration must be a positive number of seconds, not {duration!r}")
    if not isinstance(rate_hz, (int, float)) or not math.isfinite(rate_hz) or not 0 < rate_hz <= MAX_RATE_HZ:
        raise SpecError(f"rate must be in (0, {MAX_RATE_HZ:g}] Hz, not {rate_hz!r}")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise SpecError(f"seed must be a non-negative integer, not {seed!r}")
    if duration * rate_hz < 2:
        raise SpecError(f"a drive needs at least 2 samples: duration {duration:g} s at {rate_hz:g} Hz is too short")
    if duration * rate_hz > MAX_SAMPLES:
        raise SpecError(f"duration {duration:g} s at {rate_hz:g} Hz is {duration * rate_hz:.3g} samples, over the "
                        f"{MAX_SAMPLES:,} of one drive; simulate several shorter drives")


class DriveSetup(NamedTuple):
    """Everything a drive is made of before it is driven (all drawn from the seed)."""

    scenario: Scenario
    route: Route
    profile: DriverProfile
    start_speed: float  #: m/s
    context: DriverContext
    driver_noise: list  #: standard normal triples, one per sample
    sensor_rng: np.random.Generator


def drive_setup(scenario="mixed", duration: float = 120.0, seed: int = 0, rate_hz: float = 20.0,
                vehicle: VehicleParams | str | None = None) -> DriveSetup:
    """Draw the route, the driver and the noise of a drive (what :func:`simulate` drives).

    >>> s = drive_setup("urban", 60.0, seed=2)
    >>> s.route.length > 60.0 * 10.0 and len(s.driver_noise) == 1200
    True
    """
    sc = _scenario(scenario)
    _check(duration, seed, rate_hz)
    vehicle = resolve_vehicle(vehicle)[0]
    n = max(2, int(round(duration * rate_hz)))
    seed_route, *seeds = np.random.SeedSequence(int(seed)).spawn(4)
    rng_driver, rng_noise, rng_sensor = (np.random.default_rng(s) for s in seeds)
    profile = DriverProfile.sample(rng_driver)
    v_top = max(max(r.speed_limits_kmh) for r in sc.roads) * KMH * profile.speed_factor * 1.15
    route = build_route(sc, duration * v_top + 300.0, seed_route)
    plan = speed_plan(route.curvature, route.speed_limit, route.ds, profile)
    speed0 = min(rng_driver.uniform(*sc.start_speed_kmh) * KMH, float(plan[0]))
    ctx = DriverContext(
        profile=profile, ds=route.ds, plan=plan.tolist(), curvature=route.curvature.tolist(),
        lane_offset=route.lane_offset.tolist(), stop_at=tuple(route.stop_at.tolist()),
        stop_wait=tuple(route.stop_wait.tolist()), wheelbase=vehicle.wheelbase,
        understeer=vehicle.understeer_gradient, max_steer=vehicle.max_steer_angle, dt=1.0 / rate_hz,
        brake_accel=vehicle.brake_force_max / vehicle.mass, **_feel(vehicle),
    )
    noise = rng_noise.standard_normal((n, 3)).tolist()
    return DriveSetup(sc, route, profile, speed0, ctx, noise, rng_sensor)


def simulate(scenario: str = "mixed", duration: float = 120.0, seed: int = 0, attack=None, rate_hz: float = 20.0,
             vehicle: VehicleParams | str | None = None, sensors: SensorParams | None = None) -> pd.DataFrame:
    """Simulate one drive and return its trace (docs/design.md schema plus ground truth).

    Parameters
    ----------
    scenario : str or Scenario
        A key of :data:`vids.simulate.SCENARIOS` (``urban``, ``suburban``, ``highway``, ``mixed``).
    duration : float
        Seconds of driving; ``round(duration * rate_hz)`` samples from ``t = 0``.
        A shorter drive is the start of a longer one with the same seed.
    seed : int
        Everything random (route, driver, noise, sensor errors) follows from it.
    attack : Attack, str, sequence of them, or None
        Actuator attacks act inside the loop (the driver answers them); sensor attacks
        on the readings afterwards.  A string may join several specs with ``;``.
    rate_hz : float
        Sample rate of commands and sensors.
    vehicle : str or VehicleParams, optional
        A name of :data:`vids.simulate.vehicles.VEHICLES` (default ``sedan``, a mid-size
        passenger car) or the car's parameters.
    sensors : SensorParams, optional
        Sensor parameters (default: the catalogue vehicle's, or :class:`SensorParams`).

    Returns
    -------
    pandas.DataFrame
        ``t, throttle, brake, steer`` (driver's commands), ``speed, yaw_rate, accel``
        (readings after any sensor attack), ``attack`` (0/1), ``applied_*`` (plant
        inputs), ``clean_*`` (readings before sensor attacks), ``true_speed``,
        ``true_yaw_rate``, ``true_accel`` (dv/dt), ``grade`` (rad), ``gear``, ``engine_rpm`` (and for an
        electric car ``motor_torque``, ``regen``), ``x``, ``y``.
    """
    vehicle, sensors = resolve_vehicle(vehicle, sensors)
    try:
        pk = pack_vehicle(vehicle)
    except ValueError as exc:
        raise SpecError(f"vehicle parameters: {exc}") from None
    setup = drive_setup(scenario, duration, seed, rate_hz, vehicle)
    attacks = as_attacks(attack)
    n = len(setup.driver_noise)
    t = sample_times(n, rate_hz)
    label = np.zeros(n, dtype=bool)
    for a in attacks:
        label |= a.active(t)
    loop = CommandLoop([a for a in attacks if a.side == "actuator"], t)
    states, commands, applied = _closed_loop(t, setup, vehicle, pk, loop)

    ax, vy, r, grade = (states[:, i] for i in (plant.S_AX, plant.S_VY, plant.S_R, plant.S_GRADE))
    readings = measure(states[:, plant.S_VX], r, ax - vy * r + GRAVITY * np.sin(grade), sensors, setup.sensor_rng)
    df = pd.DataFrame({"t": t})
    for i, c in enumerate(COMMANDS):
        df[c] = commands[:, i]
    for m, values in zip(MEASUREMENTS, readings):
        df[m] = values
    df["attack"] = label.astype(np.int8)
    for i, c in enumerate(COMMANDS):
        df[f"applied_{c}"] = applied[:, i]
    for m, values in zip(MEASUREMENTS, readings):
        df[f"clean_{m}"] = values
    df["true_speed"], df["true_yaw_rate"], df["true_accel"] = states[:, plant.S_VX], r, ax
    df["grade"], df["gear"] = grade, states[:, plant.S_GEAR].astype(np.int8)
    for name, values in powertrain_columns(states, vehicle, sensors).items():  # engine_rpm (motor_torque, regen)
        df[name] = values
    df["x"], df["y"] = states[:, plant.S_X], states[:, plant.S_Y]
    for a in attacks:
        if a.side == "sensor":
            df = a.apply(df)
    name = setup.scenario.name
    df = validate_trace(df, source=f"simulate({name!r}, seed={seed})")
    df.attrs.update(scenario=name, seed=int(seed), rate_hz=float(rate_hz), attacks=[a.spec() for a in attacks],
                    stops=int(np.sum(setup.route.stop_at < states[-1, plant.S_DIST])),
                    distance=float(states[-1, plant.S_DIST]))
    return df


def _closed_loop(t, setup: DriveSetup, vehicle, pk, loop: CommandLoop):
    """The per-sample loop: driver (Python), actuator attacks (``loop``) and plant (numba).

    Returns states, the driver's commands and what the plant received (``applied``).
    """
    ctx, noise, speed0, route = setup.context, setup.driver_noise, setup.start_speed, setup.route
    n = len(t)
    rate = 1.0 / ctx.dt
    n_sub, dt = substeps(rate)
    whole, split = divmod(int(round(vehicle.input_delay / dt)), n_sub)
    d_long = int(round(ctx.profile.reaction_s * rate))
    d_lat = int(round(ctx.profile.steer_reaction_s * rate))
    packed_route, ds = route.packed(), route.ds
    scalars, gears, torque = pk.scalars, pk.gears, pk.torque
    times = t.tolist()
    states = np.empty((n, plant.N_STATE))
    commands = np.empty((n, 3))
    applied = np.empty((n, 3))
    seen: list[tuple[float, ...]] = []
    x = initial_state(speed0, vehicle)
    st = DriverState()
    if speed0 > 0:  # already cruising: foot on the throttle at about the cruise position
        i = min(int(speed0), len(ctx.resistance) - 1)
        st = st._replace(mode=THROTTLE, throttle=throttle_for(ctx.engine_accel[i], ctx.resistance[i]))
    for k in range(n):
        states[k] = x
        row = x.tolist()
        seen.append((row[plant.S_VX], row[plant.S_AX], row[plant.S_DIST], row[plant.S_EY], row[plant.S_EPSI]))
        lo = seen[max(0, k - d_long)]
        la = seen[max(0, k - d_lat)]
        st, cmd = driver_step(st, times[k], Perception(lo[0], lo[1], lo[2]),
                              LateralPerception(la[0], la[2], la[3], la[4]),
                              noise[k], ctx)
        commands[k] = cmd
        a = loop.step(k, cmd)
        applied[k] = a
        if k == 0:
            x = initial_state(speed0, vehicle, a, route)
            states[0] = x
        if k == n - 1:
            break
        before = applied[max(0, k - whole - 1)]
        after = applied[max(0, k - whole)]
        x = plant.advance(x, before, after, split, n_sub, dt, scalars, gears, torque, packed_route, ds)
    return states, commands, applied


