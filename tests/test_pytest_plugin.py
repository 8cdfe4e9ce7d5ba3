"""The `quadsitl_vehicle` fixture, used as a user would: here, and from a fresh project."""

import math
import subprocess
import sys
import textwrap
import time

import pytest
from pymavlink import mavutil

pytestmark = pytest.mark.network


def _offboard_roll(conn, roll_deg, seconds, sim):
    """Stream a SET_ATTITUDE_TARGET (climb-rate thrust 0.5 holds altitude) and enter OFFBOARD."""
    from quadsitl.core.attitude import quat_from_euler

    q = quat_from_euler(math.radians(roll_deg), 0.0, 0.0)
    base, main, sub = mavutil.px4_map["OFFBOARD"]
    end = sim.sim_time + seconds
    sent = 0
    deadline = time.monotonic() + 30
    while sim.sim_time < end and time.monotonic() < deadline:
        conn.mav.set_attitude_target_send(0, 1, 1, 0b111, q, 0, 0, 0, 0.5)
        sent += 1
        if sent == 2:
            conn.mav.command_long_send(1, 1, mavutil.mavlink.MAV_CMD_DO_SET_MODE, 0,
                                       base, main, sub, 0, 0, 0, 0)
        time.sleep(0.02 / sim.speed)
    return sent


@pytest.mark.quadsitl(start_altitude=5, speed=5)
def test_fixture_serves_a_pymavlink_client_and_ground_truth(quadsitl_vehicle):
    sim = quadsitl_vehicle
    conn = mavutil.mavlink_connection(sim.api_url, source_system=255, source_component=190)
    try:
        hb = conn.wait_heartbeat(timeout=10)
        assert hb is not None and hb.get_srcComponent() == 1
        conn.mav.param_set_send(1, 1, b"ATT_THR_MODE", 1, mavutil.mavlink.MAV_PARAM_TYPE_INT32)
        assert sim.state()[2] == pytest.approx(-5.0, abs=0.05)  # hovering at 5 m
        _offboard_roll(conn, -10.0, 3.0, sim)
        sim.wait_attitude(roll_deg=-10, tol_deg=1.0, within_s=2.0)
        assert sim.attitude_deg()[0] == pytest.approx(-10, abs=1.0)
    finally:
        conn.close()


@pytest.mark.exclusive
@pytest.mark.quadsitl(speed=50)
def test_waits_are_in_simulated_time_and_bounded(quadsitl_vehicle):
    from quadsitl.testing import WaitTimeout

    sim = quadsitl_vehicle
    t0 = sim.sim_time
    wall = time.monotonic()
    sim.wait_sim_time(5.0)
    assert sim.sim_time - t0 >= 5.0
    assert time.monotonic() - wall < 5.0  # 5 simulated seconds at 50× real time
    with pytest.raises(WaitTimeout, match="not reached within 0.5 s"):
        sim.wait_attitude(roll_deg=45, within_s=0.5)  # landed and disarmed: never


def test_fixture_works_from_a_fresh_project(tmp_path):
    """A project that only depends on quadsitl: no conftest, the fixture comes from the plugin."""
    project = tmp_path / "my_project"
    (project / "tests").mkdir(parents=True)
    (project / "pyproject.toml").write_text(textwrap.dedent("""\
        [project]
        name = "my-offboard-app"
        version = "0.0.1"
        dependencies = ["quadsitl"]
        """))
    (project / "tests" / "test_hover.py").write_text(textwrap.dedent("""\
        import pytest
        from pymavlink import mavutil

        @pytest.mark.quadsitl(start_altitude=3, speed=20)
        def test_vehicle_hovers(quadsitl_vehicle):
            conn = mavutil.mavlink_connection(quadsitl_vehicle.api_url)
            assert conn.wait_heartbeat(timeout=10) is not None
            quadsitl_vehicle.wait_sim_time(2.0)
            assert abs(quadsitl_vehicle.state()[2] + 3.0) < 0.05
            conn.close()
        """))
    r = subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider"],
                       cwd=project, capture_output=True, text=True, timeout=180)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "1 passed" in r.stdout
