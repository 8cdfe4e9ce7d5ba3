"""The geometric attitude controller on SO(3) (ATT_CTRL 1): Lee, Leok and McClamroch, "Geometric
tracking control of a quadrotor UAV on SE(3)", CDC 2010, its attitude law:

    e_R = ½ vee(R_dᵀR − RᵀR_d),   e_Ω = Ω − RᵀR_d Ω_d,
    M   = −k_R e_R − k_Ω e_Ω + Ω × JΩ − J(Ω̂ RᵀR_d Ω_d − RᵀR_d Ω̇_d),

with R the attitude (body FRD → NED), Ω the body rates, J = diag(Ixx, Iyy, Izz). The errors live on
the rotation group itself: no Euler angle enters, so the law holds at every attitude, and with it
the closed loop is J ė_Ω = −k_R e_R − k_Ω e_Ω while Ω_d is constant, as it is between setpoints
(tests/test_geometric.py checks the Lyapunov function of the theorem on the simulated vehicle).

It is driven by the row's commands, as the PID: R_d from (C_PHI, C_THETA, C_PSI) (what
SET_ATTITUDE_TARGET's quaternion and the outer loop write), Ω_d = (C_P, C_Q, C_R) (the setpoint's
body rates). MAVLink carries no angular acceleration, so Ω̇_d = 0: a finite difference of the
piecewise-constant setpoints would be an impulse at each new one. With a rate-only setpoint
(MODE_RATES) R_d moves along Ṙ_d = R_d Ω̂_d, integrated exactly over the tick (Ω_d is constant
within it), so it flips through ±90° of pitch where the PID's Euler-rate integration is singular;
the reference is kept as the row's Euler angles, which any attitude has.

The vertical channel is the PID's (paper_pid.vertical): T = m·g − PID(ż error), or the collective
thrust command, applied along body z as the PID applies it, without dividing by the tilt. Both
controllers thus share every input but the three moments, and a comparison of the two measures the
attitude laws alone. The moments are limited as the PID's (ATT_M_MAX, ATT_MZ_MAX)."""

from __future__ import annotations

import math

from numba import njit

from quadsitl.control.paper_pid import vertical
from quadsitl.core.attitude import euler_from_quat_compiled, quat_from_euler_compiled
from quadsitl.core.record import (
    C_Q, C_R, C_THRUST, G_GEO_KR, G_GEO_KW, K_IXX, K_IYY, K_IZZ, MODE_COLLECTIVE, MODE_RATES, P, PHI,
    PSI, Q, R, THETA, VZ,
)
from quadsitl.core.scalar import clamp, wrap_pi


@njit(cache=True, inline="always")
def rotation(q):
    """R(q), row by row, of a unit quaternion [w, x, y, z] rotating body vectors into NED."""
    w, x, y, z = q
    return (1.0 - 2.0 * (y * y + z * z), 2.0 * (x * y - w * z), 2.0 * (x * z + w * y),
            2.0 * (x * y + w * z), 1.0 - 2.0 * (x * x + z * z), 2.0 * (y * z - w * x),
            2.0 * (x * z - w * y), 2.0 * (y * z + w * x), 1.0 - 2.0 * (x * x + y * y))


@njit(cache=True, inline="always")
def _col_dot(a, b, i, j):
    """Column i of a · column j of b (3 × 3 matrices row by row): the kernel allocates nothing."""
    return a[i] * b[j] + a[3 + i] * b[3 + j] + a[6 + i] * b[6 + j]


@njit(cache=True, inline="always")
def relative(r, rd):
    """E = RᵀR_d, row by row, of two rotations given row by row: E_ij = Σ_k R_ki·R_d,kj."""
    return (_col_dot(r, rd, 0, 0), _col_dot(r, rd, 0, 1), _col_dot(r, rd, 0, 2),
            _col_dot(r, rd, 1, 0), _col_dot(r, rd, 1, 1), _col_dot(r, rd, 1, 2),
            _col_dot(r, rd, 2, 0), _col_dot(r, rd, 2, 1), _col_dot(r, rd, 2, 2))


@njit(cache=True, inline="always")
def errors(r, rd, omega, omega_d):
    """e_R = ½ vee(R_dᵀR − RᵀR_d), e_Ω = Ω − RᵀR_d Ω_d, and RᵀR_d Ω_d (the desired rates in the
    body frame). R_dᵀR − RᵀR_d is Eᵀ − E for E = RᵀR_d; vee of a skew matrix S is (S₃₂, S₁₃, S₂₁)."""
    e = relative(r, rd)
    e_r = (0.5 * (e[5] - e[7]), 0.5 * (e[6] - e[2]), 0.5 * (e[1] - e[3]))
    wd = (e[0] * omega_d[0] + e[1] * omega_d[1] + e[2] * omega_d[2],
          e[3] * omega_d[0] + e[4] * omega_d[1] + e[5] * omega_d[2],
          e[6] * omega_d[0] + e[7] * omega_d[1] + e[8] * omega_d[2])
    e_w = (omega[0] - wd[0], omega[1] - wd[1], omega[2] - wd[2])
    return e_r, e_w, wd


