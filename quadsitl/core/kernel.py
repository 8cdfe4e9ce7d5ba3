"""The physics tick, compiled: setpoint → controller → mixer → motor model → rigid body → contact.

One tick of one vehicle, on its record row (see record.py):

1. outer loop   (only if a position/velocity target is set) → attitude and ż references
2. controller   the four PID laws of paper section 3, from state k → T, M1, M2, M3
3. mixer        A⁻¹ → rotor-speed commands (skipped with ideal actuators: A·A⁻¹ is the identity)
4. motor model  rotor-speed limits, transport delay, first-order lag → applied T, M1, M2, M3
5. rigid body   one explicit-Euler or RK4 step of the section-2.4 equations, inputs held over the step
6. contact      ground at z = 0, the Euler-singularity guard, the non-finite guard

Everything is a pure function of the row (and the motors' delay ring, when a vehicle has one) and
dt; no clock, no I/O, no random numbers. One implementation serves one vehicle (the SITL) and 10⁶
(batches): `advance(w, ring, dt, integrator, n)` runs n ticks of one row, and `step` runs it over
every row of a batch. Within a call, what one tick hands the next (state, controller memory, the
references it moves, rotor speeds) is kept in locals and written back once, and the outputs no later
tick reads (the applied thrust and moments, the P, I, D terms, the ideal mixer's rotor speeds) are
written for the last tick only: every column ends bit for bit as after n calls of one tick.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from quadsitl.core.airframe import GEOMETRY, GEOMETRY_INV
from quadsitl.core.trig import sincos
from quadsitl.core.record import (
    C_MODE, C_P, C_PHI, C_PSI, C_Q, C_R, C_THETA, C_THRUST, C_VX, C_VY, C_VZ, C_X, C_Y, C_Z,
    C_ZDOT, E_PITCH, E_ROLL, E_YAW, E_ZVEL, G_AWU, G_M_MAX, G_MZ_MAX, G_PITCH_D, G_PITCH_I,
    G_PITCH_P, G_ROLL_D, G_ROLL_I, G_ROLL_P, G_YAW_D, G_YAW_I, G_YAW_P, G_ZVEL_D, G_ZVEL_I,
    G_ZVEL_P, I_PITCH, I_ROLL, I_YAW, I_ZVEL, K_ARM, K_DELAY_STEPS, K_G, K_IXX, K_IYY, K_IZZ,
    K_KQ, K_KT, K_MASS, K_MOT_TAU, K_OMEGA_LIM, K_OMEGA_MAX, K_TILT_GUARD, MODE_COLLECTIVE,
    MODE_POS_XY, MODE_POS_Z, MODE_RATES, MODE_VEL_XY, MODE_VEL_Z, MOT_W, O_TILT_MAX, O_XY_P,
    O_XY_VEL_MAX, O_XY_VEL_P, O_Z_P, O_ZVEL_DN, O_ZVEL_UP, P, PHI, PID_ROLL, PSI, RING_IDX,
    RING_WIDTH, S_ARMED, S_LANDED, S_STATUS, STATUS_NONFINITE, STATUS_SINGULAR, THETA, U_M1,
    U_M2, U_M3, U_T, VX, VY, VZ, W_1, WIDTH, X, Y, Z,
)

EULER, RK4 = 0, 1
INTEGRATORS = {"euler": EULER, "rk4": RK4}

_OUTER = MODE_POS_XY | MODE_VEL_XY | MODE_POS_Z | MODE_VEL_Z
_TWO_PI = 2.0 * math.pi


@njit(cache=True, inline="always")
def wrap_pi(a):
    """Wrap an angle to [−π, π) as Python's (a + π) % 2π − π."""
    return (a + math.pi) % _TWO_PI - math.pi


@njit(cache=True, inline="always")
def _clamp(v, lo, hi):
    return min(max(v, lo), hi)


