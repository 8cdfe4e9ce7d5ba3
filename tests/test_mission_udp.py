"""The paper mission over real UDP, at three speeds: the same Table 4 as the offline run."""

import json
import subprocess
import sys

import pytest

pytestmark = pytest.mark.network


# A mission client that is not in lockstep keeps up with the simulator's clock only with a core of its
# own: at --speed 10 and max, a busy machine delays its setpoints by ticks (exclusive: tests/conftest.py).
@pytest.mark.exclusive
@pytest.mark.parametrize("speed", ["1", "10", "max"])
def test_paper_mission_over_udp_matches_the_offline_run(tmp_path, speed):
    out = tmp_path / f"paper-{speed}"
    r = subprocess.run([sys.executable, "-m", "quadsitl", "mission", "paper", "--spawn",
                        "--speed", speed, "--out", str(out)],
                       capture_output=True, text=True, timeout=180)
    assert r.returncode == 0, r.stdout + r.stderr
    table = json.loads((out / "result.json").read_text())["table4"]
    for name, flown in table["flown"].items():
        offline = table["offline"][name]
        # Telemetry is sampled at 50 Hz: one sample (0.02 s) is the timing resolution.
        tol = 0.05 if name != "zdot" else 0.005
        assert flown["peak"] == pytest.approx(offline["peak"], abs=tol), name
        assert flown["final"] == pytest.approx(offline["final"], abs=tol), name
        assert flown["t_peak_s"] == pytest.approx(offline["t_peak_s"], abs=0.021), name
