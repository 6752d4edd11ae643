"""Innovation gating: readings that disagree too much with the prediction are left out of the update.

Symbols: ``x``, ``P`` the predicted mean and covariance, ``R`` the measurement
noise, ``z`` the reading, ``mask`` which readings are present.  With the
identity measurement the innovation of channel ``i`` and its variance are

.. math:: y_i = z_i - x_i, \\qquad S_{ii} = P_{ii} + R_{ii}, \\qquad
          \\zeta_i = y_i / \\sqrt{S_{ii}} .

A present channel with :math:`|\\zeta_i| > g` (the ``gate``, in standard
deviations) is **gated**: it is dropped from this step's update, which is then
the exact Kalman/unscented update with the remaining readings (the masked update
of :func:`vids.estimate.ukf.identity_update`; equivalent to
:math:`R_{ii} \\to \\infty` without the numerical trouble).  The filter thus
predicts through a reading that an attacker (or a fault) has pinned at zero,
instead of following it; the innovation the detector sees stays the
innovation against the prediction (Bar-Shalom, Li & Kirubarajan 2001, sec. 5.4,
validation gate).  Each reading has its own gate (0: never gated).

**Release.**  A channel gated on more than ``release`` consecutive samples is
taken as a real, persistent change (or a lost track): it is accepted again, and
its variance is inflated first, :math:`P_{ii} \\mathrel{+}= y_i^2`, so the
update re-acquires the reading in one step (:math:`K_{ii} \\approx 1`); adding
to a diagonal entry keeps ``P`` symmetric positive semi-definite.  ``gate = 0``
turns gating off (the update mask is the presence mask, bit for bit).

Examples
--------
>>> import numpy as np
>>> x, P, R = np.array([10.0, 0.0, 0.5]), np.diag([0.01, 1e-4, 0.01]), np.diag([0.01, 1e-4, 0.01])
>>> z, mask, counts = np.array([0.0, 0.0, 0.6]), np.ones(3), np.zeros(3)
>>> umask, y, s = np.empty(3), np.empty(3), np.empty(3)
>>> gate, release = np.full(3, 6.0), np.full(3, 40.0)
>>> innovation_gate(x, P, z, mask, R, gate, release, counts, umask, y, s)  # speed (bit 0) gated
1
>>> umask.tolist(), y.round(6).tolist(), counts.tolist()
([0.0, 1.0, 1.0], [-10.0, 0.0, 0.1], [1.0, 0.0, 0.0])
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

from vids.estimate.sigma import STATE_DIM

#: bit of each channel in a gated mask, in state order
GATE_BITS = {"speed": 1, "yaw_rate": 2, "accel": 4}


@dataclass(frozen=True)
class GatingConfig:
    """Innovation-gating settings (module docstring).

    Parameters
    ----------
    gate : float or 3 floats
        Gate in standard deviations of the innovation, one for all readings or
        one each for ``[speed, yaw_rate, accel]``; 0 turns gating off (for that
        reading); the paper has none.
    release : float or 3 floats
        Seconds a reading may stay gated before it is accepted again.
    """

    gate: float | tuple = 0.0
    release: float | tuple = 2.5

    def __post_init__(self):  # stored as three floats each, so equal settings compare equal
        object.__setattr__(self, "gate", tuple(_three(self.gate, "gate").tolist()))
        object.__setattr__(self, "release", tuple(_three(self.release, "gate_release").tolist()))

    @property
    def enabled(self) -> bool:
        return bool(np.any(self.gates() > 0))

    def describe(self, names=("speed", "yaw_rate", "accel")) -> str:
        """In words.

        >>> GatingConfig((6.0, 6.0, 0.0)).describe(), GatingConfig().describe()
        ('6 sigma on speed, yaw_rate', 'off')
        """
        g = self.gates()
        if not np.any(g > 0):
            return "off"
        on = [(n, v) for n, v in zip(names, g) if v > 0]
        if len({v for _, v in on}) == 1:
            return f"{on[0][1]:g} sigma on " + ", ".join(n for n, _ in on)
        return ", ".join(f"{n} {v:g} sigma" for n, v in on)

    def gates(self) -> np.ndarray:
        """The gate of each reading (3 floats).

        >>> GatingConfig((6.0, 0.0, 4.0)).gates().tolist(), GatingConfig(5.0).gates().tolist()
        ([6.0, 0.0, 4.0], [5.0, 5.0, 5.0])
        """
        return np.array(self.gate)

    def releases(self) -> np.ndarray:
        """The release time of each reading in seconds (3 floats)."""
        return np.array(self.release)

    def release_steps(self, dt: float) -> np.ndarray:
        """``release`` in samples at interval ``dt`` (each at least 1).

        >>> GatingConfig(6.0, (2.5, 2.5, 0.5)).release_steps(0.05).tolist()
        [50.0, 50.0, 10.0]
        """
        return np.maximum(1.0, np.round(self.releases() / dt))


def _three(value, name) -> np.ndarray:
    a = np.asarray(value, dtype=float).ravel()
    if a.size == 1:
        a = np.repeat(a, 3)
    if a.shape != (3,):
        raise ValueError(f"{name} must be one number or three (speed, yaw_rate, accel), got {value!r}")
    return a


@njit(cache=True, error_model="numpy", inline="always")
def innovation_gate(x, P, z, mask, R, gate, release, counts, umask, y, s):
    """Decide which present readings enter the update; returns the gated bitmask.

    ``gate`` and ``release`` (in samples) hold one value per reading.
    Writes the update mask ``umask`` (present and not gated), the innovations
    ``y`` against the prediction (NaN where absent) and their variances ``s``
    (:math:`S_{ii}` before any release inflation); ``counts`` holds each channel's
    consecutive gated samples (reset when it passes or is released).  ``P`` is
    changed only on a release (module docstring)."""
    gated = 0
    n = STATE_DIM
    for i in range(n):
        umask[i] = mask[i]
        if mask[i] == 0.0:
            y[i] = np.nan
            s[i] = np.nan
            continue
        d = z[i] - x[i]
        si = P[i, i] + R[i, i]
        y[i] = d
        s[i] = si
        if gate[i] > 0.0 and d * d > gate[i] * gate[i] * si:
            c = counts[i] + 1.0
            if c > release[i]:
                counts[i] = 0.0
                P[i, i] += d * d
            else:
                counts[i] = c
                umask[i] = 0.0
                gated |= 1 << i
        else:
            counts[i] = 0.0
    return gated


def gated_names(bits: int, names=("speed", "yaw_rate", "accel")) -> tuple[str, ...]:
    """Channel names in a gated bitmask.

    >>> gated_names(5)
    ('speed', 'accel')
    """
    return tuple(n for i, n in enumerate(names) if int(bits) >> i & 1)
