r"""The still test: an accelerometer that reads a force while the car stands still, the accelerator released.

A car held by its brake does not accelerate: its accelerometer reads the road's slope (gravity) and its
own noise, and that level stays put until the driver moves off.  Every other test stands aside there
(the filter-based tests abstain at a stop, :mod:`vids.detect.standstill`; the kinematic, step and
stuck-reading tests below walking pace, :mod:`vids.detect.isolate`), so an accelerometer bias injected
while the car waits at a light, or a zeroed accelerometer on a slope, went unseen: on the i3's held-out
trips 71 of the 78 missed accelerometer-bias windows were at a standstill (docs/results.md, "Round 12").

Still means: the speed reading is exactly 0 (a wheel-speed sensor reads 0 below its floor) and the
accelerator is released (:data:`vids.detect.automatic.PEDAL_REST`; a pressed one may be moving the car off
before the wheel-speed sensor sees it: with it, the i3's accelerometer changed by up to 1.4 m/s^2 at a
zero speed reading, without it by at most 0.52).  After :data:`SETTLE_S` of stillness (the body's pitch
settling after the stop), the mean of the next :data:`LEVEL_S` of readings is the level :math:`\bar a`:
the slope's share of gravity.  A released brake lets the car roll, and a rolling car's accelerometer reads
less and less of the slope, so a reading between :math:`\bar a` and 0 is explained (on the i3, releasing the
brake on a slope moved the reading from -0.40 to -0.14 m/s^2 for 0.6 s before the accelerator was pressed);
a reading beyond them is a force the log does not show.  With :math:`e_k = a_k - \bar a`,

.. math::
    x_k = \max\big(0,\; e_k - \max(0, -\bar a),\; \min(0, -\bar a) - e_k\big), \qquad
    d_k = \min_{j = k - n_P + 1}^{k} x_j, \qquad \text{alarm while } d_k > L

(:math:`d_k`: the distance the reading has kept beyond the explained interval for the last
:data:`PERSIST_S`, :math:`n_P` samples: noise does not persist, a bias does), and

.. math::
    L = H \max d + z\, \sigma_a \sqrt{1/n_P + 1/n_L}

over the attack-free training drives (:math:`H` = :data:`HEADROOM`, :math:`z` = :data:`NOISE_Z`,
:math:`\sigma_a` the accelerometer's noise from the model's measurement noise, :math:`n_L` the samples of
the level).

*The implied speed.*  A zero speed reading also bounds the car's speed: below the wheel-speed sensor's floor
(the i3's first reading after 0 was at most 0.37 m/s).  So for as long as the reading stays exactly 0 --
accelerator pressed or not: a launch the sensor has not seen yet is within the floor -- the accelerometer
beyond the level integrates to the speed it implies,

.. math::
    u_k = (1 - \Delta t / \tau)\, u_{k-1} + (a_k - \bar a)\, \Delta t, \qquad \text{alarm while } |u_k| > U,
    \qquad U = H \max |u| + z\, \sigma_a \tau / \sqrt{n_L}

(leaky with :math:`\tau` = :data:`IMPLIED_TAU_S`, so that the level's own error cannot build up over a long
stop: at most :math:`\tau` times it).  It sees a speed reading frozen at 0 while the car moves off, which
nothing else below walking pace does, and an accelerometer bias at a stop.  On the i3's twelve trips the
largest :math:`|u|` was 0.15-0.40 m/s per trip, on the simulated cars 0.11-0.46 m/s.  A stop whose accelerator
is pressed before the level is taken gets no implied speed.  Any sample that is not still (the car moves, the accelerator is pressed,
the reading is missing) ends the still stretch; the next one starts afresh.  Training drives with less than
:data:`MIN_STILL_S` of stillness give no test (``limit`` 0).  The test needs no vehicle model.  It does not
see an attack that began before the car stopped (the level then holds it), and it names nothing that a
still car's readings could not show: a bias smaller than ``L``, a zeroed reading on a level road.

Examples
--------
A car standing still at 20 Hz on a 3 % slope (0.3 m/s^2), its accelerometer biased by 0.8 m/s^2 from 2.5 s:

>>> n = 80
>>> accel = np.full(n, 0.3); accel[50:] += 0.8
>>> hit = np.zeros(n, np.bool_)
>>> still_run(still_state(), np.zeros(n), np.zeros(n), accel, np.r_[True, np.zeros(n - 1, np.bool_)],
...           still_sizes(0.05), 0.4, hit)
>>> int(hit[:59].sum()), int(hit[59:].sum())
(0, 21)
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from vids.detect.automatic import PEDAL_REST
from vids.detect.isolate import ACCEL, SPEED
from vids.detect.seam import AlarmResult, Defaults, is_number
from vids.model.features import seconds_to_samples

#: stillness before the level is taken (s): the pitch of the stop settles
SETTLE_S = 1.0
#: the level is the mean over this long (s)
LEVEL_S = 0.5
#: the reading must stay beyond the explained interval this long (s)
PERSIST_S = 0.5
#: the limit is this many times the largest deviation of the attack-free training drives
HEADROOM = 2.0
#: and this many standard deviations of the two means' noise on top
NOISE_Z = 3.0
#: training stillness below which there is no test (s)
MIN_STILL_S = 30.0
#: the implied speed's leak (s)
IMPLIED_TAU_S = 2.0
#: the longest persistence the state holds (samples)
MAX_WINDOW = 64
#: state: samples still (-1: not still), level sum, level count, window count, window head, then the window of
#: :math:`x`
STATE_SIZE = 5 + MAX_WINDOW


#: the implied speed's state: samples the reading has been 0 (-1: not), level sum, level count, no level for
#: this stop (1), the integral
IMPLIED_SIZE = 5


def still_state() -> np.ndarray:
    """A fresh state for :func:`still_step`."""
    st = np.zeros(STATE_SIZE)
    st[0] = -1.0
    return st


def implied_state() -> np.ndarray:
    """A fresh state for :func:`implied_step`."""
    st = np.zeros(IMPLIED_SIZE)
    st[0] = -1.0
    return st


def implied_sizes(dt: float) -> np.ndarray:
    """``[settle, level, leak, dt]`` of :func:`implied_step` at interval ``dt``."""
    return np.array([seconds_to_samples(SETTLE_S, dt), seconds_to_samples(LEVEL_S, dt, least=1),
                     1.0 - dt / IMPLIED_TAU_S, dt], dtype=np.float64)


@njit(cache=True)
def implied_step(st, speed, throttle, accel, sizes, reset):
    """One sample of the implied speed; ``st`` :data:`IMPLIED_SIZE` (mutated); returns :math:`|u_k|` (NaN: none)."""
    if reset or not (speed == 0.0) or not math.isfinite(accel):
        st[0] = -1.0
        return math.nan
    if st[0] < 0.0:
        for i in range(1, IMPLIED_SIZE):
            st[i] = 0.0
    st[0] += 1.0
    if st[2] < sizes[1]:  # the level is not taken yet
        if not (throttle <= PEDAL_REST):
            st[3] = 1.0  # pressed first: no level for this stop
        if st[3] != 0.0 or st[0] <= sizes[0]:
            return math.nan
        st[1] += accel
        st[2] += 1.0
        return math.nan
    st[4] = sizes[2] * st[4] + (accel - st[1] / st[2]) * sizes[3]
    return abs(st[4])


@njit(cache=True)
def still_alarm(st, st2, speed, throttle, accel, sizes, sizes2, limit, implied_limit, reset):
    """One sample of both statistics: the suspect bitmask of :mod:`vids.detect.isolate` (0: no alarm) -- the
    accelerometer where it reads beyond the slope, the speed or the accelerometer where they disagree on the
    implied speed (a speed reading frozen at 0 or a biased accelerometer: the test cannot tell which)."""
    d = still_step(st, speed, throttle, accel, sizes, reset)
    u = implied_step(st2, speed, throttle, accel, sizes2, reset)
    code = 0
    if d > limit:
        code |= ACCEL
    if u > implied_limit:
        code |= ACCEL | SPEED
    return code


def still_sizes(dt: float) -> np.ndarray:
    """``[settle, level, persistence]`` in samples at interval ``dt`` (the last at most :data:`MAX_WINDOW`)."""
    return np.array([seconds_to_samples(SETTLE_S, dt), seconds_to_samples(LEVEL_S, dt, least=1),
                     min(seconds_to_samples(PERSIST_S, dt, least=1), MAX_WINDOW)], dtype=np.float64)


@njit(cache=True)
def still_step(st, speed, throttle, accel, sizes, reset):
    """One sample; ``st`` :data:`STATE_SIZE` (mutated); returns :math:`d_k` (NaN: no statistic)."""
    if reset or not (speed == 0.0) or not (throttle <= PEDAL_REST) or not math.isfinite(accel):
        st[0] = -1.0
        return math.nan
    if st[0] < 0.0:
        for i in range(1, 5):
            st[i] = 0.0
    st[0] += 1.0
    settle, n_level, n_win = sizes[0], sizes[1], int(sizes[2])
    if st[0] <= settle:
        return math.nan
    if st[2] < n_level:
        st[1] += accel
        st[2] += 1.0
        return math.nan
    level = st[1] / st[2]
    e = accel - level
    x = max(0.0, e - max(0.0, -level), min(0.0, -level) - e)
    head = int(st[4])
    st[5 + head] = x
    st[4] = (head + 1) % n_win
    st[3] = min(st[3] + 1.0, n_win)
    if st[3] < n_win:
        return math.nan
    d = st[5]
    for i in range(1, n_win):
        d = min(d, st[5 + i])
    return d


@njit(cache=True)
def still_run(st, speed, throttle, accel, resets, sizes, limit, out, st2=None, sizes2=None, implied_limit=np.inf):
    """:func:`still_alarm` over a trace into ``out`` (its suspect codes, or bools where an alarm is nonzero);
    without ``st2`` the first statistic alone."""
    for k in range(speed.shape[0]):
        if st2 is None:
            out[k] = ACCEL if still_step(st, speed[k], throttle[k], accel[k], sizes, resets[k]) > limit else 0
        else:
            out[k] = still_alarm(st, st2, speed[k], throttle[k], accel[k], sizes, sizes2, limit, implied_limit,
                                 resets[k])


@njit(cache=True)
def still_statistics(st, speed, throttle, accel, resets, sizes, out, st2=None, sizes2=None, out2=None):
    """:math:`d_k` of :func:`still_step` over a trace into ``out`` (NaN where there is none), and with ``st2``
    :math:`|u_k|` of :func:`implied_step` into ``out2``."""
    for k in range(speed.shape[0]):
        out[k] = still_step(st, speed[k], throttle[k], accel[k], sizes, resets[k])
        if st2 is not None:
            out2[k] = implied_step(st2, speed[k], throttle[k], accel[k], sizes2, resets[k])


def _arrays(trace):
    return tuple(trace[c].to_numpy(dtype=np.float64) for c in ("speed", "throttle", "accel"))


class StillTest(Defaults):
    """The still test behind the alarm-test seam (:mod:`vids.pipeline.alarms`); parameters ``limit`` (m/s^2, 0:
    no test), ``seconds`` (the training drives' stillness) and ``implied`` (the implied speed's limit :math:`U`,
    m/s, 0: none; files from before it have none)."""

    name = "still"
    description = "the still test: an accelerometer that changes while the car stands still, pedal released"
    methods = ("ukf-mlp",)

    def calibrate(self, data) -> dict:
        """:math:`L` of the module docstring from the attack-free training drives."""
        sizes, sizes2 = still_sizes(data.dt), implied_sizes(data.dt)
        ds, us = [], []
        for seg, resets, _ in data.segments(0.0):
            d, u = np.empty(len(seg)), np.empty(len(seg))
            still_statistics(still_state(), *_arrays(seg), resets, sizes, d, implied_state(), sizes2, u)
            ds.append(d[np.isfinite(d)])
            us.append(u[np.isfinite(u)])
        d = np.concatenate(ds) if ds else np.zeros(0)
        u = np.concatenate(us) if us else np.zeros(0)
        seconds = float(len(d) * data.dt)
        sigma = float(np.sqrt(data.model.methods["ukf-mlp"].measurement_noise[2, 2]))
        noise = NOISE_Z * sigma * math.sqrt(1.0 / sizes[2] + 1.0 / sizes[1])
        largest = float(d.max()) if len(d) else None
        largest_u = float(u.max()) if len(u) else None
        on = seconds >= MIN_STILL_S
        limit = HEADROOM * largest + noise if on else 0.0
        implied = HEADROOM * largest_u + NOISE_Z * sigma * IMPLIED_TAU_S / math.sqrt(sizes2[1]) if on else 0.0
        data.record["ukf-mlp/still"] = {"seconds": seconds, "largest": largest, "headroom": HEADROOM,
                                        "noise_sigma": sigma, "noise_z": NOISE_Z, "limit": limit,
                                        "largest_implied": largest_u, "implied": implied}
        return {"limit": limit, "seconds": seconds, "implied": implied}

    def problem(self, params) -> str | None:
        ok = isinstance(params, dict) and set(params) in ({"limit", "seconds"}, {"limit", "seconds", "implied"})
        vals = [params.get(k, 0.0) for k in ("limit", "seconds", "implied")] if ok else []
        if not ok or not all(is_number(v) and v >= 0 for v in vals):
            return (f"the still test takes a limit (m/s^2, 0 or more), the seconds of stillness and an implied-speed "
                    f"limit (m/s, 0 or more), got {params!r}")
        return None

    @staticmethod
    def _settings(model, params):
        lim, imp = float(params["limit"]), float(params.get("implied", 0.0))
        dt = model.sample_interval
        return (still_sizes(dt), implied_sizes(dt), lim if lim > 0.0 else np.inf, imp if imp > 0.0 else np.inf)

    def run(self, model, params, trace, out, evidence) -> AlarmResult:
        from vids.pipeline.kernel import O_RESET

        sizes, sizes2, limit, implied = self._settings(model, params)
        codes = np.zeros(len(out), dtype=np.int64)
        still_run(still_state(), *_arrays(trace), np.ascontiguousarray(out[:, O_RESET] != 0.0), sizes, limit, codes,
                  implied_state(), sizes2, implied)
        return AlarmResult(codes != 0, suspect=codes)

    def stream(self, model, params, method) -> "StillStream":
        return StillStream(*self._settings(model, params))

    def summary(self, params) -> str:
        if params["limit"] <= 0:
            return f"still test: off (the training drives stand still {params['seconds']:.0f} s, under {MIN_STILL_S:g})"
        return (f"still test: limit {params['limit']:.3g} m/s^2, implied speed {params.get('implied', 0.0):.3g} m/s "
                f"({params['seconds']:.0f} s still)")


class StillStream:
    """The still test sample by sample (:func:`still_alarm`)."""

    statistic = 0.0
    suspect = 0

    def __init__(self, sizes, sizes2, limit, implied):
        self._args = (sizes, sizes2, limit, implied)
        self._state, self._implied = still_state(), implied_state()

    def reset(self) -> None:
        self._state[:] = still_state()
        self._implied[:] = implied_state()

    def step(self, values, out, restart, abstain, r_accel) -> bool:
        self.suspect = int(still_alarm(self._state, self._implied, values[3], values[0], values[5], *self._args,
                                       restart))
        return self.suspect != 0
