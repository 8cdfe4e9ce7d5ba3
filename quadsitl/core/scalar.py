"""Scalar helpers the compiled stages share: the yaw wrap and a clamp."""

from __future__ import annotations

import math

from numba import njit

_TWO_PI = 2.0 * math.pi


@njit(cache=True, inline="always")
def wrap_pi(a):
    """Wrap an angle to [−π, π) as Python's (a + π) % 2π − π."""
    return (a + math.pi) % _TWO_PI - math.pi


@njit(cache=True, inline="always")
def clamp(v, lo, hi):
    return min(max(v, lo), hi)
