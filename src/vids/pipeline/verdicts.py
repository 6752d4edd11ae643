"""The verdicts: the tests that run on what the estimator emitted, OR-ed into ``alarm``, and the suspect column.

One step after the kernel, shared by :meth:`vids.pipeline.model.Model.detect` and the fleet
(:mod:`vids.fleet`); :class:`vids.pipeline.monitor.Monitor` runs the same tests sample by sample
(a test shows they agree bit for bit).  In order: without a brake channel, the unseen brake
(:mod:`vids.detect.unseen_brake`) takes a released pedal's negative acceleration innovation out of the
window and Page tests; automatic drive (:mod:`vids.detect.automatic`), coming to a stop
(:mod:`vids.detect.standstill`) and a pedal in a gap of the training coverage (:mod:`vids.model.coverage`)
mask the window test, restart the Page
test and pause the command-response test; the command-response test (:mod:`vids.pipeline.response`); the
alarm tests of :mod:`vids.pipeline.alarms` (the Page CUSUM on the acceleration innovation, or on the share of it
the command-response residual confirms, :mod:`vids.detect.page`; the step test, :mod:`vids.detect.step`); the
joint test; the lateral test; the suspect rule with the kinematic test
(:mod:`vids.detect.isolate`); the stuck-reading test (:mod:`vids.detect.stuck`), whose channel
overrides the rule's.  Each test adds its ``<test>_alarm`` column (docs/design.md, "Verdicts").
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from vids.detect.blocked import B_ON
from vids.pipeline import kernel as K
from vids.pipeline.alarms import Evidence, active
from vids.pipeline.registry import DEFAULT_METHOD


def verdicts(model, trace: pd.DataFrame, out: np.ndarray, method: str = DEFAULT_METHOD,
             threshold: float | None = None) -> pd.DataFrame:
    """The verdict table of the kernel outputs ``out`` over a checked ``trace``: the tests that run on
    what the estimator emitted (Page, command-response, lateral, kinematic) and the suspect column.
    :meth:`detect` and the fleet (:mod:`vids.fleet`) both end here; ``threshold``: the kernel's ``t1``
    when it was not the model's."""
    from vids.detect.isolate import KINEMATIC, suspect_names

    table = verdict_table(trace, out, model.channels)
    r_page = out[:, K.O_R:K.O_R + 3]
    if model.unseen_brake_for(method):  # no brake channel: braking explains a car slower than predicted
        table, r_page = unseen_brake(model, trace, out, table, method, threshold)
    auto = model.automatic(trace, method)
    stop = model.stopping(trace, out[:, K.O_X], method)
    restart = out[:, K.O_RESET] != 0.0
    if auto is not None:
        table["automatic"] = auto.astype(np.int8)
    if stop is not None:
        table["stopping"] = stop.astype(np.int8)
    abstain = auto if stop is None else (stop if auto is None else auto | stop)
    gap = model.coverage_gap(trace, out[:, K.O_X], method)
    if gap is not None:  # a pedal where the training drives never pressed it: the models would extrapolate
        table["coverage_gap"] = gap.astype(np.int8)
        abstain = gap if abstain is None else (abstain | gap)
    if abstain is not None:  # the pedal is not in command: the pedal-based tests abstain and restart
        table["alarm"] = (table["alarm"].to_numpy() & ~abstain).astype(np.int8)
    # a model driven by the motor torque sees the cruise control's torque: it pauses at stops only
    pause = stop if model.response_column is not None else abstain
    last = model.last_metres(trace, out[:, K.O_X], method)  # the last metres of any stop
    if last is not None:
        pause = last if pause is None else (pause | last)
    # the command-response test runs first: the Page test reads its residual (its columns go at the end)
    res = response_test(model, table, trace, out, method, "response", pause)
    evidence = Evidence(method, r_page, restart, abstain, None if res is None else res[:, 0])
    at = table.columns.get_loc("bridged") + 1
    named = np.zeros(len(out), dtype=np.int64)  # the channels the tests that name them blame (OR of them)
    for name, test, params in active(model, method):  # the alarm tests (vids.pipeline.alarms): Page, step
        got = test.run(model, params, trace, out, evidence)
        if got.suspect is not None:
            named |= np.where(got.alarm, np.asarray(got.suspect, dtype=np.int64), 0)
        for col, values in {**got.columns, name + "_alarm": got.alarm.astype(np.int8)}.items():
            table.insert(at, col, values)
            at += 1
        table["alarm"] = (table["alarm"].to_numpy() | got.alarm).astype(np.int8)
    s_response, z_response = (res[:, 1], res[:, 2]) if res is not None else (np.full(len(out), np.nan),) * 2
    if res is not None:
        held = [m for m in (pause, abstain) if m is not None]  # the pedals not in command, as the stream has it
        joint_test(model, table, res, method, np.logical_or.reduce(held) if held else None)
    longitudinal = table["alarm"].to_numpy() != 0  # every test so far: the pedals and the acceleration
    lateral = response_test(model, table, trace, out, method, "lateral")
    codes = suspect_codes(model, trace, out, table["alarm"].to_numpy(), s_response, z_response, method)
    if lateral is not None:
        codes = lateral_codes(codes, lateral[:, 4] != 0.0, longitudinal)
    codes = np.where(named != 0, (codes & KINEMATIC) | named, codes)  # a test that says which reading it saw wrong
    if np.isfinite(model.kinematic_for(method)):
        kin = (codes & KINEMATIC) != 0
        table["kinematic_alarm"] = kin.astype(np.int8)
        table["alarm"] = (table["alarm"].to_numpy() | kin).astype(np.int8)
    stuck = stuck_codes(model, trace, out, method)
    if stuck is not None:  # a reading stuck at one value names itself: the strongest evidence of all
        hit = stuck != 0
        table["stuck_alarm"] = hit.astype(np.int8)
        table["alarm"] = (table["alarm"].to_numpy() | hit).astype(np.int8)
        codes = np.where(hit, (codes & KINEMATIC) | stuck, codes)
    names = {c: suspect_names(int(c)) for c in np.unique(codes)}
    table.insert(table.columns.get_loc("bridged") + 1, "suspect", [names[c] for c in codes])
    return table

