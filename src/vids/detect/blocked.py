r"""The blocked-command test: a likelihood ratio between "the car got the commands as logged" and
"the car got none of them".

A DoS on the actuators (the paper's attack) zeroes what reaches the powertrain while the log
keeps the driver's pedals.  The command-response model (:mod:`vids.model.response`) predicts the
acceleration :math:`\hat a^0_k` from the logged commands; the same model with the throttle and brake of
its history scaled by :math:`(\rho^j_T, \rho^j_B)` predicts :math:`\hat a^j_k` under hypothesis
:math:`j` of the bank (:data:`BANK`).  The bank has two groups, each with a sum, a threshold and an alarm
of its own: *blocked* -- throttle (0, 1), brake (1, 0), both (0, 0) -- and *weak*, an actuator that delivers
half of its command -- throttle (0.5, 1), brake (1, 0.5): the loss of actuator effectiveness of the
fault-detection literature, which a scaling attack is (Blanke et al., *Diagnosis and Fault-Tolerant
Control*, 2016, ch. 2).  The groups are calibrated apart because a model's errors in transients often look
like a weaker actuator: in one group the weak hypotheses raise the blocked ones' threshold, and blocked pedals
are lost (docs/results.md, "Round 12").  With the residual :math:`e_k` (offset removed) and the model's scales,

.. math::
    \lambda^j_k = \log\frac{\hat\sigma^0_k}{\hat\sigma^j_k} + \frac{(e^0_k)^2}{2 (\hat\sigma^0_k)^2}
                  - \frac{(e^j_k)^2}{2 (\hat\sigma^j_k)^2}, \qquad
    G^j_k = \max(0,\; G^j_{k-1} + \min(\lambda^j_k, \lambda_{max}) - \nu)

and :math:`G_k = \max_{j \in \text{group}} G^j_k` per group (a generalised likelihood ratio over the bank of hypotheses,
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

Models trained before the weak group ran the blocked one alone (:data:`LEGACY_BANK`) and keep it (the model
file's ``blocked_bank``).

Examples
--------
>>> st = blocked_state(); cfg = blocked_config(threshold=3.0, dt=0.05)
>>> [round(blocked_update(st, cfg, np.array([0.0, 0.0, 2.5, 0.0, 0.0, 0.0]), 10.0)[0], 2) for _ in range(3)]
[2.0, 4.0, 6.0]

the weak group's evidence goes to its own sum (the third value returned):

>>> st = blocked_state()
>>> [round(blocked_update(st, cfg, np.array([0.0, 0.0, 0.0, 1.5, 0.0, 0.0]), 10.0)[2], 2) for _ in range(2)]
[1.0, 2.0]

however large one sample's ratio, it adds at most ``MAX_LLR - drift``:

>>> st = blocked_state()
>>> [round(blocked_update(st, cfg, np.array([40.0, 0.0, 0.0, 0.0, 0.0, 0.0]), 10.0)[0], 2) for _ in range(2)]
[2.5, 5.0]
"""

from __future__ import annotations

import numpy as np
from numba import njit

from vids.model.features import seconds_to_samples

#: the groups: 0 blocked, 1 weak (half effective)
BLOCKED, WEAK = 0, 1
#: the hypotheses, (throttle factor, brake factor, group): blocked throttle, brake, both; half the throttle,
#: half the brake
BANK = ((0.0, 1.0, BLOCKED), (1.0, 0.0, BLOCKED), (0.0, 0.0, BLOCKED), (0.5, 1.0, WEAK), (1.0, 0.5, WEAK))
#: the bank of models trained before the weak group
LEGACY_BANK = BANK[:3]
#: the most hypotheses a bank holds
MAX_HYPOTHESES = 6
#: state: G per hypothesis, then (from :data:`SINCE`) per group the samples since its evidence last pushed
SINCE = MAX_HYPOTHESES
STATE_SIZE = MAX_HYPOTHESES + 2
#: config: the blocked group's threshold, drift, smallest speed with evidence (m/s), hold (samples), enabled,
#: the most one sample adds (nats), the number of hypotheses, the weak group's threshold, then per hypothesis
#: its (throttle factor, brake factor, group)
B_H, B_NU, B_VMIN, B_HOLD, B_ON, B_MAX, B_N, B_H_WEAK, B_BANK = 0, 1, 2, 3, 4, 5, 6, 7, 8
CFG_SIZE = B_BANK + 3 * MAX_HYPOTHESES
#: drift per sample (in log-likelihood units): the sums decay where there is no evidence
DRIFT = 0.5
#: no evidence below this speed (m/s)
MIN_SPEED = 4.0
#: the alarm holds this long after the evidence last pushed (s)
HOLD_S = 0.3
#: the most log-likelihood ratio one sample adds (nats): a 2.45-sigma misfit explained away; at Lorden's
#: floor (:func:`vids.pipeline.response.lorden_threshold`, 11.2 at 20 Hz) an alarm takes 4 samples or more
MAX_LLR = 3.0


