"""The physics tick, compiled: setpoint → controller → mixer → motor model → rigid body → contact.

One tick of one vehicle reads and writes its record row (see record.py):

1. outer loop   (only if a position/velocity target is set) → attitude and ż references
2. controller   the four PID laws of paper section 3, from state k → T, M1, M2, M3
3. mixer        A⁻¹ → rotor-speed commands (skipped with ideal actuators: A·A⁻¹ is the identity)
4. motor model  rotor-speed limits, transport delay, first-order lag → applied T, M1, M2, M3
5. rigid body   one explicit-Euler or RK4 step of the section-2.4 equations, inputs held over the step
6. contact      ground at z = 0, the Euler-singularity guard, the non-finite guard

Everything is a pure function of the row and dt; no clock, no I/O, no random numbers. The same code
serves one vehicle (the SITL) and 10⁶ (batches): the loops below walk vehicles outermost so that one
vehicle's row stays in cache for a whole horizon. Outputs that no later tick reads (the applied
thrust and moments, the P, I, D terms, the ideal mixer's rotor speeds) are written on the last tick
of a call only — a third of the work of a tick in the paper's setting, and no column ends different.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from quadsitl.core.airframe import GEOMETRY, GEOMETRY_INV
from quadsitl.core.record import (
    C_MODE, C_P, C_PHI, C_PSI, C_Q, C_R, C_THETA, C_THRUST, C_VX, C_VY, C_VZ, C_X, C_Y, C_Z,
    C_ZDOT, E_PITCH, E_ROLL, E_YAW, E_ZVEL, G_AWU, G_M_MAX, G_MZ_MAX, G_PITCH_D, G_PITCH_I,
    G_PITCH_P, G_ROLL_D, G_ROLL_I, G_ROLL_P, G_YAW_D, G_YAW_I, G_YAW_P, G_ZVEL_D, G_ZVEL_I,
    G_ZVEL_P, I_PITCH, I_ROLL, I_YAW, I_ZVEL, K_ARM, K_DELAY_STEPS, K_G, K_IXX, K_IYY, K_IZZ,
    K_KQ, K_KT, K_MASS, K_MOT_TAU, K_OMEGA_LIM, K_OMEGA_MAX, K_TILT_GUARD, MODE_COLLECTIVE,
    MODE_POS_XY, MODE_POS_Z, MODE_RATES, MODE_VEL_XY, MODE_VEL_Z, MOT_W, O_TILT_MAX, P, Q, R,
    O_XY_P, O_XY_VEL_MAX, O_XY_VEL_P, O_Z_P, O_ZVEL_DN, O_ZVEL_UP, PHI, PID_PITCH, PID_ROLL,
    PID_YAW, PID_ZVEL, PSI, RING, RING_IDX, S_ARMED, S_LANDED, S_STATUS, STATUS_NONFINITE,
    STATUS_SINGULAR, THETA, U_M1, U_M2, U_M3, U_T, VX, VY, VZ, W_1, X, Y, Z,
)

EULER, RK4 = 0, 1
INTEGRATORS = {"euler": EULER, "rk4": RK4}

_OUTER = MODE_POS_XY | MODE_VEL_XY | MODE_POS_Z | MODE_VEL_Z
_TWO_PI = 2.0 * math.pi


@njit(cache=True, inline="always")
def wrap_pi(a):
    """Wrap an angle to [−π, π)."""
    x = a + math.pi
    # In range, Python's float modulo returns x itself: skip the fmod, same result bit for bit.
    if 0.0 <= x < _TWO_PI:
        return x - math.pi
    return x % _TWO_PI - math.pi


@njit(cache=True, inline="always")
def _clamp(v, lo, hi):
    return min(max(v, lo), hi)


@njit(cache=True, inline="always")
def derivatives(w, x, y, z, vx, vy, vz, phi, theta, psi, p, q, r, T, M1, M2, M3):
    """The twelve equations of paper section 2.4, written term for term as printed there."""
    m = w[K_MASS]
    ixx = w[K_IXX]
    iyy = w[K_IYY]
    izz = w[K_IZZ]
    sph = math.sin(phi)
    cph = math.cos(phi)
    sth = math.sin(theta)
    cth = math.cos(theta)
    sps = math.sin(psi)
    cps = math.cos(psi)
    tth = math.tan(theta)
    sec = 1.0 / cth
    ax = -(1.0 / m) * (sps * sph + cps * sth * cph) * T
    ay = -(1.0 / m) * (-cps * sph + sps * sth * cph) * T
    az = -(1.0 / m) * cth * cph * T + w[K_G]
    dphi = p + sph * tth * q + cph * tth * r
    dtheta = cph * q - sph * r
    dpsi = sph * sec * q + cph * sec * r
    dp = ((iyy - izz) / ixx) * q * r + M1 / ixx
    dq = ((izz - ixx) / iyy) * r * p + M2 / iyy
    dr = ((ixx - iyy) / izz) * p * q + M3 / izz
    return vx, vy, vz, ax, ay, az, dphi, dtheta, dpsi, dp, dq, dr


@njit(cache=True, inline="always")
def _outer_loop(w, mode):
    """Position/velocity targets → attitude and ż references (a cascaded P–P loop, small-angle)."""
    if mode & (MODE_POS_XY | MODE_VEL_XY):
        vxs = 0.0
        vys = 0.0
        if mode & MODE_VEL_XY:
            vxs = w[C_VX]
            vys = w[C_VY]
        if mode & MODE_POS_XY:
            vxs += w[O_XY_P] * (w[C_X] - w[X])
            vys += w[O_XY_P] * (w[C_Y] - w[Y])
        speed = math.sqrt(vxs * vxs + vys * vys)
        vmax = w[O_XY_VEL_MAX]
        if speed > vmax:
            vxs *= vmax / speed
            vys *= vmax / speed
        ax = w[O_XY_VEL_P] * (vxs - w[VX])
        ay = w[O_XY_VEL_P] * (vys - w[VY])
        # Rotate into the heading frame; ẍ ≈ −g·θ and ÿ ≈ g·φ near hover (section 2.4 linearised).
        cps = math.cos(w[PSI])
        sps = math.sin(w[PSI])
        a_fwd = cps * ax + sps * ay
        a_right = -sps * ax + cps * ay
        tilt = w[O_TILT_MAX]
        g = w[K_G]
        w[C_THETA] = _clamp(-math.atan(a_fwd / g), -tilt, tilt)
        w[C_PHI] = _clamp(math.atan(a_right / g), -tilt, tilt)
        w[C_P] = 0.0
    if mode & MODE_POS_Z:
        zd = w[O_Z_P] * (w[C_Z] - w[Z])
        if mode & MODE_VEL_Z:
            zd += w[C_VZ]
        w[C_ZDOT] = _clamp(zd, -w[O_ZVEL_UP], w[O_ZVEL_DN])
    elif mode & MODE_VEL_Z:
        w[C_ZDOT] = _clamp(w[C_VZ], -w[O_ZVEL_UP], w[O_ZVEL_DN])


@njit(cache=True, inline="always")
def _limit_integral(w, col, ki, limit):
    # Anti-windup by clamping: the integral term KI·Σe·dt may not exceed the output limit on its own.
    if ki > 0.0 and math.isfinite(limit):
        lim = limit / ki
        w[col] = _clamp(w[col], -lim, lim)


@njit(cache=True, inline="always")
def _controller(w, dt):
    """Paper section 3: the four PID laws, evaluated on state k. Returns T, M1, M2, M3 and the
    P, I, D terms of roll, pitch, yaw and ż (outputs only: `_write_outputs`)."""
    if w[S_ARMED] == 0.0:
        for c in range(I_ROLL, E_ZVEL + 1):
            w[c] = 0.0
        return 0.0, 0.0, 0.0, 0.0, (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    mode = int(w[C_MODE])
    if mode & _OUTER:
        _outer_loop(w, mode)
    if mode & MODE_RATES:
        # A body-rate setpoint moves the attitude reference along the Euler kinematics, so the
        # paper's attitude laws track it (with the rate as the roll channel's derivative reference).
        a = w[C_PHI]
        b = w[C_THETA]
        sa = math.sin(a)
        ca = math.cos(a)
        tb = math.tan(b)
        sb = 1.0 / math.cos(b)
        pc = w[C_P]
        qc = w[C_Q]
        rc = w[C_R]
        w[C_PHI] = a + dt * (pc + sa * tb * qc + ca * tb * rc)
        w[C_THETA] = b + dt * (ca * qc - sa * rc)
        w[C_PSI] = wrap_pi(w[C_PSI] + dt * (sa * sb * qc + ca * sb * rc))
    awu = w[G_AWU] != 0.0
    mmax = w[G_M_MAX]
    mzmax = w[G_MZ_MAX]

    # Roll: derivative on the measured rate, KD·(p_cmd − p).
    e = w[C_PHI] - w[PHI]
    w[I_ROLL] += e * dt
    if awu:
        _limit_integral(w, I_ROLL, w[G_ROLL_I], mmax)
    tp = w[G_ROLL_P] * e
    ti = w[G_ROLL_I] * w[I_ROLL]
    td = w[G_ROLL_D] * (w[C_P] - w[P])
    w[E_ROLL] = e
    roll = (tp, ti, td)
    m1 = _clamp(tp + ti + td, -mmax, mmax)

    # Pitch: derivative on the finite difference of the tracking error, e_{−1} = 0.
    e = w[C_THETA] - w[THETA]
    w[I_PITCH] += e * dt
    if awu:
        _limit_integral(w, I_PITCH, w[G_PITCH_I], mmax)
    tp = w[G_PITCH_P] * e
    ti = w[G_PITCH_I] * w[I_PITCH]
    td = w[G_PITCH_D] * (e - w[E_PITCH]) / dt
    w[E_PITCH] = e
    pitch = (tp, ti, td)
    m2 = _clamp(tp + ti + td, -mmax, mmax)

    # Yaw: as pitch, with the error (and its change) wrapped to [−π, π).
    e = wrap_pi(w[C_PSI] - w[PSI])
    w[I_YAW] += e * dt
    if awu:
        _limit_integral(w, I_YAW, w[G_YAW_I], mzmax)
    tp = w[G_YAW_P] * e
    ti = w[G_YAW_I] * w[I_YAW]
    td = w[G_YAW_D] * wrap_pi(e - w[E_YAW]) / dt
    w[E_YAW] = e
    yaw = (tp, ti, td)
    m3 = _clamp(tp + ti + td, -mzmax, mzmax)

    # Vertical velocity: T = m·g − PID(ż_cmd − ż); NED, so less thrust descends.
    e = w[C_ZDOT] - w[VZ]
    if mode & MODE_COLLECTIVE:
        thrust = w[C_THRUST]
        w[I_ZVEL] = 0.0
        w[E_ZVEL] = e
        zvel = (0.0, 0.0, 0.0)
    else:
        w[I_ZVEL] += e * dt
        tp = w[G_ZVEL_P] * e
        ti = w[G_ZVEL_I] * w[I_ZVEL]
        td = w[G_ZVEL_D] * (e - w[E_ZVEL]) / dt
        w[E_ZVEL] = e
        zvel = (tp, ti, td)
        thrust = w[K_MASS] * w[K_G] - (tp + ti + td)
    return thrust, m1, m2, m3, roll + pitch + yaw + zvel


@njit(cache=True, inline="always")
def _write_outputs(w, dt, thrust, m1, m2, m3, terms, ideal):
    """The outputs of a tick that nothing in the next tick reads back: the thrust and moments
    applied, the controller's P, I, D terms, and (ideal actuators) the rotor speeds."""
    if ideal:
        _actuators(w, dt, thrust, m1, m2, m3)
    w[U_T] = thrust
    w[U_M1] = m1
    w[U_M2] = m2
    w[U_M3] = m3
    for j in range(12):
        w[PID_ROLL + j] = terms[j]


