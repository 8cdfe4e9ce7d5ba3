"""Counter-based random streams (core/streams.py): keyed by (seed, vehicle, stage), so a vehicle's
draws do not depend on N, on the order vehicles are drawn for, or on other stages."""

from __future__ import annotations

import numpy as np
from numba import njit

from quadsitl.core import streams

GYRO, BARO = streams.stage_id("sensors.gyro"), streams.stage_id("sensors.baro")


@njit
def _normals(seed, vehicles, stage, n):
    out = np.empty((vehicles.shape[0], n))
    for j in range(vehicles.shape[0]):
        k = streams.key(seed, vehicles[j], stage)
        for c in range(n):
            out[j, c] = streams.normal(k, c)
    return out


@njit
def _uniforms(k, n):
    out = np.empty(n)
    for c in range(n):
        out[c] = streams.uniform(k, c)
    return out


def test_a_vehicles_draws_do_not_depend_on_n_order_or_other_stages():
    alone = _normals(7, np.array([42]), GYRO, 100)[0]
    fleet = np.random.default_rng(0).permutation(1000)
    many = _normals(7, fleet, GYRO, 100)
    assert np.array_equal(many[list(fleet).index(42)], alone)
    _normals(7, fleet, BARO, 100)  # another stage drawing in between changes nothing
    assert np.array_equal(_normals(7, np.array([42]), GYRO, 100)[0], alone)


def _uncorrelated(a, b) -> bool:
    return abs(np.corrcoef(a, b)[0, 1]) < 0.1  # 1000 draws: |r| of independent ones ≈ 0.03


def _uniform_enough(u) -> bool:
    counts, _ = np.histogram(u, bins=100, range=(0, 1))
    expected = len(u) / 100
    return ((counts - expected) ** 2 / expected).sum() < 150  # χ², 99 dof: p ≈ 0.0005 at 150


def test_streams_differ_by_seed_vehicle_and_stage():
    base = _normals(7, np.array([1]), GYRO, 1000)[0]
    for other in (_normals(8, np.array([1]), GYRO, 1000)[0], _normals(7, np.array([2]), GYRO, 1000)[0],
                  _normals(7, np.array([1]), BARO, 1000)[0]):
        assert _uncorrelated(base, other)
    assert GYRO != BARO and streams.stage_id("sensors.gyro") == GYRO  # stable by name


def test_uniform_and_normal_draws_have_their_distributions():
    u = _uniforms(streams.key(3, 0, GYRO), 1_000_000)
    assert u.min() > 0.0 and u.max() < 1.0
    assert _uniform_enough(u)
    z = _normals(3, np.arange(100), GYRO, 10_000).ravel()
    assert abs(z.mean()) < 0.005 and abs(z.std() - 1.0) < 0.005
    assert abs((np.abs(z) < 1.96).mean() - 0.95) < 0.002


def test_the_checks_can_fail():
    """The checks reject what they are for: streams keyed without the vehicle (every vehicle the
    same draws, or shifted by one draw: correlated), and uniforms bent by 3 %."""
    a = _normals(7, np.array([1]), GYRO, 1001)[0]
    assert not _uncorrelated(a[:1000], a[:1000])
    assert not _uncorrelated(a[:1000], 0.5 * a[:1000] + 0.5 * a[1:])
    u = _uniforms(streams.key(3, 0, GYRO), 1_000_000)
    assert not _uniform_enough(u ** 1.03)
