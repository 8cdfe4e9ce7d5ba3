"""Euler 3-2-1 angles ↔ quaternions [w, x, y, z] rotating body (FRD) vectors into NED (docs/conventions.md).

The one scalar conversion used by the simulator (setpoints in, telemetry out) and by the mission
client (setpoints out); `quadsitl.viz.geometry` has the array form for recordings.
"""

from __future__ import annotations

import math

from numba import njit


def euler_from_quat(w: float, x: float, y: float, z: float) -> tuple[float, float, float]:
    """3-2-1 (ZYX) Euler angles of a unit quaternion rotating body vectors into NED."""
    phi = math.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    theta = math.asin(max(-1.0, min(1.0, 2.0 * (w * y - z * x))))
    psi = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    return phi, theta, psi


def quat_from_euler(phi: float, theta: float, psi: float) -> tuple[float, float, float, float]:
    cr, sr = math.cos(phi / 2), math.sin(phi / 2)
    cp, sp = math.cos(theta / 2), math.sin(theta / 2)
    cy, sy = math.cos(psi / 2), math.sin(psi / 2)
    return (cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy)


# The same functions compiled, for compiled loops (telemetry, the quaternion body's Euler angles):
# the same libm calls and the same operation order, so the same bits for finite values (with NaN
# operands the sign of a NaN result may differ: the compiler may swap the operands of a product or
# sum).
quat_from_euler_compiled = njit(cache=True, inline="always")(quat_from_euler)
euler_from_quat_compiled = njit(cache=True, inline="always")(euler_from_quat)
