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

from vids.model.features import Normaliser
from vids.model.inputs import CMD_INPUTS, LAG, MAX_LAG, SOURCE, STATE_COLUMN, STATE_INPUTS, command_value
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


@njit(cache=True, error_model="numpy", inline="always")
def _clamp_norm(f, norm, i):
    """Input ``i`` clamped to the training envelope and z-scored."""
    lo = norm[NORM_LOW + i]
    hi = norm[NORM_HIGH + i]
    if f < lo:
        f = lo
    elif f > hi:
        f = hi
    return (f - norm[NORM_MEAN + i]) / norm[NORM_SCALE + i]


@njit(cache=True, error_model="numpy")
def normalise_inputs(feats, norm, z):
    """Clamp the raw inputs (:data:`vids.model.inputs.INPUTS`) to the envelope and z-score them into ``z``."""
    for i in range(N_IN):
        z[i] = _clamp_norm(feats[i], norm, i)


@njit(cache=True, error_model="numpy")
def mlp_accel(theta, hidden, norm, feats, z):
    """The MLP's acceleration (m/s^2) for raw inputs ``feats``; ``z`` is scratch (length ``N_IN``)."""
    normalise_inputs(feats, norm, z)
    return mlp_forward(theta, hidden, z) * norm[NORM_TARGET + 1] + norm[NORM_TARGET]


@njit(cache=True, error_model="numpy", inline="always")
def command_inputs(cmd, hist, feats):
    """Write the command inputs of :data:`vids.model.inputs.INPUTS` into ``feats``: ``cmd`` the commands
    (throttle, brake, steer) of the sample the prediction starts from, ``hist`` the ones before it, flat
    (``hist[3 m:3 m + 3]`` those ``m + 1`` samples earlier; at least ``3 MAX_LAG`` floats)."""
    for c in range(CMD_INPUTS.shape[0]):
        i = CMD_INPUTS[c]
        lag = LAG[i]
        if lag == 0:
            feats[i] = command_value(SOURCE[i], cmd[0], cmd[1], cmd[2])
        else:
            o = 3 * (lag - 1)
            feats[i] = command_value(SOURCE[i], hist[o], hist[o + 1], hist[o + 2])


@njit(cache=True, error_model="numpy")
def learned_transition(x, feats, steer, theta, hidden, norm, yaw, dt, lead, z, out):
    """Learned transition of one state ``x`` into ``out``: ``feats`` holds the command inputs
    (:func:`command_inputs`; its state entries are overwritten), ``z`` scratch of length ``N_IN``."""
    v = x[0]
    r = x[1]
    a = x[2]
    for c in range(STATE_INPUTS.shape[0]):
        feats[STATE_INPUTS[c]] = x[STATE_COLUMN[c]]
    a_lead = mlp_accel(theta, hidden, norm, feats, z)
    out[0] = v + dt * a
    out[1] = yaw_transition(r, v, steer, yaw[0], yaw[1], yaw[2])
    out[2] = a + (a_lead - a) / lead


@njit(cache=True, error_model="numpy", inline="always")
def learned_transition_points(sig, sig_f, feats, steer, theta, hidden, norm, yaw, dt, lead, base):
    """:func:`learned_transition` of every row of ``sig`` into ``sig_f`` at once.

    The command inputs (``feats``, :func:`command_inputs`) are shared by all points, so their share of the
    first layer (``base``, scratch of ``hidden + N_IN`` floats) is computed once; the hidden loop runs over
    all points together (branch-free ReLU).  Each sum runs in the declaration's order, first the command
    inputs, then the states: the same arithmetic as the per-point function up to summation order."""
    npts = sig.shape[0]
    o1 = N_IN * hidden
    o2 = o1 + hidden
    z = base[hidden:hidden + N_IN]
    for c in range(CMD_INPUTS.shape[0]):
        i = CMD_INPUTS[c]
        z[i] = _clamp_norm(feats[i], norm, i)
    for j in range(hidden):
        b = theta[o1 + j]
        for c in range(CMD_INPUTS.shape[0]):
            i = CMD_INPUTS[c]
            b += theta[j * N_IN + i] * z[i]
        base[j] = b
    for k in range(npts):
        v = sig[k, 0]
        r = sig[k, 1]
        a = sig[k, 2]
        for c in range(STATE_INPUTS.shape[0]):
            i = STATE_INPUTS[c]
            z[i] = _clamp_norm(sig[k, STATE_COLUMN[c]], norm, i)
        out = theta[o2 + hidden]
        for j in range(hidden):
            h = base[j]
            for c in range(STATE_INPUTS.shape[0]):
                i = STATE_INPUTS[c]
                h += theta[j * N_IN + i] * z[i]
            out += theta[o2 + j] * max(h, 0.0)
        a_lead = out * norm[NORM_TARGET + 1] + norm[NORM_TARGET]
        sig_f[k, 0] = v + dt * a
        sig_f[k, 1] = yaw_transition(r, v, steer, yaw[0], yaw[1], yaw[2])
        sig_f[k, 2] = a + (a_lead - a) / lead


@njit(cache=True, error_model="numpy")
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
    >>> from vids.model.inputs import N_IN
    >>> nz = Normaliser(np.zeros(N_IN), np.ones(N_IN), 0.0, 1.0, -np.full(N_IN, 9.0), np.full(N_IN, 9.0))
    >>> dyn = LearnedDynamics(np.zeros(n_params(20)), 20, nz, YawModel(0.5, 0.1, 0.0), lead=1)
    >>> dyn.transition(np.array([10.0, 0.2, 1.0]), 0.5, 0.0, 0.1, 0.05).round(6).tolist()
    [10.05, 0.2, 0.0]
    """

    theta: np.ndarray
    hidden: int
    normaliser: Normaliser
    yaw: YawModel
    lead: int = 1

    def transition(self, state, throttle, brake, steer, dt, history=()):
        """One step with these commands; ``history``: the earlier ``(throttle, brake, steer)``, the most recent
        first, for inputs with a lag (where it is shorter than their lag, its oldest row, or these commands,
        stand in, as in the kernel)."""
        out = np.empty(3)
        cmd = np.array([throttle, brake, steer], dtype=float)
        rows = [np.asarray(h, dtype=float) for h in history][:MAX_LAG] or [cmd]
        rows += [rows[-1]] * (max(MAX_LAG, 1) - len(rows))
        feats = np.empty(N_IN)
        command_inputs(cmd, np.concatenate(rows), feats)
        learned_transition(np.asarray(state, float), feats, float(steer), self.theta, self.hidden,
                           norm_array(self.normaliser), self.yaw.to_array(), float(dt), float(self.lead),
                           np.empty(N_IN), out)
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
