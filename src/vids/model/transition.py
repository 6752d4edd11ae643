"""State transitions of the two methods, as numba kernels and as :class:`Dynamics` objects.

State ``x = [speed, yaw_rate, accel]`` (m/s, rad/s, m/s^2); commands at the
previous sample drive the step to the next one (interval ``dt``).

Learned (UKF-MLP), paper "Machine Learning":

.. math::
    v' = v + \\Delta t\\, a, \\qquad
    r' = \\alpha r + c \\frac{v s}{1 + K v^2}, \\qquad
    a' = a + (\\mathrm{MLP}(u, s, v, r, a) - a) / L

with the unified pedal :math:`u`, steering :math:`s`, and the lead :math:`L`
(samples in 50 ms; at 20 Hz :math:`L = 1` and :math:`a' = \\mathrm{MLP}(\\cdot)`
exactly as the paper; at higher rates the 50 ms-ahead prediction is reached
linearly over its :math:`L` steps).  The MLP inputs are clamped to the training
envelope, so extreme states never make the network extrapolate.

Physics (KF baseline): :math:`v' = v + \\Delta t a`, :math:`r' = r`,
:math:`a' = k_T T - k_B B - r_{travel}/M` (:mod:`vids.model.physics`).

Kernel arrays: ``norm`` = input mean (5), scale (5), low (5), high (5), target
mean, target scale (:data:`NORM_SIZE` = 4 x 5 + 2 numbers at the offsets ``NORM_*``, :meth:`Normaliser` order); ``yaw`` = alpha,
gain, understeer.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np
from numba import njit

from vids.model.features import Normaliser, unified_pedal
from vids.model.mlp import N_IN, mlp_forward
from vids.model.physics import PhysicsModel
from vids.model.yaw import YawModel, yaw_transition


class Dynamics(Protocol):
    """A one-step model of the state ``[speed, yaw_rate, accel]``."""

    def transition(self, state: np.ndarray, throttle: float, brake: float, steer: float, dt: float) -> np.ndarray:
        """The state one sample later, given the commands at this sample."""
        ...


#: offsets in the ``norm`` kernel array: input mean, scale, low, high (``N_IN`` each), then the target's
#: mean and scale
NORM_MEAN, NORM_SCALE, NORM_LOW, NORM_HIGH, NORM_TARGET = 0, N_IN, 2 * N_IN, 3 * N_IN, 4 * N_IN
NORM_SIZE = 4 * N_IN + 2


def norm_array(nz: Normaliser) -> np.ndarray:
    """The ``norm`` kernel array of a :class:`Normaliser`."""
    return np.concatenate([nz.input_mean, nz.input_scale, nz.input_low, nz.input_high,
                           [nz.target_mean, nz.target_scale]]).astype(np.float64)


@njit(cache=True)
def _clamp_norm(f, norm, i):
    """Input ``i`` clamped to the training envelope and z-scored."""
    lo = norm[NORM_LOW + i]
    hi = norm[NORM_HIGH + i]
    if f < lo:
        f = lo
    elif f > hi:
        f = hi
    return (f - norm[NORM_MEAN + i]) / norm[NORM_SCALE + i]


@njit(cache=True)
def normalise_inputs(feats, norm, z):
    """Clamp the raw five inputs to the envelope and z-score them into ``z``."""
    for i in range(5):
        z[i] = _clamp_norm(feats[i], norm, i)


@njit(cache=True)
def mlp_accel(theta, hidden, norm, feats, z):
    """The MLP's acceleration (m/s^2) for raw inputs ``feats``; ``z`` is scratch (length 5)."""
    normalise_inputs(feats, norm, z)
    return mlp_forward(theta, hidden, z) * norm[NORM_TARGET + 1] + norm[NORM_TARGET]


@njit(cache=True)
def learned_transition(x, pedal, steer, theta, hidden, norm, yaw, dt, lead, feats, z, out):
    """Learned transition of one state ``x`` into ``out`` (``feats``, ``z``: scratch of length 5)."""
    v = x[0]
    r = x[1]
    a = x[2]
    feats[0] = pedal
    feats[1] = steer
    feats[2] = v
    feats[3] = r
    feats[4] = a
    a_lead = mlp_accel(theta, hidden, norm, feats, z)
    out[0] = v + dt * a
    out[1] = yaw_transition(r, v, steer, yaw[0], yaw[1], yaw[2])
    out[2] = a + (a_lead - a) / lead




