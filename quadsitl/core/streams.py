"""Random numbers for the stages, counter-based: a draw is a pure function of (key, counter).

A stage that needs noise (a sensor, a gust) asks for draw number `counter` of its own stream, the
stream being keyed by (seed, vehicle, stage). Nothing is carried from one draw to the next, so what
a vehicle draws does not depend on how many vehicles are flown, in which order, in which process,
or on which other stages draw too: the same seed gives the same flight, vehicle by vehicle.

The mixing function is SplitMix64's finaliser (Steele, Lea and Flood, OOPSLA 2014), which passes
BigCrush when fed a counter; a key is the mix of the seed, the vehicle and the stage, and a draw
the mix of the key and the counter. Uniforms take the top 53 bits; normals come from two uniforms
by Box–Muller. Stage numbers are derived from the stage's name (`stage_id`), so no registry is kept.
"""

from __future__ import annotations

import math
import zlib

import numpy as np
from numba import njit

_GOLDEN = np.uint64(0x9E3779B97F4A7C15)
_M1 = np.uint64(0xBF58476D1CE4E5B9)
_M2 = np.uint64(0x94D049BB133111EB)
_S30, _S27, _S31, _S11 = np.uint64(30), np.uint64(27), np.uint64(31), np.uint64(11)
_TO_UNIT = 2.0 ** -53


def stage_id(name: str) -> int:
    """A stage's stream number, from its name (stable across versions and machines)."""
    return zlib.crc32(name.encode())


@njit(cache=True, inline="always")
def _mix(z):
    z = (z ^ (z >> _S30)) * _M1
    z = (z ^ (z >> _S27)) * _M2
    return z ^ (z >> _S31)


@njit(cache=True)
def key(seed, vehicle, stage):
    """The stream of one stage of one vehicle under one seed (all whole numbers ≥ 0)."""
    k = _mix(np.uint64(seed) * _GOLDEN + np.uint64(1))
    k = _mix(k ^ (np.uint64(vehicle) * _GOLDEN + np.uint64(2)))
    return _mix(k ^ (np.uint64(stage) * _GOLDEN + np.uint64(3)))


@njit(cache=True, inline="always")
def uniform(k, counter):
    """Draw `counter` of stream k, uniform on (0, 1): never exactly 0 or 1."""
    bits = _mix(k ^ (np.uint64(counter) * _GOLDEN))
    return (float(bits >> _S11) + 0.5) * _TO_UNIT


@njit(cache=True, inline="always")
def normal(k, counter):
    """Draw `counter` of stream k, standard normal (Box–Muller on draws 2·counter and 2·counter + 1
    of the stream's uniforms)."""
    u1 = uniform(k, 2 * counter)
    u2 = uniform(k, 2 * counter + 1)
    return math.sqrt(-2.0 * math.log(u1)) * math.cos(2.0 * math.pi * u2)
