"""The bench suite measures through the code users run, its baselines compute what they claim, and
its verdicts can fail (no timing is asserted)."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from numba import njit

from benchmarks import pure_python, suite
from quadsitl.core import scalar
from quadsitl.autopilot.telemetry import DEFAULT_RATES_HZ


def test_plain_python_baseline_computes_what_the_kernel_computes():
    fleet = suite._paper_fleet()
    fleet.step(200)
    baseline = np.array(pure_python.paper_run())
    assert suite.baseline_agrees(baseline, fleet.ws[0, :12])
    # Paper section 5: X ≈ −2.7 m, Y ≈ −2.2 m at t = 2 s.
    assert fleet.ws[0, 0] == pytest.approx(-2.7, abs=0.05) and fleet.ws[0, 1] == pytest.approx(-2.2, abs=0.05)
    # The check can fail: a yaw gain 1 % off moves the final state far outside its tolerance.
    gains = (0.2, 0.0, 0.15, 0.2, 0.0, 0.15, 0.808, 0.0, 0.3, 10.0, 0.2, 0.0)
    assert not suite.baseline_agrees(np.array(pure_python.paper_run(gains=gains)), fleet.ws[0, :12])


def test_wrap_pi_equals_the_plain_expression():
    wrap = njit(lambda a: scalar.wrap_pi(a))
    # Around each end of its fast path (a + π = 0, ±2π): the floats on either side of each end.
    ends = np.array([-math.pi, math.pi, -3 * math.pi])
    edges = np.concatenate([np.nextafter(ends, np.inf), np.nextafter(ends, -np.inf),
                            np.nextafter(np.nextafter(ends, np.inf), np.inf)])
    values = np.concatenate([np.random.default_rng(0).uniform(-20, 20, 5000), edges,
                             np.random.default_rng(1).uniform(-1e-15, 1e-15, 100) - math.pi,
                             [-math.pi, math.pi, 0.0, -0.0, 2 * math.pi, 1e300, -1e300, math.inf,
                              -math.inf, math.nan]])
    got = np.array([wrap(v) for v in values])
    ref = np.array([(v + math.pi) % (2 * math.pi) - math.pi for v in values.tolist()])
    assert np.array_equal(got.view(np.int64), ref.view(np.int64))


def test_a_missed_target_says_by_how_much_and_a_met_one_does_not():
    missed = suite.verdict("single_steps_per_s", {"median": 1.5e6})
    assert missed["meets_target"] is False and missed["shortfall"].startswith("25 % below")
    assert suite.verdict("single_steps_per_s", {"median": 2.5e6})["meets_target"] is True
    over = suite.verdict("realtime_250_core_fraction", {"median": 0.3})
    assert over["meets_target"] is False and over["shortfall"].startswith("20 % above")
    # the speed-max factor is judged by its ratio to the encode ceiling, not by its value
    fig = {"median": 900.0, "ratio_to_pymavlink_encode_ceiling": 0.9}
    assert suite.verdict("sitl_speed_max_realtime_factor", fig)["meets_target"] is False
    assert suite.verdict("bytes_per_vehicle", {"value": 776})["meets_target"] is True


def test_the_encode_baselines_are_the_default_streams_on_both_links():
    per_s = suite.encode_seconds_per_sim_second(3.5)
    assert math.isclose(per_s, 2 * sum(DEFAULT_RATES_HZ.values()) * 3.5e-6)
    assert set(suite.default_streams().values()) == set(DEFAULT_RATES_HZ.values())


def test_the_montecarlo_figure_runs_the_command_five_times_warm():
    fig = suite.montecarlo(3000, 5)
    assert fig["runs"] == 5 and fig["samples"] == 3000
    assert fig["min"] <= fig["median"] <= fig["max"] and fig["compile_s"] >= 0.0


def test_quick_style_report_has_every_figure_and_its_verdict(monkeypatch, tmp_path):
    # Shrink every loop: this checks the plumbing and the report's shape, not the speed.
    monkeypatch.setattr(suite.rotorpy_baseline, "available", lambda: "not available (skipped in tests)")
    monkeypatch.setattr(suite.sitl, "available", lambda: "not available (skipped in tests)")
    for name, small in (("montecarlo", lambda samples, runs, f=suite.montecarlo: f(2000, runs)),
                        ("batch", lambda sizes, runs, f=suite.batch: f([300], runs)),
                        ("montecarlo_loop", lambda runs, f=suite.montecarlo_loop: f(runs, 500))):
        monkeypatch.setattr(suite, name, small)
    path = tmp_path / "bench.json"
    assert suite.main(["--quick", "--json", str(path)]) == 0
    report = json.loads(path.read_text())
    for key in ("montecarlo_paper_samples_per_s", "single_steps_per_s", "batch_vehicle_steps_per_s_per_core",
                "montecarlo_loop_vehicle_steps_per_s_per_core", "bytes_per_vehicle"):
        assert "meets_target" in report[key] or key == "montecarlo_loop_vehicle_steps_per_s_per_core", key
        assert report[key].get("runs", 5) >= 5, key
    assert report["bytes_per_vehicle"]["value"] <= 1024 and report["bytes_per_vehicle"]["meets_target"]
    assert report["single_steps_per_s"]["ratio"]["pure_python"] > 0
    assert report["sitl_speed_max_realtime_factor"]["status"].startswith("not available")
    assert report["sitl_speed_max_realistic_realtime_factor"]["status"].startswith("not available")
    sensed = report["sensors_estimator_ns_per_vehicle_step"]
    assert sensed["with_sensors_ns"] > sensed["truth_ns"] > 0 and sensed["median"] > 0
    assert report["default_streams_hz"]["ATTITUDE"] == DEFAULT_RATES_HZ[30]
    assert "pymavlink_parse_attitude_us" in report["baselines"]