@njit(cache=True)
def learned_transition_points(sig, sig_f, pedal, steer, theta, hidden, norm, yaw, dt, lead, base):
    """:func:`learned_transition` of every row of ``sig`` into ``sig_f`` at once.

    The commands are shared by all points, so their share of the first layer
    (``base``, scratch of length ``hidden``) is computed once; the hidden loop runs
    over all points together (branch-free ReLU).  Same arithmetic as the
    per-point function up to summation order."""
    npts = sig.shape[0]
    o1 = 5 * hidden
    o2 = o1 + hidden
    zp = _clamp_norm(pedal, norm, 0)
    zs = _clamp_norm(steer, norm, 1)
    for j in range(hidden):
        base[j] = theta[o1 + j] + theta[j * 5] * zp + theta[j * 5 + 1] * zs
    for k in range(npts):
        v = sig[k, 0]
        r = sig[k, 1]
        a = sig[k, 2]
        z2 = _clamp_norm(v, norm, 2)
        z3 = _clamp_norm(r, norm, 3)
        z4 = _clamp_norm(a, norm, 4)
        out = theta[o2 + hidden]
        for j in range(hidden):
            h = base[j] + theta[j * 5 + 2] * z2 + theta[j * 5 + 3] * z3 + theta[j * 5 + 4] * z4
            out += theta[o2 + j] * max(h, 0.0)
        a_lead = out * norm[NORM_TARGET + 1] + norm[NORM_TARGET]
        sig_f[k, 0] = v + dt * a
        sig_f[k, 1] = yaw_transition(r, v, steer, yaw[0], yaw[1], yaw[2])
        sig_f[k, 2] = a + (a_lead - a) / lead


@njit(cache=True)
def physics_matrices(dt, throttle, brake, kf, F, g):
    """``F`` and input term ``g`` of the baseline; ``kf`` = throttle gain, brake gain, r_travel/M."""
    for i in range(3):
        g[i] = 0.0
        for j in range(3):
            F[i, j] = 0.0
    F[0, 0] = 1.0
    F[0, 2] = dt
    F[1, 1] = 1.0
    g[2] = kf[0] * throttle - kf[1] * brake - kf[2]


@dataclass(frozen=True)
class LearnedDynamics:
    """MLP acceleration + Newton speed + lagged single-track yaw (module docstring).

    >>> import numpy as np
    >>> from vids.model.mlp import n_params
    >>> nz = Normaliser(np.zeros(5), np.ones(5), 0.0, 1.0, -np.full(5, 9.0), np.full(5, 9.0))
    >>> dyn = LearnedDynamics(np.zeros(n_params(20)), 20, nz, YawModel(0.5, 0.1, 0.0), lead=1)
    >>> dyn.transition(np.array([10.0, 0.2, 1.0]), 0.5, 0.0, 0.1, 0.05).round(6).tolist()
    [10.05, 0.2, 0.0]
    """

    theta: np.ndarray
    hidden: int
    normaliser: Normaliser
    yaw: YawModel
    lead: int = 1

    def transition(self, state, throttle, brake, steer, dt):
        out = np.empty(3)
        learned_transition(np.asarray(state, float), float(unified_pedal(throttle, brake)), float(steer),
                           self.theta, self.hidden, norm_array(self.normaliser), self.yaw.to_array(),
                           float(dt), float(self.lead), np.empty(5), np.empty(5), out)
        return out


@dataclass(frozen=True)
class PhysicsDynamics:
    """The KF baseline's linear model (module docstring).

    >>> import numpy as np
    >>> dyn = PhysicsDynamics(PhysicsModel(2.0, 5.0, 0.2))
    >>> dyn.transition(np.array([10.0, 0.1, 1.0]), 0.5, 0.0, 0.0, 0.05).round(6).tolist()
    [10.05, 0.1, 0.8]
    """

    physics: PhysicsModel

    def matrices(self, throttle, brake, dt):
        F = np.empty((3, 3))
        g = np.empty(3)
        physics_matrices(float(dt), float(throttle), float(brake), self.physics.to_array(), F, g)
        return F, g

    def transition(self, state, throttle, brake, steer, dt):
        F, g = self.matrices(throttle, brake, dt)
        return F @ np.asarray(state, float) + g
