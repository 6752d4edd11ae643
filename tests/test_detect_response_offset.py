"""The response test's offset tracker: learned where the model is sure, hardly moved where it is not."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from vids.detect.response import STATE_SIZE, page_reset, page_step_z, response_config


def _offset_after(residuals, sigmas, unit, tau=3.0):
    cfg = response_config(drift=1.0, tau=tau, gate=1e9, threshold=1e9, dt=0.05)
    state = np.zeros(STATE_SIZE)
    page_reset(state)
    for k, (e, s) in enumerate(zip(residuals, sigmas)):
        page_step_z(state, cfg, e, s, k == 0, unit)
    return state[0]


@settings(max_examples=80, deadline=None)
@given(st.floats(-2.0, 2.0), st.floats(0.01, 1.0), st.floats(1.0, 50.0), st.integers(1, 200))
def test_an_unsure_regime_moves_the_offset_by_its_precision(e, unit, ratio, n):
    """n samples of residual ``e`` at scale ``ratio * unit`` move the offset ``ratio**-2`` as fast as at
    the typical scale (a running mean at first, then the EWMA): never farther, the same sign."""
    sure = _offset_after([e] * n, [unit] * n, unit)
    unsure = _offset_after([e] * n, [ratio * unit] * n, unit)
    assert abs(sure - e) <= 1e-9 * (1 + abs(e))  # the running mean of a constant is the constant
    assert abs(unsure) <= abs(sure) + 1e-12 and unsure * e >= 0.0
    # the first sample alone: the running mean takes it whole when sure, 1/ratio^2 of it when not
    assert np.isclose(_offset_after([e], [ratio * unit], unit), e / ratio**2, rtol=1e-9, atol=1e-15)


def test_a_regime_error_is_not_carried_into_the_next_regime():
    """5 s at full throttle where the model is 0.4 m/s^2 off (its scale twice the typical), then a cruise
    where it is right: the offset learned in the first is small, so the cruise's z stays small."""
    dt, unit = 0.05, 0.1
    full = int(5.0 / dt)
    cruise = int(3.0 / dt)
    residuals = [0.0] * 200 + [-0.4] * full + [0.0] * cruise
    weighted = _offset_after(residuals[:200 + full], [unit] * 200 + [2 * unit] * full, unit)
    unweighted = _offset_after(residuals[:200 + full], [unit] * (200 + full), unit)
    assert unweighted < -0.3  # an unweighted EWMA of 3 s learns most of the regime's error ...
    assert -0.2 < weighted < 0.0  # ... a precision-weighted one a fraction of it
    assert abs(0.0 - weighted) / unit < 2.0  # so the cruise's z starts under 2 (above 3 unweighted)


def _alarms(z, refractory=None):
    from vids.detect.response import REFRACTORY_S

    cfg = response_config(drift=1.0, tau=1e9, gate=1e9, threshold=5.0, dt=0.05,
                          refractory=REFRACTORY_S if refractory is None else refractory)
    state = np.zeros(STATE_SIZE)
    for k in range(4000):  # a long quiet start: the offset's running mean then hardly moves
        page_step_z(state, cfg, 0.0, 1.0, k == 0)
    return [bool(page_step_z(state, cfg, v, 1.0, False)[1]) for v in z]


def _runs(alarm):
    return int(np.sum(np.diff(np.r_[0, np.asarray(alarm, dtype=int)]) == 1))


def test_a_sum_hovering_at_its_threshold_is_one_alarm_and_the_next_pwm_pulse_still_alarms():
    # an event (released 0.3 s after its last push), then two pushes within 0.5 s of the release while
    # the sum still sits above h: a flicker without the refractory, one alarm with it
    z = np.zeros(120)
    z[5:15] = 4.0
    z[15:60] = 1.0  # at the drift: neither pushing nor decaying, so the sum stays at its cap
    z[24] = z[28] = 2.0
    assert _runs(_alarms(z, refractory=0.0)) == 2
    assert _runs(_alarms(z)) == 1
    z[40] = 2.0  # a push after the refractory is a new alarm: the rule only merges, it never mutes
    assert _runs(_alarms(z)) == 2
    # a PWM attack (1 s on, 1 s off at 20 Hz): every pulse alarms, from its first samples
    pwm = np.where((np.arange(200) // 20) % 2 == 0, 6.0, -1.0)
    pwm[:20] = 0.0
    alarm = np.asarray(_alarms(pwm))
    for start in range(40, 200, 40):
        assert alarm[start:start + 3].any(), start
