r"""The still test: an accelerometer that reads a force while the car stands still, the accelerator released.

A car held by its brake does not accelerate: its accelerometer reads the road's slope (gravity) and its
own noise, and that level stays put until the driver moves off.  Every other test stands aside there
(the filter-based tests abstain at a stop, :mod:`vids.detect.standstill`; the kinematic, step and
stuck-reading tests below walking pace, :mod:`vids.detect.isolate`), so an accelerometer bias injected
while the car waits at a light went unseen (the measurements behind every choice here: docs/results.md,
"Round 12", "The still test").

Still means: the speed reading is exactly 0 (a wheel-speed sensor reads 0 below its floor) and the
accelerator is released (:data:`vids.detect.automatic.PEDAL_REST`; a pressed one may be moving the car off
before the wheel-speed sensor sees it).  After :data:`SETTLE_S` of stillness (the body's pitch
settling after the stop), the mean of the next :data:`LEVEL_S` of readings is the level :math:`\bar a`:
the slope's share of gravity.  A released brake lets the car roll, and a rolling car's accelerometer reads
less and less of the slope, so a reading between :math:`\bar a` and 0 is explained; a reading beyond them is
a force the log does not show.  With :math:`e_k = a_k - \bar a`,

.. math::
    x_k = \max\big(0,\; e_k - \max(0, -\bar a),\; \min(0, -\bar a) - e_k\big), \qquad
    d_k = \min_{j = k - n_P + 1}^{k} x_j, \qquad \text{alarm while } d_k > L

(:math:`d_k`: the distance the reading has kept beyond the explained interval for the last
:data:`PERSIST_S`, :math:`n_P` samples: noise does not persist, a bias does), and

.. math::
    L = H \max d + z\, \sigma_a \sqrt{1/n_P + 1/n_L}

over the attack-free training drives (:math:`H` = :data:`HEADROOM`, :math:`z` = :data:`NOISE_Z`,
:math:`\sigma_a` the accelerometer's noise from the model's measurement noise, :math:`n_L` the samples of
the level).  Any sample that is not still (the car moves, the accelerator is pressed, the reading is missing)
ends the still stretch; the next one starts afresh.

*The implied speed.*  A zero speed reading also bounds the car's speed: below the wheel-speed sensor's
floor.  So for as long as the reading stays exactly 0 -- accelerator pressed or not: a launch the sensor has
not seen yet is within the floor -- the accelerometer beyond the level integrates to the speed it implies,

.. math::
    u_k = (1 - \Delta t / \tau)\, u_{k-1} + (a_k - \bar a)\, \Delta t, \qquad \text{alarm while } |u_k| > U,
    \qquad U = H \max |u| + z\, \sigma_a \tau / \sqrt{n_L}

(leaky with :math:`\tau` = :data:`IMPLIED_TAU_S`, so that the level's own error cannot build up over a long
stop: at most :math:`\tau` times it).  Two limits: :math:`U` over the whole stop, and :math:`U_0` (the same
rule over the samples of the training stops whose accelerator stayed released since the level was taken) while
it stays released.  A pressed accelerator may be moving the car off before the wheel-speed sensor reports it,
and those launches set :math:`U`; a car whose accelerator stayed released is held, and an accelerometer zeroed
there (reading 0 on a slope) implies that it rolls at the slope's share of gravity (on the i3's stops the
largest implied speed was 0.15-0.18 m/s with the accelerator released, 0.35-0.42 m/s with it pressed).  It
sees a speed reading frozen at 0 while the car moves off, which
nothing else below walking pace does, and an accelerometer bias at a stop.  A stop whose accelerator is
pressed before the level is taken gets no implied speed.

Training drives with less than :data:`MIN_STILL_S` of stillness give no test (``limit`` and ``implied`` 0).
The test needs no vehicle model.  It cannot see an attack that began before the car stopped (the level then
holds it), a bias smaller than ``L``, or a zeroed reading on a level road.

Examples
--------
A car standing still at 20 Hz on a 3 % slope (0.3 m/s^2), its accelerometer biased by 0.8 m/s^2 from 2.5 s:

>>> n = 80
>>> accel = np.full(n, 0.3); accel[50:] += 0.8
>>> hit = np.zeros(n, np.bool_)
>>> still_run(still_state(), np.zeros(n), np.zeros(n), accel, np.r_[True, np.zeros(n - 1, np.bool_)],
...           still_sizes(0.05), 0.4, np.inf, np.inf, hit)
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
#: the limits are this many times the largest statistic of the attack-free training drives
HEADROOM = 2.0
#: and this many standard deviations of their noise on top
NOISE_Z = 3.0
#: training stillness below which there is no test (s)
MIN_STILL_S = 30.0
#: the implied speed's leak (s)
IMPLIED_TAU_S = 2.0
#: the longest persistence the state holds (samples)
MAX_WINDOW = 64
#: state, first statistic: samples still (-1: not still), level sum, level count, window count, window head, then
#: the window of :math:`x`
STILL_SIZE = 5 + MAX_WINDOW
#: then the implied speed: samples the reading has been 0 (-1: not), level sum, level count, no level for this
#: stop (1), the integral, the accelerator pressed since the level was taken (1)
IMPLIED_SIZE = 6
STATE_SIZE = STILL_SIZE + IMPLIED_SIZE


def still_state() -> np.ndarray:
    """A fresh state for :func:`still_alarm` (both statistics)."""
    st = np.zeros(STATE_SIZE)
    st[0] = -1.0
    st[STILL_SIZE] = -1.0
    return st


def still_sizes(dt: float) -> np.ndarray:
    """``[settle, level, persistence, leak, dt]`` at interval ``dt``: samples (the persistence at most
    :data:`MAX_WINDOW`), then the implied speed's leak per sample and the interval."""
    return np.array([seconds_to_samples(SETTLE_S, dt), seconds_to_samples(LEVEL_S, dt, least=1),
                     min(seconds_to_samples(PERSIST_S, dt, least=1), MAX_WINDOW), 1.0 - dt / IMPLIED_TAU_S, dt],
                    dtype=np.float64)


