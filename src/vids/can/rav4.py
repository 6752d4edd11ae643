"""The embedded real drive: 60 s of a 2017 Toyota RAV4 from comma2k19 (MIT, comma.ai).

Files under ``vids/data/rav4/`` (see its README): the raw CAN log
(``can.log.gz``, candump -L, 135,468 frames on four channels) and comma's own
decodes for checking against (``can_speed.csv.gz``, ``can_steering_angle.csv.gz``,
``imu_accelerometer.csv.gz``, ``imu_gyro.csv.gz``), all on one clock (seconds
since the recording device booted).

Examples
--------
>>> RAV4_LOG.name
'can.log.gz'
>>> list(read_reference("imu_gyro").columns)
['t', 'gx', 'gy', 'gz']
"""

from __future__ import annotations

from pathlib import Path

import pandas as pd

RAV4_DIR = Path(__file__).resolve().parent.parent / "data" / "rav4"
RAV4_LOG = RAV4_DIR / "can.log.gz"
#: the car name that decodes the embedded log
RAV4_CAR = "toyota-rav4-2017"
#: comma's decoded references: name -> (columns and units)
REFERENCES = {
    "can_speed": "t, speed_mps (m/s; mean of the four wheel speeds)",
    "can_steering_angle": "t, steering_angle_deg (steering-wheel degrees)",
    "imu_accelerometer": "t, ax_forward, ay_right, az_down (m/s^2, phone IMU)",
    "imu_gyro": "t, gx, gy, gz (rad/s about forward, right, down; phone IMU)",
}


def read_reference(name: str) -> pd.DataFrame:
    """One of comma's reference tables (:data:`REFERENCES`) as a DataFrame."""
    if name not in REFERENCES:
        raise KeyError(f"no reference {name!r}; known: {', '.join(REFERENCES)}")
    return pd.read_csv(RAV4_DIR / f"{name}.csv.gz")
