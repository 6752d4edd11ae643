r"""Isolation: which channel an alarm blames (the verdicts' ``suspect`` column).

An alarm says that commands and readings disagree; which of them lies follows from
what else still agrees.  Two consistency checks that need no vehicle model:

*Kinematics.*  The speed sensor and the accelerometer measure the same motion:

.. math::
    \kappa_k = \frac{v_k - v_{k-W}}{W \Delta t} - \frac{1}{W} \sum_{j=k-W+1}^{k} a_j

is the road grade's share of the accelerometer reading (slow) plus noise.  A slow
offset ``b`` is tracked (EWMA, :data:`TAU_S`; while :math:`|\kappa - b|` is
beyond the limit, ten times slower and by at most the limit per sample), and :math:`|\kappa_k - b| > \kappa_{lim}` says a *reading* is
wrong (:math:`\kappa_{lim}` from the sensors' noise, :func:`kinematic_limit`).

*Innovations.*  The filter's normalised innovations :math:`|y_i| / \sqrt{S_{ii}}`
say which reading departs from the prediction; the innovation gate's verdict
(``gated``) is the strongest such evidence.

Rule, on each alarmed sample: readings the gate left out -> those readings; else
kinematics broken -> the accelerometer when it also disagrees with the commands (the
command-response residual :math:`e` beyond :data:`AGREE_Z` sigmas, pointing at the break and at least
:data:`AGREE_SHARE` of it: :math:`e (\kappa_k - b) < 0` and :math:`|e| >` :data:`AGREE_SHARE` :math:`|\kappa_k - b|`,
since an accelerometer that reads ``d`` too much leaves :math:`e = d` and :math:`\kappa - b = -d` once the
window has filled (less of it before), while a speed reading that is off leaves :math:`e` alone; or :math:`e`
beyond :data:`RESPONSE_LIMIT` sigmas in any direction), else the speed.  But a residual beyond
:data:`RESPONSE_LIMIT` sigmas and more than :data:`EXPLAIN_RATIO` times the break blames the commands: no
reading's error explains it (a wheel slips under a command that did not reach the car).  Without the
command-response test: the speed or the accelerometer, whichever has the larger normalised innovation.
Kinematics whole: the yaw rate when its innovation alone is large; else -> the commands (``throttle+brake``:
the car moved as its sensors say, but not as it was told).  Not alarmed: empty.

An alarm is one event, and its blame is decided over the event, not sample by sample:

* between the speed and the accelerometer, the alarm's broken samples vote (the command residual is noisy;
  per sample, an accelerometer bias on a drawn car flickered between the two);
* once the kinematics have been broken on one side for :data:`KEEP_AFTER_S` of the alarm, the reading they
  blamed stays blamed while their deviation keeps that side and :data:`KEEP_SHARE` of the limit (a bias of
  0.8 m/s^2 against a limit of 0.56 dips under the limit half of the time), and the blame's own offset
  :math:`b'` learns ten times slower meanwhile (learned at the test's rate, the offset absorbs the bias in a
  few seconds); the kinematic test's statistic keeps its own offset ``b``;
* while the kinematic test's alarm holds (:data:`HOLD_S` after its evidence) on a sample whose kinematics are
  no longer broken, the blame stays on the reading that its evidence blamed.

These rules change only the blame, never an alarm (measured: docs/results.md, "Round 16").

The kinematic check is also a *test*: :math:`|\kappa_k - b|` above a threshold
calibrated on attack-free driving (robust profile) alarms by itself -- a speed
reading that steps by 1 m/s with no matching acceleration, a frozen speed while the
accelerometer reads a manoeuvre, an accelerometer that reads 0 while the speed
changes.  It needs no model of the vehicle, so it carries over unchanged.  Below
:data:`MIN_SPEED` there is no evidence (wheel-speed sensors stop measuring); an alarm
holds :data:`HOLD_S` after its evidence.

Examples
--------
>>> st = np.zeros(STATE_SIZE); ring = np.zeros((4, 2))
>>> [round(kinematic_step(ring, st, 10.0 + 0.1 * k, 2.0, 0.05, 3, 0.1), 6) for k in range(5)][-1]
0.0
"""

