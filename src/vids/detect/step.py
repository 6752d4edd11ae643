r"""The step test: the kinematic check over a short window, for a reading that jumps.

The kinematic check of :mod:`vids.detect.isolate` compares the speed's change with the
accelerometer over :data:`~vids.detect.isolate.WINDOW_S` (1 s): right for slow
disagreements (an accelerometer bias, a frozen reading in a manoeuvre), but a step
``b`` in the speed reading (a spoofed offset switched on) shows in it only as
:math:`b / W` for one window.  Over :data:`WINDOW_S` (0.3 s) the same step is
:math:`b / 0.3` -- a 1 m/s step is 3.3 m/s^2 of acceleration that the accelerometer did
not feel -- while the noise of the difference quotient grows more slowly (the
accelerometer's lag and the grade dominate it, not the speed sensor's noise).

The statistic is :math:`|\kappa_k - b_k|` of :func:`vids.detect.isolate.kinematic_step` at
this window, with its own slow offset; the alarm is on while it exceeds a threshold
calibrated on attack-free driving (:func:`vids.train`) and holds
:data:`~vids.detect.isolate.HOLD_S` after the evidence, so that one step is one alarm.

*The offset a step leaves.*  A spoofed offset switched on stays on after its step, while the
kinematic check sees only the step.  So a step that the reading made between two samples (the largest
jump of the window at least half the step, so that a jolt of the accelerometer does not count, and the
reading moving before it: a frozen reading that thaws is no offset switched on) *away from the filter's
speed* (at least a quarter of the step: a reading that returns to what the filter expects is not one
either) arms a reference: the speed the reading would have without it, :math:`v^{ref} = v - o_0` with the step
:math:`o_0 = (\kappa - b) W \Delta t`, carried on by the accelerometer,
:math:`v^{ref}_k = v^{ref}_{k-1} + (a_k - b_k) \Delta t`.  The alarm holds (and names the speed) while the
reading keeps that offset, :math:`|v_k - v^{ref}_k - o_0| < |o_0| / 2`, for at most :data:`MAX_HOLD_S`;
any further step (the offset switched off, or a reading that moves on) or a drift of the reference ends it,
and that step arms no new one.  Below :data:`~vids.detect.isolate.MIN_SPEED` the hold ends (no kinematic evidence).

Examples
--------
A 1 m/s step in the speed reading at 20 Hz, the accelerometer reading a steady 1 m/s^2:

>>> n = 120; speed = 10 + 0.05 * np.arange(n); speed[20:80] += 1.0     # an offset on for 3 s
>>> codes = np.zeros(n, np.int8)
>>> filter_speed = 10 + 0.05 * np.arange(n)                           # the filter keeps the true speed
>>> step_run(np.zeros((7, 2)), np.zeros(STATE_SIZE), speed, np.ones(n), filter_speed,
...          np.r_[True, np.zeros(n - 1, np.bool_)], 0.05, 6, 0.2, 1.5, 10, 600, codes)
>>> int(np.flatnonzero(codes)[0]), bool(codes[:20].any())           # found at its step
(20, False)
>>> bool((codes[20:80] != NONE).all()), int((codes[36:80] == OFFSET).sum())   # held to its end
(True, 44)
>>> int(np.flatnonzero(codes)[-1])      # the step back alarms (the evidence and its hold), and arms nothing
95
"""

from __future__ import annotations

import numpy as np
from numba import njit

from vids.detect.isolate import HOLD_S, K_OFFSET, K_SEEN, MIN_SPEED, SPEED, STATE_SIZE as _KIN_STATE, kinematic_step
from vids.model.features import seconds_to_samples
from vids.detect.seam import AlarmResult, Defaults, is_number

#: the step test's window (s)
WINDOW_S = 0.3
#: the longest the alarm holds on an offset a step left (s): the accelerometer's reference drifts
MAX_HOLD_S = 30.0
#: its state: the kinematic check's, then samples since the evidence, and the offset's hold: armed,
#: the offset o0, the reference speed, the event's largest |deviation| (0: the event arms nothing), whether
#: the event may arm one, samples since it was armed
S_SINCE, S_ACTIVE, S_OFFSET, S_REF, S_PEAK, S_NOARM, S_AGE = (_KIN_STATE + i for i in range(7))
STATE_SIZE = _KIN_STATE + 7
#: the step test's verdict codes per sample: none, the evidence's alarm, the offset's hold
NONE, EVIDENCE, OFFSET = 0, 1, 2


