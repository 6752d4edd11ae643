"""The decoded RAV4 drive against comma's own decodes and the phone IMU (the truth).

Both sides are put on the trace's 20 Hz grid the same way (zero-order hold of the
latest sample at or before each grid time, on the shared device clock).

Tolerances, and why (measured values in docs/real-data.md):

* speed: the same wheel-speed signals comma decodes, so RMS < 1e-3 m/s (their CSV
  has 6 decimals);
* steering angle: the same signals, RMS < 1e-6 deg;
* yaw rate against minus the gyro's z (the phone's axes are forward, right, down):
  another sensor, quantised at 0.244 deg/s (0.0043 rad/s) on the car side and with
  its own zero; |bias| < 0.015 rad/s, RMS after removing the bias < 0.006 rad/s,
  and the 0.5 s averages correlate above 0.85 (this fails if the sign is wrong);
* acceleration against the phone's forward axis: the phone is mounted with a
  tilt, so gravity adds a constant; |bias| < 1.0 m/s^2, RMS after the bias
  < 0.8 m/s^2 on raw 20 Hz samples (road and engine vibration), < 0.3 m/s^2 and
  correlation > 0.9 on 0.5 s averages;
* acceleration against the derivative of comma's speed (a third, independent
  check of the sign): correlation > 0.8 on 0.5 s averages.
"""

from __future__ import annotations

import numpy as np
import pytest

from vids.can import ingest
from vids.can.rav4 import RAV4_CAR, RAV4_LOG, read_reference

AVERAGE = 10  # samples: 0.5 s at 20 Hz


@pytest.fixture(scope="module")
def aligned():
    trace, report = ingest(RAV4_LOG, car=RAV4_CAR)
    grid = report.t_start + trace["t"].to_numpy()

    def hold(name, column):
        ref = read_reference(name)
        i = np.searchsorted(ref["t"].to_numpy(), grid, side="right") - 1
        assert (i >= 0).all(), f"{name} starts after the trace"
        return ref[column].to_numpy()[i]

    return {
        "trace": trace,
        "speed": hold("can_speed", "speed_mps"),
        "steer_deg": hold("can_steering_angle", "steering_angle_deg"),
        "yaw_rate": -hold("imu_gyro", "gz"),
        "accel": hold("imu_accelerometer", "ax_forward"),
    }


def moving_average(x, n=AVERAGE):
    return np.convolve(x, np.ones(n) / n, mode="valid")


def rms(x):
    return float(np.sqrt(np.mean(np.square(x))))


def test_speed_equals_comma(aligned):
    diff = aligned["trace"].speed.to_numpy() - aligned["speed"]
    assert rms(diff) < 1e-3


def test_steering_angle_equals_comma(aligned):
    from vids.can.cars import TOYOTA_STEER_FULL_SCALE_DEG

    diff = aligned["trace"].steer.to_numpy() * TOYOTA_STEER_FULL_SCALE_DEG - aligned["steer_deg"]
    assert rms(diff) < 1e-6


def test_yaw_rate_agrees_with_the_gyro(aligned):
    ours, gyro = aligned["trace"].yaw_rate.to_numpy(), aligned["yaw_rate"]
    diff = ours - gyro
    assert abs(diff.mean()) < 0.015
    assert rms(diff - diff.mean()) < 0.006
    assert np.corrcoef(moving_average(ours), moving_average(gyro))[0, 1] > 0.85


def test_accel_agrees_with_the_accelerometer(aligned):
    ours, imu = aligned["trace"].accel.to_numpy(), aligned["accel"]
    diff = ours - imu
    assert abs(diff.mean()) < 1.0
    assert rms(diff - diff.mean()) < 0.8
    smooth = moving_average(ours) - moving_average(imu)
    assert rms(smooth - smooth.mean()) < 0.3
    assert np.corrcoef(moving_average(ours), moving_average(imu))[0, 1] > 0.9


def test_accel_sign_matches_the_speed_derivative(aligned):
    dv = np.gradient(aligned["speed"], 0.05)
    ours = aligned["trace"].accel.to_numpy()
    assert np.corrcoef(moving_average(ours), moving_average(dv))[0, 1] > 0.8


def test_steering_and_yaw_turn_the_same_way(aligned):
    """Both positive to the left: over 0.5 s, steering angle and yaw rate move together."""
    tr = aligned["trace"]
    assert np.corrcoef(moving_average(tr.steer.to_numpy()), moving_average(tr.yaw_rate.to_numpy()))[0, 1] > 0.5