from __future__ import annotations

import numpy as np
from numba import njit

#: the kinematic check's window (s) and offset time constant (s)
WINDOW_S = 1.0
TAU_S = 5.0
#: the smallest kinematic limit (m/s^2): the accelerometer's lag and mounting make up the rest
MIN_LIMIT = 0.2
#: normalised innovation above which a reading counts as departing
INNOVATION_LIMIT = 4.0
#: normalised command-response residual beyond which the accelerometer disagrees with the commands
RESPONSE_LIMIT = 3.0
#: ... or beyond this many, pointing at the broken kinematics and at least this share of them (:math:`e \\kappa < 0`,
#: :math:`|e| >` share :math:`|\\kappa|`): an accelerometer off by ``d`` reads ``d`` more than the commands give,
#: and the speed's change ``d`` less than it reads; a speed reading that is off leaves the command residual alone
AGREE_Z = 1.0
AGREE_SHARE = 0.5
#: broken kinematics with a command residual this many times their deviation do not blame the accelerometer:
#: an accelerometer off by ``d`` leaves a residual near ``d``; a wheel that slips under a command that did
#: not reach the car leaves a small deviation beside a large residual
EXPLAIN_RATIO = 3.0
#: state: the kinematic check's offset b, samples seen, whether initialised; samples since the kinematic test's
#: evidence, the reading the broken kinematics last blamed (0: none); the blame's own offset (learned slowly while a
#: reading is blamed), the reading the alarm keeps blaming (0: none), the side of the deviation that armed it and
#: how many samples the kinematics were broken on that side, the alarm's votes for the accelerometer (+1) against
#: the speed (-1)
K_OFFSET, K_SEEN, K_INIT, K_SINCE, K_HELD, K_BLAME_OFFSET, K_KEPT, K_SIDE, K_BROKEN, K_VOTES = range(10)
STATE_SIZE = 10
#: while the alarm lasts, a reading the broken kinematics blamed stays blamed while their deviation keeps
#: its sign and this share of the limit
KEEP_SHARE = 0.5
#: ... once they have been broken on one side for this long (s) in the alarm: the accelerometer's lag breaks them
#: for a moment at every jolt
KEEP_AFTER_S = 0.5
#: below this speed (m/s) wheel-speed sensors stop measuring: no kinematic evidence
MIN_SPEED = 1.5
#: the kinematic alarm holds this long after its evidence (s): one event, not a flicker
HOLD_S = 0.5
#: channel codes of the suspect bitmask
SPEED, YAW_RATE, ACCEL, COMMANDS = 1, 2, 4, 8
#: the steering command (the lateral response test cannot tell a steering attack from a yaw-rate one)
STEER = 32
#: the bit a kinematic-test alarm sets (not a channel)
KINEMATIC = 16
NAMES = {SPEED: "speed", YAW_RATE: "yaw_rate", ACCEL: "accel", COMMANDS: "throttle+brake", STEER: "steer"}
#: the channel bits in the order a ``suspect`` names them
CHANNELS = (SPEED, YAW_RATE, ACCEL, COMMANDS, STEER)


def kinematic_limit(measurement_noise: np.ndarray, window: int, dt: float) -> float:
    r""":math:`\\kappa_{lim}`: 4 standard deviations of :math:`\\kappa`'s sensor noise, at least :data:`MIN_LIMIT`.

    >>> kinematic_limit(np.diag([1e-4, 1e-6, 1e-3]), 10, 0.05) >= MIN_LIMIT
    True
    """
    r = np.diag(measurement_noise)
    sd = np.sqrt(2.0 * r[0]) / (window * dt) + np.sqrt(r[2] / window)
    return float(max(4.0 * sd, MIN_LIMIT))


