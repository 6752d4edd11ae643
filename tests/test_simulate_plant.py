"""The plant against physics: closed forms, plausible car figures, and CommonRoad's single-track model."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from vids.simulate import VehicleParams, run_plant
from vids.simulate.params import GRAVITY, pack_vehicle
from vids.simulate.plant import lateral_rates, tyre_force
from vids.simulate.route import straight_route

RATE = 20.0
CAR = VehicleParams()


def constant(n: int, throttle=0.0, brake=0.0, steer=0.0) -> np.ndarray:
    return np.tile([throttle, brake, steer], (n, 1)).astype(float)


def test_full_throttle_top_speed_and_0_100_in_passenger_car_range():
    tr = run_plant(constant(int(150 * RATE), throttle=1.0))
    v = tr["true_speed"].to_numpy()
    t_100 = float(tr["t"][np.argmax(v >= 100 / 3.6)])
    top = v[-1] * 3.6
    assert 6.0 <= t_100 <= 14.0, t_100
    assert 160.0 <= top <= 250.0, top
    assert abs(tr["true_accel"].iloc[-1]) < 0.02  # settled: drag balances the engine
    assert tr["gear"].max() == len(CAR.gear_ratios)  # the box went through its gears
    assert np.all(np.diff(tr["gear"].to_numpy()) >= 0)  # and only upwards


def test_heavier_car_accelerates_and_brakes_less():
    heavy = dataclasses.replace(CAR, mass=1.2 * CAR.mass)
    cmd = constant(int(12 * RATE), throttle=1.0)
    v_normal = run_plant(cmd)["true_speed"].iloc[-1]
    v_heavy = run_plant(cmd, vehicle=heavy)["true_speed"].iloc[-1]
    assert v_heavy < 0.95 * v_normal
    brake = constant(int(2 * RATE), brake=1.0)
    assert run_plant(brake, vehicle=heavy, speed=25.0)["true_speed"].iloc[-1] > \
        run_plant(brake, speed=25.0)["true_speed"].iloc[-1] + 1.0


def test_coast_down_in_neutral_follows_the_closed_form():
    """m_eff dv/dt = -(c_air v^2 + c_roll m g): v(t) = sqrt(a/b) tan(atan(v0 sqrt(b/a)) - sqrt(ab) t)."""
    n = int(60 * RATE)
    tr = run_plant(constant(n), speed=35.0, neutral=np.ones(n))
    m_eff = CAR.mass + CAR.wheel_inertia / CAR.wheel_radius**2
    a, b = CAR.rolling_force / m_eff, CAR.air_coeff / m_eff
    t = tr["t"].to_numpy()
    v_exact = math.sqrt(a / b) * np.tan(np.arctan(35.0 * math.sqrt(b / a)) - math.sqrt(a * b) * t)
    np.testing.assert_allclose(tr["true_speed"], v_exact, rtol=2e-4)
    # and the deceleration at each speed is the force balance (F = c_air v^2 + c_roll m g)
    v = tr["true_speed"].to_numpy()[1:]
    np.testing.assert_allclose(-tr["true_accel"].to_numpy()[1:], a + b * v**2, rtol=2e-3)


def test_engine_braking_when_the_throttle_is_released():
    n = int(5 * RATE)
    in_gear = run_plant(constant(n), speed=20.0)
    neutral = run_plant(constant(n), speed=20.0, neutral=np.ones(n))
    early = slice(10, 20)  # 0.5-1 s: the throttle has closed, the speeds are still close
    extra = neutral["true_accel"].iloc[early].mean() - in_gear["true_accel"].iloc[early].mean()
    assert extra > 0.15  # engine drag through the gearbox
    assert in_gear["true_accel"].iloc[early].max() < -0.35


def test_grade_adds_g_sin_theta():
    n = int(3 * RATE)
    theta = math.atan(0.06)
    up = run_plant(constant(n), speed=20.0, neutral=np.ones(n), route=straight_route(2000.0, grade=theta))
    m_eff = CAR.mass + CAR.wheel_inertia / CAR.wheel_radius**2
    v = up["true_speed"].to_numpy()[1:]
    force = CAR.rolling_force * math.cos(theta) + CAR.air_coeff * v**2 + CAR.mass * GRAVITY * math.sin(theta)
    np.testing.assert_allclose(-up["true_accel"].to_numpy()[1:], force / m_eff, rtol=2e-3)


def test_full_brake_deceleration_and_standstill_hold():
    tr = run_plant(constant(int(6 * RATE), brake=1.0), speed=25.0)
    steady = tr["true_accel"].to_numpy()[10:30]  # after the actuator lag, before the stop
    assert 8.0 <= -steady.mean() <= 9.8
    assert tr["true_speed"].iloc[-1] == 0.0 and tr["true_accel"].iloc[-1] == 0.0  # stopped, and stays
    uphill = run_plant(constant(int(3 * RATE)), route=straight_route(500.0, grade=math.atan(0.1)))
    assert np.all(uphill["true_speed"] == 0.0)  # hill hold: never rolls back


def test_input_delay_and_actuator_lag():
    """Nothing moves before the 50 ms transport delay; then the brake builds up with its time constant."""
    n = int(2 * RATE)
    cmd = constant(n)
    cmd[20:, 1] = 1.0  # brake from t = 1.0 s
    braked = run_plant(cmd, speed=20.0)
    free = run_plant(constant(n), speed=20.0)
    same = np.flatnonzero(braked["true_speed"].to_numpy() != free["true_speed"].to_numpy())
    assert braked["t"][same[0]] == pytest.approx(1.0 + CAR.input_delay + 1 / RATE)  # first sample after 1.05 s
    state = braked["brake_state"].to_numpy()
    k = 20 + int(round(CAR.input_delay * RATE))  # brake state at 1.05 s + 0.1 s: 1 - exp(-0.1/tau)
    assert state[k] == 0.0
    assert state[k + 2] == pytest.approx(1 - math.exp(-0.1 / CAR.brake_lag), rel=0.02)


def test_steering_map_and_rate_limit():
    tr = run_plant(constant(int(3 * RATE), steer=1.0), speed=2.0)
    delta = tr["road_wheel_angle"].to_numpy()
    assert delta[-1] == pytest.approx(CAR.max_steer_angle, rel=1e-3)
    assert np.diff(delta).max() <= CAR.steer_rate_max / RATE + 1e-12


# ---- lateral dynamics against CommonRoad's single-track model ------------------------


def commonroad_matched():
    """CommonRoad vehicle 2 (BMW 320i) parameters, and our car with the same ones."""
    from vehiclemodels.parameters_vehicle2 import parameters_vehicle2

    p = parameters_vehicle2()
    mu, c_s = p.tire.p_dy1, -p.tire.p_ky1 / p.tire.p_dy1
    car = dataclasses.replace(CAR, mass=p.m, cg_to_front=p.a, cg_to_rear=p.b, yaw_inertia=p.I_z, cg_height=p.h_s,
                              friction=mu, cornering_front=mu * c_s, cornering_rear=mu * c_s)
    return p, car


def rk4(f, x, dt):
    k1 = f(x)
    k2 = f(x + 0.5 * dt * k1)
    k3 = f(x + 0.5 * dt * k2)
    k4 = f(x + dt * k3)
    return x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)


@pytest.mark.parametrize("speed", [8.0, 15.0, 25.0, 35.0])
def test_step_steer_yaw_rate_matches_commonroad_single_track(speed):
    """Step steer (a_y <= 1.5 m/s^2) at constant speed: yaw rate within 2 % of CommonRoad's throughout.

    CommonRoad's ``vehicle_dynamics_st`` (linear tyres, vehicle 2) and our single-track
    model with Pacejka tyres of the same cornering stiffness, both integrated by RK4;
    at steady state within 0.2 %.
    """
    from vehiclemodels.vehicle_dynamics_st import vehicle_dynamics_st

    p, car = commonroad_matched()
    params = pack_vehicle(car).scalars
    delta, dt = min(0.01, 1.5 * car.wheelbase / speed**2), 0.002  # lateral acceleration <= 1.5 m/s^2
    ref = np.array([0, 0, delta, speed, 0, 0, 0.0])  # x, y, delta, v, psi, r, beta
    ours = np.zeros(2)  # v_y, r

    def f_ref(x):
        return np.array(vehicle_dynamics_st(list(x), [0.0, 0.0], p))

    def f_ours(x):
        dvy, dr, _ = lateral_rates(speed, x[0], x[1], delta, 0.0, params)
        return np.array([dvy, dr])

    r_ref, r_ours = [], []
    for _ in range(int(3.0 / dt)):
        ref, ours = rk4(f_ref, ref, dt), rk4(f_ours, ours, dt)
        r_ref.append(ref[5])
        r_ours.append(ours[1])
    r_ref, r_ours = np.array(r_ref), np.array(r_ours)
    steady = r_ref[-1]
    assert steady == pytest.approx(speed * delta / car.wheelbase, rel=1e-3)  # CommonRoad's car is neutral steer
    assert r_ours[-1] == pytest.approx(steady, rel=2e-3)
    assert np.max(np.abs(r_ours - r_ref)) < 0.02 * abs(steady)
    assert np.arctan2(ours[0], speed) == pytest.approx(ref[6], rel=0.05, abs=2e-5)  # side slip


def test_full_plant_yaw_gain_matches_commonroad_at_low_lateral_acceleration():
    """The whole plant (actuators, Euler substeps, load transfer) in a gentle steady turn vs the reference gain."""
    _, car = commonroad_matched()
    n = int(40 * RATE)
    cmd = constant(n, throttle=0.17, steer=0.02)
    tr = run_plant(cmd, vehicle=car, speed=20.0)
    last = tr.iloc[-int(RATE):]
    v, r, delta = last["true_speed"].mean(), last["true_yaw_rate"].mean(), last["road_wheel_angle"].mean()
    assert v * r < 2.0  # low lateral acceleration
    assert r / delta == pytest.approx(v / car.wheelbase, rel=0.01)


@pytest.mark.parametrize("speed", [10.0, 20.0, 30.0])
def test_default_car_yaw_gain_is_the_linear_single_track_gain(speed):
    """r / delta = v / (L + K_us v^2) with K_us = (1/g)(1/c_f - 1/c_r) (understeer), at a_y below 1 m/s^2."""
    n = int(30 * RATE)
    hold = {10.0: 0.09, 20.0: 0.16, 30.0: 0.26}[speed]  # about the throttle that holds this speed
    tr = run_plant(constant(n, throttle=hold, steer=0.004), speed=speed)
    last = tr.iloc[-20:]
    v, r, delta = last["true_speed"].mean(), last["true_yaw_rate"].mean(), last["road_wheel_angle"].mean()
    assert v * r < 1.0
    assert r / delta == pytest.approx(CAR.yaw_rate_gain(v), rel=0.02)
    assert r / delta < 0.9 * v / CAR.wheelbase or speed < 15  # understeer lowers the gain at speed


def test_tyre_saturates_nonlinearly():
    fz, c = 8000.0, CAR.cornering_front
    small = tyre_force(0.002, fz, c, CAR.friction, CAR.tyre_shape, CAR.tyre_curvature)
    assert small == pytest.approx(c * fz * 0.002, rel=1e-3)  # linear at small slip
    big = tyre_force(0.15, fz, c, CAR.friction, CAR.tyre_shape, CAR.tyre_curvature)
    assert big < 0.8 * c * fz * 0.15 and big <= CAR.friction * fz  # saturated, bounded by mu F_z
    assert tyre_force(-0.05, fz, c, 1.0, 1.3, 0.0) == -tyre_force(0.05, fz, c, 1.0, 1.3, 0.0)
