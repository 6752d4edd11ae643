r"""The blocked-command test: a likelihood ratio between "the car got the commands as logged" and
"the car got none of them".

A DoS on the actuators (the paper's attack) zeroes what reaches the powertrain while the log
keeps the driver's pedals.  The command-response model (:mod:`vids.model.response`) predicts the
acceleration :math:`\hat a^0_k` from the logged commands; the same model with the commands of its
history zeroed predicts :math:`\hat a^j_k` under hypothesis :math:`j` -- throttle blocked, brake
blocked, both blocked.  With the residual :math:`e_k` (offset removed) and the model's scales,

.. math::
    \lambda^j_k = \log\frac{\hat\sigma^0_k}{\hat\sigma^j_k} + \frac{(e^0_k)^2}{2 (\hat\sigma^0_k)^2}
                  - \frac{(e^j_k)^2}{2 (\hat\sigma^j_k)^2}, \qquad
    G^j_k = \max(0,\; G^j_{k-1} + \min(\lambda^j_k, \lambda_{max}) - \nu)

and :math:`G_k = \max_j G^j_k` (a generalised likelihood ratio over the bank of hypotheses,
Basseville & Nikiforov 1993, ch. 2).  Where the commands are zero anyway both predictions agree
and :math:`\lambda = 0`: no evidence either way.  A mispredicted gear shift makes :math:`e^0`
large but rarely makes the *blocked* prediction fit better, which is what sets this test apart
from a test on :math:`|e^0|` alone.  No sample adds more than :math:`\lambda_{max}` = :data:`MAX_LLR`
nats (a bounded-influence likelihood ratio, Huber 1965): one sample that the logged commands explain
many sigmas worse than a blocked pedal says more about a transient the model never learned (a sharp
lift-off, a re-press after it) than about the car, while a blocked pedal's evidence goes on for as
long as the pulse; on attack-free driving such single samples set the calibrated threshold
(docs/results.md, "Round 7").  Below :data:`MIN_SPEED` (creeping to a stop, where a light
throttle barely matters and the model is least sure) no evidence is counted.  The alarm is on
while :math:`G_k > h` and the present sample still adds to it (held ``hold`` samples); once it
has released, the sums restart from 0, so that a sum left high by a long attack does not flicker on
noise while it decays.  ``h`` is calibrated on attack-free driving (:func:`vids.train`), trusting
its cross-fitted calibration in full.  Off for logs without a brake channel: there, less acceleration than the throttle asks
for may be an unlogged brake, which no hypothesis about the commands can tell apart.

Examples
--------
>>> st = np.zeros(STATE_SIZE); st[3] = 1e9
>>> cfg = blocked_config(threshold=3.0, dt=0.05)
>>> [round(blocked_update(st, cfg, np.array([0.0, 0.0, 2.5]), 10.0)[0], 2) for _ in range(3)]
[2.0, 4.0, 6.0]

however large one sample's ratio, it adds at most ``MAX_LLR - drift``:

>>> st = np.zeros(STATE_SIZE); st[3] = 1e9
>>> [round(blocked_update(st, cfg, np.array([40.0, 0.0, 0.0]), 10.0)[0], 2) for _ in range(2)]
[2.5, 5.0]
"""

from __future__ import annotations

import numpy as np
from numba import njit

from vids.model.features import seconds_to_samples

#: state: G per hypothesis (throttle, brake, both), samples since the evidence last pushed
STATE_SIZE = 4
#: config: threshold, drift, smallest speed with evidence (m/s), hold (samples), enabled, the most one
#: sample adds (nats)
B_H, B_NU, B_VMIN, B_HOLD, B_ON, B_MAX = 0, 1, 2, 3, 4, 5
CFG_SIZE = 6
#: drift per sample (in log-likelihood units): the sums decay where there is no evidence
DRIFT = 0.5
#: no evidence below this speed (m/s)
MIN_SPEED = 4.0
#: the alarm holds this long after the evidence last pushed (s)
HOLD_S = 0.3
#: the most log-likelihood ratio one sample adds (nats): a 2.45-sigma misfit explained away; at Lorden's
#: floor (:func:`vids.pipeline.response.lorden_threshold`, 11.2 at 20 Hz) an alarm takes 4 samples or more
MAX_LLR = 3.0


def blocked_config(threshold: float = np.inf, dt: float = 0.05, drift: float = DRIFT,
                   min_speed: float = MIN_SPEED, hold: float = HOLD_S, enabled: bool = True,
                   max_llr: float = MAX_LLR) -> np.ndarray:
    """The test's config array (``threshold`` inf: the statistic only, as calibration needs)."""
    return np.array([threshold, drift, min_speed, seconds_to_samples(hold, dt), 1.0 if enabled else 0.0,
                     max_llr])


@njit(cache=True)
def blocked_update(st, cfg, lam, speed):
    """Advance the sums by the log-likelihood ratios ``lam`` (3,); returns ``(G, alarm)``."""
    if not np.isfinite(speed) or speed < cfg[B_VMIN]:
        for j in range(3):
            lam[j] = 0.0
    g = 0.0
    pushed = False
    for j in range(3):
        x = st[j] + min(lam[j], cfg[B_MAX]) - cfg[B_NU]
        x = 0.0 if not np.isfinite(x) or x < 0.0 else x
        st[j] = x
        g = max(g, x)
        if x > cfg[B_H] and lam[j] > cfg[B_NU]:
            pushed = True
    if pushed:
        st[3] = 0.0
    else:
        st[3] += 1.0
    alarm = g > cfg[B_H] and st[3] <= cfg[B_HOLD]
    if g > cfg[B_H] and not alarm:  # the event is over: start afresh (no flicker while a large sum decays)
        for j in range(3):
            st[j] = 0.0
    return g, alarm


@njit(cache=True)
def blocked_reset(st):
    for j in range(3):
        st[j] = 0.0
    st[3] = 1e9