@njit(cache=True, inline="always")
def _ideal(w):
    """No rotor-speed limit, no delay, no lag: u is applied as the controller computed it, and the
    rotor speeds are outputs only — nothing in the tick reads them back."""
    return int(w[K_DELAY_STEPS]) == 0 and w[K_MOT_TAU] == 0.0 and w[K_OMEGA_LIM] == 0.0


@njit(cache=True, inline="always")
def _actuators(w, dt, thrust, m1, m2, m3):
    """Mixer and motor model. Returns the thrust and moments the rotors actually produce."""
    kt = w[K_KT]
    kq = w[K_KQ]
    lkt = w[K_ARM] * kt
    b0 = thrust / kt
    b1 = m1 / lkt
    b2 = m2 / lkt
    b3 = m3 / kq
    delay = int(w[K_DELAY_STEPS])
    tau = w[K_MOT_TAU]
    limit = w[K_OMEGA_LIM] != 0.0
    ideal = delay == 0 and tau == 0.0 and not limit
    omax = w[K_OMEGA_MAX]
    alpha = 1.0 - math.exp(-dt / tau) if tau > 0.0 else 1.0
    idx = int(w[RING_IDX])
    s0 = 0.0
    s1 = 0.0
    s2 = 0.0
    s3 = 0.0
    for i in range(4):
        w2 = (GEOMETRY_INV[i, 0] * b0 + GEOMETRY_INV[i, 1] * b1
              + GEOMETRY_INV[i, 2] * b2 + GEOMETRY_INV[i, 3] * b3)
        omega = math.sqrt(max(w2, 0.0))
        if ideal:
            w[MOT_W + i] = omega
            w[W_1 + i] = omega
            continue
        if limit:
            omega = min(omega, omax)
        if delay > 0:
            slot = RING + 4 * idx + i
            delayed = w[slot]
            w[slot] = omega
            omega = delayed
        w[MOT_W + i] += alpha * (omega - w[MOT_W + i])
        wi = w[MOT_W + i]
        w[W_1 + i] = wi
        sq = wi * wi
        s0 += GEOMETRY[0, i] * sq
        s1 += GEOMETRY[1, i] * sq
        s2 += GEOMETRY[2, i] * sq
        s3 += GEOMETRY[3, i] * sq
    if ideal:
        return thrust, m1, m2, m3
    if delay > 0:
        w[RING_IDX] = (idx + 1) % delay
    return kt * s0, lkt * s1, lkt * s2, kq * s3


