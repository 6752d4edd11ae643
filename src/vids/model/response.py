r"""The command-response model: what acceleration the commands of the last second should produce.

The paper's MLP predicts the acceleration 50 ms ahead *from the measured
acceleration*, so the UKF residual of a blocked pedal is only the small change per
step.  This model sees what drives the car instead, and never the measured
acceleration: the throttle and brake commands over the last second (averaged over
lag bins that cover the transport delay, actuator lag and torque build-up), the
measured speed, the cornering load :math:`(s v)^2`, a low-speed ramp
:math:`\\min(v, 2)` for the stop, and the gear when the training logs have one
(one-hot).  A DoS on a pedal, a zeroed accelerometer or a zeroed speed reading then
leaves a residual as large as the effect of the attack, for as long as it lasts.

Per sample ``k`` with features :math:`\\phi_k` (clamped to the training envelope,
z-scored; the scale is at least a tenth of the predicted response's departure from
its training mean; beyond the envelope the scale is inflated by
:math:`1 + 2 \sum_i |\phi_i - \mathrm{clip}(\phi_i)| / s_i`, since the model is then guessing):

.. math::
    \\hat a_k = \\mathrm{clip}\\big(f_\\mu(\\phi_k), a_{min}, a_{max}\\big), \\qquad e_k = a_k - \\hat a_k, \\qquad
    \\hat\\sigma_k = c\\, e^{f_\\sigma(\\phi_k)}

(:math:`[a_{min}, a_{max}]` the range of the training responses: the network extrapolates a
full-pedal launch that the training drives held only briefly far beyond the drivetrain's limit;
unclipped, that residual drags the response test's offset tracker for the following seconds:
docs/results.md, "Round 4".)  ``f_mu`` and ``f_sigma`` are ReLU MLPs (:mod:`vids.model.net`); ``f_sigma`` is the
heteroscedastic scale, fitted to :math:`\\log(|e| + \\epsilon)`: the model's error
is larger in a kick-down or coming to a stop than at a cruise, and the test
(:mod:`vids.detect.response`) weighs each residual by what is normal *for these
commands*.  ``c`` makes :math:`|e|/\\hat\\sigma` have median 0.6745 (the normal
one's) on the training rows.

Every feature is computed by the same numba loop in training, batch detection and
streaming (:func:`features_step`), from a ring buffer of past commands, so the three
agree bit for bit.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

from vids.model.net import net_forward_t

#: lag bins (seconds before now, [from, to)) over which the commands are averaged
LAG_BINS = ((0.0, 0.05), (0.05, 0.1), (0.1, 0.15), (0.15, 0.25), (0.25, 0.4), (0.4, 0.6), (0.6, 1.0))
#: gears the one-hot covers (0 neutral .. MAX_GEARS - 1; higher gears share the last slot)
MAX_GEARS = 10
#: the scale is at least this fraction of the predicted response (its departure from the training mean)
RELATIVE_FLOOR = 0.1
#: how fast the scale grows outside the training envelope (per standard deviation of a feature)
EXTRAPOLATION_GAIN = 2.0
#: the low-speed ramp's top (m/s)
STOP_SPEED = 2.0


def bin_samples(dt: float) -> np.ndarray:
    """``(n_bins, 2)`` sample offsets ``[i0, i1)`` of :data:`LAG_BINS` at interval ``dt`` (at least one each).

    >>> bin_samples(0.05).astype(int).tolist()[:3], bin_samples(0.1).astype(int).tolist()[-1]
    ([[0, 1], [1, 2], [2, 3]], [6, 10])
    """
    out = []
    for a, b in LAG_BINS:
        i0 = int(np.floor(a / dt + 0.5))
        i1 = max(int(np.floor(b / dt + 0.5)), i0 + 1)
        out.append((i0, i1))
    return np.array(out, dtype=np.float64)


def n_features(n_gears: int) -> int:
    """Width of the feature vector: throttle and brake per bin, speed, cornering, low-speed ramp, gears."""
    return 2 * len(LAG_BINS) + 3 + n_gears


@njit(cache=True, error_model="numpy")
def features_step(ring, head_count, bins, n_gears, throttle, brake, steer, speed, gear, phi):
    """Push this sample's commands into ``ring`` (``(L, 2)``) and write the features into ``phi``.

    ``head_count = [head, count]`` (mutated).  Missing commands (NaN) repeat the last
    ones.  Returns False when the features cannot be formed (speed missing)."""
    L = ring.shape[0]
    head = int(head_count[0])
    count = int(head_count[1])
    if count > 0:
        last = (head - 1) % L
        if not np.isfinite(throttle):
            throttle = ring[last, 0]
        if not np.isfinite(brake):
            brake = ring[last, 1]
    if not np.isfinite(throttle):
        throttle = 0.0
    if not np.isfinite(brake):
        brake = 0.0
    ring[head, 0] = throttle
    ring[head, 1] = brake
    head = (head + 1) % L
    count = min(count + 1, L)
    head_count[0] = head
    head_count[1] = count
    nb = bins.shape[0]
    for j in range(nb):
        i0 = int(bins[j, 0])
        i1 = int(bins[j, 1])
        if i0 > count - 1:  # not yet seen: the oldest sample stands in
            i0 = count - 1
        if i1 > count:
            i1 = count
        if i1 <= i0:
            i1 = i0 + 1
        st = 0.0
        sb = 0.0
        for i in range(i0, i1):
            r = (head - 1 - i) % L
            st += ring[r, 0]
            sb += ring[r, 1]
        phi[j] = st / (i1 - i0)
        phi[nb + j] = sb / (i1 - i0)
    if not np.isfinite(speed):
        return False
    s = steer if np.isfinite(steer) else 0.0
    phi[2 * nb] = speed
    phi[2 * nb + 1] = (s * speed) ** 2
    phi[2 * nb + 2] = min(speed, 2.0)
    if n_gears > 0:
        for g in range(n_gears):
            phi[2 * nb + 3 + g] = 0.0
        if np.isfinite(gear):
            g = int(min(max(np.floor(gear + 0.5), 0.0), n_gears - 1))
            phi[2 * nb + 3 + g] = 1.0
    return True


@njit(cache=True, error_model="numpy", nogil=True)
def features_run(ring, head_count, bins, n_gears, samples, resets, phi, ok):
    """:func:`features_step` over rows ``(throttle, brake, steer, speed, gear)``; ``resets`` empty the ring."""
    for k in range(samples.shape[0]):
        if resets[k]:
            head_count[0] = 0.0
            head_count[1] = 0.0
        s = samples[k]
        ok[k] = features_step(ring, head_count, bins, n_gears, s[0], s[1], s[2], s[3], s[4], phi[k])


@njit(cache=True, error_model="numpy")
def predict_step(phi, lo, hi, mu, sd, theta_m, hidden_m, theta_s, hidden_s, target, z, pre):
    """``(a_hat, sigma_hat)`` for one feature row; ``target = [mean, scale, c, floor, low, high]``; the
    networks' weights input-major (:func:`vids.model.net.input_major`); ``z`` (``d`` floats) and ``pre``
    (the larger hidden size) scratch."""
    d = phi.shape[0]
    outside = 0.0
    for i in range(d):
        v = min(max(phi[i], lo[i]), hi[i])
        outside += abs(phi[i] - v) / sd[i]
        z[i] = (v - mu[i]) / sd[i]
    a = net_forward_t(theta_m, d, hidden_m, z, pre) * target[1] + target[0]
    # never more than the car was seen to do (a briefly seen full-pedal launch is extrapolated far beyond)
    a = min(max(a, target[4]), target[5])
    ls = net_forward_t(theta_s, d, hidden_s, z, pre)
    ls = min(max(ls, -20.0), 5.0)
    # never surer than RELATIVE_FLOOR of the predicted response (a tyre or a powertrain near its limit);
    # beyond the training envelope the model extrapolates: its scale grows with the distance
    sigma = max(target[2] * np.exp(ls), target[3], RELATIVE_FLOOR * abs(a - target[0]))
    return a, sigma * (1.0 + EXTRAPOLATION_GAIN * outside)


@dataclass(frozen=True)
class ResponseModel:
    """A fitted command-response model (module docstring).

    ``bins`` the lag bins in samples, ``n_gears`` 0 when the model does not use the
    gear; ``low``/``high`` the training envelope, ``mean``/``scale`` the z-score of
    the features; ``target`` = ``[mean, scale, c, floor, low, high]`` (acceleration z-score,
    scale calibration, the smallest scale in m/s^2, the range of the training responses that
    bounds the prediction).
    """

    bins: np.ndarray
    n_gears: int
    low: np.ndarray
    high: np.ndarray
    mean: np.ndarray
    scale: np.ndarray
    theta_mean: np.ndarray
    hidden_mean: int
    theta_scale: np.ndarray
    hidden_scale: int
    target: np.ndarray
    #: what drives the car in the model's command history: ``"pedals"`` (throttle and brake) or
    #: ``"motor_torque"`` (the drivetrain's logged torque, for logs without a brake pedal)
    command: str = "pedals"

    @property
    def n_in(self) -> int:
        return n_features(self.n_gears)

    @property
    def ring_length(self) -> int:
        return int(self.bins[:, 1].max())

    def new_state(self) -> tuple[np.ndarray, np.ndarray]:
        """Fresh ring buffer and ``[head, count]``."""
        return np.zeros((self.ring_length, 2)), np.zeros(2)

    def features(self, samples: np.ndarray, resets: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Feature rows (and whether each could be formed) of ``(n, 5)`` samples."""
        return trace_features(self.bins, self.n_gears, samples, resets)


def trace_features(bins, n_gears, samples, resets) -> tuple[np.ndarray, np.ndarray]:
    """:func:`features_run` from a fresh ring: ``(phi (n, d), ok (n,))``."""
    n = len(samples)
    phi = np.zeros((n, n_features(n_gears)))
    ok = np.zeros(n, dtype=np.bool_)
    ring = np.zeros((int(np.asarray(bins)[:, 1].max()), 2))
    features_run(ring, np.zeros(2), np.ascontiguousarray(bins, dtype=np.float64), int(n_gears),
                 np.ascontiguousarray(samples, dtype=np.float64), np.ascontiguousarray(resets, dtype=np.bool_),
                 phi, ok)
    return phi, ok
