"""`quadsitl compare`: both controllers on identical conditions, and docs/comparison.md generated
from the run. The report is checked as its header states: regenerated here with a small
Monte-Carlo, every line outside the Monte-Carlo section equals the committed one, and that section
equals it with its numbers masked."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from quadsitl.cli import main
from quadsitl.compare import metrics, report, study

DOC = Path(__file__).resolve().parents[1] / "docs" / "comparison.md"


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    out = tmp_path_factory.mktemp("comparison")
    assert main(["compare", "--out", str(out), "--samples", "64"]) == 0
    return out


def test_compare_writes_the_json_the_figure_and_the_report(run):
    doc = json.loads((run / "comparison.json").read_text())
    assert (run / "comparison.png").stat().st_size > 10_000
    names = {e["name"] for e in doc["cases"]}
    assert {"paper", "roll_90", "yaw_90", "pitch_60", "flip", "sine"} <= names
    pitch_90 = [e for e in doc["cases"] if e["name"] == "pitch_90"]
    assert pitch_90 and all("singularity guard" in e["refused"] for e in pitch_90)
    for e in doc["cases"]:
        if e["refused"] is None:
            assert set(e["controllers"]) == {"pid", "geometric"}
            for m in e["controllers"].values():
                assert m["outcome"] in ("within ±1°", "outside ±1°", "diverged", "reached the ground")
    assert doc["montecarlo"]["samples"] == 64
    assert set(doc["montecarlo"]["pid"]["channels"]) == {"roll", "pitch", "yaw", "zdot"}


def test_the_two_controllers_fly_differently_but_alike_at_small_roll(run):
    doc = json.loads((run / "comparison.json").read_text())
    case = {(e["name"], e["condition"]): e for e in doc["cases"]}
    small = case[("roll_10", "ideal")]["controllers"]
    # Matched small-angle gains: a 10° roll settles within 0.05 s of each other ...
    assert abs(small["pid"]["settling_time_s"] - small["geometric"]["settling_time_s"]) < 0.05
    # ... and the laws differ where they should: the PID's pitch derivative kick.
    kick = case[("pitch_10", "ideal")]["controllers"]
    assert kick["pid"]["peak_rate_dps"] > 3 * kick["geometric"]["peak_rate_dps"]


def test_the_gust_and_the_sensor_noise_are_flown_by_each_controller_and_change_the_metrics(run):
    doc = json.loads((run / "comparison.json").read_text())
    case = {(e["name"], e["condition"]): e for e in doc["cases"]}
    assert {n for n, c in case if c == "gust"} == set(study.CONDITION_CASES["gust"])
    assert {n for n, c in case if c == "sensors"} == {n for n, c in case if c == "ideal"}
    for condition in ("gust", "sensors"):
        for (name, c), e in case.items():
            if c == condition and e["refused"] is None:
                assert set(e["controllers"]) == {"pid", "geometric"}
    for ctrl in ("pid", "geometric"):
        # Still air holds the start exactly; the gust pushes both off by more than half a metre.
        assert case[("hold", "ideal")]["controllers"][ctrl]["max_position_error_m"] == 0.0
        assert case[("hold", "gust")]["controllers"][ctrl]["max_position_error_m"] > 0.5
        # On the filter's estimate a 10° roll step ends off by the noise, where `ideal` ends on it.
        ideal = case[("roll_10", "ideal")]["controllers"][ctrl]["final_error_deg"]
        noisy = case[("roll_10", "sensors")]["controllers"][ctrl]["final_error_deg"]
        assert ideal < 0.01 < 0.1 < noisy


@pytest.mark.parametrize("condition", ["gust", "sensors"])
def test_the_noisy_conditions_are_the_same_for_the_same_seed_and_only_then(condition):
    def hold(seed):
        flight = study.fly(study.hold(), condition, seed)
        return [metrics.controller(flight, i)["max_position_error_m"] for i in range(2)]

    assert hold(0) == hold(0)
    assert hold(0) != hold(1)


def test_the_committed_report_is_the_generated_one(run):
    generated = (run / "comparison.md").read_text()
    committed = DOC.read_text()
    # The figure's link is relative to where the report is written.
    generated = generated.replace("](comparison.png)", "](comparison/comparison.png)")
    assert report.masked(generated) == report.masked(committed)


def test_the_check_fails_on_a_changed_number_outside_the_monte_carlo(run):
    committed = DOC.read_text()
    head, sep, tail = committed.partition(report.MC_HEADING)
    assert sep
    changed = head.replace("| roll step 10° | PID | within ±1° | 1.48 |",
                           "| roll step 10° | PID | within ±1° | 1.47 |") + sep + tail
    assert changed != committed
    assert report.masked(changed) != report.masked(committed)
    # while the Monte-Carlo's numbers may change
    mc_changed = head + sep + tail.replace("0.0 %", "9.9 %")
    assert report.masked(mc_changed) == report.masked(committed)
