"""The kernel's sine and cosine (quadsitl/core/trig.py): within 1 ulp of libm, the same bits compiled
and interpreted."""

import math
from types import FunctionType

import numpy as np
from numba import njit

from quadsitl.core import trig
from quadsitl.core.trig import sincos


@njit(error_model="numpy")
def _over(xs, s, c):
    for i in range(xs.shape[0]):
        s[i], c[i] = sincos(xs[i])


def _ulps(got, want):
    return np.abs(got - want) / np.spacing(np.abs(want))


def _bits(a):
    return np.asarray(a, dtype=float).view(np.int64)


def test_within_one_ulp_of_libm_up_to_a_million_radians():
    rng = np.random.default_rng(0)
    multiples = np.arange(-63, 64) * (math.pi / 4)
    xs = np.concatenate([rng.uniform(-0.8, 0.8, 300_000), rng.uniform(-100.0, 100.0, 300_000),
                         rng.uniform(-1e6, 1e6, 200_000),
                         multiples, np.nextafter(multiples, 0.0), np.nextafter(multiples, 200.0),
                         [0.0, 1e-300, 5e-324, 1e-8, -1e-8]])
    s, c = np.empty_like(xs), np.empty_like(xs)
    _over(xs, s, c)
    for got, want in ((s, np.sin(xs)), (c, np.cos(xs))):
        assert _ulps(got, want).max() <= 1.0
        assert (got == want).mean() > 0.9  # mostly the very same double
    # The measure can fail: 2 ulp off is seen.
    assert _ulps(np.sin(xs[:10]) * (1 + 4.5e-16), np.sin(xs[:10])).max() > 1.0


def _interpreted():
    """trig's sincos run by the interpreter throughout (its helpers too)."""
    ns = dict(vars(trig))
    for name in ("_polynomials", "_reduced", "sincos"):
        ns[name] = FunctionType(getattr(trig, name).py_func.__code__, ns)
    return ns["sincos"]


def test_interpreted_and_compiled_give_the_same_bits():
    quarter = math.pi / 4
    xs = np.concatenate([np.random.default_rng(1).uniform(-10.0, 10.0, 3000),
                         [quarter, -quarter, np.nextafter(quarter, 0.0), np.nextafter(-quarter, 0.0),
                          np.nextafter(quarter, 1.0), 0.0, -0.0, 1e-300, 3 * quarter]])
    s, c = np.empty_like(xs), np.empty_like(xs)
    _over(xs, s, c)
    compiled = np.stack([s, c], axis=1)
    interpreted = _interpreted()
    assert np.array_equal(_bits([interpreted(x) for x in xs.tolist()]), _bits(compiled))


def test_special_values():
    for x in (math.nan, math.inf, -math.inf):
        assert all(math.isnan(v) for v in sincos(x))
    s, c = sincos(-0.0)
    assert s == 0.0 and math.copysign(1.0, s) == -1.0 and c == 1.0
    assert sincos(0.0) == (0.0, 1.0)
