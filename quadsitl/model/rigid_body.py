"""The rigid body: paper section 2.4's twelve equations (Euler angles 3-2-1, NED/FRD) and the two
integrators, explicit Euler (the paper's) and classic RK4, with the inputs held over the step.

This is the paper's body (SIM_BODY 0): tan θ and sec θ make it singular at θ = ±90°, where the
kernel stops it at the tilt guard. model/rigid_body_quat.py is the same body at every attitude."""

from __future__ import annotations

from numba import njit

from quadsitl.core.record import K_G, K_IXX, K_IYY, K_IZZ, K_MASS
from quadsitl.core.trig import sincos


@njit(cache=True, inline="always")
def constants(w):
    """The rigid body's constants, (1/m, (Iyy − Izz)/Ixx, (Izz − Ixx)/Iyy, (Ixx − Iyy)/Izz, Ixx, Iyy,
    Izz, g): the quotients of parameters alone, computed once per call rather than per tick."""
    m = w[K_MASS]
    ixx = w[K_IXX]
    iyy = w[K_IYY]
    izz = w[K_IZZ]
    return 1.0 / m, (iyy - izz) / ixx, (izz - ixx) / iyy, (ixx - iyy) / izz, ixx, iyy, izz, w[K_G]


@njit(cache=True, inline="always")
def rate_derivatives(body, p, q, r, M1, M2, M3):
    """Euler's equations for the body rates (section 2.4, principal axes), which no attitude
    parametrisation enters."""
    inv_m, j1, j2, j3, ixx, iyy, izz, g = body
    return j1 * q * r + M1 / ixx, j2 * r * p + M2 / iyy, j3 * p * q + M3 / izz


@njit(cache=True, inline="always")
def derivatives(body, x, y, z, vx, vy, vz, phi, theta, psi, p, q, r, T, M1, M2, M3):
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
    dp, dq, dr = rate_derivatives(body, p, q, r, M1, M2, M3)
    return vx, vy, vz, ax, ay, az, dphi, dtheta, dpsi, dp, dq, dr


@njit(cache=True, inline="always")
def euler_step(body, dt, x, u):
    """One explicit-Euler step of the section-2.4 equations from state x with inputs u held."""
    d = derivatives(body, x[0], x[1], x[2], x[3], x[4], x[5], x[6], x[7], x[8], x[9], x[10], x[11],
                     u[0], u[1], u[2], u[3])
    return (x[0] + dt * d[0], x[1] + dt * d[1], x[2] + dt * d[2], x[3] + dt * d[3],
            x[4] + dt * d[4], x[5] + dt * d[5], x[6] + dt * d[6], x[7] + dt * d[7],
            x[8] + dt * d[8], x[9] + dt * d[9], x[10] + dt * d[10], x[11] + dt * d[11])


@njit(cache=True, inline="always")
def rk4_step(body, dt, x, u):
    """One classic RK4 step of the section-2.4 equations from state x with inputs u held."""
    x0, x1, x2, x3, x4, x5, x6, x7, x8, x9, x10, x11 = x
    k1 = derivatives(body, x[0], x[1], x[2], x[3], x[4], x[5], x[6], x[7], x[8], x[9], x[10], x[11],
                     u[0], u[1], u[2], u[3])
    h = 0.5 * dt
    k2 = derivatives(body, x0 + h * k1[0], x1 + h * k1[1], x2 + h * k1[2], x3 + h * k1[3],
                     x4 + h * k1[4], x5 + h * k1[5], x6 + h * k1[6], x7 + h * k1[7],
                     x8 + h * k1[8], x9 + h * k1[9], x10 + h * k1[10], x11 + h * k1[11], u[0], u[1], u[2], u[3])
    k3 = derivatives(body, x0 + h * k2[0], x1 + h * k2[1], x2 + h * k2[2], x3 + h * k2[3],
                     x4 + h * k2[4], x5 + h * k2[5], x6 + h * k2[6], x7 + h * k2[7],
                     x8 + h * k2[8], x9 + h * k2[9], x10 + h * k2[10], x11 + h * k2[11], u[0], u[1], u[2], u[3])
    k4 = derivatives(body, x0 + dt * k3[0], x1 + dt * k3[1], x2 + dt * k3[2], x3 + dt * k3[3],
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
def derivatives_for(w, x, y, z, vx, vy, vz, phi, theta, psi, p, q, r, T, M1, M2, M3):
    """The state's time derivative for vehicle row w (paper section 2.4)."""
    return derivatives(constants(w), x, y, z, vx, vy, vz, phi, theta, psi, p, q, r, T, M1, M2, M3)
