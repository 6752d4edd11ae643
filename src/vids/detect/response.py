"""The response test: a two-sided Page CUSUM on the command-response residual.

Input: the residual :math:`e_k = a_k - \\hat a_k` of the command-response model and
its normal scale :math:`\\hat\\sigma_k` (:mod:`vids.model.response`).  A slowly
varying offset (road grade felt by the accelerometer, load, wind, a sensor
bias drifting in) is tracked and removed:

.. math::
    z_k = (e_k - b_{k-1}) / \\hat\\sigma_k, \\qquad
    b_k = b_{k-1} + \\alpha_k (e_k - b_{k-1}) \\text{ while } |z_k| < z_{gate}

with :math:`\\alpha_k = \\max(\\Delta t / \\tau, 1 / n_k)\\, \\min\\big(1, (s / \\hat\\sigma_k)^2\\big)`
(a running mean for the first :math:`\\tau` seconds after a reset, then an EWMA of time constant
:math:`\\tau`, weighted by the sample's precision against the model's typical scale :math:`s`: the
offset is the sensor's and the car's, learned where the model is sure of itself; a regime where it
is unsure -- full throttle at motorway speed, blended friction and regenerative braking -- hardly
moves it, so that its error is not carried into the next regime, where it held the sum at its cap
for seconds: docs/results.md, "Round 5"); a sample beyond the gate does not move the offset, so an
attack is not learned as the new normal.  While the commands are not in control (automatic drive, a
stop: :mod:`vids.detect.automatic`, :mod:`vids.detect.standstill`) the test pauses: the offset and a
sum under ``h`` wait (evidence to be completed after the stop), a sum over ``h`` restarts (the event it
reported before the stop is not a new one at the launch: docs/results.md, "Round 6").  Then (Page 1954)

.. math::
    g^+_k = \\min(c h, \\max(0, g^+_{k-1} + z_k - \\nu)), \\qquad
    g^-_k = \\min(c h, \\max(0, g^-_{k-1} - z_k - \\nu))

and the alarm is on while a sum is above ``h`` *and* the present sample still
pushes it (:math:`z_k > \\nu` for :math:`g^+`, :math:`z_k < -\\nu` for
:math:`g^-`): it follows the attack's pulses and releases as soon as the evidence
stops (it holds :data:`HOLD_S` after the last such sample, so that one event is
one alarm rather than a flicker; and once it has ended, a new alarm cannot start for
:data:`REFRACTORY_S`, so that a sum hovering at ``h`` after an event does not count as several), instead
of staying on through a PWM attack's gaps.  ``h`` is calibrated on
attack-free driving (:func:`vids.train`); a reset of the filter (a gap, the first
sample) restarts everything.

Examples
--------
A pulse right after a reset, partly absorbed by the running-mean start of the offset:

>>> z = np.zeros(12); z[3:8] = 4.0
>>> cfg = response_config(drift=1.0, tau=1e9, gate=1e9, threshold=5.0, dt=0.05)
>>> st = np.zeros(STATE_SIZE)
>>> [int(page_step_z(st, cfg, z[k], 1.0, k == 0)[1]) for k in range(12)]
[0, 0, 0, 0, 0, 1, 1, 1, 0, 0, 0, 0]
"""

from __future__ import annotations

import numpy as np
from numba import njit

from vids.detect.blocked import B_BANK, B_N, B_ON, B_VMIN, MAX_HYPOTHESES, blocked_reset, blocked_update
from vids.model.features import seconds_to_samples
from vids.model.response import features_step, predict_step

#: state: offset b, samples since reset, g+, g-, samples since the evidence last pushed a sum over h,
#: samples since the alarm was last on
STATE_SIZE = 6
#: config: drift, 1/tau*dt, gate, threshold, cap factor, hold (samples), one-sided (1: only g+),
#: restart (1: the sums restart once an event has ended), refractory (samples)
C_DRIFT, C_ALPHA, C_GATE, C_H, C_CAP, C_HOLD, C_ONE_SIDED, C_RESTART, C_REFRACTORY = 0, 1, 2, 3, 4, 5, 6, 7, 8
CFG_SIZE = 9
CAP_FACTOR = 1.5
#: rate of the offset tracker beyond the gate, relative to within it
SLOW_FACTOR = 0.1
#: the alarm holds this long after the evidence last pushed (s): one event, not a flicker of alarms
HOLD_S = 0.3
#: once an alarm has ended, a new one cannot start for this long (s): a sum that hovers at its threshold
#: after an event is one alarm, not a flicker of them; shorter than the gap of a PWM attack (1 s in the
#: protocol) less :data:`HOLD_S`, so that its next pulse alarms on time
REFRACTORY_S = 0.5



