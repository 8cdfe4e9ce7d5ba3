"""The geometric controllers (ATT_CTRL 1 and 2): Lee, Leok and McClamroch, "Geometric tracking
control of a quadrotor UAV on SE(3)", CDC 2010.

ATT_CTRL 1, the attitude law on SO(3):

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
attitude laws alone. The moments are limited as the PID's (ATT_M_MAX, ATT_MZ_MAX).

ATT_CTRL 2, the SE(3) form, with a horizontal position or velocity target (the outer loop's): the
desired force F = m·g·e3 − m·a_d, a_d the desired acceleration — horizontally the outer loop's
(its cascaded P–PI on position and velocity is Lee's −k_x e_x − k_v e_v + m ẍ_d with
k_x = m·MPC_XY_P·MPC_XY_VEL_P, k_v = m·MPC_XY_VEL_P, plus the velocity integral), vertically the ż loop's (F·e3 is
paper_pid.vertical's m·g − PID) — gives the thrust f = F·R e3, projected on the body's actual z
axis, and the desired attitude: b3_d = F/‖F‖ (tilted at most MPC_TILTMAX_AIR, the outer loop's
envelope, keeping F's vertical component: PX4's ControlMath::limitTilt) and the heading ψ_d, as PX4's
ControlMath::bodyzToAttitude builds it (b1_d orthogonal to b3_d and to the heading's normal
(−sin ψ_d, cos ψ_d, 0)), so that R_d's 3-2-1 yaw is ψ_d exactly and R_d is written back as the
row's (C_PHI, C_THETA, C_PSI). Ω_d = 0 (Lee's Ω_d, Ω̇_d are derivatives of b3_d, which need the
target's jerk; PX4 feeds none either). The moments are the SO(3) law's. Without a horizontal
target there is no desired acceleration, and ATT_CTRL 2 flies as ATT_CTRL 1."""

from __future__ import annotations

import math

from numba import njit

from quadsitl.control.paper_pid import vertical
from quadsitl.core.attitude import euler_from_quat_compiled, quat_from_euler_compiled
from quadsitl.core.record import (
    C_Q, C_R, C_THRUST, EO_QW, G_GEO_KR, G_GEO_KW, K_IXX, K_IYY, K_IZZ, K_MASS, MODE_COLLECTIVE,
    MODE_RATES, O_TILT_MAX, P, PHI, PSI, Q, R, THETA, VZ,
)
from quadsitl.core.scalar import clamp, wrap_pi
from quadsitl.core.trig import sincos

SO3, SE3 = 1, 2  # ATT_CTRL's geometric values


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
def attitude(x, qa, quat, aux, filtered):
    """The attitude the controller acts on, as a quaternion: the filter's own estimate (filtered:
    the vehicle flies on it; the EKF's nominal state is a quaternion, carried to now), the
    quaternion body's own (quat), or the one of the Euler angles x (the Euler body keeps none)."""
    if filtered:
        return (aux[EO_QW], aux[EO_QW + 1], aux[EO_QW + 2], aux[EO_QW + 3])
    if quat:
        return qa
    return quat_from_euler_compiled(x[PHI], x[THETA], x[PSI])


@njit(cache=True, inline="always")
def _law(w, mmax, mzmax, x, q, qd, omega_d):
    """The SO(3) law's moments (limited) and its −k_R e_R, −k_Ω e_Ω terms, at attitude q, rates x's,
    towards qd, Ω_d."""
    omega = (x[P], x[Q], x[R])
    e_r, e_w, wd = errors(rotation(q), rotation(qd), omega, omega_d)
    m, tp, td = moments(w[G_GEO_KR], w[G_GEO_KW], (w[K_IXX], w[K_IYY], w[K_IZZ]), omega, e_r, e_w, wd)
    return (clamp(m[0], -mmax, mmax), clamp(m[1], -mmax, mmax), clamp(m[2], -mzmax, mzmax)), tp, td