@njit(cache=True, inline="always")
def _body(w):
    """The rigid body's constants, (1/m, (Iyy − Izz)/Ixx, (Izz − Ixx)/Iyy, (Ixx − Iyy)/Izz, Ixx, Iyy,
    Izz, g): the quotients of parameters alone, computed once per call rather than per tick."""
    m = w[K_MASS]
    ixx = w[K_IXX]
    iyy = w[K_IYY]
    izz = w[K_IZZ]
    return 1.0 / m, (iyy - izz) / ixx, (izz - ixx) / iyy, (ixx - iyy) / izz, ixx, iyy, izz, w[K_G]


@njit(cache=True, inline="always")
def _derivatives(body, x, y, z, vx, vy, vz, phi, theta, psi, p, q, r, T, M1, M2, M3):
    """The twelve equations of paper section 2.4, written term for term as printed there, with
    tan θ evaluated as sin θ / cos θ (the sine and cosine the rotation needs anyway) and the
    trigonometry of trig.py; the test reference does the same, so the results stay bit for bit its."""
    inv_m, j1, j2, j3, ixx, iyy, izz, g = body
    sph, cph = sincos(phi)
    sth, cth = sincos(theta)
    sps, cps = sincos(psi)
    tth = sth / cth
    sec = 1.0 / cth
    ax = -inv_m * (sps * sph + cps * sth * cph) * T
    ay = -inv_m * (-cps * sph + sps * sth * cph) * T
    az = -inv_m * cth * cph * T + g
    dphi = p + sph * tth * q + cph * tth * r
    dtheta = cph * q - sph * r
    dpsi = sph * sec * q + cph * sec * r
    dp = j1 * q * r + M1 / ixx
    dq = j2 * r * p + M2 / iyy
    dr = j3 * p * q + M3 / izz
    return vx, vy, vz, ax, ay, az, dphi, dtheta, dpsi, dp, dq, dr


@njit(cache=True, inline="always")
def _euler_step(body, dt, x, u):
    """One explicit-Euler step of the section-2.4 equations from state x with inputs u held."""
    d = _derivatives(body, x[0], x[1], x[2], x[3], x[4], x[5], x[6], x[7], x[8], x[9], x[10], x[11],
                     u[0], u[1], u[2], u[3])
    return (x[0] + dt * d[0], x[1] + dt * d[1], x[2] + dt * d[2], x[3] + dt * d[3],
            x[4] + dt * d[4], x[5] + dt * d[5], x[6] + dt * d[6], x[7] + dt * d[7],
            x[8] + dt * d[8], x[9] + dt * d[9], x[10] + dt * d[10], x[11] + dt * d[11])


@njit(cache=True, inline="always")
def derivatives(w, x, y, z, vx, vy, vz, phi, theta, psi, p, q, r, T, M1, M2, M3):
    """The state's time derivative for vehicle row w (paper section 2.4)."""
    return _derivatives(_body(w), x, y, z, vx, vy, vz, phi, theta, psi, p, q, r, T, M1, M2, M3)


@njit(cache=True, inline="always")
def _outer_loop(w, mode, x, y, z, vx, vy, psi, c_phi, c_theta, c_p, c_zdot):
    """Position/velocity targets → attitude and ż references (a cascaded P–P loop, small-angle).
    Returns the references (c_phi, c_theta, c_p, c_zdot) as they are after this tick's update."""
    if mode & (MODE_POS_XY | MODE_VEL_XY):
        vxs = 0.0
        vys = 0.0
        if mode & MODE_VEL_XY:
            vxs = w[C_VX]
            vys = w[C_VY]
        if mode & MODE_POS_XY:
            vxs += w[O_XY_P] * (w[C_X] - x)
            vys += w[O_XY_P] * (w[C_Y] - y)
        speed = math.sqrt(vxs * vxs + vys * vys)
        vmax = w[O_XY_VEL_MAX]
        if speed > vmax:
            vxs *= vmax / speed
            vys *= vmax / speed
        ax = w[O_XY_VEL_P] * (vxs - vx)
        ay = w[O_XY_VEL_P] * (vys - vy)
        # Rotate into the heading frame; ẍ ≈ −g·θ and ÿ ≈ g·φ near hover (section 2.4 linearised).
        sps, cps = sincos(psi)
        a_fwd = cps * ax + sps * ay
        a_right = -sps * ax + cps * ay
        tilt = w[O_TILT_MAX]
        g = w[K_G]
        c_theta = _clamp(-math.atan(a_fwd / g), -tilt, tilt)
        c_phi = _clamp(math.atan(a_right / g), -tilt, tilt)
        c_p = 0.0
    if mode & MODE_POS_Z:
        zd = w[O_Z_P] * (w[C_Z] - z)
        if mode & MODE_VEL_Z:
            zd += w[C_VZ]
        c_zdot = _clamp(zd, -w[O_ZVEL_UP], w[O_ZVEL_DN])
    elif mode & MODE_VEL_Z:
        c_zdot = _clamp(w[C_VZ], -w[O_ZVEL_UP], w[O_ZVEL_DN])
    return c_phi, c_theta, c_p, c_zdot


