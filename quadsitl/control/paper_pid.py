"""The paper's controller (section 3): four PID laws — roll, pitch, yaw and vertical velocity — on
the attitude and ż references, with optional output limits and anti-windup, and a body-rate
setpoint integrated into the attitude reference along the Euler kinematics."""

from __future__ import annotations

import math

from numba import njit

from quadsitl.core.record import (
    C_Q, C_R, C_THRUST, G_PITCH_D, G_PITCH_I, G_PITCH_P, G_ROLL_D, G_ROLL_I, G_ROLL_P, G_YAW_D,
    G_YAW_I, G_YAW_P, G_ZVEL_D, G_ZVEL_I, G_ZVEL_P, MODE_COLLECTIVE, MODE_RATES,
)
from quadsitl.core.scalar import clamp, wrap_pi
from quadsitl.core.trig import sincos


@njit(cache=True, inline="always")
def _limit_integral(value, ki, limit):
    # Anti-windup by clamping: the integral term KI·Σe·dt may not exceed the output limit on its own.
    if ki > 0.0 and math.isfinite(limit):
        lim = limit / ki
        return clamp(value, -lim, lim)
    return value


@njit(cache=True, inline="always")
def gains(w):
    """The twelve PID gains (KP, KI, KD of roll, pitch, yaw, ż), in the row's order."""
    return (w[G_ROLL_P], w[G_ROLL_I], w[G_ROLL_D], w[G_PITCH_P], w[G_PITCH_I], w[G_PITCH_D],
            w[G_YAW_P], w[G_YAW_I], w[G_YAW_D], w[G_ZVEL_P], w[G_ZVEL_I], w[G_ZVEL_D])


@njit(cache=True, inline="always")
def vertical(kp_z, ki_z, kd_z, dt, mg, collective, thrust_cmd, vz, c_zdot, i_zvel, e_zvel, grounded):
    """The vertical channel, shared by both attitude controllers: T = m·g − PID(ż_cmd − ż) (NED, so
    less thrust descends), or the collective thrust command. Returns T, the updated Σe·dt and
    e_{k−1}, and the P, I, D terms."""
    e = c_zdot - vz
    if collective:
        return thrust_cmd, 0.0, e, 0.0, 0.0, 0.0
    i_zvel = 0.0 if grounded else i_zvel + e * dt
    tp_z = kp_z * e
    ti_z = ki_z * i_zvel
    td_z = kd_z * (e - e_zvel) / dt
    return mg - (tp_z + ti_z + td_z), i_zvel, e, tp_z, ti_z, td_z


@njit(cache=True, inline="always")
def pid(gains, dt, awu, mmax, mzmax, mg, collective, thrust_cmd, phi, theta, vz, psi, p, mem,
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
    m1 = clamp(tp_r + ti_r + td_r, -mmax, mmax)

    # Pitch: derivative on the finite difference of the tracking error, e_{−1} = 0.
    e = c_theta - theta
    i_pitch = 0.0 if grounded else i_pitch + e * dt
    if awu:
        i_pitch = _limit_integral(i_pitch, ki_p, mmax)
    tp_p = kp_p * e
    ti_p = ki_p * i_pitch
    td_p = kd_p * (e - e_pitch) / dt
    e_pitch = e
    m2 = clamp(tp_p + ti_p + td_p, -mmax, mmax)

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
    m3 = clamp(tp_y + ti_y + td_y, -mzmax, mzmax)

    thrust, i_zvel, e_zvel, tp_z, ti_z, td_z = vertical(
        kp_z, ki_z, kd_z, dt, mg, collective, thrust_cmd, vz, c_zdot, i_zvel, e_zvel, grounded)
    terms = (tp_r, ti_r, td_r, tp_p, ti_p, td_p, tp_y, ti_y, td_y, tp_z, ti_z, td_z)
    return thrust, m1, m2, m3, terms, (i_roll, i_pitch, i_yaw, i_zvel, e_roll, e_pitch, e_yaw, e_zvel)


@njit(cache=True, inline="always")
def control(w, dt, mode, awu, mmax, mzmax, gains, mg, phi, theta, psi, p, vz, mem, cmd, grounded):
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
    thrust, m1, m2, m3, terms, mem = pid(
        gains, dt, awu, mmax, mzmax, mg, mode & MODE_COLLECTIVE, w[C_THRUST], phi, theta, vz, psi,
        p, mem, cmd, grounded)
    return thrust, m1, m2, m3, terms, mem, cmd