def unseen_brake(model, trace, out, table, method: str, threshold: float | None):
    """The window statistic and alarm and the Page test's residuals with the negative acceleration
    innovation of a released pedal left out (:mod:`vids.detect.unseen_brake`): ``(table, residuals)``."""
    from vids.detect.cusum import alarms
    from vids.detect.unseen_brake import explained, page_accel

    throttle = trace["throttle"].to_numpy(dtype=np.float64)
    share = explained(out[:, K.O_R:K.O_R + 3], throttle, out[:, K.O_RESET] != 0.0, model.detector.window)
    s1 = out[:, K.O_S1] - model.detector.w1[2] * share
    t1 = model.threshold(method) if threshold is None else float(threshold)
    hit = np.where(share != 0.0, alarms(s1, out[:, K.O_S2], t1, model.detector.gamma), out[:, K.O_ALARM] != 0.0)
    table["s1"] = s1
    table["alarm"] = hit.astype(np.int8)
    residuals = out[:, K.O_R:K.O_R + 3].copy()
    residuals[:, 2] = page_accel(residuals[:, 2], throttle)
    return table, residuals


def response_test(model, table, trace, out, method: str, name: str, pause=None):
    """Run the ``response`` or ``lateral`` test on the filter's speed (a gated, zeroed or spoofed reading
    does not enter); add its ``r_<name>``, ``<name>``, ``<name>_alarm`` columns and OR its alarm in.
    Where ``pause`` (automatic drive, a stop) holds, the test abstains (its state waits): the pedals are not
    in command.
    Returns its ``(n, 9)`` outputs, or None when the model has no such test."""
    lateral = name == "lateral"
    runner = model.response_runner(method, lateral=lateral)
    if runner is None:
        return None
    from vids.pipeline.response import response_samples

    # the filter's speed, in the lateral model's steer x speed too: a zeroed reading made it a car driving straight
    samples = response_samples(trace, "yaw_rate" if lateral else "accel", runner.model.command, speed=out[:, K.O_X])
    resets = out[:, K.O_RESET] != 0.0
    res = runner.run(samples, resets, pause)
    hit = res[:, 4] != 0.0
    table["r_" + name] = res[:, 0]
    table[name] = res[:, 3]
    table[name + "_alarm"] = hit.astype(np.int8)
    if not lateral and runner.gcfg[B_ON] != 0.0:  # the blocked-command test runs with it
        blocked = res[:, 6] != 0.0
        table["blocked"] = res[:, 5]
        table["blocked_alarm"] = blocked.astype(np.int8)
        hit = hit | blocked
        if np.isfinite(model.weak_threshold):  # and its weak group: an actuator that delivers half its command
            weak = res[:, 8] != 0.0
            table["weak"] = res[:, 7]
            table["weak_alarm"] = weak.astype(np.int8)
            hit = hit | weak
    table["alarm"] = (table["alarm"].to_numpy() | hit).astype(np.int8)
    return res


def joint_test(model, table, res, method: str, paused=None) -> None:
    """Add the joint test's ``joint`` and ``joint_alarm`` columns (:mod:`vids.detect.joint`) from the Page
    statistic and the command-response runner's outputs ``res``, and OR its alarm in (nothing where it is off)."""
    from vids.detect.joint import TESTS, joint_config, joint_run, joint_state

    config = joint_config(model, method)
    if config is None:
        return
    stats = np.zeros((len(res), len(TESTS)))
    if "page" in table:
        stats[:, 0] = table["page"].to_numpy(dtype=np.float64)
    stats[:, 1], stats[:, 2], stats[:, 3] = res[:, 3], res[:, 5], res[:, 7]
    paused_ = np.zeros(len(res), bool) if paused is None else np.ascontiguousarray(paused, dtype=bool)
    j = np.empty((len(res), 2))
    joint_run(joint_state(), stats, config.thresholds, config.level, config.hold, paused_, j)
    hit = j[:, 1] != 0.0
    table["joint"] = j[:, 0]
    table["joint_alarm"] = hit.astype(np.int8)
    table["alarm"] = (table["alarm"].to_numpy() | hit).astype(np.int8)