@njit(cache=True, inline="always")
def _limit_integral(value, ki, limit):
    # Anti-windup by clamping: the integral term KI·Σe·dt may not exceed the output limit on its own.
    if ki > 0.0 and math.isfinite(limit):
        lim = limit / ki
        return _clamp(value, -lim, lim)
    return value


@njit(cache=True, inline="always")
def _gains(w):
    """The twelve PID gains (KP, KI, KD of roll, pitch, yaw, ż), in the row's order."""
    return (w[G_ROLL_P], w[G_ROLL_I], w[G_ROLL_D], w[G_PITCH_P], w[G_PITCH_I], w[G_PITCH_D],
            w[G_YAW_P], w[G_YAW_I], w[G_YAW_D], w[G_ZVEL_P], w[G_ZVEL_I], w[G_ZVEL_D])


@njit(cache=True, inline="always")
def _pid(gains, dt, awu, mmax, mzmax, mg, collective, thrust_cmd, phi, theta, vz, psi, p, mem,
         cmd, grounded):
    """Paper section 3: the four PID laws, evaluated on state k (armed).

    mem: (Σe·dt of roll, pitch, yaw, ż; e_{k−1} of the same); cmd: (φ, θ, ψ, p references, ż
    reference); mg: m·g. grounded: the vehicle rests on the ground (state k came out of contact).
    There the errors measure the ground, not the flight: integrating them would wind the
    controller up for the next takeoff, so the integrals are held at zero, as PX4 resets its
    integrators while landed. In flight (the paper's setting) the laws are exactly section 3's.
    Returns T, M1, M2, M3, the P, I, D terms (outputs only) and the updated mem."""
    kp_r, ki_r, kd_r, kp_p, ki_p, kd_p, kp_y, ki_y, kd_y, kp_z, ki_z, kd_z = gains
    i_roll, i_pitch, i_yaw, i_zvel, e_roll, e_pitch, e_yaw, e_zvel = mem
    c_phi, c_theta, c_psi, c_p, c_zdot = cmd

    # Roll: derivative on the measured rate, KD·(p_cmd − p).
    e = c_phi - phi
    i_roll = 0.0 if grounded else i_roll + e * dt
    if awu:
        i_roll = _limit_integral(i_roll, ki_r, mmax)
    tp_r = kp_r * e
    ti_r = ki_r * i_roll
    td_r = kd_r * (c_p - p)
    e_roll = e
    m1 = _clamp(tp_r + ti_r + td_r, -mmax, mmax)

    # Pitch: derivative on the finite difference of the tracking error, e_{−1} = 0.
    e = c_theta - theta
    i_pitch = 0.0 if grounded else i_pitch + e * dt
    if awu:
        i_pitch = _limit_integral(i_pitch, ki_p, mmax)
    tp_p = kp_p * e
    ti_p = ki_p * i_pitch
    td_p = kd_p * (e - e_pitch) / dt
    e_pitch = e
    m2 = _clamp(tp_p + ti_p + td_p, -mmax, mmax)

    # Yaw: as pitch, with the error (and its change) wrapped to [−π, π).
    e = wrap_pi(c_psi - psi)
    de = wrap_pi(e - e_yaw)
    i_yaw = 0.0 if grounded else i_yaw + e * dt
    if awu:
        i_yaw = _limit_integral(i_yaw, ki_y, mzmax)
    tp_y = kp_y * e
    ti_y = ki_y * i_yaw
    td_y = kd_y * de / dt
    e_yaw = e
    m3 = _clamp(tp_y + ti_y + td_y, -mzmax, mzmax)

    # Vertical velocity: T = m·g − PID(ż_cmd − ż); NED, so less thrust descends.
    e = c_zdot - vz
    if collective:
        thrust = thrust_cmd
        i_zvel = 0.0
        e_zvel = e
        tp_z = 0.0
        ti_z = 0.0
        td_z = 0.0
    else:
        i_zvel = 0.0 if grounded else i_zvel + e * dt
        tp_z = kp_z * e
        ti_z = ki_z * i_zvel
        td_z = kd_z * (e - e_zvel) / dt
        e_zvel = e
        thrust = mg - (tp_z + ti_z + td_z)
    terms = (tp_r, ti_r, td_r, tp_p, ti_p, td_p, tp_y, ti_y, td_y, tp_z, ti_z, td_z)
    return thrust, m1, m2, m3, terms, (i_roll, i_pitch, i_yaw, i_zvel, e_roll, e_pitch, e_yaw, e_zvel)