def step_window(dt: float) -> int:
    """The window in samples at interval ``dt`` (at least 2).

    >>> step_window(0.05), step_window(0.1)
    (6, 3)
    """
    return seconds_to_samples(WINDOW_S, dt, least=2)


def hold_samples(dt: float) -> int:
    """:data:`~vids.detect.isolate.HOLD_S` in samples."""
    return seconds_to_samples(HOLD_S, dt)


@njit(cache=True, error_model="numpy")
def _largest_jump(ring, st, window):
    """The reading's largest change between two consecutive samples of the window (signed), and how many of
    the changes before it are not zero (a frozen reading's are)."""
    n = int(st[K_SEEN]) - 1  # the sample just written
    best = 0.0
    moved = 0
    for j in range(min(window, n)):  # from the newest change back
        d = ring[(n - j) % (window + 1), 0] - ring[(n - j - 1) % (window + 1), 0]
        if abs(d) > abs(best):
            best = d
            moved = 0  # count the changes older than the largest
        elif d != 0.0:
            moved += 1
    return best, moved


@njit(cache=True, error_model="numpy")
def step_step(ring, st, speed, accel, filter_speed, dt, window, limit, threshold, hold, max_hold, reset):
    """One sample of the step test; ``st`` :data:`STATE_SIZE` (mutated), ``filter_speed`` the estimator's
    speed at this sample; returns :data:`NONE`, :data:`EVIDENCE` or :data:`OFFSET` (the module docstring's
    hold)."""
    if reset:
        st[:] = 0.0
        st[S_SINCE] = 1e9
    dev = kinematic_step(ring, st, speed, accel, dt, window, limit)
    if st[S_ACTIVE] != 0.0:
        if np.isfinite(accel):
            st[S_REF] += (accel - st[K_OFFSET]) * dt
        st[S_AGE] += 1.0
    if np.isfinite(dev) and abs(dev) > threshold:
        if st[S_SINCE] > hold:  # a new event
            st[S_PEAK] = 0.0
            st[S_NOARM] = 0.0
            if st[S_ACTIVE] != 0.0:  # a step while an offset holds ends it, and arms nothing
                st[S_ACTIVE] = 0.0
                st[S_NOARM] = 1.0
        if st[S_NOARM] == 0.0 and abs(dev) > st[S_PEAK]:  # arm, at the event's largest deviation
            o0 = dev * window * dt
            jump, moved = _largest_jump(ring, st, window)
            st[S_PEAK] = abs(dev)
            away = speed - filter_speed
            if (jump * o0 > 0.0 and abs(jump) >= 0.5 * abs(o0) and moved > 0 and away * o0 > 0.0
                    and abs(away) >= 0.25 * abs(o0)):
                st[S_OFFSET] = o0
                st[S_REF] = speed - o0
                st[S_ACTIVE] = 1.0
                st[S_AGE] = 0.0
        st[S_SINCE] = 0.0
    else:
        st[S_SINCE] += 1.0
    if st[S_SINCE] <= hold:
        return EVIDENCE
    if st[S_ACTIVE] != 0.0:
        o = speed - st[S_REF]
        o0 = st[S_OFFSET]
        if (np.isfinite(o) and speed >= MIN_SPEED and o * o0 > 0.0 and abs(o - o0) < 0.5 * abs(o0)
                and st[S_AGE] <= max_hold):
            return OFFSET
        st[S_ACTIVE] = 0.0
    return NONE


@njit(cache=True, error_model="numpy", nogil=True)
def step_run(ring, st, speed, accel, filter_speed, resets, dt, window, limit, threshold, hold, max_hold, out):
    """:func:`step_step` over a trace into ``out`` (int8 codes)."""
    if st.shape[0] != STATE_SIZE or ring.shape[0] < window + 1:  # the kernels index without bounds checks
        raise ValueError("step_run: the state must hold STATE_SIZE values and the ring window + 1 rows")
    for k in range(speed.shape[0]):
        out[k] = step_step(ring, st, speed[k], accel[k], filter_speed[k], dt, window, limit, threshold, hold, max_hold,
                           resets[k])


