"""The joint test: the filter's Page test and the command-response tests part of the way to their thresholds at once.

Two models watch the pedals' effect on the acceleration, each with its own tests calibrated on their own to
the false-alarm target, with headroom over what the training drives showed them: the 5-input MLP of the
filter, whose acceleration innovation the Page CUSUM sums (:mod:`vids.detect.page`), and the command-response
network, which sees the commands' history, with its Page test and its blocked and weak hypotheses
(:mod:`vids.detect.response`, :mod:`vids.detect.blocked`).  The two models make their own mistakes in normal
driving; a blocked pedal moves both the same way at once.  The joint statistic is the geometric mean of the
Page test's ratio of statistic to threshold and the largest of the command-response family's,

.. math::
    J_k = \\sqrt{\\rho_{0,k}\\, \\max(\\rho_{1,k}, \\rho_{2,k}, \\rho_{3,k})}, \\qquad \\rho_{i,k} = g_{i,k} / h_i

(:data:`TESTS` gives the order; a test that is off has :math:`h_i = \\infty` and :math:`\\rho_i = 0`).  Two tests
of the same family do not make a pair: the response, blocked and weak statistics are one network's errors, and
in an attack-free hour of the sedan the response and weak ratios stood at 0.69-0.77 together, at 32 m/s in sixth
gear (docs/results.md, "Round 17").  It alarms while :math:`J_k > J^*` and the evidence still arrives --
:math:`J` rose at most :data:`HOLD_S` ago -- the pedals in command: the sums fall slowly once an attack's pulse
has ended, and an alarm held through the fall would be on after the attack.  :data:`LEVEL` is 0.7: each
threshold is at least 1.5 times the largest value its own statistic reached on the training drives
(``headroom``), so no test alone passed 0.67 of its threshold there, and both models past 0.7 together is
beyond what either did.  A test that alarms by itself still does; the joint test adds alarms where both
models are close.

Examples
--------
>>> thresholds = np.array([10.0, 50.0, 20.0, np.inf])
>>> joint_statistic(np.array([7.5, 40.0, 2.0, 99.0]), thresholds)  # Page 0.75, response 0.8
0.7745966692414834
>>> joint_statistic(np.array([0.0, 45.0, 19.0, 0.0]), thresholds)  # one model alone is not enough
0.0
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import njit

from vids.model.features import seconds_to_samples

#: the tests of the joint statistic, in the order of its arrays
TESTS = ("page", "response", "blocked", "weak")
#: the joint test alarms above this (a fraction of the thresholds, see the module docstring)
LEVEL = 0.7
#: ... while its statistic rose at most this long ago (s): the alarm follows the evidence, not the sums' fall
HOLD_S = 0.3
#: the state: the last statistic, samples since it last rose
STATE_SIZE = 2


def joint_state() -> np.ndarray:
    """A fresh state: nothing seen."""
    return np.array([0.0, 1e9])


@njit(cache=True, error_model="numpy")
def joint_step(state, statistics, thresholds, level, hold, paused) -> bool:
    """One sample: its alarm (``hold`` in samples); ``state`` as :func:`joint_state`."""
    j = joint_statistic(statistics, thresholds)
    state[1] = 0.0 if j > state[0] else state[1] + 1.0
    state[0] = j
    return j > level and state[1] <= hold and not paused


@njit(cache=True, error_model="numpy", inline="always")
def _ratio(statistic, threshold) -> float:
    """:math:`g / h`, 0 for a NaN or negative statistic and a threshold that is not positive and finite."""
    if not (np.isfinite(threshold) and threshold > 0.0 and np.isfinite(statistic) and statistic > 0.0):
        return 0.0
    return statistic / threshold


@njit(cache=True, error_model="numpy", inline="always")
def joint_statistic(statistics, thresholds) -> float:
    """:math:`J` of one sample: ``statistics`` and ``thresholds`` over :data:`TESTS`."""
    family = 0.0
    for i in range(1, statistics.shape[0]):
        family = max(family, _ratio(statistics[i], thresholds[i]))
    return math.sqrt(_ratio(statistics[0], thresholds[0]) * family)


@njit(cache=True, error_model="numpy")
def joint_run(state, statistics, thresholds, level, hold, paused, out):
    """:func:`joint_step` over a whole trace: :math:`J` into ``out[:, 0]`` and the alarm (1.0 / 0.0) into
    ``out[:, 1]``; ``statistics`` ``(n, len(TESTS))``, ``paused`` where the pedals are not in command."""
    if state.shape[0] != STATE_SIZE:
        raise ValueError("joint_run: the state has the wrong size")
    for k in range(statistics.shape[0]):
        alarm = joint_step(state, statistics[k], thresholds, level, hold, paused[k])
        out[k, 0] = state[0]
        out[k, 1] = 1.0 if alarm else 0.0


class JointConfig(NamedTuple):
    """What the joint test runs with: the thresholds of :data:`TESTS` (inf for a test that is off), its level and
    its hold (samples)."""

    thresholds: np.ndarray
    level: float
    hold: int


def joint_config(model, method: str) -> JointConfig | None:
    """The joint test's settings for ``method``, or None where it does not run (switched off, or no
    command-response test: the KF baseline, a log without pedals or motor torque)."""
    if not np.isfinite(model.joint_level) or method != "ukf-mlp" or model.response is None:
        return None
    thresholds = np.array([model.page_threshold(method), model.response_threshold, model.blocked_threshold,
                           model.weak_threshold], dtype=np.float64)
    return JointConfig(thresholds, float(model.joint_level), seconds_to_samples(HOLD_S, model.sample_interval))