def suspect_codes(model, trace: pd.DataFrame, out: np.ndarray, alarm: np.ndarray, s_response: np.ndarray,
                  z_response: np.ndarray, method: str = DEFAULT_METHOD) -> np.ndarray:
    """Suspect bitmasks (:mod:`vids.detect.isolate`, with the kinematic test's bit) of kernel outputs and
    the other tests' alarms."""
    from vids.detect.isolate import STATE_SIZE, suspect_run

    window, limit = model.isolation(method)
    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
        ny = np.abs(out[:, K.O_R:K.O_R + 3]) / np.sqrt(out[:, K.O_S:K.O_S + 3])
    codes = np.zeros(len(out), dtype=np.int64)
    suspect_run(np.zeros((window + 1, 2)), np.zeros(STATE_SIZE), np.ascontiguousarray(alarm != 0),
                np.ascontiguousarray(out[:, K.O_GATED].astype(np.int64)),
                trace["speed"].to_numpy(dtype=np.float64), trace["accel"].to_numpy(dtype=np.float64),
                np.ascontiguousarray(ny), np.ascontiguousarray(s_response, dtype=np.float64),
                np.ascontiguousarray(z_response, dtype=np.float64),
                np.ascontiguousarray(out[:, K.O_RESET] != 0.0),
                model.sample_interval, window, limit, model.kinematic_for(method), codes)
    return codes


def stuck_codes(model, trace: pd.DataFrame, out: np.ndarray, method: str = DEFAULT_METHOD):
    """Suspect bits of the readings stuck at their limit per sample (:mod:`vids.detect.stuck`), or None."""
    limits = model.stuck_for(method)
    if limits is None:
        return None
    from vids.detect.stuck import stuck_run, stuck_state

    readings = np.ascontiguousarray(trace[["speed", "yaw_rate", "accel"]].to_numpy(dtype=np.float64))
    codes = np.zeros(len(out), dtype=np.int64)
    stuck_run(stuck_state(), limits, np.ascontiguousarray(out[:, K.O_X]), readings,
              np.ascontiguousarray(out[:, K.O_RESET] != 0.0), codes)
    return codes


def verdict_table(trace: pd.DataFrame, out: np.ndarray, channels=("yaw_rate",)) -> pd.DataFrame:
    """The verdict DataFrame of kernel outputs (``r_yaw_rate`` NaN when ``yaw_rate`` is not a channel)."""
    cols = {
        "t": trace["t"].to_numpy(dtype=float),
        "alarm": out[:, K.O_ALARM].astype(np.int8),
        "s1": out[:, K.O_S1],
        "s2": out[:, K.O_S2],
        "r_speed": out[:, K.O_R],
        "r_yaw_rate": out[:, K.O_R + 1] if "yaw_rate" in channels else np.full(len(out), np.nan),
        "r_accel": out[:, K.O_R + 2],
        "nis": out[:, K.O_NIS],
        "gated": out[:, K.O_GATED].astype(np.int8),
        "missing": out[:, K.O_MISSING].astype(np.int8),
        "reset": out[:, K.O_RESET].astype(np.int8),
        "bridged": out[:, K.O_BRIDGED].astype(np.int64),
    }
    if "attack" in trace.columns:
        cols["attack"] = trace["attack"].to_numpy().astype(np.int8)
    return pd.DataFrame(cols)


def lateral_codes(codes: np.ndarray, lateral_alarm: np.ndarray, longitudinal_alarm=None) -> np.ndarray:
    """:func:`vids.detect.isolate.with_lateral` over whole arrays.

    >>> from vids.detect.isolate import COMMANDS, SPEED, with_lateral
    >>> c, a = np.array([0, COMMANDS, COMMANDS, SPEED, SPEED]), np.array([True, True, True, True, False])
    >>> g = np.array([False, False, True, True, False])
    >>> (lateral_codes(c, a, g).tolist()
    ...  == [with_lateral(int(x), bool(y), bool(z)) for x, y, z in zip(c, a, g)])
    True
    """
    from vids.detect.isolate import COMMANDS, KINEMATIC, STEER, YAW_RATE

    codes = np.asarray(codes, dtype=np.int64)
    base = codes & ~KINEMATIC
    backed = (np.zeros(len(codes), bool) if longitudinal_alarm is None
              else np.asarray(longitudinal_alarm, dtype=bool))
    blamed = np.where((base == 0) | ((base == COMMANDS) & ~backed), (codes & KINEMATIC) | YAW_RATE | STEER,
                      codes | YAW_RATE | STEER)
    return np.where(np.asarray(lateral_alarm, dtype=bool), blamed, codes).astype(np.int64)

