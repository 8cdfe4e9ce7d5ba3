"""The Quad(+) motor layout of paper Table 1, as data, and the allocation/mixing matrices derived from it.

    u = [T, M1, M2, M3] = A · [Ω1², Ω2², Ω3², Ω4²]

A rotor at angle ξ (from the nose, clockwise seen from above) sits at r = l·(cos ξ, sin ξ, 0) in the
body FRD frame and pushes along −z_b with kT·Ω², so its moment r × F is (−l·kT·sin ξ, l·kT·cos ξ, 0)·Ω².
Its reaction torque is O·kQ·Ω² about z_b (O = +1 counter-clockwise, −1 clockwise, seen from above).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Motor:
    number: int
    location: str
    spin: int  # O_i: +1 counter-clockwise, −1 clockwise (seen from above)
    angle_deg: float  # ξ_i: from the nose, clockwise seen from above


QUAD_PLUS: tuple[Motor, ...] = (
    Motor(1, "front", +1, 0.0),
    Motor(2, "left", -1, 270.0),
    Motor(3, "back", +1, 180.0),
    Motor(4, "right", -1, 90.0),
)
"""Paper Table 1."""


def _snap(x: float) -> float:
    # sin/cos of multiples of 90° are exact integers; floating point leaves 1e-16 residue.
    r = round(x)
    return float(r) if abs(x - r) < 1e-12 else x


def geometry_matrix(layout: tuple[Motor, ...] = QUAD_PLUS) -> np.ndarray:
    """A with kT = kQ = l = 1: rows T, M1, M2, M3; one column per motor."""
    cols = []
    for m in layout:
        xi = math.radians(m.angle_deg)
        cols.append([1.0, _snap(-math.sin(xi)), _snap(math.cos(xi)), float(m.spin)])
    return np.array(cols, dtype=float).T


def allocation_matrix(kt: float, kq: float, arm_length: float,
                      layout: tuple[Motor, ...] = QUAD_PLUS) -> np.ndarray:
    """A, mapping squared rotor speeds to [T, M1, M2, M3]."""
    scale = np.array([kt, arm_length * kt, arm_length * kt, kq])
    return scale[:, None] * geometry_matrix(layout)


def mixing_matrix(kt: float, kq: float, arm_length: float,
                  layout: tuple[Motor, ...] = QUAD_PLUS) -> np.ndarray:
    """A⁻¹, mapping [T, M1, M2, M3] to squared rotor speeds."""
    return np.linalg.inv(allocation_matrix(kt, kq, arm_length, layout))


GEOMETRY = geometry_matrix()
GEOMETRY_INV = np.vectorize(lambda x: round(x * 8) / 8 if abs(x * 8 - round(x * 8)) < 1e-12 else x)(
    np.linalg.inv(GEOMETRY)
)
"""Used by the kernel: A⁻¹ = G⁻¹ · diag(1/kT, 1/(l·kT), 1/(l·kT), 1/kQ), so per-vehicle kT, kQ, l
(a live parameter change, a Monte-Carlo draw) never need a matrix inverse in the step."""
