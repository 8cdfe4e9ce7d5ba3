"""The bench suite runs and its baselines compute what they claim (no timings are asserted)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from numba import njit

from benchmarks import mavlink_cost, pure_python, suite
from quadsitl.core import kernel, scalar
from quadsitl.montecarlo.batch import template_row
from quadsitl.sitl.telemetry import DEFAULT_RATES_HZ


def test_plain_python_baseline_computes_what_the_kernel_computes():
    ws = template_row()[None, :].copy()
    kernel.step(ws, np.zeros((1, 0)), 0.01, kernel.EULER, 200)
    baseline = np.array(pure_python.paper_run())
    assert suite.baseline_agrees(baseline, ws[0, :12])
    # Paper section 5: X ≈ −2.7 m, Y ≈ −2.2 m at t = 2 s.
    assert ws[0, 0] == pytest.approx(-2.7, abs=0.05) and ws[0, 1] == pytest.approx(-2.2, abs=0.05)
    # The check can fail: a yaw gain 1 % off moves the final state far outside its tolerance.
    gains = (0.2, 0.0, 0.15, 0.2, 0.0, 0.15, 0.808, 0.0, 0.3, 10.0, 0.2, 0.0)
    assert not suite.baseline_agrees(np.array(pure_python.paper_run(gains=gains)), ws[0, :12])


def test_wrap_pi_equals_the_plain_expression():
    wrap = njit(lambda a: scalar.wrap_pi(a))
    values = np.concatenate([np.random.default_rng(0).uniform(-20, 20, 5000),
                             [-math.pi, math.pi, 0.0, -0.0, 2 * math.pi, 1e300, math.inf, math.nan]])
    got = np.array([wrap(v) for v in values])
    ref = np.array([(v + math.pi) % (2 * math.pi) - math.pi for v in values.tolist()])
    assert np.array_equal(got.view(np.int64), ref.view(np.int64))


def test_parallel_batch_step_is_the_serial_one():
    from quadsitl.montecarlo.batch import build_rows
    from quadsitl.montecarlo.sampling import draw

    base = build_rows(draw(1, 0, 300), template_row())
    a, b = base.copy(), base.copy()
    rings = np.zeros((len(base), 0))
    kernel.step(a, rings, 0.01, kernel.RK4, 50)
    suite.step_parallel(b, rings, 0.01, kernel.RK4, 50)
    assert np.array_equal(a, b)


def test_mavlink_costs_are_measured():
    assert mavlink_cost.encode_us(50) > 0
    assert mavlink_cost.parse_us("attitude", 50) > 0
    assert mavlink_cost.parse_us("set_attitude_target", 50) > 0


def test_quick_style_report_has_the_required_keys(monkeypatch, tmp_path):
    # Shrink every loop: this checks the plumbing and the report's shape, not the speed.
    monkeypatch.setattr(suite, "HORIZON", 20)
    monkeypatch.setattr(suite.rotorpy_baseline, "available", lambda: "not available (skipped in tests)")
    monkeypatch.setattr(suite.sitl, "available", lambda: "not available (skipped in tests)")
    monkeypatch.setattr(suite, "batch", _small_batch(suite.batch))
    path = tmp_path / "bench.json"
    assert suite.main(["--quick", "--json", str(path)]) == 0
    import json

    report = json.loads(path.read_text())
    for key in ("single_steps_per_s", "batch_vehicle_steps_per_s_per_core",
                "sitl_speed_max_realtime_factor", "realtime_250_core_fraction", "baselines"):
        assert key in report
    single = report["single_steps_per_s"]
    assert single["median"] > 0 and single["min"] <= single["median"] <= single["max"]
    assert single["ratio"]["pure_python"] > 0 and "meets_target" in single
    assert report["batch_vehicle_steps_per_s_per_core"]["bytes_per_vehicle"] <= 1024
    assert report["sitl_speed_max_realtime_factor"]["status"].startswith("not available")
    assert "pymavlink_parse_attitude_us" in report["baselines"]
    # the SITL figures' baselines come from the same run's pymavlink encode cost
    encode_s = (2 * sum(DEFAULT_RATES_HZ.values())
                * report["baselines"]["pymavlink_encode_attitude_us"]["median"] * 1e-6)
    ceiling = report["sitl_speed_max_realtime_factor"]["ratio"]
    floor = report["realtime_250_core_fraction"]["ratio"]
    assert ceiling["pymavlink_encode_ceiling"] is None  # no SITL figure here to divide
    assert math.isclose(ceiling["pymavlink_encode_ceiling_value"] * encode_s, 1.0)
    assert math.isclose(floor["pymavlink_encode_floor_value"], 250 * encode_s)


def _small_batch(batch):
    def small(sizes, runs, parallel=False):
        return batch([200, 1000], 1, parallel)

    return small
