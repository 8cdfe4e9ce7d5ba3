"""Attitude conversions and the drawn Quad(+) airframe, for the views (no rerun, no matplotlib here).

Angles follow docs/conventions.md: Euler 3-2-1 (ψ, then θ, then φ); quaternions in MAVLink order
[w, x, y, z], rotating body-frame (FRD) vectors into NED.
"""

from __future__ import annotations

import math

import numpy as np

from quadsitl.core.airframe import QUAD_PLUS, Motor


def euler_to_quat(phi, theta, psi) -> np.ndarray:
    """Euler 3-2-1 angles (rad, scalars or arrays of one shape) → quaternions [..., (w, x, y, z)]."""
    hr, hp, hy = (np.asarray(a, dtype=float) / 2.0 for a in (phi, theta, psi))
    cr, sr, cp, sp, cy, sy = np.cos(hr), np.sin(hr), np.cos(hp), np.sin(hp), np.cos(hy), np.sin(hy)
    return np.stack(
        [
            cr * cp * cy + sr * sp * sy,
            sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy,
        ],
        axis=-1,
    )


def quat_to_euler(q) -> np.ndarray:
    """Quaternions [..., (w, x, y, z)] (normalised here) → Euler 3-2-1 [..., (phi, theta, psi)] in rad."""
    q = np.asarray(q, dtype=float)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    phi = np.arctan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    theta = np.arcsin(np.clip(2.0 * (w * y - z * x), -1.0, 1.0))
    psi = np.arctan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    return np.stack([phi, theta, psi], axis=-1)


def wxyz_to_xyzw(q) -> np.ndarray:
    """MAVLink order → rerun's order (rerun's Quaternion is x, y, z, w)."""
    q = np.asarray(q, dtype=float)
    return np.concatenate([q[..., 1:], q[..., :1]], axis=-1)


def rotor_positions(arm_length_m: float, layout: tuple[Motor, ...] = QUAD_PLUS) -> np.ndarray:
    """(n, 3) rotor hubs in the body FRD frame: l·(cos ξ, sin ξ, 0), ξ from the nose clockwise."""
    out = []
    for m in layout:
        xi = math.radians(m.angle_deg)
        out.append([arm_length_m * round(math.cos(xi), 12), arm_length_m * round(math.sin(xi), 12), 0.0])
    return np.array(out)


# Colours by spin direction seen from above (counter-clockwise / clockwise).
SPIN_COLORS = {+1: (40, 120, 255), -1: (255, 140, 0)}
SPIN_NAMES = {+1: "CCW", -1: "CW"}


def rotor_labels(layout: tuple[Motor, ...] = QUAD_PLUS) -> list[str]:
    return [f"{m.number} {m.location} {SPIN_NAMES[m.spin]}" for m in layout]


def rotor_colors(layout: tuple[Motor, ...] = QUAD_PLUS) -> list[tuple[int, int, int]]:
    return [SPIN_COLORS[m.spin] for m in layout]
