"""What an expectation means: `by` and `reaches_by` need the condition to become true in their
window, so an event that never happens cannot pass because the vehicle started in that state."""

import re
import subprocess
import sys
from pathlib import Path

import pytest

from quadsitl.scripted import builtin, evaluate, spec
from quadsitl.scripted.deterministic import fly_deterministic
from quadsitl.scripted.engine import MissionClient

ROOT = Path(__file__).parent.parent

# Arm, take off to 5 m, hover, never land: the landing checks must fail.
NEVER_LANDS = """\
name = "never-lands"
timeout = 40.0
[[action]]
do = "wait_vehicle"
[[action]]
do = "arm"
[[action]]
do = "takeoff"
altitude = 5.0
[[action]]
do = "wait"
duration = 20.0
[[expect]]
what = "landed"
equals = true
by = 30
[[expect]]
what = "altitude_m"
below = 0.2
by = 30
"""

# Stay on the ground: "landed" and "below 0.2 m" hold from the first sample and never change.
NEVER_TAKES_OFF = """\
timeout = 20.0
[[action]]
do = "wait_vehicle"
[[action]]
do = "wait"
duration = 10.0
[[expect]]
what = "landed"
equals = true
by = 15
"""


def client_with(what: str, samples, action_starts=()) -> MissionClient:
    """A mission client that 'received' these (t, value) samples of `what`."""
    client = MissionClient(spec.Mission("hand-made", ()))
    for t, v in samples:
        client.series[what].add(t, v)
    client.action_starts = list(action_starts)
    return client


def judge(exp, samples, action_starts=()):
    return evaluate.judge(exp, client_with(exp.what, samples, action_starts))


def landed(**kw):
    return spec.Expectation("landed", equals=True, **kw)


IN_THE_AIR = [(t, False) for t in (0.0, 5.0, 10.0, 20.0, 30.0)]
ON_THE_GROUND = [(t, True) for t in (0.0, 5.0, 10.0, 20.0, 30.0)]
TAKES_OFF_LANDS = [(0.0, True), (2.0, False), (10.0, False), (12.3, True), (20.0, True), (30.0, True)]
LANDS_THEN_TAKES_OFF = [(0.0, False), (12.3, True), (20.0, False), (30.0, False)]


def test_by_fails_when_the_vehicle_never_lands():
    v = judge(landed(by=30.0), IN_THE_AIR)
    assert not v.passed and "never true" in v.detail


def test_by_fails_when_already_true_at_the_window_start_and_it_stays():
    v = judge(landed(by=30.0), ON_THE_GROUND)
    assert not v.passed
    assert "already true at the window's start t = 0.00 s" in v.detail, v.detail


def test_by_fails_when_it_was_true_at_the_start_then_false_for_good():
    v = judge(spec.Expectation("altitude_m", below=0.2, by=30.0),
              [(0.0, 0.0), (0.5, 0.3), (3.0, 5.0), (30.0, 5.0)])
    assert not v.passed
    assert "already true at the window's start t = 0.00 s" in v.detail
    assert "false from 0.50 s" in v.detail and "never true again" in v.detail, v.detail


def test_by_passes_when_the_vehicle_lands_and_says_when():
    v = judge(landed(by=30.0), TAKES_OFF_LANDS)
    assert v.passed and "became true at 12.30 s" in v.detail, v.detail


def test_by_fails_when_it_became_true_then_false_before_the_deadline():
    v = judge(landed(by=30.0), LANDS_THEN_TAKES_OFF)
    assert not v.passed
    assert "became true at 12.30 s but false at 30 s" in v.detail, v.detail


def test_by_judges_the_last_sample_at_or_before_the_deadline():
    # False after the deadline does not matter; false at it does.
    assert judge(landed(by=25.0), [(0.0, False), (12.0, True), (25.0, True), (26.0, False)]).passed
    assert not judge(landed(by=25.0), [(0.0, False), (12.0, True), (24.9, False), (26.0, True)]).passed


def test_reaches_by_passes_when_it_became_true_in_time_even_if_false_at_the_deadline():
    v = judge(landed(reaches_by=30.0), LANDS_THEN_TAKES_OFF)
    assert v.passed and "became true at 12.30 s" in v.detail, v.detail
    assert not judge(landed(reaches_by=10.0), LANDS_THEN_TAKES_OFF).passed


def test_reaches_by_also_needs_a_change():
    assert not judge(landed(reaches_by=30.0), ON_THE_GROUND).passed
    assert not judge(landed(reaches_by=30.0), IN_THE_AIR).passed
    climb = [(0.0, 0.0), (1.0, 2.0), (3.0, 4.8), (8.0, 5.0)]
    assert judge(spec.Expectation("altitude_m", above=4.5, reaches_by=5.0), climb).passed
    assert not judge(spec.Expectation("altitude_m", above=4.5, reaches_by=2.0), climb).passed