def response_config(drift: float, tau: float, gate: float, threshold: float, dt: float,
                    cap_factor: float = CAP_FACTOR, hold: float = HOLD_S, one_sided: bool = False,
                    restart: bool = False, refractory: float = REFRACTORY_S) -> np.ndarray:
    """The test's config array; ``one_sided``: only more acceleration than commanded counts (a log
    without the brake pedal cannot tell an unlogged brake from a blocked throttle); ``restart``: once an
    alarm has released (no pushing sample for ``hold``), the sums restart from 0, so that a sum left
    at its cap by a long attack does not flicker on noise while it decays (for tests of lasting attacks;
    a PWM attack's next pulse is found sooner without it)."""
    return np.array([drift, dt / tau, gate, threshold, cap_factor, seconds_to_samples(hold, dt),
                     1.0 if one_sided else 0.0, 1.0 if restart else 0.0, seconds_to_samples(refractory, dt)],
                    dtype=np.float64)


@njit(cache=True, error_model="numpy")
def page_reset(st):
    """The test's state as after a reset: no offset, no sums, no recent evidence."""
    for i in range(STATE_SIZE):
        st[i] = 0.0
    st[4] = 1e9
    st[5] = 1e9


@njit(cache=True, error_model="numpy")
def page_step_z(st, cfg, e, sigma, reset, unit=np.inf):
    """One residual ``e`` of scale ``sigma`` (NaN: missing, nothing moves); returns ``(p, alarm, z)``.

    ``unit``: the model's typical scale; beyond the gate the offset moves by at most ``gate * min(sigma, unit)``
    per sample, so that a stretch of absurd readings (where the scale is inflated) cannot throw it off."""
    if reset:
        page_reset(st)
    if not (np.isfinite(e) and np.isfinite(sigma) and sigma > 0.0):
        return max(st[2], st[3]), False, np.nan
    z = (e - st[0]) / sigma
    st[1] += 1.0
    a = max(cfg[C_ALPHA], 1.0 / st[1])
    if sigma > unit:  # precision-weighted: where the model is unsure, the offset hardly moves
        a *= (unit / sigma) * (unit / sigma)
    step = e - st[0]
    if abs(z) >= cfg[C_GATE]:  # beyond the gate the offset follows ten times slower: not learned from a pulse,
        a *= SLOW_FACTOR  # yet a lasting change of the normal (a new load, a recalibrated sensor) is, in time;
        lim = cfg[C_GATE] * min(sigma, unit)  # and by at most the gate per sample: absurd readings cannot throw it
        step = lim if step > lim else (-lim if step < -lim else step)
    st[0] += a * step
    h = cfg[C_H]
    cap = cfg[C_CAP] * h
    nu = cfg[C_DRIFT]
    gp = st[2] + z - nu
    gm = st[3] - z - nu
    gp = 0.0 if gp < 0.0 else (cap if gp > cap else gp)
    gm = 0.0 if (gm < 0.0 or cfg[C_ONE_SIDED] != 0.0) else (cap if gm > cap else gm)
    st[2] = gp
    st[3] = gm
    if (gp > h and z > nu) or (gm > h and z < -nu):
        st[4] = 0.0
    else:
        st[4] += 1.0
    alarm = max(gp, gm) > h and st[4] <= cfg[C_HOLD]
    if alarm and 0.0 < st[5] <= cfg[C_REFRACTORY]:  # it has just ended: the same event, not a new one
        alarm = False
        st[4] = cfg[C_HOLD] + 1.0  # and this push's evidence is spent (it does not alarm once the time is up)
    st[5] = 0.0 if alarm else st[5] + 1.0
    if cfg[C_RESTART] != 0.0 and not alarm and max(gp, gm) > h:  # the event is over: start afresh
        st[2] = 0.0
        st[3] = 0.0
    return max(gp, gm), alarm, z