def suspect_names(mask: int) -> str:
    """The ``suspect`` text of a bitmask: channel names joined by ``+``.

    >>> suspect_names(SPEED | ACCEL), suspect_names(COMMANDS), suspect_names(0)
    ('speed+accel', 'throttle+brake', '')
    """
    return "+".join(NAMES[b] for b in CHANNELS if mask & b)


def with_lateral(code: int, lateral_alarm: bool, longitudinal_alarm: bool = False) -> int:
    """A lateral-response alarm blames the steering or the yaw rate (the sensors cannot tell which).  It
    replaces a bare ``throttle+brake`` where that only says that no reading was found at fault, and adds to
    it where a longitudinal test (the window, Page, command-response or blocked-command test) alarms too
    (``longitudinal_alarm``): then the pedals disagree with the acceleration as well, and both are suspects.

    >>> suspect_names(with_lateral(COMMANDS, True)), suspect_names(with_lateral(SPEED, True))
    ('yaw_rate+steer', 'speed+yaw_rate+steer')
    >>> suspect_names(with_lateral(COMMANDS, True, longitudinal_alarm=True))
    'yaw_rate+throttle+brake+steer'
    """
    if not lateral_alarm:
        return code
    base = code & ~KINEMATIC
    if base == 0 or (base == COMMANDS and not longitudinal_alarm):
        return (code & KINEMATIC) | YAW_RATE | STEER
    return code | YAW_RATE | STEER


def kinematic_statistics(trace, resets, dt: float, window: int, limit: float):
    r""":math:`|\kappa_k - b|` over a trace (NaN where it cannot be formed)."""
    out = np.empty(len(trace))
    kinematic_run(np.zeros((window + 1, 2)), np.zeros(STATE_SIZE), trace["speed"].to_numpy(dtype=np.float64),
                  trace["accel"].to_numpy(dtype=np.float64), np.ascontiguousarray(resets, dtype=np.bool_), dt, window,
                  limit, out)
    return np.abs(out)


@njit(cache=True, error_model="numpy")
def _offset_step(dev, limit, dt, slow):
    """The offset's change for a deviation ``dev``: an EWMA of :data:`TAU_S`; beyond the limit, or ``slow``,
    ten times slower and by at most the limit per sample (a grade that changes is learned in time, a spoofed
    reading for a few seconds is not)."""
    a = min(dt / TAU_S, 1.0)
    if abs(dev) < limit and not slow:
        return a * dev
    return 0.1 * a * max(-limit, min(dev, limit))


@njit(cache=True, error_model="numpy")
def _kappa(ring, st, speed, accel, dt, window):
    """Write one sample into the ring and return :math:`\\kappa_k` (NaN until ``window`` samples, below
    :data:`MIN_SPEED` or on a missing reading); the offsets start at the first :math:`\\kappa`."""
    n = int(st[K_SEEN])
    head = n % (window + 1)
    ring[head, 0] = speed
    ring[head, 1] = accel
    st[K_SEEN] = n + 1
    if n < window or not (np.isfinite(speed) and np.isfinite(accel)):
        return np.nan
    old = ring[(n - window) % (window + 1), 0]
    if speed < MIN_SPEED or old < MIN_SPEED:
        return np.nan
    mean_a = 0.0
    for j in range(window):
        mean_a += ring[(n - j) % (window + 1), 1]
    mean_a /= window
    kappa = (speed - old) / (window * dt) - mean_a
    if not np.isfinite(kappa):
        return np.nan
    if st[K_INIT] == 0.0:
        st[K_OFFSET] = kappa
        st[K_BLAME_OFFSET] = kappa
        st[K_INIT] = 1.0
    return kappa


@njit(cache=True, error_model="numpy")
def _deviation(st, i, kappa, limit, dt, slow):
    """:math:`\\kappa_k` less the offset ``st[i]``, which then learns (:func:`_offset_step`)."""
    dev = kappa - st[i]
    st[i] += _offset_step(dev, limit, dt, slow)
    return dev


