"""The monitor step: estimator + online adaptation + window CUSUM as ONE numba call.

:func:`step` is the only per-sample kernel; :func:`run` loops it over a whole
trace, so batch detection and streaming are the same arithmetic (a test checks
bit-for-bit equality).  All state lives in preallocated arrays (a
:class:`KernelState`), so a streaming call allocates nothing in Python.

Symbols: ``x``, ``P`` the filter's mean and covariance over ``[speed, yaw_rate,
accel]``; ``Q``, ``R``, ``P0`` process, measurement and initial covariance;
``z`` the measurement, ``y`` the innovation, ``S`` its covariance.

One step at time ``t`` with commands and readings:

1. Not yet initialised, or the time since the last sample is not positive or
   exceeds ``max_gap``: (re)initialise: ``x = z`` clamped to the physical
   bounds (absent readings 0, so ``x`` and ``P`` are always finite), ``P = P0``, the window and
   the adaptation history are emptied, ``reset`` is set (a sample without all
   three readings cannot initialise; the next one tries again).
2. Otherwise ``round(gap / dt)`` predictions with the previous sample's commands
   (held across missing samples; ``bridged`` counts the extra ones; the MLP's inputs as
   :mod:`vids.model.inputs` declares them, a lagged command input from the command history
   ``hist``, which a (re)initialisation fills with the first commands), then
   innovation gating when a gate is set (:func:`vids.estimate.gating.innovation_gate`:
   a present reading more than ``gate`` standard deviations from the
   prediction is left out of this update, for up to ``gate_release`` samples
   in a row; ``gated`` is the bitmask; gate 0 skips this step entirely), then
   an update with the readings that are present and not gated (finite; UKF:
   the exact closed form for the identity measurement,
   :func:`vids.estimate.ukf.adjugate_update`; KF: Joseph form).  A gated
   reading's innovation (against the prediction) is still reported and enters
   the window; a sample with a gated reading is neither adapted on nor used as
   an adaptation input.  No reading present:
   predict only; the window is not advanced; ``missing`` is set (also when only
   some readings or commands are missing; missing commands are held).
3. The innovation (absent components as 0, each clamped to ``+-R_CLAMP`` so an
   absurd reading cannot overflow the window sums) enters the window; ``s1``,
   ``s2`` and the alarm follow (:mod:`vids.detect.cusum`; a non-finite statistic
   alarms).
4. UKF-MLP with adaptation on: one Adam step on the sample pair (inputs ``lead``
   samples ago, accel now) with learning rate
   :math:`l = lr (1 - \\sigma(S_{rate} \\|y\\|_2))` (paper eq. 14; the present
   components of the innovation), gradient norm clipped, every parameter moving
   at most :math:`l` (:mod:`vids.model.adapt`).
5. Safety: ``P`` is symmetrised with its diagonal kept in [floor, ceiling]
   (:func:`vids.estimate.linalg.condition_covariance`), the state clamped to
   physical bounds; a non-finite state re-initialises (``reset``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

from vids.detect.cusum import ACC_SIZE, window_push, window_reset, window_stats
from vids.estimate.gating import innovation_gate
from vids.estimate.kf import kf_predict
from vids.estimate.linalg import condition_covariance
from vids.estimate.sigma import sigma_points, unscented_transform
from vids.estimate.ukf import N_MATS, N_VEC, adjugate_update, identity_update
from vids.model.adapt import adapt_step
from vids.model.inputs import MAX_LAG, N_IN, STATE_COLUMN, STATE_INPUTS
from vids.model.transition import NORM_SIZE, command_inputs, learned_transition_points, physics_matrices


def _layout(fields):
    off, out = 0, {}
    for name, size in fields:
        out[name] = off
        off += size
    return out, off


UKF_MLP, KF_PHYSICS = 0, 1
#: sigma points of the 3-dimensional state (2 n + 1)
N_SIGMA = 7

#: the kernel's config fields, ``(name, size)`` in array order: the one declaration that
#: :func:`pack_cfg` and the ``C_*`` offsets follow
CFG_FIELDS = (
    ("method", 1), ("dt", 1), ("lead", 1), ("hidden", 1), ("max_gap", 1),
    ("lam", 1), ("Wm", N_SIGMA), ("Wc", N_SIGMA), ("norm", NORM_SIZE), ("yaw", 3), ("phys", 3),
    ("w", 3 + 9), ("t1", 1), ("t2", 1),
    ("adapt", 1), ("lr", 1), ("s_rate", 1), ("grad_clip", 1), ("beta1", 1), ("beta2", 1), ("eps", 1),
    ("p_floor", 1), ("p_ceiling", 1), ("limit", 3), ("gate", 3), ("gate_release", 3),
)
CFG, CFG_SIZE = _layout(CFG_FIELDS)
_CFG_SIZES = dict(CFG_FIELDS)


def pack_cfg(**fields) -> np.ndarray:
    """The config array of :func:`step` from every field of :data:`CFG_FIELDS`, by name.

    A field left out, one the kernel does not know, or one of the wrong size is a ``ValueError``
    naming it, so that no slot is silently left at 0.

    >>> pack_cfg(method=0)
    Traceback (most recent call last):
    ...
    ValueError: kernel config: missing fields dt, lead, hidden, max_gap, lam, Wm, Wc, norm, yaw, phys, w, t1, t2, adapt, lr, s_rate, grad_clip, beta1, beta2, eps, p_floor, p_ceiling, limit, gate, gate_release
    """
    unknown = sorted(set(fields) - set(_CFG_SIZES))
    if unknown:
        raise ValueError(f"kernel config: unknown fields {', '.join(unknown)}")
    missing = [name for name, _ in CFG_FIELDS if name not in fields]
    if missing:
        raise ValueError(f"kernel config: missing fields {', '.join(missing)}")
    cfg = np.zeros(CFG_SIZE)
    for name, size in CFG_FIELDS:
        value = np.asarray(fields[name], dtype=np.float64).ravel()
        if value.size != size:
            raise ValueError(f"kernel config: field {name} has {value.size} values, the kernel takes {size}")
        cfg[CFG[name]:CFG[name] + size] = value
    return cfg


C_METHOD, C_DT, C_LEAD, C_HIDDEN, C_MAXGAP = CFG["method"], CFG["dt"], CFG["lead"], CFG["hidden"], CFG["max_gap"]
C_LAM, C_WM, C_WC, C_NORM, C_YAW, C_PHYS = CFG["lam"], CFG["Wm"], CFG["Wc"], CFG["norm"], CFG["yaw"], CFG["phys"]
C_W, C_T1, C_T2 = CFG["w"], CFG["t1"], CFG["t2"]
C_ADAPT, C_LR, C_SRATE, C_GCLIP = CFG["adapt"], CFG["lr"], CFG["s_rate"], CFG["grad_clip"]
C_B1, C_B2, C_EPS = CFG["beta1"], CFG["beta2"], CFG["eps"]
C_PFLOOR, C_PCEIL, C_LIMIT = CFG["p_floor"], CFG["p_ceiling"], CFG["limit"]
C_GATE, C_GREL = CFG["gate"], CFG["gate_release"]
#: mats[0] = Q, mats[1] = R, mats[2] = P0
M_Q, M_R, M_P0 = 0, 1, 2

#: rows of the command history in the state (the inputs' longest lag, at least one)
HIST_ROWS = max(MAX_LAG, 1)

FS, FS_SIZE = _layout((
    ("x", 3), ("t", 1), ("init", 1), ("cmd", 3), ("hist", 3 * HIST_ROWS), ("beta_t", 2),
    ("feat_count", 1), ("feat_head", 1), ("s1", 1), ("s2", 1), ("alarm", 1), ("steps", 1), ("gate_count", 3),
))
F_X, F_T, F_INIT, F_CMD, F_HIST = FS["x"], FS["t"], FS["init"], FS["cmd"], FS["hist"]
F_BETA_T, F_FCOUNT, F_FHEAD = FS["beta_t"], FS["feat_count"], FS["feat_head"]
F_S1, F_S2, F_ALARM, F_STEPS, F_GCOUNT = FS["s1"], FS["s2"], FS["alarm"], FS["steps"], FS["gate_count"]

OUT, OUT_SIZE = _layout((
    ("alarm", 1), ("s1", 1), ("s2", 1), ("r", 3), ("nis", 1), ("missing", 1), ("reset", 1),
    ("bridged", 1), ("lr", 1), ("x", 3), ("S", 3), ("gated", 1),
))
O_ALARM, O_S1, O_S2, O_R, O_NIS = OUT["alarm"], OUT["s1"], OUT["s2"], OUT["r"], OUT["nis"]
O_MISSING, O_RESET, O_BRIDGED, O_LR, O_X, O_S, O_GATED = (OUT["missing"], OUT["reset"], OUT["bridged"], OUT["lr"],
                                                          OUT["x"], OUT["S"], OUT["gated"])

#: scratch: ``work`` floats (the step's named locals below; update vectors; then one region that
#: prediction and adaptation use in turn); ``smat`` 3 x 3 matrices (update, then predict); ``sig`` two
#: sets of 7 sigma points
WORK, W_LOCALS = _layout((
    ("z", 3), ("mask", 3), ("new_cmd", 3), ("y", 3), ("r", 3), ("dscr", 3), ("umask", 3),
    ("gate_y", 3), ("gate_S", 3),
))
W_Z, W_MASK, W_CMD, W_Y, W_R, W_DSCR = WORK["z"], WORK["mask"], WORK["new_cmd"], WORK["y"], WORK["r"], WORK["dscr"]
W_UMASK, W_GATE_Y, W_GATE_S = WORK["umask"], WORK["gate_y"], WORK["gate_S"]
W_UPD = 32
if W_LOCALS > W_UPD:  # pragma: no cover - a layout error, caught at import
    raise ImportError(f"kernel scratch: {W_LOCALS} named locals do not fit below the update region at {W_UPD}")
W_SHARED = W_UPD + N_VEC
S_UPD, S_PRED, N_SMAT = 0, N_MATS, N_MATS + 5

#: innovation components enter the window clamped to +-R_CLAMP (far beyond any physical residual)
R_CLAMP = 1e6

#: sample columns as :func:`run` takes them
SAMPLE_COLUMNS = ("t", "throttle", "brake", "steer", "speed", "yaw_rate", "accel")


@dataclass
class KernelState:
    """The preallocated arrays one monitor owns: scalars ``fs``, covariance ``P``, window
    ``acc``/``ring``, MLP weights ``theta`` and Adam moments ``opt``, adaptation history
    ``featq``, and scratch (``work``, ``smat``, ``sig``) so that no step allocates."""

    fs: np.ndarray
    P: np.ndarray
    acc: np.ndarray
    ring: np.ndarray
    theta: np.ndarray
    opt: np.ndarray
    featq: np.ndarray
    work: np.ndarray
    smat: np.ndarray
    sig: np.ndarray

    @classmethod
    def new(cls, window: int, theta: np.ndarray, lead: int) -> "KernelState":
        th = np.array(theta, dtype=np.float64, copy=True)
        fs = np.zeros(FS_SIZE)
        fs[F_BETA_T:F_BETA_T + 2] = 1.0  # beta^0
        return cls(fs, np.zeros((3, 3)), np.zeros(ACC_SIZE), np.zeros((int(window), 3)), th,
                   np.zeros(2 * len(th)), np.zeros((max(int(lead), 1), N_IN)), np.zeros(W_SHARED + 2 * len(th) + 64),
                   np.zeros((N_SMAT, 3, 3)), np.zeros((2, 7, 3)))

    def arrays(self) -> tuple:
        return (self.fs, self.P, self.acc, self.ring, self.theta, self.opt, self.featq, self.work, self.smat,
                self.sig)


@njit(cache=True, error_model="numpy", inline="always")
def _initialise(fs, P, acc, ring, featq, cfg, mats, z, complete, out):
    window_reset(ring, acc)
    for i in range(3):
        fs[F_GCOUNT + i] = 0.0
    fs[F_FCOUNT] = 0.0
    fs[F_FHEAD] = 0.0
    fs[F_S1] = 0.0
    fs[F_S2] = 0.0
    fs[F_ALARM] = 0.0
    out[O_S1] = 0.0
    out[O_S2] = 0.0
    out[O_ALARM] = 0.0
    out[O_RESET] = 1.0
    for i in range(3):  # x = z within the physical bounds (0 for an absent reading); P = P0: always finite
        lim = cfg[C_LIMIT + i]
        v = z[i] if np.isfinite(z[i]) else 0.0
        fs[F_X + i] = min(max(v, -lim), lim)
        for j in range(3):
            P[i, j] = mats[M_P0, i, j]
    if complete:
        for i in range(3):
            out[O_R + i] = 0.0
            out[O_X + i] = fs[F_X + i]
            out[O_S + i] = mats[M_P0, i, i] + mats[M_R, i, i]
        out[O_NIS] = 0.0
        fs[F_INIT] = 1.0
    else:
        fs[F_INIT] = 0.0


@njit(cache=True, error_model="numpy", inline="always")
def _predict(x, P, cmd, hist, cfg, mats, theta, w, smat, sig):
    """One prediction with commands ``cmd`` (``hist`` the ones before them); ``w`` (>= hidden + 2 N_IN floats),
    ``smat`` (>= 4), ``sig`` (2, 7, 3) scratch."""
    dt = cfg[C_DT]
    if cfg[C_METHOD] == UKF_MLP:
        steer = cmd[2]
        hidden = int(cfg[C_HIDDEN])
        feats = w[hidden + N_IN:hidden + 2 * N_IN]
        command_inputs(cmd, hist, feats)
        norm = cfg[C_NORM:C_NORM + NORM_SIZE]
        yaw = cfg[C_YAW:C_YAW + 3]
        lead = cfg[C_LEAD]
        sig0 = sig[0]
        sig_f = sig[1]
        sigma_points(x, P, cfg[C_LAM], sig0, smat[0], smat[1], smat[2])
        learned_transition_points(sig0, sig_f, feats, steer, theta, hidden, norm, yaw, dt, lead, w[:hidden + N_IN])
        unscented_transform(sig_f, cfg[C_WM:C_WM + 7], cfg[C_WC:C_WC + 7], mats[M_Q], x, P)
    else:
        F = smat[0]
        g = w[0:3]
        physics_matrices(dt, cmd[0], cmd[1], cfg[C_PHYS:C_PHYS + 3], F, g)
        kf_predict(x, P, F, g, mats[M_Q], smat[1:], w[3:])


@njit(cache=True, error_model="numpy")
def step(fs, P, acc, ring, theta, opt, featq, work, smat, sig, cfg, mats, out, t, throttle, brake, steer, speed,
         yaw_rate, accel):
    """One monitor step (module docstring); writes the verdict into ``out``."""
    for i in range(OUT_SIZE):
        out[i] = 0.0
    for i in range(3):
        out[O_R + i] = np.nan
        out[O_X + i] = np.nan
        out[O_S + i] = np.nan
    out[O_NIS] = np.nan
    out[O_S1] = fs[F_S1]
    out[O_S2] = fs[F_S2]
    out[O_ALARM] = fs[F_ALARM]
    fs[F_STEPS] += 1.0

    z = work[W_Z:W_Z + 3]
    mask = work[W_MASK:W_MASK + 3]
    new_cmd = work[W_CMD:W_CMD + 3]
    y = work[W_Y:W_Y + 3]
    r = work[W_R:W_R + 3]
    dscr = work[W_DSCR:W_DSCR + 3]
    S = smat[N_SMAT - 1]
    z[0] = speed
    z[1] = yaw_rate
    z[2] = accel
    n_avail = 0
    for i in range(3):
        mask[i] = 1.0 if np.isfinite(z[i]) else 0.0
        if mask[i] != 0.0:
            n_avail += 1
    cmd_ok = np.isfinite(throttle) and np.isfinite(brake) and np.isfinite(steer)
    if n_avail < 3 or not cmd_ok:
        out[O_MISSING] = 1.0

    x = fs[F_X:F_X + 3]
    cmd = fs[F_CMD:F_CMD + 3]
    if cmd_ok:
        new_cmd[0] = min(max(throttle, 0.0), 1.0)
        new_cmd[1] = min(max(brake, 0.0), 1.0)
        new_cmd[2] = min(max(steer, -1.0), 1.0)
    else:
        for i in range(3):
            new_cmd[i] = cmd[i]

    gap = t - fs[F_T]
    if fs[F_INIT] == 0.0 or not gap > 0.0 or gap > cfg[C_MAXGAP]:
        _initialise(fs, P, acc, ring, featq, cfg, mats, z, n_avail == 3, out)
        fs[F_T] = t
        for i in range(3):
            cmd[i] = new_cmd[i]
            for m in range(HIST_ROWS):  # no history yet: these commands stand in for the earlier ones
                fs[F_HIST + 3 * m + i] = new_cmd[i]
        _push_features(fs, featq, cmd, fs[F_HIST:F_HIST + 3 * HIST_ROWS], z, n_avail == 3 and cmd_ok)
        return

    dt = cfg[C_DT]
    nsteps = int(np.floor(gap / dt + 0.5))
    if nsteps < 1:
        nsteps = 1
    out[O_BRIDGED] = nsteps - 1
    if nsteps > 1:
        fs[F_FCOUNT] = 0.0
    for _ in range(nsteps):
        _predict(x, P, cmd, fs[F_HIST:F_HIST + 3 * HIST_ROWS], cfg, mats, theta, work[W_SHARED:], smat[S_PRED:],
                 sig)

    gated = 0
    if n_avail > 0:
        wu = work[W_UPD:W_SHARED]
        mu = smat[S_UPD:S_PRED]
        umask = mask
        if cfg[C_GATE] > 0.0 or cfg[C_GATE + 1] > 0.0 or cfg[C_GATE + 2] > 0.0:
            umask = work[W_UMASK:W_UMASK + 3]
            gated = innovation_gate(x, P, z, mask, mats[M_R], cfg[C_GATE:C_GATE + 3], cfg[C_GREL:C_GREL + 3],
                                    fs[F_GCOUNT:F_GCOUNT + 3], umask, work[W_GATE_Y:W_GATE_Y + 3],
                                    work[W_GATE_S:W_GATE_S + 3])
        # UKF: the identity measurement makes the unscented update exact in closed form, the 3 x 3 inverse
        # written out (vids.estimate.ukf.adjugate_update; P - K S K^T as filterpy's UKF); KF: Joseph form
        if cfg[C_METHOD] == UKF_MLP:
            nis = adjugate_update(x, P, z, umask, mats[M_R], y, S, mu, wu)
        else:
            nis = identity_update(x, P, z, umask, mats[M_R], y, S, mu, wu, True)
        rnorm2 = 0.0
        for i in range(3):
            r[i] = 0.0
            if gated >> i & 1:  # gated: the innovation against the prediction, not used in the update
                y[i] = work[W_GATE_Y + i]
                S[i, i] = work[W_GATE_S + i]
            out[O_R + i] = y[i]
            if mask[i] != 0.0:
                # the window sees the innovation within +-R_CLAMP: an absurd reading cannot overflow its sums
                r[i] = min(max(y[i], -R_CLAMP), R_CLAMP)
                rnorm2 += r[i] * r[i]
                out[O_S + i] = S[i, i]
        out[O_NIS] = nis
        out[O_GATED] = gated
        window_push(ring, acc, r)
        s1, s2 = window_stats(acc, cfg[C_W:C_W + 3], cfg[C_W + 3:C_W + 12])
        if np.isfinite(s1) and np.isfinite(s2):
            alarm = 1.0 if (abs(s1) > cfg[C_T1] and s2 > cfg[C_T2]) else 0.0
        else:  # cannot happen with clamped innovations; never let a broken statistic hide an attack
            alarm = 1.0
        fs[F_S1] = s1
        fs[F_S2] = s2
        fs[F_ALARM] = alarm
        out[O_S1] = s1
        out[O_S2] = s2
        out[O_ALARM] = alarm
        lead = int(cfg[C_LEAD])
        if (cfg[C_METHOD] == UKF_MLP and cfg[C_ADAPT] != 0.0 and mask[2] != 0.0 and gated == 0
                and fs[F_FCOUNT] >= lead):
            past = featq[int(fs[F_FHEAD]) % lead]
            m = theta.shape[0]
            fs[F_BETA_T] *= cfg[C_B1]  # running beta1^t, beta2^t of Adam's bias correction
            fs[F_BETA_T + 1] *= cfg[C_B2]
            out[O_LR] = adapt_step(theta, opt[:m], opt[m:], fs[F_BETA_T], fs[F_BETA_T + 1], past, z[2],
                                   int(cfg[C_HIDDEN]),
                                   cfg[C_NORM:C_NORM + NORM_SIZE], np.sqrt(rnorm2), cfg[C_LR], cfg[C_SRATE],
                                   cfg[C_GCLIP], cfg[C_B1], cfg[C_B2], cfg[C_EPS], work[W_SHARED:])

    # safety: bounded, finite state and a well-conditioned covariance
    finite = True
    for i in range(3):
        if not np.isfinite(x[i]):
            finite = False
    if finite:
        condition_covariance(P, cfg[C_PFLOOR], cfg[C_PCEIL], dscr)
        for i in range(3):
            lim = cfg[C_LIMIT + i]
            if x[i] > lim:
                x[i] = lim
            elif x[i] < -lim:
                x[i] = -lim
    else:
        _initialise(fs, P, acc, ring, featq, cfg, mats, z, n_avail == 3, out)
    if MAX_LAG > 0:  # the command history moves on by one sample: row 0 = the commands just used
        for m in range(HIST_ROWS - 1, 0, -1):
            for i in range(3):
                fs[F_HIST + 3 * m + i] = fs[F_HIST + 3 * (m - 1) + i]
        for i in range(3):
            fs[F_HIST + i] = cmd[i]
    for i in range(3):
        if fs[F_INIT] != 0.0:
            out[O_X + i] = x[i]
        cmd[i] = new_cmd[i]
    fs[F_T] = t
    _push_features(fs, featq, cmd, fs[F_HIST:F_HIST + 3 * HIST_ROWS], z, n_avail == 3 and cmd_ok and gated == 0)


@njit(cache=True, error_model="numpy", inline="always")
def _push_features(fs, featq, cmd, hist, z, complete):
    """Remember this sample's MLP inputs (its commands ``cmd``, the earlier ones ``hist``, its readings ``z``)
    for the adaptation pair ``lead`` samples later."""
    if not complete:
        fs[F_FCOUNT] = 0.0
        return
    lead = featq.shape[0]
    head = int(fs[F_FHEAD])
    row = featq[head]
    command_inputs(cmd, hist, row)
    for c in range(STATE_INPUTS.shape[0]):
        row[STATE_INPUTS[c]] = z[STATE_COLUMN[c]]
    fs[F_FHEAD] = (head + 1) % lead
    fs[F_FCOUNT] = min(fs[F_FCOUNT] + 1.0, float(lead))


@njit(cache=True, error_model="numpy", nogil=True)
def run(fs, P, acc, ring, theta, opt, featq, work, smat, sig, cfg, mats, samples, out):
    """:func:`step` over every row of ``samples`` (columns :data:`SAMPLE_COLUMNS`) into ``out``."""
    for k in range(samples.shape[0]):
        s = samples[k]
        step(fs, P, acc, ring, theta, opt, featq, work, smat, sig, cfg, mats, out[k], s[0], s[1], s[2], s[3], s[4],
             s[5], s[6])
