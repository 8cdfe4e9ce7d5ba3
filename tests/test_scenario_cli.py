"""`quadsitl scenario` end to end, as a user runs it, on a fresh output folder."""

import csv
import json
import subprocess
import sys

import pytest

PY = sys.executable


def run_cli(*args, cwd=None):
    return subprocess.run([PY, "-m", "quadsitl", *args], capture_output=True, text=True,
                          timeout=300, cwd=cwd)


def test_paper_scenario_writes_every_output(tmp_path):
    out = tmp_path / "fresh" / "paper"
    r = run_cli("scenario", "paper", "--out", str(out))
    assert r.returncode == 0, r.stderr
    for name in ("trajectory.csv", "metrics.json", "figure.png", "recording.rrd"):
        assert (out / name).stat().st_size > 0, name
    rows = list(csv.reader((out / "trajectory.csv").open()))
    assert rows[0][:13] == ["t", "x", "y", "z", "vx", "vy", "vz", "phi", "theta", "psi", "p", "q", "r"]
    assert len(rows) == 1 + 201
    assert float(rows[-1][0]) == 2.0
    assert float(rows[-1][1]) == pytest.approx(-2.7, abs=0.05)
    m = json.loads((out / "metrics.json").read_text())
    assert m["scenario"] == "paper" and m["dt"] == 0.01 and m["duration_s"] == 2.0
    assert set(m["channels"]) == {"roll", "pitch", "yaw", "zdot"}
    for ch in m["channels"].values():
        assert set(ch) >= {"unit", "command", "peak", "t_peak_s", "overshoot_pct", "settling_time_s", "final"}
    assert m["paper_table4"]["yaw"]["peak"] == 12.0
    # The printed comparison shows ours beside the paper's.
    assert "pitch (deg)" in r.stdout and "paper" in r.stdout and "X = -2.700 m" in r.stdout


def test_user_scenario_file(tmp_path):
    from pathlib import Path

    example = Path(__file__).parent.parent / "examples" / "step.toml"
    out = tmp_path / "step"
    r = run_cli("scenario", str(example), "--out", str(out), "--no-figure", "--no-recording")
    assert r.returncode == 0, r.stderr
    m = json.loads((out / "metrics.json").read_text())
    assert m["integrator"] == "rk4" and m["airframe"] == "realistic"
    assert m["channels"]["roll"]["command"] == 0.0
    assert m["channels"]["zdot"]["command"] == -1.0
    assert m["channels"]["zdot"]["final"] == pytest.approx(-1.0, abs=0.05)
    assert m["final_position_m"]["z"] < -10.0  # climbed
    rows = list(csv.reader((out / "trajectory.csv").open()))
    assert len(rows) == 1 + 801


def test_bad_scenario_is_a_clear_error(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("dt = -0.01\n")
    r = run_cli("scenario", str(bad), "--out", str(tmp_path / "o"))
    assert r.returncode == 2
    assert "dt" in r.stderr and "Traceback" not in r.stderr


def test_rerun_option_saves_or_reports_a_missing_viewer(tmp_path):
    from quadsitl.viz import readback

    saved = tmp_path / "live.rrd"
    r = run_cli("scenario", "paper", "--out", str(tmp_path / "a"), "--no-figure", "--rerun", "save", str(saved))
    assert r.returncode == 0, r.stderr
    assert {"world/vehicle", "plots/roll/actual", "plots/zdot/command"} <= readback.entities(saved)
    # No viewer on a port nobody uses: one clear line, and every file is still written.
    r = run_cli("scenario", "paper", "--out", str(tmp_path / "b"), "--no-figure",
                "--rerun", "connect", "rerun+http://127.0.0.1:9/proxy")
    assert r.returncode == 0
    assert "no rerun viewer is listening" in r.stderr and "Traceback" not in r.stderr
    assert (tmp_path / "b" / "metrics.json").exists()