@njit(cache=True, error_model="numpy")
def _reset(st):
    st[:] = 0.0
    st[K_SINCE] = 1e9


@njit(cache=True, error_model="numpy")
def kinematic_step(ring, st, speed, accel, dt, window, limit):
    """Advance the kinematic check by one sample; returns :math:`\\kappa_k - b` (NaN until ``window`` samples)."""
    kappa = _kappa(ring, st, speed, accel, dt, window)
    return _deviation(st, K_OFFSET, kappa, limit, dt, False) if np.isfinite(kappa) else np.nan


@njit(cache=True, error_model="numpy")
def suspect_step(ring, st, alarm, gated, speed, accel, ny_speed, ny_yaw, ny_accel, s_response, z_response, dt, window,
                 limit, reset, kin_threshold=np.inf):
    """The suspect bitmask of one sample (rule in the module docstring); ``ny_*`` normalised innovations,
    ``z_response`` the command-response test's normalised residual and ``s_response`` its scale (NaN without
    that test).

    The kinematic test: ``|kappa - b| > kin_threshold`` is an alarm of its own (bit :data:`KINEMATIC`
    in the returned value, above the channel bits); it lasts while the evidence does."""
    if reset:
        _reset(st)
    kappa = _kappa(ring, st, speed, accel, dt, window)
    dev = dev_blame = np.nan
    if np.isfinite(kappa):  # the test's deviation, and the blame's (its offset learns slowly while one is blamed)
        dev = _deviation(st, K_OFFSET, kappa, limit, dt, False)
        dev_blame = _deviation(st, K_BLAME_OFFSET, kappa, limit, dt, st[K_KEPT] != 0.0)
    if np.isfinite(dev) and abs(dev) > kin_threshold:
        st[K_SINCE] = 0.0
    else:
        st[K_SINCE] += 1.0
    kin = KINEMATIC if st[K_SINCE] * dt <= HOLD_S else 0
    if kin:
        alarm = True
    else:
        st[K_HELD] = 0.0  # the hold is over: its blame with it
    if not alarm:
        st[K_KEPT] = 0.0
        st[K_BROKEN] = 0.0
        st[K_VOTES] = 0.0
        return 0
    code = _blame(dev_blame, gated, ny_speed, ny_yaw, ny_accel, z_response, s_response, limit)
    if gated == 0:
        code = _event_blame(st, code, dev_blame, kin, limit, dt)
    return kin | code


@njit(cache=True, error_model="numpy")
def _event_blame(st, code, dev, kin, limit, dt):
    """The blame of an alarmed sample over its alarm (module docstring): the votes, the kept reading and the
    kinematic hold; ``code`` the sample's own blame, ``dev`` the kinematic deviation from the blame's offset."""
    if np.isfinite(dev) and abs(dev) > limit:
        if code == ACCEL or code == SPEED:  # which of the two: the alarm's broken samples vote
            st[K_VOTES] += 1.0 if code == ACCEL else -1.0
            if st[K_VOTES] != 0.0:
                code = ACCEL if st[K_VOTES] > 0.0 else SPEED
        st[K_HELD] = code  # the reading the broken kinematics blame
        side = 1.0 if dev > 0 else -1.0
        st[K_BROKEN] = st[K_BROKEN] + 1.0 if side == st[K_SIDE] else 1.0
        st[K_SIDE] = side
        if st[K_BROKEN] * dt >= KEEP_AFTER_S and code != COMMANDS:
            st[K_KEPT] = code
    elif kin and st[K_HELD] != 0.0:
        code = int(st[K_HELD])  # the kinematic alarm's hold keeps the blame of its evidence
    elif st[K_KEPT] != 0.0 and code == COMMANDS:
        if np.isfinite(dev) and dev * st[K_SIDE] > KEEP_SHARE * limit:
            code = int(st[K_KEPT])  # the reading keeps the offset that broke the kinematics
        elif np.isfinite(dev):
            st[K_KEPT] = 0.0
    return code


