"""Compiled quaternion algebra for the sensors and the filter: unit quaternions [w, x, y, z] rotating
body (FRD) vectors into NED (docs/conventions.md), as 4-tuples; vectors as 3-tuples.

The IMU model takes the rotation of a step as q0⁻¹ ⊗ q1 (`log`) and the filter turns it back into a
rotation (`exp`): the two are inverse to rounding, so a filter fed perfect sensors flies the same
attitude as the body (docs/estimation.md)."""

from __future__ import annotations

import math

from numba import njit


@njit(cache=True, inline="always")
def mul(a, b):
    """a ⊗ b (Hamilton product)."""
    return (a[0] * b[0] - a[1] * b[1] - a[2] * b[2] - a[3] * b[3],
            a[0] * b[1] + a[1] * b[0] + a[2] * b[3] - a[3] * b[2],
            a[0] * b[2] - a[1] * b[3] + a[2] * b[0] + a[3] * b[1],
            a[0] * b[3] + a[1] * b[2] - a[2] * b[1] + a[3] * b[0])


@njit(cache=True, inline="always")
def conj(a):
    return (a[0], -a[1], -a[2], -a[3])


@njit(cache=True, inline="always")
def normalised(a):
    k = 1.0 / math.sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2] + a[3] * a[3])
    return (a[0] * k, a[1] * k, a[2] * k, a[3] * k)


@njit(cache=True, inline="always")
def exp(vx, vy, vz):
    """The unit quaternion of the rotation vector v (axis · angle, rad)."""
    angle = math.sqrt(vx * vx + vy * vy + vz * vz)
    if angle < 1e-12:
        return normalised((1.0, 0.5 * vx, 0.5 * vy, 0.5 * vz))
    s = math.sin(0.5 * angle) / angle
    return (math.cos(0.5 * angle), vx * s, vy * s, vz * s)


@njit(cache=True, inline="always")
def log(a):
    """The rotation vector of the unit quaternion a (the shorter way round)."""
    w = a[0]
    sign = 1.0 if w >= 0.0 else -1.0
    n = math.sqrt(a[1] * a[1] + a[2] * a[2] + a[3] * a[3])
    if n < 1e-12:
        return (2.0 * sign * a[1], 2.0 * sign * a[2], 2.0 * sign * a[3])
    k = 2.0 * math.atan2(n, abs(w)) / n * sign
    return (a[1] * k, a[2] * k, a[3] * k)


@njit(cache=True, inline="always")
def matrix(a):
    """R(a), row-major 9-tuple: R · v_body = v_ned."""
    w, x, y, z = a[0], a[1], a[2], a[3]
    return (1.0 - 2.0 * (y * y + z * z), 2.0 * (x * y - w * z), 2.0 * (x * z + w * y),
            2.0 * (x * y + w * z), 1.0 - 2.0 * (x * x + z * z), 2.0 * (y * z - w * x),
            2.0 * (x * z - w * y), 2.0 * (y * z + w * x), 1.0 - 2.0 * (x * x + y * y))


@njit(cache=True, inline="always")
def rotate(m, vx, vy, vz):
    """m · v for a row-major 9-tuple m."""
    return (m[0] * vx + m[1] * vy + m[2] * vz, m[3] * vx + m[4] * vy + m[5] * vz,
            m[6] * vx + m[7] * vy + m[8] * vz)


@njit(cache=True, inline="always")
def rotate_t(m, vx, vy, vz):
    """mᵀ · v for a row-major 9-tuple m."""
    return (m[0] * vx + m[3] * vy + m[6] * vz, m[1] * vx + m[4] * vy + m[7] * vz,
            m[2] * vx + m[5] * vy + m[8] * vz)