@njit(cache=True, error_model="numpy")
def still_step(st, speed, throttle, accel, sizes, reset):
    """The first statistic; ``st`` its :data:`STILL_SIZE` part (mutated); returns :math:`d_k` (NaN: none)."""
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


@njit(cache=True, error_model="numpy")
def implied_step(st, speed, throttle, accel, sizes, reset):
    """The implied speed; ``st`` its :data:`IMPLIED_SIZE` part (mutated); returns :math:`|u_k|` (NaN: none)."""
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
    if not (throttle <= PEDAL_REST):
        st[5] = 1.0  # a launch the wheel-speed sensor has not seen yet: the wider limit for the rest of the stop
    st[4] = sizes[3] * st[4] + (accel - st[1] / st[2]) * sizes[4]
    return abs(st[4])


@njit(cache=True, error_model="numpy")
def still_alarm(st, speed, throttle, accel, sizes, limit, implied_limit, released_limit, reset):
    """One sample of both statistics: the suspect bitmask of :mod:`vids.detect.isolate` (0: no alarm) -- the
    accelerometer where it reads beyond the slope, the speed or the accelerometer where they disagree on the
    implied speed (a speed reading frozen at 0 or a biased accelerometer: the test cannot tell which), against
    ``released_limit`` while the accelerator has stayed released since the level was taken."""
    d = still_step(st[:STILL_SIZE], speed, throttle, accel, sizes, reset)
    u = implied_step(st[STILL_SIZE:], speed, throttle, accel, sizes, reset)
    code = 0
    if d > limit:
        code |= ACCEL
    if u > (implied_limit if st[STILL_SIZE + 5] != 0.0 else released_limit):
        code |= ACCEL | SPEED
    return code


@njit(cache=True, error_model="numpy", nogil=True)
def still_run(st, speed, throttle, accel, resets, sizes, limit, implied_limit, released_limit, out):
    """:func:`still_alarm` over a trace into ``out`` (its suspect codes; bools: where it alarms)."""
    for k in range(speed.shape[0]):
        out[k] = still_alarm(st, speed[k], throttle[k], accel[k], sizes, limit, implied_limit, released_limit,
                             resets[k])


