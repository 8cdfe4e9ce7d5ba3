"""Body drag on the air-relative velocity, for the quaternion body (SIM_BODY 1): a force term of the
rigid body's derivatives, so that every RK4 stage sees it (docs/environment.md, "Drag").

In body axes (FRD), with u = R(q)ᵀ·(v − v_wind) the velocity through the air,

    F_i = −(c1_i·u_i + c2_i·|u_i|·u_i),   c_x = c_y = SIM_DRAG_*_XY,  c_z = SIM_DRAG_*_Z,

the linear term standing for the rotors' drag (blade flapping, induced drag: proportional to the
speed through the rotor disc) and the quadratic one for the frame's pressure drag (½ρ·Cd·A). The
Euler-angle body (SIM_BODY 0, the paper's) has no drag: its equations stay the paper's."""

from __future__ import annotations

from numba import njit

from quadsitl.core.record import K_DRAG_LIN_XY, K_DRAG_LIN_Z, K_DRAG_QUAD_XY, K_DRAG_QUAD_Z


@njit(cache=True, inline="always")
def coefficients(aux):
    """(c1_xy, c1_z, c2_xy, c2_z), from the auxiliary record aux (the quaternion body always has one)."""
    return aux[K_DRAG_LIN_XY], aux[K_DRAG_LIN_Z], aux[K_DRAG_QUAD_XY], aux[K_DRAG_QUAD_Z]


@njit(cache=True, inline="always")
def any_drag(c):
    return c[0] != 0.0 or c[1] != 0.0 or c[2] != 0.0 or c[3] != 0.0


@njit(cache=True, inline="always")
def _force(c1, c2, u):
    return -(c1 * u + c2 * abs(u) * u)


@njit(cache=True, inline="always")
def drag_accel(c, wind, inv_m, vx, vy, vz, qw, qx, qy, qz):
    """The drag's acceleration in NED, for velocity (vx, vy, vz), attitude q (body → NED) and the
    wind (the air's NED velocity)."""
    ux = vx - wind[0]
    uy = vy - wind[1]
    uz = vz - wind[2]
    r00 = 1.0 - 2.0 * (qy * qy + qz * qz)
    r01 = 2.0 * (qx * qy - qw * qz)
    r02 = 2.0 * (qx * qz + qw * qy)
    r10 = 2.0 * (qx * qy + qw * qz)
    r11 = 1.0 - 2.0 * (qx * qx + qz * qz)
    r12 = 2.0 * (qy * qz - qw * qx)
    r20 = 2.0 * (qx * qz - qw * qy)
    r21 = 2.0 * (qy * qz + qw * qx)
    r22 = 1.0 - 2.0 * (qx * qx + qy * qy)
    fx = _force(c[0], c[2], r00 * ux + r10 * uy + r20 * uz)
    fy = _force(c[0], c[2], r01 * ux + r11 * uy + r21 * uz)
    fz = _force(c[1], c[3], r02 * ux + r12 * uy + r22 * uz)
    return (inv_m * (r00 * fx + r01 * fy + r02 * fz), inv_m * (r10 * fx + r11 * fy + r12 * fz),
            inv_m * (r20 * fx + r21 * fy + r22 * fz))