# _nrt=False: the tick allocates nothing and owns no memory, so it needs none of numba's reference
# counting; with it, every tick paid several atomic increments and decrements of the row's refcount
# (≈ 15 ns of ≈ 60 per vehicle-step).
@njit(cache=True, _nrt=False)
def tick(w, dt, integrator, report=True):
    """Advance one vehicle row by one step of dt. A stopped vehicle (status ≠ ok) stays frozen.

    The outputs nothing in the next tick reads back (`_write_outputs`: the applied thrust and
    moments, the P, I, D terms and, with ideal actuators, the mixer's rotor speeds) are written only
    when `report`: a caller that steps many ticks asks for them on the last one, the only one whose
    outputs can be seen; a tick that stops the vehicle writes them anyway."""
    if w[S_STATUS] != 0.0:
        return
    thrust, m1, m2, m3, terms = _controller(w, dt)
    ideal = _ideal(w)
    if not ideal:
        thrust, m1, m2, m3 = _actuators(w, dt, thrust, m1, m2, m3)
    if report:
        _write_outputs(w, dt, thrust, m1, m2, m3, terms, ideal)

    x0 = w[0]
    x1 = w[1]
    x2 = w[2]
    x3 = w[3]
    x4 = w[4]
    x5 = w[5]
    x6 = w[6]
    x7 = w[7]
    x8 = w[8]
    x9 = w[9]
    x10 = w[10]
    x11 = w[11]
    k1 = derivatives(w, x0, x1, x2, x3, x4, x5, x6, x7, x8, x9, x10, x11, thrust, m1, m2, m3)
    if integrator == EULER:
        n = (x0 + dt * k1[0], x1 + dt * k1[1], x2 + dt * k1[2], x3 + dt * k1[3],
             x4 + dt * k1[4], x5 + dt * k1[5], x6 + dt * k1[6], x7 + dt * k1[7],
             x8 + dt * k1[8], x9 + dt * k1[9], x10 + dt * k1[10], x11 + dt * k1[11])
    else:
        h = 0.5 * dt
        k2 = derivatives(w, x0 + h * k1[0], x1 + h * k1[1], x2 + h * k1[2], x3 + h * k1[3],
                         x4 + h * k1[4], x5 + h * k1[5], x6 + h * k1[6], x7 + h * k1[7],
                         x8 + h * k1[8], x9 + h * k1[9], x10 + h * k1[10], x11 + h * k1[11],
                         thrust, m1, m2, m3)
        k3 = derivatives(w, x0 + h * k2[0], x1 + h * k2[1], x2 + h * k2[2], x3 + h * k2[3],
                         x4 + h * k2[4], x5 + h * k2[5], x6 + h * k2[6], x7 + h * k2[7],
                         x8 + h * k2[8], x9 + h * k2[9], x10 + h * k2[10], x11 + h * k2[11],
                         thrust, m1, m2, m3)
        k4 = derivatives(w, x0 + dt * k3[0], x1 + dt * k3[1], x2 + dt * k3[2], x3 + dt * k3[3],
                         x4 + dt * k3[4], x5 + dt * k3[5], x6 + dt * k3[6], x7 + dt * k3[7],
                         x8 + dt * k3[8], x9 + dt * k3[9], x10 + dt * k3[10], x11 + dt * k3[11],
                         thrust, m1, m2, m3)
        s = dt / 6.0
        n = (x0 + s * (k1[0] + 2.0 * k2[0] + 2.0 * k3[0] + k4[0]),
             x1 + s * (k1[1] + 2.0 * k2[1] + 2.0 * k3[1] + k4[1]),
             x2 + s * (k1[2] + 2.0 * k2[2] + 2.0 * k3[2] + k4[2]),
             x3 + s * (k1[3] + 2.0 * k2[3] + 2.0 * k3[3] + k4[3]),
             x4 + s * (k1[4] + 2.0 * k2[4] + 2.0 * k3[4] + k4[4]),
             x5 + s * (k1[5] + 2.0 * k2[5] + 2.0 * k3[5] + k4[5]),
             x6 + s * (k1[6] + 2.0 * k2[6] + 2.0 * k3[6] + k4[6]),
             x7 + s * (k1[7] + 2.0 * k2[7] + 2.0 * k3[7] + k4[7]),
             x8 + s * (k1[8] + 2.0 * k2[8] + 2.0 * k3[8] + k4[8]),
             x9 + s * (k1[9] + 2.0 * k2[9] + 2.0 * k3[9] + k4[9]),
             x10 + s * (k1[10] + 2.0 * k2[10] + 2.0 * k3[10] + k4[10]),
             x11 + s * (k1[11] + 2.0 * k2[11] + 2.0 * k3[11] + k4[11]))

    for v in n:
        if not math.isfinite(v):
            w[S_STATUS] = STATUS_NONFINITE  # keep the last finite state, for diagnosis
            if not report:  # the vehicle's last tick: its outputs stay visible
                _write_outputs(w, dt, thrust, m1, m2, m3, terms, ideal)
            return
    for c in range(12):
        w[c] = n[c]
    if abs(w[THETA]) >= w[K_TILT_GUARD]:
        w[S_STATUS] = STATUS_SINGULAR
        if not report:
            _write_outputs(w, dt, thrust, m1, m2, m3, terms, ideal)
        return
    # Ground contact: the vehicle rests on z = 0 (NED: z > 0 is below ground) instead of sinking.
    if w[Z] >= 0.0 and w[VZ] >= 0.0:
        w[Z] = 0.0
        for c in (VX, VY, VZ, PHI, THETA, P, Q, R):
            w[c] = 0.0
        w[S_LANDED] = 1.0
    else:
        w[S_LANDED] = 0.0


@njit(cache=True)
def step(ws, dt, integrator, n_steps):
    """Advance every vehicle of the batch ws (N × WIDTH) by n_steps ticks."""
    for i in range(ws.shape[0]):
        w = ws[i]
        for j in range(n_steps):
            tick(w, dt, integrator, j == n_steps - 1)


@njit(cache=True)
def record(ws, dt, integrator, n_steps, cols, out):
    """As step, recording the columns cols of every vehicle: out[0] before the first tick and
    out[k + 1] after tick k (out has shape (n_steps + 1, N, len(cols)))."""
    nc = cols.shape[0]
    for i in range(ws.shape[0]):
        w = ws[i]
        for j in range(nc):
            out[0, i, j] = w[cols[j]]
        for k in range(n_steps):
            tick(w, dt, integrator)
            for j in range(nc):
                out[k + 1, i, j] = w[cols[j]]


def warm_up() -> None:
    """Compile (or load from the on-disk cache) every kernel once, so the first real tick is fast."""
    from quadsitl.core.record import WIDTH

    ws = np.zeros((1, WIDTH))
    step(ws, 0.01, EULER, 0)
    record(ws, 0.01, EULER, 0, np.zeros(1, dtype=np.int64), np.zeros((1, 1, 1)))