@njit(cache=True, error_model="numpy")
def _blame(dev, gated, ny_speed, ny_yaw, ny_accel, z_response, s_response, limit):
    if gated != 0:
        return gated
    broken = np.isfinite(dev) and abs(dev) > limit
    if broken:
        if np.isfinite(z_response):  # the commands explain the speed, or they explain the accelerometer
            e = z_response * s_response  # an accelerometer off by d: e = d and kappa = -d; a speed off: e ~ 0
            if abs(z_response) > RESPONSE_LIMIT and abs(e) > EXPLAIN_RATIO * abs(dev):
                return COMMANDS  # the commands disagree far more than the readings do: no reading's error explains it
            if abs(z_response) > AGREE_Z and e * dev < 0.0 and abs(e) > AGREE_SHARE * abs(dev):
                return ACCEL  # the residual points at the break and is at least half of it
            return ACCEL if abs(z_response) > RESPONSE_LIMIT else SPEED
        s = ny_speed if np.isfinite(ny_speed) else 0.0
        a = ny_accel if np.isfinite(ny_accel) else 0.0
        return SPEED if s >= a else ACCEL
    if np.isfinite(ny_yaw) and ny_yaw > INNOVATION_LIMIT and not (ny_speed > INNOVATION_LIMIT
                                                                 or ny_accel > INNOVATION_LIMIT):
        return YAW_RATE
    return COMMANDS


@njit(cache=True, error_model="numpy")
def suspect_from_row(ring, st, alarm, row, offsets, speed, accel, s_response, z_response, dt, window, limit,
                     kin_threshold):
    r""":func:`suspect_step` of one sample from the estimator's output ``row`` (the streaming monitor's one
    call): ``offsets = [residuals, their variances, gated, reset]`` index ``row``; the normalised innovations
    are :math:`|r_i| / \sqrt{S_{ii}}` (NaN where :math:`S_{ii} \le 0`)."""
    r, v = offsets[0], offsets[1]
    ny = np.empty(3)
    for i in range(3):
        ny[i] = abs(row[r + i]) / np.sqrt(row[v + i]) if row[v + i] > 0 else np.nan
    return suspect_step(ring, st, alarm, int(row[offsets[2]]), speed, accel, ny[0], ny[1], ny[2], s_response,
                        z_response, dt, window, limit, row[offsets[3]] != 0.0, kin_threshold)


@njit(cache=True, error_model="numpy", nogil=True)
def suspect_run(ring, st, alarm, gated, speed, accel, ny, s_response, z_response, resets, dt, window, limit,
                kin_threshold, out):
    """:func:`suspect_step` over whole arrays into ``out`` (int64 bitmasks)."""
    if st.shape[0] != STATE_SIZE or ring.shape[0] < window + 1:  # the kernels index without bounds checks
        raise ValueError("suspect_run: the state must hold STATE_SIZE values and the ring window + 1 rows")
    for k in range(alarm.shape[0]):
        out[k] = suspect_step(ring, st, alarm[k], gated[k], speed[k], accel[k], ny[k, 0], ny[k, 1], ny[k, 2],
                              s_response[k], z_response[k], dt, window, limit, resets[k], kin_threshold)


@njit(cache=True, error_model="numpy", nogil=True)
def kinematic_run(ring, st, speed, accel, resets, dt, window, limit, out):
    r""":math:`\kappa_k - b` of whole arrays (the kinematic test's statistic, for calibration)."""
    if st.shape[0] < STATE_SIZE or ring.shape[0] < window + 1:  # the kernels index without bounds checks
        raise ValueError("kinematic_run: the state must hold STATE_SIZE values and the ring window + 1 rows")
    for k in range(speed.shape[0]):
        if resets[k]:
            _reset(st)
        out[k] = kinematic_step(ring, st, speed[k], accel[k], dt, window, limit)
