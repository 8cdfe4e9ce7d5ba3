"""The first-hour ground case over real UDP with pymavlink: a reposition into the ground is detected
as a landing and disarms; the next takeoff reaches and holds its target; the landing after it
descends at MPC_LAND_SPEED. Every wait is bounded."""

from __future__ import annotations

import time

import pytest
from pymavlink.dialects.v20 import ardupilotmega as M

from quadsitl.runtime.testing import SimProcess, free_udp_ports
from tests.test_sitl_udp import command, connect, wait

pytestmark = pytest.mark.network
SPEED = 10


def statustext(m, needle: str, timeout_s: float) -> str:
    return wait(m, "STATUSTEXT", timeout_s, lambda s: needle in s.text).text


def test_after_flying_into_the_ground_the_vehicle_disarms_and_flies_normally_again():
    (port,) = free_udp_ports(1)
    with SimProcess("--speed", str(SPEED), "--mavlink", f"udpout:127.0.0.1:{port}") as sim:
        sim.wait_banner()
        m = connect(port)
        home = wait(m, "HOME_POSITION", 5)
        home_alt = home.altitude / 1000
        lat, lon = home.latitude * 1e-7, home.longitude * 1e-7
        assert command(m, M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == 0
        assert command(m, M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, float("nan"), float("nan"),
                       float("nan"), home_alt + 5) == 0
        statustext(m, "Takeoff complete", 20 / SPEED + 5)
        # 20 m below home, AMSL: the vehicle flies into the ground.
        assert command(m, M.MAV_CMD_DO_REPOSITION, -1, 0, 0, float("nan"), lat, lon,
                       home_alt - 20) == 0
        statustext(m, "Landing detected", 20 / SPEED + 5)
        statustext(m, "Landed: disarmed", 5 / SPEED + 5)
        assert command(m, M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == 0
        assert command(m, M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, float("nan"), float("nan"),
                       float("nan"), home_alt + 10) == 0
        statustext(m, "Takeoff complete", 30 / SPEED + 5)
        end = time.monotonic() + 15 / SPEED  # settle
        while time.monotonic() < end:
            m.recv_match(blocking=True, timeout=0.05)
        worst = max(abs(wait(m, "GLOBAL_POSITION_INT", 2).relative_alt - 10000) for _ in range(20))
        assert worst <= 20, f"{worst} mm off a 10 m takeoff"
        assert command(m, M.MAV_CMD_NAV_LAND, 0, 0, 0, float("nan")) == 0
        lpn = wait(m, "LOCAL_POSITION_NED", 30 / SPEED + 5, lambda p: -p.z < 4.0)  # below MPC_LAND_ALT2
        assert lpn.vz == pytest.approx(0.7, abs=0.05)
        statustext(m, "Landed: disarmed", 20 / SPEED + 5)
        m.close()
        assert sim.stop() == 0