def bank_problem(bank) -> str | None:
    """Why ``bank`` (from a model file) is not a list of 1-:data:`MAX_HYPOTHESES` triples (throttle factor, brake
    factor, group) with factors in [0, 1] that change a command and a group 0 or 1, or None."""
    try:
        b = np.asarray(bank, dtype=float)
        bools = any(isinstance(v, bool) for row in bank for v in row)
    except (TypeError, ValueError):
        b, bools = np.zeros((0, 0)), True
    if (bools or b.ndim != 2 or b.shape[1] != 3 or not 1 <= len(b) <= MAX_HYPOTHESES or not np.isfinite(b).all()
            or (b[:, :2] < 0).any() or (b[:, :2] > 1).any() or (b[:, :2] == 1).all(axis=1).any()
            or not np.isin(b[:, 2], (BLOCKED, WEAK)).all()):
        return (f"blocked_bank must be 1 to {MAX_HYPOTHESES} triples (throttle factor, brake factor, group 0 or 1), "
                f"the factors in [0, 1] and not both 1, got {bank!r}")
    return None


def blocked_config(threshold: float = np.inf, dt: float = 0.05, drift: float = DRIFT,
                   min_speed: float = MIN_SPEED, hold: float = HOLD_S, enabled: bool = True,
                   max_llr: float = MAX_LLR, bank=BANK, weak_threshold: float = np.inf) -> np.ndarray:
    """The test's config array (a threshold inf: that group's statistic only, as calibration needs)."""
    factors = np.ones(3 * MAX_HYPOTHESES)
    factors[:3 * len(bank)] = np.asarray(bank, dtype=np.float64).ravel()
    return np.r_[threshold, drift, min_speed, seconds_to_samples(hold, dt), 1.0 if enabled else 0.0, max_llr,
                 len(bank), weak_threshold, factors]


def blocked_state() -> np.ndarray:
    """A fresh state: no sums, no evidence yet."""
    st = np.zeros(STATE_SIZE)
    st[SINCE:] = 1e9
    return st


@njit(cache=True, error_model="numpy")
def blocked_update(st, cfg, lam, speed):
    """Advance the sums by the log-likelihood ratios ``lam`` (one per hypothesis); returns ``(G, alarm)`` of the
    blocked group, then of the weak group."""
    n = min(int(cfg[B_N]), lam.shape[0], SINCE)  # never beyond the ratios given or the state
    if not np.isfinite(speed) or speed < cfg[B_VMIN]:
        for j in range(n):
            lam[j] = 0.0
    g0 = 0.0
    g1 = 0.0
    pushed0 = False
    pushed1 = False
    for j in range(n):
        x = st[j] + min(lam[j], cfg[B_MAX]) - cfg[B_NU]
        x = 0.0 if not np.isfinite(x) or x < 0.0 else x
        st[j] = x
        if cfg[B_BANK + 3 * j + 2] == WEAK:
            g1 = max(g1, x)
            pushed1 = pushed1 or (x > cfg[B_H_WEAK] and lam[j] > cfg[B_NU])
        else:
            g0 = max(g0, x)
            pushed0 = pushed0 or (x > cfg[B_H] and lam[j] > cfg[B_NU])
    a0 = _group_alarm(st, cfg, n, BLOCKED, g0, cfg[B_H], pushed0)
    a1 = _group_alarm(st, cfg, n, WEAK, g1, cfg[B_H_WEAK], pushed1)
    return g0, a0, g1, a1


@njit(cache=True, error_model="numpy")
def _group_alarm(st, cfg, n, group, g, h, pushed):
    """One group's alarm: on while its sum is over ``h`` and the evidence pushed within the hold; once the event is
    over its sums start afresh (no flicker while a large sum decays)."""
    k = SINCE + group
    if pushed:
        st[k] = 0.0
    else:
        st[k] += 1.0
    alarm = g > h and st[k] <= cfg[B_HOLD]
    if g > h and not alarm:
        for j in range(n):
            if cfg[B_BANK + 3 * j + 2] == group:
                st[j] = 0.0
    return alarm


@njit(cache=True, error_model="numpy")
def blocked_reset(st):
    for j in range(SINCE):
        st[j] = 0.0
    for k in range(SINCE, STATE_SIZE):
        st[k] = 1e9
