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


def _broken_kinematics_blame(offset_in_speed, offset_in_accel, e, z):
    """The blame of an alarmed sample whose speed change and accelerometer disagree (the speed reading gains
    ``offset_in_speed`` m/s over the 1 s window, the accelerometer reads ``offset_in_accel`` too much), with the
    command-response residual ``e`` at ``z`` sigmas."""
    ring, st = np.zeros((21, 2)), np.zeros(STATE_SIZE)
    for k in range(40):  # steady 1 m/s^2 at 10 m/s and up: consistent, the offset learns 0
        suspect_step(ring, st, False, 0, 10.0 + 0.05 * k, 1.0, 0.0, 0.0, 0.0, np.nan, np.nan, 0.05, 20, 0.2, k == 0)
    code = 0
    for k in range(40, 61):  # the speed is off by a growing amount, or the accelerometer by a constant one
        speed = 10.0 + 0.05 * k + offset_in_speed * (k - 40) / 20
        code = suspect_step(ring, st, True, 0, speed, 1.0 + offset_in_accel, 0.0, 0.0, 0.0, abs(e / z), z, 0.05,
                            20, 0.2, False)
    return code


def test_broken_kinematics_blame_the_reading_that_the_command_residual_points_at():
    # an accelerometer reading 0.8 too much: the commands explain 0.8 less, at 2 sigmas (below the 3-sigma rule)
    assert _broken_kinematics_blame(0.0, 0.8, 0.8, 2.0) == ACCEL
    # a speed reading that gains 0.8 m/s in a second: the accelerometer agrees with the commands
    assert _broken_kinematics_blame(0.8, 0.0, 0.1, 0.25) == SPEED
    # the residual points the other way: it does not explain the break, the speed is blamed
    assert _broken_kinematics_blame(0.0, 0.8, -0.8, -2.0) == SPEED
    # beyond 3 sigmas the accelerometer is blamed whatever the direction, as before
    assert _broken_kinematics_blame(0.8, 0.0, -1.5, -3.5) == ACCEL
    # ... unless the commands disagree far more than the readings do (a wheel slipping under a brake that the
    # log does not show): no reading's error explains a residual of 3 m/s^2 beside a break of 0.3
    assert _broken_kinematics_blame(0.3, 0.0, -3.0, -10.0) == COMMANDS
    # an accelerometer that reads 0 while the car gains 1 m/s^2: residual and break agree, at any size
    assert _broken_kinematics_blame(0.0, -1.0, -1.0, -10.0) == ACCEL


def _accel_offset_codes(offsets, z_sign):
    """Suspect codes of a stream at 1 m/s^2 and 10 m/s up whose accelerometer reads ``offsets[k]`` too much from
    sample 40 on, alarmed from there; the command-response residual explains the offset at 2 sigmas, with the
    sign ``z_sign[k]`` (-1: it points the other way on that sample)."""
    ring, st = np.zeros((21, 2)), np.zeros(STATE_SIZE)
    codes = []
    for k, (d, zs) in enumerate(zip(offsets, z_sign)):
        z = 2.0 * zs if d else np.nan
        codes.append(suspect_step(ring, st, k >= 40, 0, 10.0 + 0.05 * k, 1.0 + d, 0.0, 0.0, 0.0, abs(d) / 2.0, z,
                                  0.05, 20, 0.2, k == 0))
    return np.array(codes)


