"""Deterministic mode: simulator and mission in one process, through the real MAVLink bytes."""

import dataclasses
import subprocess
import sys
import time

import numpy as np
import pytest

from quadsitl.core import record as rec
from quadsitl.scripted import builtin, evaluate, spec
from quadsitl.scripted.deterministic import fly_deterministic
from quadsitl.scripted.engine import MissionClient, MissionError
from quadsitl.scripted import transport
from quadsitl.scenario import definition, runner


@pytest.fixture(scope="module")
def paper_flight():
    return fly_deterministic(builtin.paper(), keep_rows=True)


def test_paper_mission_passes_its_expectations(paper_flight):
    client = paper_flight.client
    assert client.error is None
    verdicts = evaluate.judge_all(client)
    assert verdicts and all(v.passed for v in verdicts), evaluate.table(verdicts)
    assert client.latest("mode") == "OFFBOARD"


def test_paper_mission_is_the_offline_trajectory_bit_for_bit(paper_flight):
    rows = paper_flight.rows_before
    # The first tick whose record carries the step command: from there the SITL is the offline run.
    k = next(i for i in range(len(rows)) if rows[i][rec.C_PHI] < -0.1)
    n = 200
    assert len(paper_flight.states) > k + n
    scenario = dataclasses.replace(definition.paper(), timeline=(), duration_s=n * 0.01,
                                   config=paper_flight.sim.fleet.configs[0])
    offline = runner.run(scenario, initial_row=rows[k])
    assert np.array_equal(offline.state, paper_flight.states[k : k + n + 1])
    # And it is the paper's scenario: the same Table 4 values as the built-in offline run.
    paper = runner.run(definition.paper())
    assert np.abs(offline.state - paper.state).max() < 1e-6


def test_same_mission_gives_the_same_telemetry_bytes(paper_flight):
    again = fly_deterministic(builtin.paper())
    assert again.telemetry_sha256 == paper_flight.telemetry_sha256
    assert again.tx_bytes == paper_flight.tx_bytes > 10_000


def test_takeoff_land_and_attitude_box_pass():
    for make in (builtin.takeoff_land, builtin.attitude_box):
        run = fly_deterministic(make())
        verdicts = evaluate.judge_all(run.client)
        assert run.client.error is None, run.client.error
        assert all(v.passed for v in verdicts), evaluate.table(verdicts)


def test_a_failing_expectation_fails_the_mission_and_names_it(tmp_path):
    m = builtin.paper()
    wrong = spec.Expectation("roll_deg", near=+10.0, within=0.5, t_from=3.0, t_to=3.5, line=7)
    run = fly_deterministic(dataclasses.replace(m, expectations=m.expectations + (wrong,)))
    verdicts = evaluate.judge_all(run.client)
    failed = [v for v in verdicts if not v.passed]
    assert [v.expectation for v in failed] == [wrong]
    assert "roll_deg within 0.5 of 10 from t = 3 s to 3.5 s" in evaluate.table(verdicts)
    assert "line 7" in evaluate.table(verdicts)


def test_cli_deterministic_exit_codes(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text('start_altitude = 5.0\ntimeout = 4.0\n[[action]]\ndo = "wait"\nduration = 1.0\n'
                   '[[expect]]\nwhat = "altitude_m"\nabove = 7.0\nfrom = 0.5\nto = 1.0\n')
    r = subprocess.run([sys.executable, "-m", "quadsitl", "mission", str(bad), "--deterministic"],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 1
    assert "FAIL" in r.stdout and "altitude_m > 7" in r.stdout
    out = tmp_path / "paper"
    r = subprocess.run([sys.executable, "-m", "quadsitl", "mission", "paper", "--deterministic",
                        "--out", str(out)], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "Table 4 from the telemetry received" in r.stdout
    assert (out / "telemetry.csv").read_text().count("\n") > 100
    from PIL import Image

    with Image.open(out / "figure.png") as png:  # Figure 1's layout, from the telemetry received
        assert png.size[0] > 800 and png.size[1] > 400
    from quadsitl.viz import readback

    assert {"world/vehicle", "plots/roll/actual"} <= readback.entities(out / "recording.rrd")


def test_mission_against_no_simulator_ends_with_a_clear_error():
    sock, peer = transport.open_socket("udpin:127.0.0.1:0")
    client = MissionClient(builtin.paper())
    start = time.monotonic()
    with pytest.raises(MissionError, match="no vehicle answered within 1 s"):
        transport.fly(client, sock, peer, first_contact_s=1.0)
    assert time.monotonic() - start < 5.0
    sock.close()