@njit(cache=True, inline="always")
def _controller(w, dt, mode, awu, mmax, mzmax, gains, mg, phi, theta, psi, p, vz, mem, cmd, grounded):
    """The PID laws for row w in its mode: a body-rate setpoint first moves the attitude
    reference; collective thrust replaces the ż loop. Returns T, M1, M2, M3, the P, I, D terms and
    the updated mem and cmd."""
    c_phi, c_theta, c_psi, c_p, c_zdot = cmd
    if mode & MODE_RATES:
        # A body-rate setpoint moves the attitude reference along the Euler kinematics, so the
        # paper's attitude laws track it (with the rate as the roll channel's derivative reference).
        a = c_phi
        b = c_theta
        sa, ca = sincos(a)
        sin_b, cb = sincos(b)
        tb = sin_b / cb  # tan b, as in derivatives
        sb = 1.0 / cb
        pc = c_p
        qc = w[C_Q]
        rc = w[C_R]
        c_phi = a + dt * (pc + sa * tb * qc + ca * tb * rc)
        c_theta = b + dt * (ca * qc - sa * rc)
        c_psi = wrap_pi(c_psi + dt * (sa * sb * qc + ca * sb * rc))
        cmd = (c_phi, c_theta, c_psi, c_p, c_zdot)
    thrust, m1, m2, m3, terms, mem = _pid(
        gains, dt, awu, mmax, mzmax, mg, mode & MODE_COLLECTIVE, w[C_THRUST], phi, theta, vz, psi,
        p, mem, cmd, grounded)
    return thrust, m1, m2, m3, terms, mem, cmd


@njit(cache=True, inline="always")
def _ideal(w):
    """No rotor-speed limit, no delay, no lag: u is applied as the controller computed it, and the
    rotor speeds are outputs only — nothing in the tick reads them back."""
    return int(w[K_DELAY_STEPS]) == 0 and w[K_MOT_TAU] == 0.0 and w[K_OMEGA_LIM] == 0.0


@njit(cache=True, inline="always")
def _omega(i, b0, b1, b2, b3):
    w2 = (GEOMETRY_INV[i, 0] * b0 + GEOMETRY_INV[i, 1] * b1
          + GEOMETRY_INV[i, 2] * b2 + GEOMETRY_INV[i, 3] * b3)
    return math.sqrt(max(w2, 0.0))


@njit(cache=True, inline="always")
def _rotor_commands(w, thrust, m1, m2, m3):
    """The mixer, Ω² = A⁻¹·u, as rotor speeds (negative squares clamped to 0)."""
    kt = w[K_KT]
    lkt = w[K_ARM] * kt
    b0 = thrust / kt
    b1 = m1 / lkt
    b2 = m2 / lkt
    b3 = m3 / w[K_KQ]
    return (_omega(0, b0, b1, b2, b3), _omega(1, b0, b1, b2, b3), _omega(2, b0, b1, b2, b3),
            _omega(3, b0, b1, b2, b3))