@njit(cache=True, inline="always")
def _cross(a, b):
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


@njit(cache=True, inline="always")
def moments(kr, kw, j, omega, e_r, e_w, wd):
    """M = −k_R e_R − k_Ω e_Ω + Ω × JΩ − J(Ω × RᵀR_dΩ_d) (Ω̇_d = 0), and the −k_R e_R, −k_Ω e_Ω
    terms. j: (Ixx, Iyy, Izz)."""
    jw = (j[0] * omega[0], j[1] * omega[1], j[2] * omega[2])
    gyro = _cross(omega, jw)
    ff = _cross(omega, wd)
    tp = (-kr * e_r[0], -kr * e_r[1], -kr * e_r[2])
    td = (-kw * e_w[0], -kw * e_w[1], -kw * e_w[2])
    m = (tp[0] + td[0] + gyro[0] - j[0] * ff[0], tp[1] + td[1] + gyro[1] - j[1] * ff[1],
         tp[2] + td[2] + gyro[2] - j[2] * ff[2])
    return m, tp, td


@njit(cache=True, inline="always")
def _rotate_by_rates(qd, wx, wy, wz, dt):
    """q_d ⊗ exp(½ Ω_d dt): the reference after a tick of Ṙ_d = R_d Ω̂_d at constant Ω_d."""
    n = math.sqrt(wx * wx + wy * wy + wz * wz)
    if n == 0.0:
        return qd
    h = 0.5 * n * dt
    c = math.cos(h)
    s = math.sin(h) / n
    a, b, cc, d = c, s * wx, s * wy, s * wz
    w, x, y, z = qd
    return (w * a - x * b - y * cc - z * d, w * b + x * a + y * d - z * cc,
            w * cc - x * d + y * a + z * b, w * d + x * cc - y * b + z * a)


@njit(cache=True, inline="always")
def attitude(x, qa, quat):
    """The attitude the controller acts on, as a quaternion: the quaternion body's own (quat), or
    the one of the estimate's Euler angles (the Euler body does not keep a quaternion)."""
    if quat:
        return qa
    return quat_from_euler_compiled(x[PHI], x[THETA], x[PSI])


# Called, not inlined: inlined, this stage's code was compiled into every copy of the tick's loop
# (the kernel's entry points each hold two), which made the first start's compilation ≈ 10× longer;
# the call costs a few ns on vehicles that run this stage.
@njit(cache=True)
def control(w, dt, mode, mmax, mzmax, gains, mg, x, q, mem, cmd, grounded):
    """The geometric law for row w in its mode, on the estimate x and its attitude q; the same
    arguments and results as paper_pid.control (gains: the PID's, of which the ż loop's are read).
    The PID's attitude memory is kept at zero; the P and D slots of its terms hold −k_R e_R and
    −k_Ω e_Ω."""
    c_phi, c_theta, c_psi, c_p, c_zdot = cmd
    qd = quat_from_euler_compiled(c_phi, c_theta, c_psi)
    omega_d = (c_p, w[C_Q], w[C_R])
    if mode & MODE_RATES:
        qd = _rotate_by_rates(qd, omega_d[0], omega_d[1], omega_d[2], dt)
        c_phi, c_theta, c_psi = euler_from_quat_compiled(qd[0], qd[1], qd[2], qd[3])
        c_psi = wrap_pi(c_psi)
        cmd = (c_phi, c_theta, c_psi, c_p, c_zdot)
    omega = (x[P], x[Q], x[R])
    e_r, e_w, wd = errors(rotation(q), rotation(qd), omega, omega_d)
    m, tp, td = moments(w[G_GEO_KR], w[G_GEO_KW], (w[K_IXX], w[K_IYY], w[K_IZZ]), omega, e_r, e_w, wd)
    thrust, i_zvel, e_zvel, tp_z, ti_z, td_z = vertical(
        gains[9], gains[10], gains[11], dt, mg, mode & MODE_COLLECTIVE, w[C_THRUST], x[VZ], c_zdot,
        mem[3], mem[7], grounded)
    terms = (tp[0], 0.0, td[0], tp[1], 0.0, td[1], tp[2], 0.0, td[2], tp_z, ti_z, td_z)
    mem = (0.0, 0.0, 0.0, i_zvel, 0.0, 0.0, 0.0, e_zvel)
    return (thrust, clamp(m[0], -mmax, mmax), clamp(m[1], -mmax, mmax), clamp(m[2], -mzmax, mzmax),
            terms, mem, cmd)
