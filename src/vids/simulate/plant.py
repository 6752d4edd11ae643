"""The car as a numba kernel: powertrain, brakes, single-track lateral dynamics, path.

One explicit-Euler substep (``dt`` about 2 ms) integrates::

    delayed inputs (transport delay ``input_delay``) -> first-order actuator lags
    (throttle -> engine torque, brake -> pressure, steer -> road-wheel angle, rate limited)
    -> automatic gearbox shift logic -> forces -> accelerations -> states

Longitudinal: engine torque curve with closed-throttle drag (engine braking), a
torque converter that slips below ``lock_rpm`` (creep at standstill, torque
multiplication at launch), six gears with torque interruption while shifting,
front-axle traction limit, brakes, aerodynamic drag, rolling resistance, grade,
and the rotating inertia of wheels and (coupled) engine.  A car at rest stays at
rest while the brake and rolling resistance hold it (hill hold: it never rolls back).
An electric car (``P_ELECTRIC``) has instead a motor on a single reduction, no
converter and no shifts, and regenerates below a pedal threshold
(:func:`motor_torque`; one-pedal driving); a rear-driven car's traction limit is
the rear axle load, both ways (drive and regeneration).

Lateral: single-track model in body axes with states ``v_y`` and yaw rate ``r``::

    m (dv_y/dt + v_x r) = F_yf cos(delta) + F_yr
    I_z dr/dt          = l_f F_yf cos(delta) - l_r F_yr
    alpha_f = delta - atan((v_y + l_f r) / v_x),   alpha_r = -atan((v_y - l_r r) / v_x)
    F_y = D sin(C atan(B alpha - E (B alpha - atan(B alpha)))),  D = mu F_z,  B = c / (C mu)

(Pacejka's magic formula; Pacejka, *Tire and Vehicle Dynamics*, 2012) with axle
loads shifted by the longitudinal acceleration, ``F_zf = m (g l_r - a_x h) / L``.
Below ``kinematic_below`` the states relax to the kinematic model
``r = v_x tan(delta) / L`` (as CommonRoad's ST model does near standstill).

Path frame (Frenet): distance ``s`` along the route of curvature ``kappa(s)``,
lateral offset ``e_y`` (left positive) and heading error ``e_psi``::

    ds/dt = (v_x cos e_psi - v_y sin e_psi) / (1 - kappa e_y)
    de_y/dt = v_x sin e_psi + v_y cos e_psi,    de_psi/dt = r - kappa ds/dt

Symbols (kernel only): ``x`` state vector (layout ``S_*``), ``p`` packed parameters
(layout ``P_*`` of :mod:`vids.simulate.params`).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from vids.simulate.params import (
    GRAVITY, P_BRAKE, P_CAIR, P_CF, P_CONV, P_CR, P_CREEP, P_CROLL, P_DMAX, P_DOWN0, P_DOWN1,
    P_DRAG0, P_DRAG1, P_DRATE, P_ELECTRIC, P_ETA, P_FINAL, P_H, P_IZ, P_JE, P_JW, P_LF, P_LOCK, P_LR,
    P_MASS, P_MU, P_NGEARS, P_REAR_DRIVE, P_REDLINE, P_REGEN_FADE, P_REGEN_P, P_REGEN_PEDAL, P_REGEN_TQ,
    P_RW, P_SHIFT_MIN, P_SHIFT_T, P_SHIFT_TQ, P_STALL, P_TAU_BR, P_TAU_ST, P_TAU_TH, P_TC, P_TE, P_UP0,
    P_UP1, P_VDYN, P_VKIN,
)

#: state layout
(S_VX, S_VY, S_R, S_DELTA, S_THR, S_BRK, S_GEAR, S_SHIFT, S_SINCE, S_DIST, S_EY, S_EPSI,
 S_X, S_Y, S_PSI, S_AX, S_GRADE) = range(17)
N_STATE = 17
RPM_PER_RAD_S = 60.0 / (2.0 * math.pi)
KINEMATIC_RELAX = 0.05  #: s, relaxation of v_y and r to the kinematic model at low speed


@njit(cache=True, error_model="numpy")
def interp_clamped(xs, ys, x):
    """Piecewise-linear ``ys(x)`` over increasing ``xs``, constant beyond the ends."""
    n = xs.shape[0]
    if x <= xs[0]:
        return ys[0]
    if x >= xs[n - 1]:
        return ys[n - 1]
    lo, hi = 0, n - 1
    while hi - lo > 1:
        mid = (lo + hi) // 2
        if xs[mid] <= x:
            lo = mid
        else:
            hi = mid
    w = (x - xs[lo]) / (xs[hi] - xs[lo])
    return ys[lo] + w * (ys[hi] - ys[lo])


@njit(cache=True, error_model="numpy")
def route_value(row, ds, s):
    """Linear interpolation of a route profile sampled every ``ds`` metres."""
    n = row.shape[0]
    u = s / ds
    if u <= 0.0:
        return row[0]
    i = int(u)
    if i >= n - 1:
        return row[n - 1]
    w = u - i
    return row[i] + w * (row[i + 1] - row[i])


@njit(cache=True, error_model="numpy")
def engine_rpm(vx, gear, p, gears):
    """Engine speed (rpm) that the wheels impose in ``gear`` (1-based)."""
    return vx / p[P_RW] * gears[gear - 1] * p[P_FINAL] * RPM_PER_RAD_S


@njit(cache=True, error_model="numpy")
def motor_torque(vx, pedal, p, gears, torque):
    """Electric motor torque (N m; negative: regenerating) at speed ``vx`` and pedal state ``pedal``.

    ``T = T_max(n) (u - u_0) / (1 - u_0)`` above the regeneration threshold ``u_0``,
    ``T = -(1 - u / u_0) min(T_regen, P_regen / omega) min(1, v / v_fade)`` below it.
    """
    n = vx / p[P_RW] * gears[0] * p[P_FINAL] * RPM_PER_RAD_S
    u0 = p[P_REGEN_PEDAL]
    if pedal >= u0:
        return interp_clamped(torque[0], torque[1], n) * (pedal - u0) / (1.0 - u0)
    omega = n / RPM_PER_RAD_S
    limit = p[P_REGEN_TQ] if p[P_REGEN_TQ] * omega <= p[P_REGEN_P] else p[P_REGEN_P] / omega
    return -(1.0 - pedal / u0) * limit * min(1.0, vx / p[P_REGEN_FADE])


@njit(cache=True, error_model="numpy")
def engine_speed(vx, thr, gear, p, gears):
    """Engine (or motor) speed in rpm: the wheels' through the gearbox, or the slipping converter's."""
    n_wheel = engine_rpm(vx, gear, p, gears)
    lock = p[P_LOCK]
    if p[P_ELECTRIC] > 0.0 or n_wheel >= lock:
        return n_wheel
    return lock + (p[P_STALL] - lock) * thr * (1.0 - n_wheel / lock)


@njit(cache=True, error_model="numpy")
def powertrain_outputs(states, p, gears, torque):
    """Per state row: engine (motor) rpm, motor torque (N m, 0 for an engine) and regeneration level 0..1."""
    n = states.shape[0]
    out = np.zeros((n, 3))
    for k in range(n):
        vx, thr, gear = states[k, S_VX], states[k, S_THR], int(states[k, S_GEAR])
        out[k, 0] = engine_speed(vx, thr, gear, p, gears)
        if p[P_ELECTRIC] > 0.0:
            t = motor_torque(vx, thr, p, gears, torque)
            out[k, 1] = t
            out[k, 2] = min(1.0, -t / p[P_REGEN_TQ]) if t < 0.0 else 0.0
    return out


@njit(cache=True, error_model="numpy")
def drive_force(vx, thr, gear, shifting, neutral, p, gears, torque):
    """Tractive force at the wheels (N) and the engine inertia reflected to them (kg).

    Returns ``(force, inertia_mass)``.  ``thr`` is the engine's throttle state.
    """
    if neutral:
        return 0.0, 0.0
    if p[P_ELECTRIC] > 0.0:  # motor on a fixed reduction: always coupled, no shifts
        ratio = gears[0] * p[P_FINAL]
        t_mot = motor_torque(vx, thr, p, gears, torque)
        t_wheel = t_mot * ratio * p[P_ETA] if t_mot >= 0.0 else t_mot * ratio / p[P_ETA]
        return t_wheel / p[P_RW], p[P_JE] * (ratio / p[P_RW]) ** 2
    ratio = gears[gear - 1] * p[P_FINAL]
    n_wheel = vx / p[P_RW] * ratio * RPM_PER_RAD_S
    lock = p[P_LOCK]
    if n_wheel >= lock:  # converter locked: engine turns with the wheels
        full = interp_clamped(torque[0], torque[1], n_wheel)
        drag = -(p[P_DRAG0] + p[P_DRAG1] * n_wheel)
        t_eng = drag if n_wheel > p[P_REDLINE] else thr * full + (1.0 - thr) * drag
        coupling = 1.0
    else:  # converter slips: creep at idle, torque multiplication at launch
        lam = n_wheel / lock
        n_eng = lock + (p[P_STALL] - lock) * thr * (1.0 - lam)
        full = interp_clamped(torque[0], torque[1], n_eng)
        mult = 1.0 + (p[P_CONV] - 1.0) * (1.0 - lam)
        drag = -(p[P_DRAG0] + p[P_DRAG1] * lock)
        t_eng = thr * full * mult + (1.0 - thr) * (p[P_CREEP] * (1.0 - lam) + drag * lam)
        coupling = lam
    if shifting and t_eng > 0.0:
        t_eng *= p[P_SHIFT_TQ]
    eta = p[P_ETA]
    t_wheel = t_eng * ratio * eta if t_eng >= 0.0 else t_eng * ratio / eta
    inertia = coupling * p[P_JE] * (ratio / p[P_RW]) ** 2
    return t_wheel / p[P_RW], inertia


@njit(cache=True, error_model="numpy")
def tyre_force(alpha, fz, stiffness, mu, shape, curvature):
    """Pacejka magic-formula lateral force (N) of one axle; slope ``stiffness * fz`` at 0."""
    if fz <= 0.0:
        return 0.0
    b = stiffness / (shape * mu)
    ba = b * alpha
    return mu * fz * math.sin(shape * math.atan(ba - curvature * (ba - math.atan(ba))))


@njit(cache=True, error_model="numpy")
def lateral_rates(vx, vy, r, delta, ax, p):
    """``(dv_y/dt, dr/dt, F_yf)`` of the single-track model with Pacejka tyres (``vx > 0``)."""
    m, lf, lr = p[P_MASS], p[P_LF], p[P_LR]
    wb = lf + lr
    fzf = m * (GRAVITY * lr - ax * p[P_H]) / wb
    fzr = m * (GRAVITY * lf + ax * p[P_H]) / wb
    alpha_f = delta - math.atan2(vy + lf * r, vx)
    alpha_r = -math.atan2(vy - lr * r, vx)
    fyf = tyre_force(alpha_f, fzf, p[P_CF], p[P_MU], p[P_TC], p[P_TE])
    fyr = tyre_force(alpha_r, fzr, p[P_CR], p[P_MU], p[P_TC], p[P_TE])
    cd = math.cos(delta)
    dvy = (fyf * cd + fyr) / m - vx * r
    dr = (lf * fyf * cd - lr * fyr) / p[P_IZ]
    return dvy, dr, fyf


@njit(cache=True, error_model="numpy")
def _shift_logic(x, dt, p, gears):
    x[S_SINCE] += dt
    if x[S_SHIFT] > 0.0:
        x[S_SHIFT] = max(0.0, x[S_SHIFT] - dt)
    gear = int(x[S_GEAR])
    thr = x[S_THR]
    n = engine_rpm(x[S_VX], gear, p, gears)
    up = p[P_UP0] + (p[P_UP1] - p[P_UP0]) * thr
    down = p[P_DOWN0] + (p[P_DOWN1] - p[P_DOWN0]) * thr
    if gear < int(p[P_NGEARS]) and n > up and x[S_SINCE] >= p[P_SHIFT_MIN]:
        x[S_GEAR] = gear + 1
        x[S_SHIFT] = p[P_SHIFT_T]
        x[S_SINCE] = 0.0
    elif gear > 1 and n < down:
        # slowing down with the throttle closed: step down at once, one gear per shift time
        wait = p[P_SHIFT_T] if n < p[P_DOWN0] else p[P_SHIFT_MIN]
        if x[S_SINCE] >= wait and n * gears[gear - 2] / gears[gear - 1] < p[P_REDLINE] - 300.0:
            x[S_GEAR] = gear - 1
            x[S_SHIFT] = p[P_SHIFT_T]
            x[S_SINCE] = 0.0


@njit(cache=True, error_model="numpy")
def substep(x, thr_cmd, brk_cmd, steer_cmd, dt, neutral, p, gears, torque, route, ds):
    """Advance state ``x`` in place by one Euler step of ``dt`` under the given actuator inputs."""
    if not neutral:
        _shift_logic(x, dt, p, gears)
    vx, vy, r, delta = x[S_VX], x[S_VY], x[S_R], x[S_DELTA]
    m = p[P_MASS]
    wb = p[P_LF] + p[P_LR]
    s = x[S_DIST]
    kappa = route_value(route[0], ds, s)
    grade = route_value(route[1], ds, s)
    # ---- longitudinal forces
    f_drive, j_engine = drive_force(vx, x[S_THR], int(x[S_GEAR]), x[S_SHIFT] > 0.0, neutral, p, gears, torque)
    if p[P_REAR_DRIVE] > 0.0:
        grip = p[P_MU] * max(m * (GRAVITY * p[P_LF] + x[S_AX] * p[P_H]) / wb, 0.0)
        f_drive = max(-grip, min(f_drive, grip))
    else:
        fz_front = m * (GRAVITY * p[P_LR] - x[S_AX] * p[P_H]) / wb
        f_drive = min(f_drive, p[P_MU] * max(fz_front, 0.0))
    f_brake = min(x[S_BRK] * p[P_BRAKE], p[P_MU] * m * GRAVITY)
    f_roll = p[P_CROLL] * m * GRAVITY * math.cos(grade)
    f_grade = m * GRAVITY * math.sin(grade)
    m_eff = m + p[P_JW] / (p[P_RW] * p[P_RW]) + j_engine
    # ---- lateral: tyre model, blended into the kinematic model near standstill
    w = min(1.0, max(0.0, (vx - p[P_VKIN]) / (p[P_VDYN] - p[P_VKIN])))
    r_kin = vx * math.tan(delta) / wb
    vy_kin = p[P_LR] * r_kin
    dvy = (1.0 - w) * (vy_kin - vy) / KINEMATIC_RELAX
    dr = (1.0 - w) * (r_kin - r) / KINEMATIC_RELAX
    fyf = 0.0
    if w > 0.0:
        dvy_dyn, dr_dyn, fyf = lateral_rates(vx, vy, r, delta, x[S_AX], p)
        dvy += w * dvy_dyn
        dr += w * dr_dyn
        fyf *= w
    if vx > 0.0:
        f_net = f_drive - f_brake - p[P_CAIR] * vx * vx - f_roll - f_grade
        dvx = f_net / m_eff + vy * r - fyf * math.sin(delta) / m
    else:  # at rest: static friction of brakes and tyres holds the car
        motive = f_drive - f_grade
        hold = f_brake + f_roll
        dvx = (motive - hold) / m_eff if motive > hold else 0.0
    vx_new = max(0.0, vx + dt * dvx)
    # ---- path and world kinematics
    epsi = x[S_EPSI]
    ce, se = math.cos(epsi), math.sin(epsi)
    sdot = (vx * ce - vy * se) / max(1.0 - kappa * x[S_EY], 0.1)
    psi = x[S_PSI]
    x[S_DIST] = s + dt * sdot
    x[S_EY] += dt * (vx * se + vy * ce)
    x[S_EPSI] = epsi + dt * (r - kappa * sdot)
    x[S_X] += dt * (vx * math.cos(psi) - vy * math.sin(psi))
    x[S_Y] += dt * (vx * math.sin(psi) + vy * math.cos(psi))
    x[S_PSI] = psi + dt * r
    # ---- motion states
    x[S_AX] = (vx_new - vx) / dt
    x[S_VX] = vx_new
    x[S_VY] = vy + dt * dvy
    x[S_R] = r + dt * dr
    x[S_GRADE] = grade
    # ---- actuators (first-order lags; steering also rate limited)
    x[S_THR] += dt * (thr_cmd - x[S_THR]) / p[P_TAU_TH]
    x[S_BRK] += dt * (brk_cmd - x[S_BRK]) / p[P_TAU_BR]
    rate = (steer_cmd * p[P_DMAX] - delta) / p[P_TAU_ST]
    rate = min(p[P_DRATE], max(-p[P_DRATE], rate))
    x[S_DELTA] = delta + dt * rate


@njit(cache=True, error_model="numpy")
def advance(x0, before, after, split, n_sub, dt, p, gears, torque, route, ds):
    """One sample interval: ``n_sub`` substeps, inputs ``before`` for the first ``split``, then ``after``.

    ``before`` and ``after`` are ``[throttle, brake, steer]`` as the actuators
    receive them (already delayed).  Returns the new state; ``x0`` is not changed.
    """
    x = x0.copy()
    for j in range(n_sub):
        c = before if j < split else after
        substep(x, c[0], c[1], c[2], dt, False, p, gears, torque, route, ds)
    return x


@njit(cache=True, error_model="numpy")
def run_open_loop(x0, applied, neutral, n_sub, dt, delay, p, gears, torque, route, ds):
    """Batch: drive the plant with a whole command sequence; states at every sample.

    ``applied[k]`` is the input the car receives at sample ``k`` (held for one sample
    interval of ``n_sub`` substeps); the actuators see it ``delay`` substeps later
    (before the first sample, they see ``applied[0]``).  Row ``k`` of the result is
    the state at sample ``k``, before its input acts.
    """
    n = applied.shape[0]
    out = np.empty((n, x0.shape[0]))
    x = x0.copy()
    for k in range(n):
        out[k] = x
        if k == n - 1:
            break
        for j in range(n_sub):
            i = (k * n_sub + j - delay) // n_sub
            if i < 0:
                i = 0
            substep(x, applied[i, 0], applied[i, 1], applied[i, 2], dt, neutral[k] != 0,
                    p, gears, torque, route, ds)
    return out