@njit(cache=True, error_model="numpy")
def still_statistics(st, speed, throttle, accel, resets, sizes, d, u, pressed):
    """:math:`d_k` and :math:`|u_k|` over a trace into ``d`` and ``u`` (NaN where there is none), and whether the
    accelerator was pressed since the level was taken into ``pressed``."""
    for k in range(speed.shape[0]):
        d[k] = still_step(st[:STILL_SIZE], speed[k], throttle[k], accel[k], sizes, resets[k])
        u[k] = implied_step(st[STILL_SIZE:], speed[k], throttle[k], accel[k], sizes, resets[k])
        pressed[k] = st[STILL_SIZE + 5] != 0.0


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
        sizes = still_sizes(data.dt)
        ds, us, rs = [], [], []
        for seg, resets, _ in data.segments(0.0):
            d, u, pressed = np.empty(len(seg)), np.empty(len(seg)), np.zeros(len(seg), np.bool_)
            still_statistics(still_state(), *_arrays(seg), resets, sizes, d, u, pressed)
            ds.append(d[np.isfinite(d)])
            us.append(u[np.isfinite(u)])
            rs.append(u[np.isfinite(u) & ~pressed])
        d = np.concatenate(ds) if ds else np.zeros(0)
        u = np.concatenate(us) if us else np.zeros(0)
        r = np.concatenate(rs) if rs else np.zeros(0)
        seconds = float(len(d) * data.dt)
        sigma = float(np.sqrt(data.model.methods["ukf-mlp"].measurement_noise[2, 2]))
        noise = NOISE_Z * sigma * math.sqrt(1.0 / sizes[2] + 1.0 / sizes[1])
        largest = float(d.max()) if len(d) else None
        largest_u = float(u.max()) if len(u) else None
        on = seconds >= MIN_STILL_S
        limit = HEADROOM * largest + noise if on else 0.0
        u_noise = NOISE_Z * sigma * IMPLIED_TAU_S / math.sqrt(sizes[1])
        implied = HEADROOM * largest_u + u_noise if on else 0.0
        largest_r = float(r.max()) if len(r) else None
        released = min(HEADROOM * largest_r + u_noise, implied) if on and largest_r is not None else implied
        data.record["ukf-mlp/still"] = {"seconds": seconds, "largest": largest, "headroom": HEADROOM,
                                        "noise_sigma": sigma, "noise_z": NOISE_Z, "limit": limit,
                                        "largest_implied": largest_u, "implied": implied,
                                        "largest_implied_released": largest_r, "implied_released": released}
        return {"limit": limit, "seconds": seconds, "implied": implied, "implied_released": released}

    def problem(self, params) -> str | None:
        ok = isinstance(params, dict) and set(params) in (
            {"limit", "seconds"}, {"limit", "seconds", "implied"}, {"limit", "seconds", "implied", "implied_released"})
        vals = [params.get(k, 0.0) for k in ("limit", "seconds", "implied", "implied_released")] if ok else []
        if not ok or not all(is_number(v) and v >= 0 for v in vals):
            return (f"the still test takes a limit (m/s^2, 0 or more), the seconds of stillness and implied-speed "
                    f"limits (m/s, 0 or more: with the accelerator pressed, and released), got {params!r}")
        return None

    @staticmethod
    def _settings(model, params):
        lim, imp = float(params["limit"]), float(params.get("implied", 0.0))
        rel = float(params.get("implied_released", imp))  # files from before it: one limit for both
        return (still_sizes(model.sample_interval), (lim if lim > 0.0 else np.inf), (imp if imp > 0.0 else np.inf),
                (rel if rel > 0.0 else np.inf))

    def run(self, model, params, trace, out, evidence) -> AlarmResult:
        from vids.pipeline.kernel import O_RESET

        codes = np.zeros(len(out), dtype=np.int64)
        still_run(still_state(), *_arrays(trace), np.ascontiguousarray(out[:, O_RESET] != 0.0),
                  *self._settings(model, params), codes)
        return AlarmResult(codes != 0, suspect=codes)

    def stream(self, model, params, method) -> "StillStream":
        return StillStream(*self._settings(model, params))

    def summary(self, params) -> str:
        if params["limit"] <= 0:
            return f"still test: off (the training drives stand still {params['seconds']:.0f} s, under {MIN_STILL_S:g})"
        imp = params.get("implied", 0.0)
        return (f"still test: limit {params['limit']:.3g} m/s^2, implied speed {imp:.3g} m/s "
                f"({params.get('implied_released', imp):.3g} with the accelerator released) "
                f"({params['seconds']:.0f} s still)")


class StillStream:
    """The still test sample by sample (:func:`still_alarm`)."""

    statistic = 0.0
    suspect = 0

    def __init__(self, sizes, limit, implied, released):
        self._args = (sizes, limit, implied, released)
        self._state = still_state()

    def reset(self) -> None:
        self._state[:] = still_state()

    def step(self, values, out, restart, abstain, r_accel, e_response=float("nan")) -> bool:
        self.suspect = int(still_alarm(self._state, values[3], values[0], values[5], *self._args, restart))
        return self.suspect != 0
