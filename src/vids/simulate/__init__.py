"""The embedded vehicle simulator (a stand-in for CARLA).

A passenger car with nonlinear powertrain and tyre dynamics (:mod:`.plant`),
human-like drivers (:mod:`.driver`) on seeded random roads (:mod:`.route`),
noisy sensors (:mod:`.sensors`) and DoS attacks inside the loop (:mod:`.drive`).

>>> sorted(SCENARIOS)
['highway', 'mixed', 'suburban', 'urban']
>>> trace = simulate("highway", duration=3.0, seed=1, attack="dos-actuator:throttle@1s")
>>> int(trace["attack"].sum()) > 0 and bool((trace["applied_throttle"] <= trace["throttle"]).all())
True
"""

from vids.simulate.drive import DriveSetup, drive_setup, simulate
from vids.simulate.driver import DriverProfile
from vids.simulate.openloop import STATE_COLUMNS, initial_state, run_plant
from vids.simulate.params import SensorParams, VehicleParams, sensor_sigmas
from vids.simulate.route import SCENARIOS, RoadType, Route, Scenario

__all__ = [
    "SCENARIOS", "STATE_COLUMNS", "DriveSetup", "DriverProfile", "RoadType", "Route", "Scenario", "SensorParams",
    "VehicleParams", "drive_setup", "initial_state", "run_plant", "sensor_sigmas", "simulate",
]
