"""The failsafes over real UDP with pymavlink as the client: PX4's GCS-link failsafe fires
COM_DL_LOSS_T after the last GCS heartbeat and not before, and the manual-input one COM_RC_LOSS_T
after the last MANUAL_CONTROL; the times are the simulator's own (ATTITUDE's time_boot_ms)."""

from __future__ import annotations

import time

import pytest
from pymavlink.dialects.v20 import ardupilotmega as M

from quadsitl.runtime.testing import SimProcess, free_udp_ports
from test_sitl_udp import command, connect, set_param, wait

pytestmark = pytest.mark.network


def sim_time(m) -> float:
    """The simulator's newest time (s): the last ATTITUDE in the queue."""
    last = None
    while (msg := m.recv_match(type="ATTITUDE", blocking=False)) is not None:
        last = msg
    return (last or wait(m, "ATTITUDE", 2.0)).time_boot_ms / 1000.0


def failsafe_after(m, t0: float, text: str, timeout: float) -> float:
    """Simulated seconds from t0 until the STATUSTEXT starting with text."""
    wait(m, "STATUSTEXT", timeout, lambda s: s.text.startswith(text))
    return sim_time(m) - t0


def test_px4_gcs_link_and_manual_input_failsafes_over_udp():
    (port,) = free_udp_ports(1)
    with SimProcess("--speed", "2", "--start-altitude", "10", "--mavlink", f"udpout:127.0.0.1:{port}") as sim:
        sim.wait_banner()
        m = connect(port)
        set_param(m, "NAV_DLL_ACT", 1, M.MAV_PARAM_TYPE_INT32)  # Hold
        set_param(m, "COM_DL_LOSS_T", 6.0)
        for _ in range(10):  # a GCS: heartbeats for 2.5 s of wall clock
            time.sleep(0.25)
            m.mav.heartbeat_send(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0)
        last = sim_time(m)
        elapsed = failsafe_after(m, last, "Failsafe: connection to ground station lost", 10.0)
        assert 6.0 - 0.3 <= elapsed <= 6.0 + 0.3, elapsed
        set_param(m, "COM_FAIL_ACT_T", 0.0)
        set_param(m, "COM_RC_LOSS_T", 2.0)
        assert command(m, M.MAV_CMD_DO_SET_MODE, 1, 3, 0) == 0  # POSCTL
        for _ in range(40):
            time.sleep(0.025)
            m.mav.manual_control_send(1, 0, 0, 500, 0, 0)
        last = sim_time(m)
        elapsed = failsafe_after(m, last, "Failsafe: manual control lost", 5.0)
        assert 2.0 - 0.3 <= elapsed <= 2.0 + 0.3, elapsed
        m.close()
        assert sim.stop() == 0
