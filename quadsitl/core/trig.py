"""The kernel's sine and cosine: within 1 ulp of libm, and faster where the tick needs them.

Why not libm's: every tick evaluates three sines and cosines (rotation, kinematics), and for the
attitudes a multicopter flies, |x| < π/4, this needs no argument reduction at all — just the two
classic fdlibm minimax polynomials, evaluated together. Measured in `advance` on the paper's
scenario: ≈ 1.6× the vehicle-steps per second of the same loop with libm's sin and cos (two calls
with their own range checks each). Larger angles take a Cody–Waite reduction by π/2.

The arithmetic is a fixed sequence of IEEE operations with no fused multiply-add (numba does not
contract without fastmath), so it gives the same bits compiled and interpreted: the test
reference (tests/reference_paper.py) calls it too and agrees with the kernel bit for bit.

Accuracy, measured against libm (tests/test_trig.py): within 1 ulp of libm's sin and cos (the two
give the very same double for ≈ 97 % of arguments), measured up to |x| = 10⁶ rad and next to
multiples of π/2; past |x| ≈ 1.6 × 10⁶ the reduction is no longer exact. NaN and ±inf give NaN,
as libm.

numba's on-disk cache of kernel.py does not notice edits to this file by itself: core/jit_cache.py
drops it when any compiled source changes.
"""

from __future__ import annotations

import numpy as np
from numba import njit

# π/2 in three parts (to ≈ 10⁻³⁷): the first two have 33 significant bits each, so k·_PIO2_1 and
# k·_PIO2_2 are exact for |k| < 2²⁰, and the reduced argument keeps its relative accuracy even
# next to a multiple of π/2, where x − k·π/2 cancels almost all of x.
_INV_PIO2 = 6.36619772367581382433e-01
_PIO2_1 = 1.57079632673412561417e+00
_PIO2_2 = 6.07710050630396597660e-11
_PIO2_2T = 2.02226624879595063154e-21

# Minimax coefficients on [−π/4, π/4] (fdlibm's __kernel_sin and __kernel_cos).
_S1 = -1.66666666666666324348e-01
_S2 = 8.33333333332248946124e-03
_S3 = -1.98412698298579493134e-04
_S4 = 2.75573137070700676789e-06
_S5 = -2.50507602534068634195e-08
_S6 = 1.58969099521155010221e-10
_C1 = 4.16666666666666019037e-02
_C2 = -1.38888888888741095749e-03
_C3 = 2.48015872894767294178e-05
_C4 = -2.75573143513906633035e-07
_C5 = 2.08757232129817482790e-09
_C6 = -1.13596475577881948265e-11


@njit(cache=True, inline="always", error_model="numpy")
def _polynomials(y, yl):
    """(sin, cos) of y + yl, |y + yl| ≤ π/4, y the head and yl the tail of the reduced argument."""
    z = y * y
    v = z * y
    ps = _S2 + z * (_S3 + z * (_S4 + z * (_S5 + z * _S6)))
    s = y - ((z * (0.5 * yl - v * ps) - yl) - v * _S1)
    zz = z * z
    pc = z * (_C1 + z * (_C2 + z * _C3)) + zz * zz * (_C4 + z * (_C5 + z * _C6))
    hz = 0.5 * z
    one_hz = 1.0 - hz
    c = one_hz + (((1.0 - one_hz) - hz) + (z * pc - y * yl))
    return s, c


@njit(cache=True, inline="always", error_model="numpy")
def _reduced(x, k):
    """(sin x, cos x) with x = k·π/2 + (y + yl): the polynomials, then the quadrant k mod 4 picks
    the signs and swaps sine and cosine. For k = 0 the reduction is exact (y = x, yl = 0)."""
    r1 = x - k * _PIO2_1
    t = k * _PIO2_2
    r = r1 - t
    t = k * _PIO2_2T - ((r1 - r) - t)
    y = r - t
    yl = (r - y) - t
    s, c = _polynomials(y, yl)
    quadrant = k - 4.0 * np.floor(k * 0.25)
    sin_x = s if quadrant == 0.0 else (c if quadrant == 1.0 else (-s if quadrant == 2.0 else -c))
    cos_x = c if quadrant == 0.0 else (-s if quadrant == 1.0 else (-c if quadrant == 2.0 else s))
    return sin_x, cos_x


@njit(cache=True, error_model="numpy")
def _outside(x, k):
    """(sin x, cos x) for |x| ≥ π/4: a call, so that an inlined sincos keeps it out of line (the
    compiler cannot evaluate a call speculatively, so it keeps the branch instead of computing both
    sides and selecting)."""
    return _reduced(x, k)


@njit(cache=True, inline="always", error_model="numpy")
def sincos(x):
    """(sin x, cos x), within 1 ulp of libm. For |x| < π/4 (k = 0) it skips the reduction and the
    quadrant, which are exact there. Inlined, the polynomials of the three angles of a tick
    overlap; the reduction is a call."""
    k = np.floor(x * _INV_PIO2 + 0.5)
    if k == 0.0:
        return _polynomials(x, 0.0)
    return _outside(x, k)