def test_window_start_from_a_time_or_an_action():
    # Landed at 0 (before take-off), in the air from 2 s, landed at 12.3 s.
    assert judge(landed(by=30.0, t_from=5.0), TAKES_OFF_LANDS).passed
    # From 15 s it is landed all along: the sample at 12.3 s says so when the window opens.
    v = judge(landed(by=30.0, t_from=15.0), TAKES_OFF_LANDS)
    assert not v.passed and "already true at the window's start t = 15.00 s" in v.detail, v.detail
    # The value when the window opens is the last sample at or before it, even if that sample
    # is older (HEARTBEAT and EXTENDED_SYS_STATE come at 1 Hz): false at 10 s, true at 12.3 s.
    assert judge(landed(by=30.0, t_from=11.0), TAKES_OFF_LANDS).passed
    # `after` = the start of action 1 (say "land" at 8 s).
    assert judge(landed(by=30.0, after=1, after_name="land"), TAKES_OFF_LANDS, [0.0, 8.0]).passed
    v = judge(landed(by=30.0, after=1, after_name="land"), TAKES_OFF_LANDS, [0.0, 15.0])
    assert not v.passed and "already true" in v.detail


def test_after_an_action_that_never_started_or_started_too_late_fails():
    v = judge(landed(by=30.0, after=1, after_name="land"), TAKES_OFF_LANDS, [0.0])
    assert not v.passed and "never started" in v.detail, v.detail
    v = judge(landed(by=30.0, after=1, after_name="land"), TAKES_OFF_LANDS, [0.0, 31.0])
    assert not v.passed and "after the deadline" in v.detail, v.detail


def test_from_to_windows_still_need_every_sample():
    exp = spec.Expectation("altitude_m", above=4.0, t_from=1.0, t_to=3.0)
    assert judge(exp, [(0.0, 0.0), (1.0, 4.5), (2.0, 4.6), (3.0, 4.7)]).passed
    assert not judge(exp, [(1.0, 4.5), (2.0, 3.9), (3.0, 4.7)]).passed


def test_built_in_expectations_say_built_in_not_line_0():
    table = evaluate.table([evaluate.Verdict(e, True, "") for e in builtin.takeoff_land().expectations])
    assert "line 0" not in table and "built-in" in table


# --- closed loop, deterministic ---------------------------------------------------------------


def fly(text, tmp_path, name="m.toml"):
    path = tmp_path / name
    path.write_text(text)
    run = fly_deterministic(spec.load(path))
    assert run.client.error is None, run.client.error
    return evaluate.judge_all(run.client)


def test_a_vehicle_that_never_lands_fails_the_landing_checks(tmp_path):
    verdicts = fly(NEVER_LANDS, tmp_path)
    assert [v.passed for v in verdicts] == [False, False], evaluate.table(verdicts)
    assert "never true" in verdicts[0].detail
    assert "already true at the window's start" in verdicts[1].detail


def test_a_vehicle_that_never_takes_off_fails_landed_by(tmp_path):
    [v] = fly(NEVER_TAKES_OFF, tmp_path)
    assert not v.passed and "already true at the window's start" in v.detail, v.detail


def test_takeoff_land_passes_because_it_lands():
    run = fly_deterministic(builtin.takeoff_land())
    verdicts = evaluate.judge_all(run.client)
    assert run.client.error is None and all(v.passed for v in verdicts), evaluate.table(verdicts)
    assert all("became true at" in v.detail for v in verdicts), evaluate.table(verdicts)


def toml_blocks(path: Path, text: str | None = None) -> list[str]:
    text = path.read_text() if text is None else text
    return re.findall(r"```toml\n(.*?)```", text, re.S)


def doc_missions():
    """Every complete mission the docs show (one with actions), and every example file."""
    found = [(f"docs/missions.md block {i}", b)
             for i, b in enumerate(toml_blocks(ROOT / "docs" / "missions.md")) if "[[action]]" in b]
    found += [(f"spec.py docstring block {i}", b)
              for i, b in enumerate(toml_blocks(Path(spec.__file__), spec.__doc__))]
    found += [(p.name, p.read_text()) for p in sorted((ROOT / "examples" / "missions").glob("*.toml"))]
    return found


@pytest.mark.parametrize("label,text", doc_missions(), ids=[d[0] for d in doc_missions()])
def test_every_documented_mission_passes_when_flown(tmp_path, label, text):
    verdicts = fly(text, tmp_path)
    assert verdicts and all(v.passed for v in verdicts), evaluate.table(verdicts)


def test_cli_exit_codes_never_lands_fails_takeoff_land_passes(tmp_path):
    path = tmp_path / "never.toml"
    path.write_text(NEVER_LANDS)
    r = subprocess.run([sys.executable, "-m", "quadsitl", "mission", str(path), "--deterministic"],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 1, r.stdout + r.stderr
    assert "FAIL" in r.stdout and "FAILED: 2 of 2 expectations" in r.stderr
    r = subprocess.run([sys.executable, "-m", "quadsitl", "mission", "takeoff-land", "--deterministic"],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "built-in" in r.stdout and "line 0" not in r.stdout
