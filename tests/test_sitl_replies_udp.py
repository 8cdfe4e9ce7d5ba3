"""Replies over real UDP from a `quadsitl sim` process, with pymavlink: the empty log list, PX4's gyro
calibration sequence, and the exit report naming what was dropped on purpose. Every wait is bounded."""

from __future__ import annotations

import time

import pytest
from pymavlink.dialects.v20 import ardupilotmega as M

from quadsitl.runtime.testing import SimProcess, free_udp_ports
from tests.test_sitl_udp import command, connect, wait

pytestmark = pytest.mark.network
SPEED = 10


def test_log_list_calibration_and_dropped_messages_in_the_exit_report():
    (port,) = free_udp_ports(1)
    with SimProcess("--speed", str(SPEED), "--mavlink", f"udpout:127.0.0.1:{port}") as sim:
        sim.wait_banner()
        m = connect(port)
        m.mav.log_request_list_send(m.target_system, 1, 0, 0xFFFF)
        entry = wait(m, "LOG_ENTRY", 3)
        assert (entry.id, entry.num_logs, entry.last_log_num) == (0, 0, 0)

        assert command(m, M.MAV_CMD_PREFLIGHT_CALIBRATION, 1) == M.MAV_RESULT_ACCEPTED
        said = []
        deadline = time.monotonic() + 3 / SPEED + 5
        while not said or said[-1] != "[cal] calibration done: gyro":
            assert time.monotonic() < deadline, said
            said.append(wait(m, "STATUSTEXT", 5).text)
        cal = [t for t in said if t.startswith("[cal]")]
        assert cal[0] == "[cal] calibration started: 2 gyro"
        assert [t for t in cal if "progress" in t] == [f"[cal] progress <{p}>" for p in range(0, 101, 5)]

        for _ in range(5):
            m.mav.set_gps_global_origin_send(1, 0, 0, 0)
        for _ in range(2):
            m.mav.set_home_position_send(1, 0, 0, 0, 0, 0, 0, [1, 0, 0, 0], 0, 0, 0)
        m.mav.play_tune_send(1, 1, b"MFT200L16")  # consumed: not in the report
        m.mav.ping_send(0, 7, 0, 0)  # answered after everything above, which arrived on the same socket
        wait(m, "PING", 3, lambda p: p.seq == 7)
        m.close()
        assert sim.stop() == 0
    line = next(x for x in sim.stderr.splitlines() if "dropped on purpose" in x)
    assert line.endswith("dropped on purpose (not implemented): SET_GPS_GLOBAL_ORIGIN 5, SET_HOME_POSITION 2; "
                         "not handled: none"), line