@njit(cache=True, inline="always")
def _motor(ring, i, omega, speed, limit, omax, delay, idx, alpha):
    """Rotor i: speed limit, transport delay (the vehicle's ring buffer), first-order lag."""
    if limit:
        omega = min(omega, omax)
    if delay > 0:
        slot = 4 * idx + i
        delayed = ring[slot]
        ring[slot] = omega
        omega = delayed
    return speed + alpha * (omega - speed)


@njit(cache=True, inline="always")
def _motors(w, ring, dt, thrust, m1, m2, m3, mot, idx):
    """Mixer and motor model (not ideal). Returns the thrust and moments the rotors produce, the
    rotor speeds and the ring buffer's next index."""
    c0, c1, c2, c3 = _rotor_commands(w, thrust, m1, m2, m3)
    # A vehicle without a ring has no delay (Fleet gives every vehicle one when any has a delay).
    delay = int(w[K_DELAY_STEPS]) if ring.shape[0] == RING_WIDTH else 0
    tau = w[K_MOT_TAU]
    limit = w[K_OMEGA_LIM] != 0.0
    omax = w[K_OMEGA_MAX]
    alpha = 1.0 - math.exp(-dt / tau) if tau > 0.0 else 1.0
    w0 = _motor(ring, 0, c0, mot[0], limit, omax, delay, idx, alpha)
    w1 = _motor(ring, 1, c1, mot[1], limit, omax, delay, idx, alpha)
    w2 = _motor(ring, 2, c2, mot[2], limit, omax, delay, idx, alpha)
    w3 = _motor(ring, 3, c3, mot[3], limit, omax, delay, idx, alpha)
    q0, q1, q2, q3 = w0 * w0, w1 * w1, w2 * w2, w3 * w3
    if delay > 0:
        idx = (idx + 1) % delay
    kt = w[K_KT]
    lkt = w[K_ARM] * kt
    return (kt * _row_sum(0, q0, q1, q2, q3), lkt * _row_sum(1, q0, q1, q2, q3),
            lkt * _row_sum(2, q0, q1, q2, q3), w[K_KQ] * _row_sum(3, q0, q1, q2, q3),
            (w0, w1, w2, w3), idx)


@njit(cache=True, inline="always")
def _row_sum(r, q0, q1, q2, q3):
    """Row r of A·Ω² without kT, l, kQ, summed rotor by rotor from 0 as the mixer always has."""
    return (((0.0 + GEOMETRY[r, 0] * q0) + GEOMETRY[r, 1] * q1) + GEOMETRY[r, 2] * q2) + GEOMETRY[r, 3] * q3