def scratch_size(n_in: int, hidden: int) -> int:
    """Scratch a runner needs: the z-scored features, the features of a hypothesis, a ratio per hypothesis, the
    hidden units of the larger network."""
    return 2 * n_in + MAX_HYPOTHESES + hidden


@njit(cache=True, error_model="numpy")
def _blocked_ratios(phi, p2, zs, pre, nb, lo, hi, mu, sd, theta_m, hidden_m, theta_s, hidden_s, target, accel, e0,
                    sigma, a_hat, gcfg, lam):
    """:math:`\\lambda^j` of :mod:`vids.detect.blocked`: the model with the throttle and brake of its history
    scaled by each hypothesis' factors (``gcfg``'s bank).  A hypothesis that changes nothing (the pedal it
    scales was not pressed in the history) predicts ``a_hat`` and ``sigma``, those of the logged commands:
    its ratio is formed from them without running the model again (the same arithmetic)."""
    d = phi.shape[0]
    for j in range(int(gcfg[B_N])):
        ft = gcfg[B_BANK + 3 * j]
        fb = gcfg[B_BANK + 3 * j + 1]
        same = True
        for i in range(nb):
            p2[i] = ft * phi[i]
            p2[nb + i] = fb * phi[nb + i]
            same = same and p2[i] == phi[i] and p2[nb + i] == phi[nb + i]
        if same:
            a_j, s_j = a_hat, sigma
        else:
            for i in range(2 * nb, d):
                p2[i] = phi[i]
            a_j, s_j = predict_step(p2, lo, hi, mu, sd, theta_m, hidden_m, theta_s, hidden_s, target, zs, pre)
        ej = accel - a_j
        lam[j] = np.log(sigma / s_j) + 0.5 * (e0 / sigma) ** 2 - 0.5 * (ej / s_j) ** 2


@njit(cache=True, error_model="numpy")
def response_step(ring, head_count, st, phi, zs, bins, n_gears, lo, hi, mu, sd, theta_m, hidden_m, theta_s,
                  hidden_s, target, cfg, gcfg, gst, throttle, brake, steer, speed, accel, gear, reset, pause, out):
    """Features, prediction and tests for one sample; ``out = [e, sigma, z, p, alarm, G, blocked alarm, G weak,
    weak alarm]`` (``alarm``: the Page test's; ``G`` the blocked-command statistics of :mod:`vids.detect.blocked`,
    config ``gcfg``, state ``gst``); ``zs`` scratch of :func:`scratch_size` floats.  ``pause``: the
    commands are not in control (automatic drive, a stop): the command history moves on, the offset and a
    sum under ``h`` wait, a sum over ``h`` restarts, and nothing is reported (``e`` NaN, no statistic, no
    alarm)."""
    if reset:
        head_count[0] = 0.0
        head_count[1] = 0.0
        blocked_reset(gst)
    ok = features_step(ring, head_count, bins, n_gears, throttle, brake, steer, speed, gear, phi)
    if pause:
        if reset:
            page_reset(st)
        # a sum over h restarts (an event reported before the stop, or its aftermath, is not a new one at
        # the launch after it); a sum under h waits with the offset: evidence still to be completed
        if max(st[2], st[3]) > cfg[C_H]:
            st[2] = 0.0
            st[3] = 0.0
            st[4] = 1e9
        out[0] = np.nan
        out[1] = np.nan
        out[2] = np.nan
        for i in range(3, 9):
            out[i] = 0.0
        return
    e = np.nan
    sigma = np.nan
    g = 0.0
    g_alarm = False
    g_weak = 0.0
    weak_alarm = False
    if ok and np.isfinite(accel):
        d = phi.shape[0]
        a_hat, sigma = predict_step(phi, lo, hi, mu, sd, theta_m, hidden_m, theta_s, hidden_s, target, zs[:d],
                                    zs[2 * d + MAX_HYPOTHESES:])
        e = accel - a_hat
        if gcfg[B_ON] != 0.0:
            b = 0.0 if reset else st[0]  # the offset (grade, load) as the Page test tracks it
            lam = zs[2 * d:2 * d + MAX_HYPOTHESES]  # views of the scratch: nothing allocated per sample
            if np.isfinite(speed) and speed >= gcfg[B_VMIN]:
                _blocked_ratios(phi, zs[d:2 * d], zs[:d], zs[2 * d + MAX_HYPOTHESES:], bins.shape[0], lo, hi, mu, sd,
                                theta_m, hidden_m, theta_s, hidden_s, target, accel - b, e - b, sigma, a_hat, gcfg,
                                lam)
            else:  # no evidence there (blocked_update): the predictions are not needed
                for j in range(MAX_HYPOTHESES):
                    lam[j] = 0.0
            g, g_alarm, g_weak, weak_alarm = blocked_update(gst, gcfg, lam, speed)
    p, alarm, z = page_step_z(st, cfg, e, sigma, reset, 2.0 * target[3])
    out[0] = e
    out[1] = sigma
    out[2] = z
    out[3] = p
    out[4] = 1.0 if alarm else 0.0
    out[5] = g
    out[6] = 1.0 if g_alarm else 0.0
    out[7] = g_weak
    out[8] = 1.0 if weak_alarm else 0.0


