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

Examples
--------
A 1 m/s step in the speed reading at 20 Hz, the accelerometer reading a steady 1 m/s^2:

>>> n = 40; speed = 10 + 0.05 * np.arange(n); speed[20:] += 1.0
>>> hit = np.zeros(n, np.bool_)
>>> step_run(np.zeros((7, 2)), np.zeros(STATE_SIZE), speed, np.ones(n), np.r_[True, np.zeros(n - 1, np.bool_)],
...          0.05, 6, 0.2, 1.5, 10, hit)
>>> int(np.flatnonzero(hit)[0]), bool(hit[:20].any())
(20, False)
"""

from __future__ import annotations

import numpy as np
from numba import njit

from vids.detect.isolate import HOLD_S, STATE_SIZE as _KIN_STATE, kinematic_step
from vids.model.features import seconds_to_samples
from vids.pipeline.kernel import O_RESET
from vids.detect.seam import AlarmResult, Defaults, is_number

#: the step test's window (s)
WINDOW_S = 0.3
#: its state: the kinematic check's, then samples since the evidence
STATE_SIZE = _KIN_STATE + 1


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
def step_step(ring, st, speed, accel, dt, window, limit, threshold, hold, reset):
    """One sample of the step test; ``st`` :data:`STATE_SIZE` (mutated); returns the alarm."""
    if reset:
        for i in range(st.shape[0]):
            st[i] = 0.0
        st[STATE_SIZE - 1] = 1e9
    dev = kinematic_step(ring, st, speed, accel, dt, window, limit)
    if np.isfinite(dev) and abs(dev) > threshold:
        st[STATE_SIZE - 1] = 0.0
    else:
        st[STATE_SIZE - 1] += 1.0
    return st[STATE_SIZE - 1] <= hold


@njit(cache=True, error_model="numpy", nogil=True)
def step_run(ring, st, speed, accel, resets, dt, window, limit, threshold, hold, out):
    """:func:`step_step` over a trace into ``out`` (bool)."""
    if st.shape[0] != STATE_SIZE or ring.shape[0] < window + 1:  # the kernels index without bounds checks
        raise ValueError("step_run: the state must hold STATE_SIZE values and the ring window + 1 rows")
    for k in range(speed.shape[0]):
        out[k] = step_step(ring, st, speed[k], accel[k], dt, window, limit, threshold, hold, resets[k])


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
        return dt, w, limit, float(params["threshold"]), hold_samples(dt)

    def calibrate(self, data) -> dict:
        """:math:`|\\kappa - b|` at the short window over the attack-free segments, after their warm-up: the
        false-alarms-per-hour rule, times the kinematic test's headroom (training setting
        ``kinematic_headroom``; it is not cross-fitted), and never under the check's noise limit."""
        from vids.detect.isolate import kinematic_statistics
        from vids.pipeline.readings import KINEMATIC_HEADROOM
        from vids.pipeline.response import WARMUP_S

        _, w, limit, _, _ = self._settings(data.model, {"threshold": np.inf})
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
        dt, w, limit, h, hold = self._settings(model, params)
        hit = np.zeros(len(out), dtype=np.bool_)
        step_run(np.zeros((w + 1, 2)), np.zeros(STATE_SIZE), trace["speed"].to_numpy(dtype=np.float64),
                 trace["accel"].to_numpy(dtype=np.float64), np.ascontiguousarray(out[:, O_RESET] != 0.0),
                 dt, w, limit, h, hold, hit)
        return AlarmResult(hit)

    def stream(self, model, params, method) -> "StepStream":
        return StepStream(*self._settings(model, params))

    def summary(self, params) -> str:
        return f"step test: threshold {params['threshold']:.4g} m/s^2"


class StepStream:
    """The step test sample by sample (:func:`step_step`)."""

    statistic = 0.0

    def __init__(self, dt, window, limit, threshold, hold):
        self._args = (dt, window, limit, threshold, hold)
        self._ring = np.zeros((window + 1, 2))
        self._state = np.zeros(STATE_SIZE)

    def reset(self) -> None:
        self._ring[:] = 0.0
        self._state[:] = 0.0

    def step(self, values, out, restart, abstain, r_accel) -> bool:
        return bool(step_step(self._ring, self._state, values[3], values[5], *self._args, restart))
