"""The batch's vector path (kernel.step, many vehicles in the paper's setting) is advance row by row,
bit for bit, including the vehicles it hands back to advance."""

import math

import numpy as np
import pytest
from numba import njit

from quadsitl.core import kernel
from quadsitl.core import record as rec
from quadsitl.montecarlo.batch import build_rows, template_row
from quadsitl.montecarlo.sampling import draw


def _bits(a):
    return np.ascontiguousarray(a).view(np.int64)  # NaN-safe, signed-zero-safe equality


def _mixed_batch(n, seed=3):
    """n rows in the paper's setting with varied parameters, states and references, then a few
    that only advance can fly exactly, and a few not in the paper's setting at all."""
    rng = np.random.default_rng(seed)
    ws = build_rows(draw(seed, 0, n), template_row())
    ws[:, rec.STATE] += rng.normal(0.0, 0.05, (n, 12))
    ws[:, rec.C_PHI] = rng.normal(0.0, 0.3, n)
    ws[:, rec.C_THETA] = rng.normal(0.0, 0.3, n)
    ws[:, rec.C_PSI] = rng.uniform(-math.pi, math.pi, n)
    ws[:, rec.C_ZDOT] = rng.normal(0.0, 1.0, n)
    handed_back = {
        "non-finite": 5,         # a NaN rate: the first tick is not finite
        "singular": 6,           # pitching through the guard
        "yaw far off": 7,        # ψ − ψ_cmd beyond ±3π, where wrap_near is not the modulo
    }
    ws[5, rec.R] = math.nan
    ws[6, rec.THETA] = 1.55  # the guard is 89° = 1.553 rad
    ws[6, rec.Q] = 5.0
    ws[7, rec.PSI] = 40.0
    ws[8, [rec.Z, rec.VZ]] = 0.0     # on the ground, commanded down: stays landed
    ws[8, rec.C_ZDOT] = 1.0
    ws[9, rec.S_STATUS] = rec.STATUS_SINGULAR  # stopped already: frozen
    ws[10, rec.C_MODE] = rec.MODE_RATES        # not the paper's setting: advance
    ws[10, rec.C_Q] = 0.3
    ws[11, rec.G_AWU] = 1.0
    ws[12, rec.K_MOT_TAU] = 0.02
    ws[13, rec.S_ARMED] = 0.0
    return ws, handed_back


@pytest.mark.parametrize("n_steps", [1, 2, 137])
def test_step_equals_advance_row_by_row_bit_for_bit(n_steps):
    n = 3 * kernel.LANES + 5  # full blocks and a partial one
    ws, handed_back = _mixed_batch(n)
    expected = ws.copy()
    for i in range(n):
        kernel.advance(expected[i], 0.01, kernel.EULER, n_steps)
    on_vector, again = kernel.step(ws, 0.01, kernel.EULER, n_steps)
    assert np.array_equal(_bits(ws), _bits(expected))
    assert on_vector == n - 5  # all but the stopped row and the four outside the paper's setting
    assert again == len(handed_back)
    assert expected[5, rec.S_STATUS] == rec.STATUS_NONFINITE
    assert expected[6, rec.S_STATUS] == rec.STATUS_SINGULAR
    assert expected[8, rec.S_LANDED] == 1.0 and expected[8, rec.Z] == 0.0


def test_the_scenario_on_the_vector_path_lands_every_column_of_advance():
    # The Monte-Carlo batch itself, flown in two calls (the carried columns pass between them).
    ws = build_rows(draw(0, 0, 500), template_row())
    expected = ws.copy()
    for i in range(ws.shape[0]):
        kernel.advance(expected[i], 0.01, kernel.EULER, 120)
        kernel.advance(expected[i], 0.01, kernel.EULER, 80)
    assert kernel.step(ws, 0.01, kernel.EULER, 120) == (500, 0)
    assert kernel.step(ws, 0.01, kernel.EULER, 80) == (500, 0)
    assert np.array_equal(_bits(ws), _bits(expected))
    # and the comparison can fail: one ulp of one parameter of one vehicle shows
    ws2 = build_rows(draw(0, 0, 500), template_row())
    ws2[123, rec.K_IXX] = np.nextafter(ws2[123, rec.K_IXX], 1.0)
    kernel.step(ws2, 0.01, kernel.EULER, 200)
    assert not np.array_equal(_bits(ws2), _bits(expected))
    assert np.array_equal(_bits(np.delete(ws2, 123, 0)), _bits(np.delete(expected, 123, 0)))


def test_few_vehicles_or_other_integrators_take_advance():
    ws = build_rows(draw(0, 0, kernel.MIN_VECTOR - 1), template_row())
    assert kernel.step(ws, 0.01, kernel.EULER, 10) == (0, 0)
    ws = build_rows(draw(0, 0, 100), template_row())
    expected = ws.copy()
    for i in range(100):
        kernel.advance(expected[i], 0.01, kernel.RK4, 10)
    assert kernel.step(ws, 0.01, kernel.RK4, 10) == (0, 0)
    assert np.array_equal(_bits(ws), _bits(expected))


def test_wrap_near_is_the_modulo_within_three_pi_and_says_so():
    near = njit(lambda a: kernel.wrap_near(a))
    three_pi = 1.5 * (2.0 * math.pi)
    edges = []
    for e in (-three_pi, three_pi, -math.pi, math.pi, 0.0):
        edges += [np.nextafter(e, -math.inf), e, np.nextafter(e, math.inf)]
    values = np.concatenate([np.random.default_rng(1).uniform(-12.0, 12.0, 20_000), edges, [-0.0]])
    for a in values.tolist():
        got, ok = near(a)
        x = a + math.pi
        in_range = -2.0 * math.pi <= x < 4.0 * math.pi
        assert ok == in_range, a
        if in_range:
            want = (a + math.pi) % (2 * math.pi) - math.pi
            assert _bits(np.array([got])) == _bits(np.array([want])), a
