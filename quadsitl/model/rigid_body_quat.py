"""The rigid body at every attitude (SIM_BODY 1): paper section 2.4's forces and moments — thrust
along −z body, gravity, Euler's equations for the body rates with the same inertia terms — with
the attitude kept as a unit quaternion [w, x, y, z] rotating body (FRD) vectors into NED
(docs/conventions.md) instead of Euler angles. Its kinematics, q̇ = ½ q ⊗ (0, p, q, r), has no
tan θ or sec θ: no attitude is singular, and the vehicle flies through ±90° of pitch where the
Euler body (model/rigid_body.py) has to stop.

The same two integrators, explicit Euler and classic RK4 with the inputs held, step the thirteen
states (position, velocity, quaternion, rates). The exact flow keeps |q| = 1 and an integrator
does not, so the quaternion is renormalised after every step (as PX4's SIH and ArduPilot's SITL
renormalise theirs). This keeps RK4 fourth-order: the step's result is the exact solution's
(|q| = 1) plus O(dt⁵), so its norm is 1 + O(dt⁵) and dividing by it moves q by O(dt⁵) — the local
error keeps its order. Within the step the stages use q as it comes; R(q) below is the rotation
of a unit q, which the exact solution is, so the stages' error is the method's own.

With air (the realistic airframe's SIM_DRAG_*), the body drag on the air-relative velocity of
model/aerodynamics.py is a force of the derivatives, seen by every RK4 stage.

Every consumer of the state (controller, outer loop, telemetry) reads the twelve-state columns:
PHI, THETA, PSI are derived from the quaternion after each step (3-2-1, as core/attitude.py's
euler_from_quat). φ and θ are its principal values; ψ is kept continuous with the previous ψ
(the Euler body does not wrap it either), so heading does not jump by 2π at ±180°.
"""

from __future__ import annotations

import math

from numba import njit

from quadsitl.core.attitude import euler_from_quat_compiled, quat_from_euler_compiled
from quadsitl.core.record import PSI
from quadsitl.core.scalar import wrap_pi
from quadsitl.model import aerodynamics
from quadsitl.model.rigid_body import rate_derivatives


@njit(cache=True, inline="always")
def derivatives(body, vx, vy, vz, qw, qx, qy, qz, p, q, r, T, M1, M2, M3):
    """The time derivative of (x, y, z, vx, vy, vz, qw, qx, qy, qz, p, q, r) (the position does not
    enter it): section 2.4's translational and rotational dynamics, the quaternion kinematics."""
    inv_m = body[0]
    g = body[7]
    # Thrust −T along body z, in NED: the third column of R(q).
    ax = -inv_m * (2.0 * (qx * qz + qw * qy)) * T
    ay = -inv_m * (2.0 * (qy * qz - qw * qx)) * T
    az = -inv_m * (1.0 - 2.0 * (qx * qx + qy * qy)) * T + g
    # q̇ = ½ q ⊗ (0, ω), ω the body rates.
    dqw = 0.5 * (-qx * p - qy * q - qz * r)
    dqx = 0.5 * (qw * p + qy * r - qz * q)
    dqy = 0.5 * (qw * q + qz * p - qx * r)
    dqz = 0.5 * (qw * r + qx * q - qy * p)
    dp, dq, dr = rate_derivatives(body, p, q, r, M1, M2, M3)
    return vx, vy, vz, ax, ay, az, dqw, dqx, dqy, dqz, dp, dq, dr


@njit(cache=True, inline="always")
def _slope(body, s, u, air):
    """The derivatives of the thirteen states s; with air = (drag coefficients, wind) not None, the
    body drag of model/aerodynamics.py added to the translational ones (at every RK4 stage)."""
    d = derivatives(body, s[3], s[4], s[5], s[6], s[7], s[8], s[9], s[10], s[11], s[12],
                    u[0], u[1], u[2], u[3])
    if air is None:
        return d
    ax, ay, az = aerodynamics.drag_accel(air[0], air[1], body[0], s[3], s[4], s[5], s[6], s[7],
                                         s[8], s[9])
    return (d[0], d[1], d[2], d[3] + ax, d[4] + ay, d[5] + az, d[6], d[7], d[8], d[9], d[10], d[11],
            d[12])


