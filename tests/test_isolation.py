"""The verdicts' ``suspect`` column: which channel an alarm blames (vids.detect.isolate)."""

import numpy as np
import pytest

from _plant import drive, trained_model
from vids.detect.isolate import ACCEL, COMMANDS, SPEED, STATE_SIZE, kinematic_step, suspect_names, suspect_step


def test_consistent_kinematics_give_no_deviation_and_a_jump_does():
    ring, st = np.zeros((11, 2)), np.zeros(STATE_SIZE)
    devs = [kinematic_step(ring, st, 10.0 + 0.05 * k, 1.0, 0.05, 10, 0.2) for k in range(40)]
    assert np.nanmax(np.abs(devs)) < 1e-9
    jump = kinematic_step(ring, st, 10.0 + 0.05 * 40 + 1.0, 1.0, 0.05, 10, 0.2)  # a 1 m/s step in speed alone
    assert jump > 1.0


def test_rule_order():
    ring, st = np.zeros((3, 2)), np.zeros(STATE_SIZE)
    assert suspect_step(ring, st, False, 0, 1.0, 0.0, 9.0, 0.0, 0.0, np.nan, np.nan, 0.05, 2, 0.2, True) == 0
    assert suspect_step(ring, st, True, SPEED, 1.0, 0.0, 9.0, 0.0, 0.0, np.nan, np.nan, 0.05, 2, 0.2, False) == SPEED
    assert suspect_names(suspect_step(ring, st, True, 0, 1.0, 0.0, 0.0, 0.0, 0.0, np.nan, np.nan, 0.05, 2, 0.2,
                                      False)) == "throttle+brake"


@pytest.mark.parametrize("attack,channels", [({"sensor_attack": ("speed",)}, {"speed"}),
                                             ({"actuator_attack": ("throttle", "brake")}, {"throttle", "brake"})])
def test_suspect_names_the_attacked_channel_and_streams_as_batch(attack, channels):
    model = trained_model(profile="robust")
    tr = drive(40.0, seed=31, pwm={"start": 10.0}, **attack)
    v = model.detect(tr)
    hit = (v["alarm"] == 1) & (v["attack"] == 1)
    assert hit.sum() > 20
    named = [bool(set(s.split("+")) & channels) for s in v.loc[hit, "suspect"]]
    assert np.mean(named) >= 0.8
    assert (v.loc[v["alarm"] == 0, "suspect"] == "").all()
    mon = model.monitor()
    assert [mon.step(r).suspect for r in tr.to_dict("records")] == v["suspect"].tolist()


def test_lateral_codes_over_arrays_equal_the_scalar_rule():
    from vids.detect.isolate import with_lateral
    from vids.pipeline.verdicts import lateral_codes

    codes = np.repeat(np.arange(64), 2)
    alarm = np.tile([False, True], 64)
    assert lateral_codes(codes, alarm).tolist() == [with_lateral(int(c), bool(a)) for c, a in zip(codes, alarm)]
