r"""The drop test: a speed reading that falls to zero from a speed the sensor still measures.

A DoS on the speed reading (the paper's sensor attack) writes 0.  Above walking pace the filter, the
step test and the stuck-reading test see it; below it they stand aside, because a wheel-speed sensor
stops measuring there and a stopping car's readings rest (:data:`vids.detect.isolate.MIN_SPEED`).  Yet
a real stop reaches 0 *gradually*: the reading falls through the sensor's smallest measurable speeds
first.  On the i3's 126 stops (``../shared/data/tum-i3``) the last reading before 0 was at most
0.025 m/s; on the simulated cars it is the sensor's floor plus its noise.  A reading that goes from
:math:`v_{k-1}` straight to 0 from a speed that no attack-free stop left from is a zeroed reading
(a 0.5 m/s drop in one sample is 5-10 m/s^2 of braking, more than the accelerometer reads).

Statistic and alarm, per sample :math:`k` (:math:`a` the accelerometer, :math:`\Delta t` the sample interval):

.. math::
    d_k = \begin{cases} |v_{k-1}| - \Delta t \max(0, -a_k) & v_k = 0,\ v_{k-1} \ne 0 \text{ finite} \\
                         0 & \text{otherwise}\end{cases}
    \qquad \text{alarm from } d_k > L \text{ while } v = 0 \text{, for at most } T_{max}

(the braking the accelerometer reads explains part of the last step), with
:math:`L = H \max d + z \sigma_v` over the attack-free training drives: :math:`H` = :data:`HEADROOM`,
:math:`\sigma_v` the speed reading's noise (the model's measurement noise) and :math:`z` = :data:`NOISE_Z`.
There are few stops per hour, so the largest seen says little about the next one's noise: on a pickup with
a noisy speed sensor, at 10 Hz, seven training stops gave a largest drop of 0.2 m/s and the next hour one
of 0.44 (docs/results.md, "Round 11").  And
:math:`T_{max}` = :data:`MAX_HOLD_S`: the alarm follows the zeroed reading, not the standstill that may
come after.  Training drives without a stop give no limit (``limit`` 0: no test).  The test needs no
vehicle model; it is blind to a zeroed reading at a speed the sensor does not measure (nothing changed
there) and to attacks that keep the reading off zero (the other tests' work).

Examples
--------
A car rolling at 0.6 m/s whose reading is zeroed for three samples, limit 0.05 m/s:

>>> hit = np.zeros(8, np.bool_)
>>> drop_run(drop_state(), np.array([0.7, 0.6, 0.0, 0.0, 0.0, 0.6, 0.5, 0.0]), np.zeros(8),
...          np.r_[True, np.zeros(7, np.bool_)], 0.05, 0.05, 40, hit)
>>> hit.astype(int).tolist()
[0, 0, 1, 1, 1, 0, 0, 1]

A stop: the last reading before zero, less the braking the accelerometer reads over one sample:

>>> d, hit = drop_statistics(np.array([0.3, 0.12, 0.0, 0.0]), np.array([-1.0, -1.0, -1.0, 0.0]), 0.1)
>>> d.round(3).tolist(), hit.tolist()
([0.0, 0.0, 0.02, 0.0], [False, False, True, False])
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from vids.detect.seam import AlarmResult, Defaults, is_number
from vids.model.features import seconds_to_samples

#: the limit is this many times the largest drop to zero of the attack-free training drives
HEADROOM = 2.0
#: and this many standard deviations of the speed reading's noise on top (3 until round 12: docs/results.md,
#: "The drop test's noise margin")
NOISE_Z = 4.0
#: the alarm lasts at most this long after the drop (s)
MAX_HOLD_S = 2.0
#: state: the previous reading, samples the alarm has lasted (-1: none)
STATE_SIZE = 2


def drop_state() -> np.ndarray:
    """A fresh state for :func:`drop_step`."""
    return np.array([np.nan, -1.0])


def drop_statistics(speed: np.ndarray, accel: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """:math:`d_k` of the module docstring over one contiguous stretch of readings, and where the reading fell
    to zero (a stop, or a zeroed reading)."""
    v = np.asarray(speed, dtype=np.float64)
    a = np.nan_to_num(np.asarray(accel, dtype=np.float64))
    d = np.zeros(len(v))
    hit = np.zeros(len(v), dtype=bool)
    if len(v) > 1:
        prev = v[:-1]
        hit[1:] = (v[1:] == 0.0) & np.isfinite(prev) & (prev != 0.0)
        d[hit] = np.abs(v[np.flatnonzero(hit) - 1]) - dt * np.maximum(0.0, -a[hit])
    return d, hit


@njit(cache=True, error_model="numpy")
def drop_step(st, speed, accel, dt, limit, hold, reset):
    """One sample; ``st`` :data:`STATE_SIZE` (mutated); returns the alarm."""
    if reset:
        st[0] = math.nan
        st[1] = -1.0
    prev = st[0]
    st[0] = speed
    if speed == 0.0:
        brake = -accel if math.isfinite(accel) and accel < 0.0 else 0.0
        if math.isfinite(prev) and prev != 0.0 and abs(prev) - dt * brake > limit:
            st[1] = 0.0
        elif st[1] >= 0.0:
            st[1] += 1.0
    else:
        st[1] = -1.0
    if st[1] >= hold:
        st[1] = -1.0
    return st[1] >= 0.0


@njit(cache=True, error_model="numpy", nogil=True)
def drop_run(st, speed, accel, resets, dt, limit, hold, out):
    """:func:`drop_step` over a trace into ``out`` (bool)."""
    for k in range(speed.shape[0]):
        out[k] = drop_step(st, speed[k], accel[k], dt, limit, hold, resets[k])


class DropTest(Defaults):
    """The drop test behind the alarm-test seam (:mod:`vids.pipeline.alarms`); parameters ``limit`` (m/s, 0: no
    test) and ``stops`` (drops to zero the training drives held)."""

    name = "drop"
    description = "the drop test: a speed reading that falls to zero from a speed the sensor measures"
    methods = ("ukf-mlp",)

    def calibrate(self, data) -> dict:
        """:math:`L` of the module docstring from the attack-free training drives (no stop: no test)."""
        drops = []
        for seg, _, _ in data.segments(0.0):
            d, hit = drop_statistics(seg["speed"].to_numpy(dtype=np.float64),
                                     seg["accel"].to_numpy(dtype=np.float64), data.dt)
            drops.append(d[hit])
        d = np.concatenate(drops) if drops else np.zeros(0)
        sigma = float(np.sqrt(data.model.methods["ukf-mlp"].measurement_noise[0, 0]))
        largest = max(float(d.max()), 0.0) if len(d) else None
        limit = HEADROOM * largest + NOISE_Z * sigma if len(d) else 0.0
        data.record["ukf-mlp/drop"] = {"stops": int(len(d)), "largest": largest, "headroom": HEADROOM,
                                       "noise_sigma": sigma, "noise_z": NOISE_Z, "limit": limit}
        return {"limit": limit, "stops": int(len(d))}

    def problem(self, params) -> str | None:
        ok = isinstance(params, dict) and set(params) == {"limit", "stops"}
        lim, n = (params.get("limit"), params.get("stops")) if ok else (None, None)
        if not ok or not is_number(lim) or lim < 0 or not (is_number(n) and isinstance(n, int)) or n < 0:
            return f"the drop test takes a limit (m/s, 0 or more) and a count of stops, got {params!r}"
        return None

    @staticmethod
    def _settings(model, params):
        lim, dt = float(params["limit"]), model.sample_interval
        return dt, (lim if lim > 0.0 else np.inf), seconds_to_samples(MAX_HOLD_S, dt)

    def run(self, model, params, trace, out, evidence) -> AlarmResult:
        from vids.pipeline.kernel import O_RESET

        dt, limit, hold = self._settings(model, params)
        hit = np.zeros(len(out), dtype=np.bool_)
        drop_run(drop_state(), trace["speed"].to_numpy(dtype=np.float64),
                 trace["accel"].to_numpy(dtype=np.float64), np.ascontiguousarray(out[:, O_RESET] != 0.0),
                 dt, limit, hold, hit)
        return AlarmResult(hit)

    def stream(self, model, params, method) -> "DropStream":
        return DropStream(*self._settings(model, params))

    def summary(self, params) -> str:
        if params["limit"] <= 0:
            return "drop test: off (the training drives hold no stop)"
        return f"drop test: limit {params['limit']:.3g} m/s ({params['stops']} stops)"


class DropStream:
    """The drop test sample by sample (:func:`drop_step`)."""

    statistic = 0.0

    def __init__(self, dt, limit, hold):
        self._args = (dt, limit, hold)
        self._state = drop_state()

    def reset(self) -> None:
        self._state[:] = drop_state()

    def step(self, values, out, restart, abstain, r_accel, e_response=float("nan")) -> bool:
        return bool(drop_step(self._state, values[3], values[5], *self._args, restart))