@njit(cache=True, inline="always")
def _rk4_step(body, dt, x, u):
    """One classic RK4 step of the section-2.4 equations from state x with inputs u held."""
    x0, x1, x2, x3, x4, x5, x6, x7, x8, x9, x10, x11 = x
    k1 = _derivatives(body, x[0], x[1], x[2], x[3], x[4], x[5], x[6], x[7], x[8], x[9], x[10], x[11],
                     u[0], u[1], u[2], u[3])
    h = 0.5 * dt
    k2 = _derivatives(body, x0 + h * k1[0], x1 + h * k1[1], x2 + h * k1[2], x3 + h * k1[3],
                     x4 + h * k1[4], x5 + h * k1[5], x6 + h * k1[6], x7 + h * k1[7],
                     x8 + h * k1[8], x9 + h * k1[9], x10 + h * k1[10], x11 + h * k1[11], u[0], u[1], u[2], u[3])
    k3 = _derivatives(body, x0 + h * k2[0], x1 + h * k2[1], x2 + h * k2[2], x3 + h * k2[3],
                     x4 + h * k2[4], x5 + h * k2[5], x6 + h * k2[6], x7 + h * k2[7],
                     x8 + h * k2[8], x9 + h * k2[9], x10 + h * k2[10], x11 + h * k2[11], u[0], u[1], u[2], u[3])
    k4 = _derivatives(body, x0 + dt * k3[0], x1 + dt * k3[1], x2 + dt * k3[2], x3 + dt * k3[3],
                     x4 + dt * k3[4], x5 + dt * k3[5], x6 + dt * k3[6], x7 + dt * k3[7],
                     x8 + dt * k3[8], x9 + dt * k3[9], x10 + dt * k3[10], x11 + dt * k3[11], u[0], u[1], u[2], u[3])
    s = dt / 6.0
    return (x0 + s * (k1[0] + 2.0 * k2[0] + 2.0 * k3[0] + k4[0]),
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


@njit(cache=True, inline="always")
def _finite(x):
    """Whether all twelve states are finite (one expression, no early exit: it vectorises)."""
    return (math.isfinite(x[0]) & math.isfinite(x[1]) & math.isfinite(x[2]) & math.isfinite(x[3])
            & math.isfinite(x[4]) & math.isfinite(x[5]) & math.isfinite(x[6]) & math.isfinite(x[7])
            & math.isfinite(x[8]) & math.isfinite(x[9]) & math.isfinite(x[10]) & math.isfinite(x[11]))


@njit(cache=True, inline="always")
def _contact(x):
    """Ground contact: the vehicle rests on z = 0 (NED: z > 0 is below ground) instead of sinking.
    Returns the state after contact and whether the vehicle is landed (1.0) or not (0.0)."""
    if x[Z] >= 0.0 and x[VZ] >= 0.0:
        return (x[0], x[1], 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, x[8], 0.0, 0.0, 0.0), 1.0
    return x, 0.0


@njit(cache=True, inline="always")
def _write_rotors(w, mot):
    """The rotor speeds: the motor model's lag state and the reported output (the same values)."""
    for i in range(4):
        w[MOT_W + i] = mot[i]
        w[W_1 + i] = mot[i]


@njit(cache=True, inline="always")
def _run(w, ring, dt, integrator, n_steps, armed, mode, awu, ideal):
    """advance's loop, for the flags given (constant within a call), on a vehicle not stopped."""
    status = 0.0
    x = (w[0], w[1], w[2], w[3], w[4], w[5], w[6], w[7], w[8], w[9], w[10], w[11])
    mem = (w[I_ROLL], w[I_PITCH], w[I_YAW], w[I_ZVEL], w[E_ROLL], w[E_PITCH], w[E_YAW], w[E_ZVEL])
    cmd = (w[C_PHI], w[C_THETA], w[C_PSI], w[C_P], w[C_ZDOT])
    mot = (w[MOT_W], w[MOT_W + 1], w[MOT_W + 2], w[MOT_W + 3])
    idx = int(ring[RING_IDX]) if ring.shape[0] == RING_WIDTH else 0
    landed = w[S_LANDED]
    mmax = w[G_M_MAX]
    mzmax = w[G_MZ_MAX]
    guard = w[K_TILT_GUARD]
    body = _body(w)
    gains = _gains(w)
    mg = w[K_MASS] * w[K_G]
    zero = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    u = (0.0, 0.0, 0.0, 0.0)  # the applied thrust and moments of the last tick
    cu = u  # what the controller asked for (the ideal mixer's rotor speeds come from it)
    terms = zero
    for _ in range(n_steps):
        if armed:
            if mode & _OUTER:
                c4 = _outer_loop(w, mode, x[X], x[Y], x[Z], x[VX], x[VY], x[PSI], cmd[0], cmd[1],
                                 cmd[3], cmd[4])
                cmd = (c4[0], c4[1], cmd[2], c4[2], c4[3])
            thrust, m1, m2, m3, terms, mem, cmd = _controller(
                w, dt, mode, awu, mmax, mzmax, gains, mg, x[PHI], x[THETA], x[PSI], x[P], x[VZ],
                mem, cmd, landed != 0.0)
        else:
            mem = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
            thrust, m1, m2, m3, terms = 0.0, 0.0, 0.0, 0.0, zero
        cu = (thrust, m1, m2, m3)
        if ideal:
            u = cu
        else:
            t_, a_, b_, c_, mot, idx = _motors(w, ring, dt, thrust, m1, m2, m3, mot, idx)
            u = (t_, a_, b_, c_)
        n = _euler_step(body, dt, x, u) if integrator == EULER else _rk4_step(body, dt, x, u)
        if not _finite(n):
            status = STATUS_NONFINITE  # keep the last finite state, for diagnosis
            break
        if abs(n[THETA]) >= guard:
            x = n
            status = STATUS_SINGULAR
            break
        x, landed = _contact(n)
    for c in range(12):
        w[c] = x[c]
    for j in range(8):
        w[I_ROLL + j] = mem[j]
    w[C_PHI] = cmd[0]
    w[C_THETA] = cmd[1]
    w[C_PSI] = cmd[2]
    w[C_P] = cmd[3]
    w[C_ZDOT] = cmd[4]
    w[S_STATUS] = status
    w[S_LANDED] = landed
    if ideal:
        mot = _rotor_commands(w, cu[0], cu[1], cu[2], cu[3])
    elif ring.shape[0] == RING_WIDTH:
        ring[RING_IDX] = idx
    _write_rotors(w, mot)
    w[U_T] = u[0]
    w[U_M1] = u[1]
    w[U_M2] = u[2]
    w[U_M3] = u[3]
    for j in range(12):
        w[PID_ROLL + j] = terms[j]


# _nrt=False: the kernel allocates nothing and owns no memory, so it needs none of numba's reference
# counting; with it, every tick paid several atomic increments and decrements of the row's refcount
# (≈ 15 ns of ≈ 60 per vehicle-step).
@njit(cache=True, _nrt=False)
def advance(w, ring, dt, integrator, n_steps):
    """Advance one vehicle row by n_steps ticks of dt. A stopped vehicle (status ≠ ok) stays frozen.
    ring: the vehicle's motor-delay buffer (RING_WIDTH floats; empty when it has no delay).

    What one tick carries to the next — state, controller memory, the references the outer loop and
    the rate integration move, rotor speeds — lives in locals for the whole call and is written back
    once; parameters, gains and the mode are the row's and do not change within a call. The outputs
    nothing reads back (the applied thrust and moments, the P, I, D terms, the rotor speeds) are
    written for the last tick run: every column ends exactly as after n_steps single calls."""
    if w[S_STATUS] != 0.0 or n_steps <= 0:
        return
    ideal = _ideal(w)
    if integrator == EULER and ideal and w[S_ARMED] != 0.0 and int(w[C_MODE]) == 0 and w[G_AWU] == 0.0:
        # The paper's setting: the same loop with these flags as constants, so that the compiler
        # drops the branches they decide (measured ≈ 10 % faster).
        _run(w, ring, dt, EULER, n_steps, True, 0, False, True)
    else:
        _run(w, ring, dt, integrator, n_steps, w[S_ARMED] != 0.0, int(w[C_MODE]), w[G_AWU] != 0.0,
             ideal)


@njit(cache=True, _nrt=False)
def tick(w, ring, dt, integrator):
    """Advance one vehicle row by one step of dt (advance for one tick)."""
    advance(w, ring, dt, integrator, 1)


@njit(cache=True)
def step(ws, rings, dt, integrator, n_steps):
    """Advance every vehicle of the batch ws (N × WIDTH, with rings N × RING_WIDTH or N × 0) by
    n_steps ticks."""
    for i in range(ws.shape[0]):
        advance(ws[i], rings[i], dt, integrator, n_steps)


@njit(cache=True)
def record(ws, rings, dt, integrator, n_steps, cols, out):
    """As step, recording the columns cols of every vehicle: out[0] before the first tick and
    out[k + 1] after tick k (out has shape (n_steps + 1, N, len(cols)))."""
    nc = cols.shape[0]
    for i in range(ws.shape[0]):
        w = ws[i]
        for j in range(nc):
            out[0, i, j] = w[cols[j]]
        for k in range(n_steps):
            advance(w, rings[i], dt, integrator, 1)
            for j in range(nc):
                out[k + 1, i, j] = w[cols[j]]


def warm_up() -> None:
    """Compile (or load from the on-disk cache) what a tick runs, so that the first real tick is
    fast. record, the offline runner's, compiles on its first call and is left out: the SITL never
    calls it."""
    step(np.zeros((1, WIDTH)), np.zeros((1, 0)), 0.01, EULER, 0)  # compiles; runs nothing