class StepTest(Defaults):
    """The step test behind the alarm-test seam (:mod:`vids.pipeline.alarms`); parameters ``threshold``
    (m/s^2)."""

    name = "step"
    description = "the step test: the kinematic check over 0.3 s, for a reading that jumps"
    methods = ("ukf-mlp",)

    @staticmethod
    def _settings(model, params):
        from vids.detect.isolate import kinematic_limit

        dt = model.sample_interval
        w = step_window(dt)
        limit = kinematic_limit(model.methods["ukf-mlp"].measurement_noise, w, dt)
        return dt, w, limit, float(params["threshold"]), hold_samples(dt), seconds_to_samples(MAX_HOLD_S, dt)

    def calibrate(self, data) -> dict:
        """:math:`|\\kappa - b|` at the short window over the attack-free segments, after their warm-up: the
        false-alarms-per-hour rule, times the kinematic test's headroom (training setting
        ``kinematic_headroom``; it is not cross-fitted), and never under the check's noise limit."""
        from vids.detect.isolate import kinematic_statistics
        from vids.pipeline.readings import KINEMATIC_HEADROOM
        from vids.pipeline.response import WARMUP_S

        _, w, limit, _, _, _ = self._settings(data.model, {"threshold": np.inf})
        pieces = [kinematic_statistics(seg, resets, data.dt, w, limit)[warm:]
                  for seg, resets, warm in data.segments(WARMUP_S, least=w + 1)]
        cal = data.rule(pieces)
        headroom = float(data.settings.get("kinematic_headroom", KINEMATIC_HEADROOM))
        data.record["ukf-mlp/step"] = {**cal.to_dict(), "headroom": headroom}
        return {"threshold": float(max(headroom * cal.threshold, limit))}

    def problem(self, params) -> str | None:
        h = params.get("threshold") if isinstance(params, dict) else None
        if set(params) != {"threshold"} or not is_number(h) or h <= 0:
            return f"the step test takes one positive threshold, got {params!r}"
        return None

    def run(self, model, params, trace, out, evidence) -> AlarmResult:
        from vids.pipeline.kernel import O_RESET, O_X  # here: the pipeline package imports this module's registry

        dt, w, limit, h, hold, max_hold = self._settings(model, params)
        codes = np.zeros(len(out), dtype=np.int8)
        step_run(np.zeros((w + 1, 2)), np.zeros(STATE_SIZE), trace["speed"].to_numpy(dtype=np.float64),
                 trace["accel"].to_numpy(dtype=np.float64), np.ascontiguousarray(out[:, O_X]),
                 np.ascontiguousarray(out[:, O_RESET] != 0.0), dt, w, limit, h, hold, max_hold, codes)
        return AlarmResult(codes != NONE, suspect=np.where(codes == OFFSET, SPEED, 0))

    def stream(self, model, params, method) -> "StepStream":
        return StepStream(*self._settings(model, params))

    def summary(self, params) -> str:
        return f"step test: threshold {params['threshold']:.4g} m/s^2"


class StepStream:
    """The step test sample by sample (:func:`step_step`); ``suspect`` names the speed while an offset holds."""

    statistic = 0.0

    def __init__(self, dt, window, limit, threshold, hold, max_hold):
        from vids.pipeline.kernel import O_X

        self._x = O_X  # the filter's speed in the kernel's output row
        self._args = (dt, window, limit, threshold, hold, max_hold)
        self._ring = np.zeros((window + 1, 2))
        self._state = np.zeros(STATE_SIZE)
        self.suspect = 0

    def reset(self) -> None:
        self._ring[:] = 0.0
        self._state[:] = 0.0
        self.suspect = 0

    def step(self, values, out, restart, abstain, r_accel, e_response=float("nan")) -> bool:
        code = step_step(self._ring, self._state, values[3], values[5], out[self._x], *self._args, restart)
        self.suspect = SPEED if code == OFFSET else 0
        return code != NONE
