"""Ground contact and the guard on a state that is no longer a number."""

from __future__ import annotations

import math

from numba import njit

from quadsitl.core.record import VZ, Z


@njit(cache=True, inline="always")
def finite(x):
    """Whether all twelve states are finite (one expression, no early exit: it vectorises)."""
    return (math.isfinite(x[0]) & math.isfinite(x[1]) & math.isfinite(x[2]) & math.isfinite(x[3])
            & math.isfinite(x[4]) & math.isfinite(x[5]) & math.isfinite(x[6]) & math.isfinite(x[7])
            & math.isfinite(x[8]) & math.isfinite(x[9]) & math.isfinite(x[10]) & math.isfinite(x[11]))


@njit(cache=True, inline="always")
def ground(x):
    """Ground contact: the vehicle rests on z = 0 (NED: z > 0 is below ground) instead of sinking.
    Returns the state after contact and whether the vehicle is landed (1.0) or not (0.0)."""
    if x[Z] >= 0.0 and x[VZ] >= 0.0:
        return (x[0], x[1], 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, x[8], 0.0, 0.0, 0.0), 1.0
    return x, 0.0
