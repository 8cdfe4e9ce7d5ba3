"""The outer loop: position and velocity targets → attitude and ż references (a cascaded P–PI loop,
small-angle; the velocity integral holds position against wind and drag), for Hold, takeoff,
landing, RTL and position/velocity setpoints. The paper leaves it to "a complete flight-control
system"; the gains are ours (MPC_* parameters)."""

from __future__ import annotations

import math

from numba import njit

from quadsitl.core.record import (
    C_VX, C_VY, C_VZ, C_X, C_Y, C_Z, K_G, MODE_POS_XY, MODE_POS_Z, MODE_VEL_XY, MODE_VEL_Z,
    O_TILT_MAX, O_XY_P, O_XY_VEL_I, O_XY_VEL_MAX, O_XY_VEL_P, O_Z_P, O_ZVEL_DN, O_ZVEL_UP,
)
from quadsitl.core.scalar import clamp
from quadsitl.core.trig import sincos


@njit(cache=True, inline="always")
def _integral(i, e, dt, k, limit, hold):
    """The velocity error's integral after this tick: held at zero while hold (on the ground),
    clamped so that its acceleration k·i stays within the tilt's (anti-windup)."""
    if hold or k == 0.0:
        return 0.0
    return clamp(i + e * dt, -limit / k, limit / k)


@njit(cache=True, inline="always")
def references(w, mode, x, y, z, vx, vy, psi, c_phi, c_theta, c_p, c_zdot, ivx=0.0, ivy=0.0,
               dt=0.0, hold=True):
    """Position/velocity targets → attitude and ż references (a cascaded P–PI loop, small-angle).
    ivx, ivy: the horizontal velocity errors' integrals (MPC_XY_VEL_I_ACC's), dt the tick, hold
    (on the ground) keeps them at zero. Returns the references (c_phi, c_theta, c_p, c_zdot) as they
    are after this tick's update, the integrals, and the desired horizontal acceleration (north,
    east; the SE(3) form's, control/geometric.py; 0 without a horizontal target)."""
    ax = ay = 0.0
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
        tilt = w[O_TILT_MAX]
        g = w[K_G]
        ki = w[O_XY_VEL_I]
        ivx = _integral(ivx, vxs - vx, dt, ki, g * math.tan(tilt), hold)
        ivy = _integral(ivy, vys - vy, dt, ki, g * math.tan(tilt), hold)
        ax = w[O_XY_VEL_P] * (vxs - vx)
        ay = w[O_XY_VEL_P] * (vys - vy)
        if ki != 0.0:  # (not even + 0.0 without it: a P-only loop's every bit stays as it was)
            ax += ki * ivx
            ay += ki * ivy
        # Rotate into the heading frame; ẍ ≈ −g·θ and ÿ ≈ g·φ near hover (section 2.4 linearised).
        sps, cps = sincos(psi)
        a_fwd = cps * ax + sps * ay
        a_right = -sps * ax + cps * ay
        c_theta = clamp(-math.atan(a_fwd / g), -tilt, tilt)
        c_phi = clamp(math.atan(a_right / g), -tilt, tilt)
        c_p = 0.0
    if mode & MODE_POS_Z:
        zd = w[O_Z_P] * (w[C_Z] - z)
        if mode & MODE_VEL_Z:
            zd += w[C_VZ]
        c_zdot = clamp(zd, -w[O_ZVEL_UP], w[O_ZVEL_DN])
    elif mode & MODE_VEL_Z:
        c_zdot = clamp(w[C_VZ], -w[O_ZVEL_UP], w[O_ZVEL_DN])
    else:
        ivx = ivy = 0.0
    return c_phi, c_theta, c_p, c_zdot, ivx, ivy, ax, ay