def test_an_accelerometer_offset_stays_blamed_while_the_kinematics_keep_it():
    from vids.detect.isolate import KEEP_AFTER_S

    # 0.5 m/s^2 for 3 s, then 0.15 (under the limit of 0.2, over half of it) for 3 s, then none
    offsets = [0.0] * 40 + [0.5] * 60 + [0.15] * 60 + [0.0] * 60
    codes = _accel_offset_codes(offsets, [1.0] * len(offsets))
    armed = 40 + 20 + round(KEEP_AFTER_S / 0.05)  # the window fills, then the break lasts KEEP_AFTER_S
    assert (codes[armed:100] == ACCEL).all()
    # the smaller offset no longer breaks the kinematics, but keeps their deviation's side: still the accelerometer
    assert (codes[120:160] == ACCEL).all()
    assert (codes[200:] == COMMANDS).all()  # the offset is gone: no reading at fault
    # where every third sample's residual points the other way, the alarm's broken samples still vote for it
    z_sign = [1.0 if k % 3 else -1.0 for k in range(len(offsets))]
    mixed = _accel_offset_codes(offsets, z_sign)
    assert (mixed[armed:160] == ACCEL).all()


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

    codes = np.repeat(np.arange(64), 4)
    alarm = np.tile([False, True, False, True], 64)
    longitudinal = np.tile([False, False, True, True], 64)
    assert lateral_codes(codes, alarm).tolist() == [with_lateral(int(c), bool(a)) for c, a in zip(codes, alarm)]
    assert (lateral_codes(codes, alarm, longitudinal).tolist()
            == [with_lateral(int(c), bool(a), bool(g)) for c, a, g in zip(codes, alarm, longitudinal)])


def test_a_lateral_alarm_adds_to_the_pedals_when_a_longitudinal_test_alarms_too():
    from vids.detect.isolate import STEER, YAW_RATE, with_lateral

    assert with_lateral(COMMANDS, True) == YAW_RATE | STEER  # the pedals were only the fall-through
    assert with_lateral(COMMANDS, True, True) == COMMANDS | YAW_RATE | STEER  # both relations broke
    assert with_lateral(COMMANDS, False, True) == COMMANDS
    assert with_lateral(SPEED, True, True) == SPEED | YAW_RATE | STEER


def _speed_step_codes(kin_threshold):
    """Suspect codes of an alarmed stream: 2 s steady at 1 m/s^2, then the speed reading steps up by 1 m/s."""
    ring, st = np.zeros((21, 2)), np.zeros(STATE_SIZE)
    codes = []
    for k in range(120):
        speed = 10.0 + 0.05 * k + (1.0 if k >= 40 else 0.0)
        codes.append(suspect_step(ring, st, k >= 40, 0, speed, 1.0, 5.0, 0.0, 0.0, np.nan, np.nan, 0.05, 20, 0.2,
                                  k == 0, kin_threshold))
    return np.array(codes)


def test_the_kinematic_alarm_holds_the_blame_of_its_evidence():
    from vids.detect.isolate import HOLD_S, KINEMATIC

    codes = _speed_step_codes(0.5)
    kin = (codes & KINEMATIC) != 0
    assert kin[40:60].all()  # the step sits in the 1 s window for 20 samples: broken kinematics
    held = kin & (np.arange(len(codes)) >= 60)
    assert held.sum() == round(HOLD_S / 0.05)  # the hold after the evidence
    assert ((codes[kin] & ~KINEMATIC) == SPEED).all()  # the speed, through the hold too
    after = ~kin & (np.arange(len(codes)) >= 60)
    assert ((codes[after] & ~KINEMATIC) == COMMANDS).all()  # then, no reading at fault: the fall-through
    # without the kinematic test there is no hold, and the fall-through comes at once
    plain = _speed_step_codes(np.inf)
    assert (plain[60:] == COMMANDS).all()


def test_the_lateral_test_sees_the_filters_speed_not_a_zeroed_reading():
    """A speed DoS zeroes the reading; the lateral model's steer x speed takes the filter's speed, which the
    gate keeps, so its residual stays what it was (with the reading it predicted a car driving straight)."""
    model = trained_model(profile="robust")
    clean = drive(40.0, seed=33)
    attacked = clean.copy()
    t = clean["t"].to_numpy()
    on = (t >= 10.0) & (((t - 10.0) % 2.0) < 1.0)  # a PWM DoS: 1 s in every 2 from 10 s
    attacked.loc[on, "speed"] = 0.0
    rc, ra = (model.detect(tr)["r_lateral"].to_numpy() for tr in (clean, attacked))
    yaw = np.abs(clean["yaw_rate"].to_numpy()[on])
    assert yaw.max() > 0.1  # it turns while the reading is zeroed: steer x 0 would predict no yaw at all
    assert np.nanmax(np.abs(ra - rc)) < 0.2 * yaw.max()