@njit(cache=True, error_model="numpy")
def response_step_flat(ring, bins, state, model, layout, throttle, brake, steer, speed, accel, gear, reset, pause):
    """:func:`response_step` with its state and its model each in one flat array (what the streaming monitor
    calls per sample: five arrays where :func:`response_step` takes seventeen; the same arithmetic).

    ``layout`` (int64): ``n_gears, hidden_mean, hidden_scale``, then the bounds of ``state``'s parts
    (``[head, count]``, the test's state, the features, the scratch, the blocked test's state, ``out``: 7
    bounds) and of ``model``'s (``low, high, mean, scale, theta_mean, theta_scale, target, cfg, gcfg``: 10
    bounds); :func:`flat_layout` makes it."""
    s = layout[3:10]
    m = layout[10:20]
    response_step(ring, state[s[0]:s[1]], state[s[1]:s[2]], state[s[2]:s[3]], state[s[3]:s[4]], bins, layout[0],
                  model[m[0]:m[1]], model[m[1]:m[2]], model[m[2]:m[3]], model[m[3]:m[4]], model[m[4]:m[5]],
                  layout[1], model[m[5]:m[6]], layout[2], model[m[6]:m[7]], model[m[7]:m[8]], model[m[8]:m[9]],
                  state[s[4]:s[5]], throttle, brake, steer, speed, accel, gear, reset, pause, state[s[5]:s[6]])


def flat_layout(n_gears: int, hidden_mean: int, hidden_scale: int, state_sizes, model_sizes) -> np.ndarray:
    """The ``layout`` of :func:`response_step_flat` from the sizes of the state's six parts and the model's
    nine.

    >>> flat_layout(0, 8, 4, (2, 6, 3, 9, 5, 7), (3,) * 4 + (10, 10, 6, 8, 6)).tolist()[:10]
    [0, 8, 4, 0, 2, 8, 11, 20, 25, 32]
    """
    return np.r_[n_gears, hidden_mean, hidden_scale, 0, np.cumsum(state_sizes), 0,
                 np.cumsum(model_sizes)].astype(np.int64)


@njit(cache=True, error_model="numpy", nogil=True)
def response_run(ring, head_count, st, phi, zs, bins, n_gears, lo, hi, mu, sd, theta_m, hidden_m, theta_s,
                 hidden_s, target, cfg, gcfg, gst, samples, resets, pauses, out):
    """:func:`response_step` over rows ``(throttle, brake, steer, speed, accel, gear)`` into ``out`` (n, 7)."""
    for k in range(samples.shape[0]):
        s = samples[k]
        response_step(ring, head_count, st, phi, zs, bins, n_gears, lo, hi, mu, sd, theta_m, hidden_m, theta_s,
                      hidden_s, target, cfg, gcfg, gst, s[0], s[1], s[2], s[3], s[4], s[5], resets[k], pauses[k],
                      out[k])
