"""Scalar helpers the compiled stages share: the yaw wrap and a clamp."""

from __future__ import annotations

import math

from numba import njit

_TWO_PI = 2.0 * math.pi


@njit(cache=True, inline="always")
def wrap_pi(a):
    """Wrap an angle to [−π, π) as Python's (a + π) % 2π − π, bit for bit.

    Within one turn of the range, which is every angle a tick wraps, Python's float % is exact
    without its fmod: v % 2π is v for 0 < v < 2π, v + 2π for −2π < v < 0 (fmod gives v, and the
    sign fix adds 2π) and +0 for ±0. Only the rest pays the libm call: the PID wraps twice a tick,
    and the two fmod calls were ≈ 16 of the ≈ 52 ns of the paper's vehicle-step."""
    v = a + math.pi
    if 0.0 < v < _TWO_PI:
        m = v
    elif -_TWO_PI < v < 0.0:
        m = v + _TWO_PI
    elif v == 0.0:
        m = 0.0
    else:
        m = v % _TWO_PI
    return m - math.pi


@njit(cache=True, inline="always")
def clamp(v, lo, hi):
    return min(max(v, lo), hi)