@njit(cache=True, inline="always")
def _add(s, h, k):
    """s + h·k for the thirteen states."""
    return (s[0] + h * k[0], s[1] + h * k[1], s[2] + h * k[2], s[3] + h * k[3], s[4] + h * k[4],
            s[5] + h * k[5], s[6] + h * k[6], s[7] + h * k[7], s[8] + h * k[8], s[9] + h * k[9],
            s[10] + h * k[10], s[11] + h * k[11], s[12] + h * k[12])


@njit(cache=True, inline="always")
def _rk4_slope(k1, k2, k3, k4):
    """k1 + 2·k2 + 2·k3 + k4, state by state."""
    return (k1[0] + 2.0 * k2[0] + 2.0 * k3[0] + k4[0], k1[1] + 2.0 * k2[1] + 2.0 * k3[1] + k4[1],
            k1[2] + 2.0 * k2[2] + 2.0 * k3[2] + k4[2], k1[3] + 2.0 * k2[3] + 2.0 * k3[3] + k4[3],
            k1[4] + 2.0 * k2[4] + 2.0 * k3[4] + k4[4], k1[5] + 2.0 * k2[5] + 2.0 * k3[5] + k4[5],
            k1[6] + 2.0 * k2[6] + 2.0 * k3[6] + k4[6], k1[7] + 2.0 * k2[7] + 2.0 * k3[7] + k4[7],
            k1[8] + 2.0 * k2[8] + 2.0 * k3[8] + k4[8], k1[9] + 2.0 * k2[9] + 2.0 * k3[9] + k4[9],
            k1[10] + 2.0 * k2[10] + 2.0 * k3[10] + k4[10],
            k1[11] + 2.0 * k2[11] + 2.0 * k3[11] + k4[11],
            k1[12] + 2.0 * k2[12] + 2.0 * k3[12] + k4[12])


@njit(cache=True, inline="always")
def _thirteen(x, qa):
    return (x[0], x[1], x[2], x[3], x[4], x[5], qa[0], qa[1], qa[2], qa[3], x[9], x[10], x[11])


@njit(cache=True, inline="always")
def _twelve(psi_before, s):
    """The twelve-state tuple and the unit quaternion after a step of the thirteen states s:
    the quaternion renormalised, the Euler angles derived from it, ψ continuous with psi_before."""
    n2 = s[6] * s[6] + s[7] * s[7] + s[8] * s[8] + s[9] * s[9]
    k = 1.0 / math.sqrt(n2) if n2 > 0.0 else math.nan  # no attitude at all: a non-finite stop
    qa = (s[6] * k, s[7] * k, s[8] * k, s[9] * k)
    phi, theta, psi = euler_from_quat_compiled(qa[0], qa[1], qa[2], qa[3])
    psi = psi_before + wrap_pi(psi - psi_before)
    return (s[0], s[1], s[2], s[3], s[4], s[5], phi, theta, psi, s[10], s[11], s[12]), qa


# Called, not inlined: inlined, this stage's code was compiled into every copy of the tick's loop
# (the kernel's entry points each hold two), which made the first start's compilation ≈ 10× longer;
# the call costs a few ns on vehicles that run this stage.
@njit(cache=True)
def euler_step(body, dt, x, qa, u, air=None):
    """One explicit-Euler step from the twelve states x (their φ, θ, ψ unread) and the quaternion qa
    with inputs u held: the new twelve states and quaternion. air: (drag coefficients, wind), or
    None for the drag-free body."""
    s = _thirteen(x, qa)
    return _twelve(x[PSI], _add(s, dt, _slope(body, s, u, air)))


# Called, not inlined: inlined, this stage's code was compiled into every copy of the tick's loop
# (the kernel's entry points each hold two), which made the first start's compilation ≈ 10× longer;
# the call costs a few ns on vehicles that run this stage.
@njit(cache=True)
def rk4_step(body, dt, x, qa, u, air=None):
    """One classic RK4 step, as euler_step."""
    s = _thirteen(x, qa)
    h = 0.5 * dt
    k1 = _slope(body, s, u, air)
    k2 = _slope(body, _add(s, h, k1), u, air)
    k3 = _slope(body, _add(s, h, k2), u, air)
    k4 = _slope(body, _add(s, dt, k3), u, air)
    return _twelve(x[PSI], _add(s, dt / 6.0, _rk4_slope(k1, k2, k3, k4)))


@njit(cache=True, inline="always")
def after_contact(x, landed, qa):
    """The quaternion of the state contact left: on the ground contact levels the attitude (roll
    and pitch zeroed, heading kept), in flight it is the step's."""
    if landed != 0.0:
        return quat_from_euler_compiled(x[6], x[7], x[8])
    return qa
