"""A small nonlinear car for unit tests (independent of vids.simulate).

Longitudinal: first-order powertrain lag towards a speed-dependent traction
minus quadratic drag and rolling resistance; lateral: lagged single-track yaw.
A PI driver tracks a random target-speed profile.  Sensor noise is white.
Attacks are vids's own (:mod:`vids.attack`): the schedule, and the transform applied
inside the loop (actuators) or to the readings (sensors).
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from vids.attack import CommandLoop, Dos, PwmSchedule

SIGMA = {"speed": 0.05, "yaw_rate": 0.004, "accel": 0.05}


def drive(duration=120.0, seed=0, dt=0.05, mass=1500.0, actuator_attack=None, sensor_attack=None,
          noise=True, pwm=None, attacks=()):
    """One drive as a trace DataFrame.

    ``actuator_attack``: tuple of inputs ('throttle', 'brake', 'steer') zeroed at the
    plant on attacked samples; ``sensor_attack``: readings zeroed (a PWM DoS).  ``pwm``
    holds :class:`~vids.attack.PwmSchedule` arguments (default start 20 s, period 2 s,
    duty 0.5).  ``attacks``: further attacks of any mode (actuator ones in the loop).
    """
    rng = np.random.default_rng(seed)
    n = int(round(duration / dt))
    t = np.arange(n) * dt
    # target speed: random levels every 8-20 s, smoothed
    target = np.empty(n)
    k = 0
    level = rng.uniform(8, 25)
    while k < n:
        m = int(rng.uniform(8, 20) / dt)
        target[k:k + m] = level
        level = float(np.clip(level + rng.uniform(-10, 10), 3, 30))
        k += m
    target = np.convolve(np.pad(target, 40, mode="edge"), np.ones(81) / 81, mode="valid")
    steer_cmd = np.convolve(rng.normal(0, 1, n + 200), np.ones(201) / 201, mode="valid")[:n] * 1.5
    steer_cmd = np.clip(steer_cmd, -0.6, 0.6)
    schedule = PwmSchedule(**(pwm or {}))
    dos = [Dos(side, names, schedule) for side, names in (("actuator", actuator_attack), ("sensor", sensor_attack))
           if names]
    attacks = [*dos, *attacks]
    attacked = np.zeros(n, bool)
    for attack in attacks:
        attacked |= attack.active(t)
    loop = CommandLoop([a for a in attacks if a.side == "actuator"], t)
    throttle = np.zeros(n)
    brake = np.zeros(n)
    v, a, r, integ = float(target[0]), 0.0, 0.0, 0.0
    speed, accel, yaw = np.zeros(n), np.zeros(n), np.zeros(n)
    tau, alpha_yaw = 0.25, 0.8
    for k in range(n):
        speed[k], accel[k], yaw[k] = v, a, r
        err = target[k] - v
        integ = float(np.clip(integ + dt * err, -20, 20))
        u = 0.25 * err + 0.03 * integ + 0.1
        throttle[k] = float(np.clip(u, 0, 1))
        brake[k] = float(np.clip(-u * 0.8, 0, 1))
        T, B, S = loop.step(k, (throttle[k], brake[k], steer_cmd[k]))
        force = 4500.0 * T * (1.0 - v / 70.0) - 9000.0 * B - 0.39 * v * v - (170.0 if v > 0.1 else 0.0)
        a_target = force / mass
        a = a + dt / tau * (a_target - a)
        if v <= 0.0 and a < 0.0:
            a = 0.0
        r = alpha_yaw * r + 0.02 * v * S / (1.0 + 0.002 * v * v)
        v = max(v + dt * a, 0.0)
    meas = {"speed": speed, "yaw_rate": yaw, "accel": accel}
    if noise:
        nrng = np.random.default_rng(seed + 10_000)
        meas = {k: x + nrng.normal(0, SIGMA[k], n) for k, x in meas.items()}
        meas["speed"] = np.maximum(meas["speed"], 0.0)
    for attack in attacks:
        if attack.side == "sensor":
            active, rng = attack.active(t), attack.generator()
            for name in attack.channels:
                meas[name] = attack.apply_channel(name, meas[name], t, active, rng)
    df = pd.DataFrame({"t": t, "throttle": throttle, "brake": brake, "steer": steer_cmd, **meas,
                       "true_speed": speed, "true_yaw_rate": yaw, "true_accel": accel})
    if attacks:
        df["attack"] = attacked.astype(np.int8)
    return df


_MODEL = {}


def trained_model(**config):
    """A small model trained on plant drives, cached for the test session (keyed by config)."""
    import vids

    key = tuple(sorted(config.items()))
    if key not in _MODEL:
        opts = {"epochs": 60, "profile": "paper", **config}  # tests name the robust profile where they mean it
        _MODEL[key] = vids.train([drive(150.0, seed=s) for s in (1, 2, 3)], seed=0, **opts)
    return _MODEL[key]


def simulated_robust_model():
    """The default detector trained on three simulated drives of the embedded car (urban, suburban, highway:
    stops included), cached for the test session."""
    import vids
    from vids.simulate import simulate

    if "simulated" not in _MODEL:
        drives = [simulate(p, duration=150, seed=40 + i) for i, p in enumerate(("urban", "suburban", "highway"))]
        _MODEL["simulated"] = vids.train(drives, seed=0, profile="robust")
    return _MODEL["simulated"]