@njit(cache=True, inline="always")
def _result(thrust, m, tp, td, v, cmd):
    """control's results from the law's moments and terms and the vertical channel's v."""
    terms = (tp[0], 0.0, td[0], tp[1], 0.0, td[1], tp[2], 0.0, td[2], v[3], v[4], v[5])
    mem = (0.0, 0.0, 0.0, v[1], 0.0, 0.0, 0.0, v[2])
    return thrust, m[0], m[1], m[2], terms, mem, cmd


@njit(cache=True, inline="always")
def thrust_direction(fx, fy, fz, tilt_max):
    """b3_d = F/‖F‖ with its angle from e3 at most tilt_max (PX4's limitTilt), and the force along
    it: F itself within the limit; at the limit the force of F's vertical component (none if F
    points at or above the horizon: the rotors cannot pull down)."""
    n = math.sqrt(fx * fx + fy * fy + fz * fz)
    if n == 0.0:
        return (0.0, 0.0, 1.0), (0.0, 0.0, 0.0)
    b = (fx / n, fy / n, fz / n)
    if math.acos(min(b[2], 1.0)) <= tilt_max:
        return b, (fx, fy, fz)
    h = math.sqrt(b[0] * b[0] + b[1] * b[1])
    rx, ry = (b[0] / h, b[1] / h) if h > 0.0 else (1.0, 0.0)
    st, ct = sincos(tilt_max)
    b = (st * rx, st * ry, ct)
    k = max(fz, 0.0) / ct
    return b, (k * b[0], k * b[1], k * b[2])


@njit(cache=True, inline="always")
def euler_of_thrust_direction(b, psi):
    """(φ, θ) of the attitude with body z along b and 3-2-1 yaw ψ: b in the heading frame is
    (cos φ sin θ, −sin φ, cos φ cos θ) (PX4's bodyzToAttitude builds the same R_d)."""
    sp, cp = sincos(psi)
    fwd = cp * b[0] + sp * b[1]
    right = -sp * b[0] + cp * b[1]
    return -math.asin(clamp(right, -1.0, 1.0)), math.atan2(fwd, b[2])


# Called, not inlined: inlined, this stage's code was compiled into every copy of the tick's loop
# (the kernel's entry points each hold two), which made the first start's compilation ≈ 10× longer;
# the call costs a few ns on vehicles that run this stage.
@njit(cache=True)
def control(w, dt, mode, mmax, mzmax, gains, mg, x, q, mem, cmd, grounded):
    """The SO(3) law for row w in its mode, on the estimate x and its attitude q; the same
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
    m, tp, td = _law(w, mmax, mzmax, x, q, qd, omega_d)
    v = vertical(gains[9], gains[10], gains[11], dt, mg, mode & MODE_COLLECTIVE, w[C_THRUST], x[VZ],
                 c_zdot, mem[3], mem[7], grounded)
    return _result(v[0], m, tp, td, v, cmd)


# Called, not inlined, as control.
@njit(cache=True)
def control_se3(w, dt, mode, mmax, mzmax, gains, mg, x, q, mem, cmd, grounded, acc):
    """The SE(3) form for row w (module docstring), with the outer loop's desired horizontal
    acceleration acc = (north, east); arguments and results otherwise control's. The row's
    (C_PHI, C_THETA) become R_d's."""
    c_phi, c_theta, c_psi, c_p, c_zdot = cmd
    v = vertical(gains[9], gains[10], gains[11], dt, mg, mode & MODE_COLLECTIVE, w[C_THRUST], x[VZ],
                 c_zdot, mem[3], mem[7], grounded)
    m = w[K_MASS]
    b, f = thrust_direction(-m * acc[0], -m * acc[1], v[0], w[O_TILT_MAX])
    c_phi, c_theta = euler_of_thrust_direction(b, c_psi)
    cmd = (c_phi, c_theta, c_psi, c_p, c_zdot)
    r = rotation(q)
    thrust = f[0] * r[2] + f[1] * r[5] + f[2] * r[8]  # F·R e3
    moments_, tp, td = _law(w, mmax, mzmax, x, q, quat_from_euler_compiled(c_phi, c_theta, c_psi),
                            (0.0, 0.0, 0.0))
    return _result(thrust, moments_, tp, td, v, cmd)
