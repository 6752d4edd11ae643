"""Drawn vehicles: plausible for every seed, the same car for the same seed, and usable by name."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from vids.cli import main
from vids.errors import SpecError
from vids.simulate import run_plant, simulate
from vids.simulate.draw import IDLE_RPM, draw_vehicle, drawn_vehicle
from vids.simulate.params import pack_vehicle
from vids.simulate.vehicles import get_vehicle, resolve_vehicle
from vids.trace import read_trace

RATE = 20.0
SEEDS = range(8)


@given(st.integers(0, 2**32 - 1))
@settings(max_examples=200, deadline=None)
def test_every_draw_is_a_valid_car_whose_shifts_do_not_hunt(seed):
    car, sensors, description = draw_vehicle(np.random.default_rng(seed))
    pack_vehicle(car)  # the plant accepts it
    assert 1000 <= car.mass <= 2600 and car.cornering_rear > car.cornering_front  # an understeering car
    # braking force 8-10 m/s^2 times the mass, rounded to 100 N
    assert 7.95 <= car.brake_force_max / car.mass <= 10.05 and car.yaw_inertia > car.mass
    assert min(sensors.speed_sigma, sensors.accel_sigma, sensors.yaw_rate_sigma) > 0 and "\n" not in description
    if car.electric:
        assert len(car.gear_ratios) == 1 and car.final_drive == 1.0 and 0.0 <= car.regen_pedal <= 0.22
        return
    ratios = np.array(car.gear_ratios)
    assert 4 <= len(ratios) <= 10 and np.all(np.diff(ratios) < 0)
    step = float(np.max(ratios[:-1] / ratios[1:]))
    for up, down in zip(car.upshift_rpm, car.downshift_rpm):  # after an upshift the engine stays above the downshift
        assert up / step > 1.2 * down
    assert car.upshift_rpm[1] < car.redline_rpm and car.downshift_rpm[0] >= IDLE_RPM + 100  # never below idle


def test_the_same_seed_gives_the_same_car_and_others_differ():
    assert draw_vehicle(np.random.default_rng(3)) == drawn_vehicle("drawn:3") == get_vehicle("drawn:3")
    assert resolve_vehicle("drawn:3")[0] == drawn_vehicle("drawn:3").params
    assert len({drawn_vehicle(f"drawn:{k}").params for k in SEEDS}) == len(SEEDS)
    kinds = {drawn_vehicle(f"drawn:{k}").params.powertrain for k in range(20)}
    assert kinds == {"electric", "combustion"}


@pytest.mark.parametrize("name", ["drawn:", "drawn:-1", "drawn:1.5", "drawn:x"])
def test_a_malformed_draw_is_a_one_line_spec_error(name):
    with pytest.raises(SpecError, match="drawn:N must be a non-negative integer") as err:
        simulate("urban", duration=2.0, vehicle=name)
    assert "\n" not in str(err.value)


@pytest.fixture(scope="module")
def full_throttle():
    return {k: run_plant(np.tile([1.0, 0.0, 0.0], (int(150 * RATE), 1)), vehicle=drawn_vehicle(f"drawn:{k}").params)
            for k in SEEDS}


@pytest.mark.parametrize("k", SEEDS)
def test_0_100_and_top_speed_are_those_of_a_passenger_car(full_throttle, k):
    tr, car = full_throttle[k], drawn_vehicle(f"drawn:{k}").params
    speed = tr["true_speed"].to_numpy()
    assert speed.max() > 100 / 3.6
    assert 4.5 < float(tr["t"][np.argmax(speed >= 100 / 3.6)]) < 18.0
    assert 150.0 < 3.6 * speed[-1] < 260.0 and abs(tr["true_accel"].iloc[-1]) < 0.05  # settled at its top speed
    assert tr["engine_rpm"].max() <= car.redline_rpm + 1.0 and np.all(np.diff(tr["gear"].to_numpy()) >= 0)


@pytest.mark.parametrize("k", SEEDS)
def test_each_drawn_car_is_driven_like_a_person_drives_it(k):
    tr = simulate("urban", duration=180.0, seed=11, vehicle=f"drawn:{k}")
    assert not ((tr["throttle"] > 0) & (tr["brake"] > 0)).any()
    kph = 3.6 * tr["true_speed"]
    assert kph.max() < 62 and (kph < 0.1).mean() > 0.05
    assert -3.5 < tr["true_accel"].min() and tr["true_accel"].max() < 3.5
    hw = simulate("highway", duration=120.0, seed=4, vehicle=f"drawn:{k}")
    assert 3.6 * hw["true_speed"].max() > 90  # every drawn car keeps up on the motorway


def test_cli_simulates_a_drawn_car(tmp_path, capsys):
    out = tmp_path / "d.parquet"
    assert main(["simulate", "-o", str(out), "--scenario", "urban", "--duration", "5", "--vehicle", "drawn:5"]) == 0
    assert "drawn:5" in capsys.readouterr().err
    assert len(read_trace(out)) == int(5 * RATE)
    assert main(["simulate", "-o", str(tmp_path / "x.csv"), "--vehicle", "drawn:q"]) == 2
    assert capsys.readouterr().err.count("\n") == 1 and not (tmp_path / "x.csv").exists()
