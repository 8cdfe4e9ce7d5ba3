"""Replay tapes (runtime/tape.py): a real UDP session recorded, flown again with no client."""

from __future__ import annotations

import json
import subprocess
import sys
import time

import pytest
from pymavlink import mavutil

from quadsitl.autopilot import battery_failsafe
from quadsitl.runtime import tape
from quadsitl.runtime.testing import SimProcess, free_udp_ports
from tests.test_sitl_udp import wait

pytestmark = pytest.mark.network


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    """A session: pymavlink over UDP on 127.0.0.1 arms, takes off, sets a parameter and asks for
    messages, through a link that loses and delays on purpose; recorded with --tape."""
    path = tmp_path_factory.mktemp("tape") / "session.tape"
    (port,) = free_udp_ports(1)
    url = f"udpin:127.0.0.1:{port}?loss=5%&delay=30ms&seed=9"
    with SimProcess("--mavlink", url, "--speed", "2", "--tape", str(path)) as sim:
        sim.wait_banner(60)
        m = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=255, source_component=190)
        try:
            deadline = time.monotonic() + 10
            while m.wait_heartbeat(timeout=0.5) is None:  # 5 % loss: say hello until heard
                assert time.monotonic() < deadline, "no heartbeat"
                m.mav.heartbeat_send(6, 8, 0, 0, 0)
            m.mav.param_set_send(1, 1, b"MPC_XY_CRUISE", 3.0, 9)
            m.mav.command_long_send(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0)  # arm
            m.mav.command_long_send(1, 1, 22, 0, 0, 0, 0, 0, float("nan"), float("nan"), 488 + 3)
            for _ in range(20):
                m.mav.heartbeat_send(6, 8, 0, 0, 0)
                m.mav.command_long_send(1, 1, 512, 0, 148, 0, 0, 0, 0, 0, 0)  # AUTOPILOT_VERSION
                wait(m, "ATTITUDE", 2.0)
                time.sleep(0.1)
        finally:
            m.close()
        sim.stop()
    return path


@pytest.mark.exclusive
def test_a_recorded_udp_session_replays_byte_for_byte(recorded):
    header, records = tape.read(str(recorded))
    assert header["version"] and header["build"] == tape.build_id() and header["epoch"] > 1e9
    assert sum("rx" in r for r in records) > 20 and sum("tx" in r for r in records) > 500
    wall = time.monotonic()
    result = tape.replay(str(recorded))
    wall = time.monotonic() - wall
    assert result.identical, result.difference
    assert result.compared == sum("tx" in r for r in records) and not result.notes
    assert wall < result.sim.t / 2, (wall, result.sim.t)  # the session ran at 2x: the replay beats it


def test_another_build_is_reported_with_the_first_message_that_differs(recorded, monkeypatch):
    monkeypatch.setattr(battery_failsafe, "IDEAL_V", battery_failsafe.IDEAL_V + 0.001)  # a changed build
    result = tape.replay(str(recorded))
    assert not result.identical
    assert "SYS_STATUS" in result.difference and "voltage_battery" in result.difference


def test_replay_until_writes_the_vehicle_state_and_the_command_line_works(recorded, tmp_path):
    out = tmp_path / "state.json"
    done = subprocess.run([sys.executable, "-m", "quadsitl", "replay", str(recorded), "--until", "2.5",
                           "--state", str(out)], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert "identical" in done.stderr
    state = json.loads(out.read_text())
    assert state["ticks"] == 250 and state["vehicles"][0]["sysid"] == 1
    assert set(state["vehicles"][0]["state"]) >= {"x", "z", "vz", "psi"}


def test_a_rerun_recording_is_made_from_a_replay(recorded, tmp_path):
    rrd = tmp_path / "replay.rrd"
    done = subprocess.run([sys.executable, "-m", "quadsitl", "replay", str(recorded), "--rerun", "save", str(rrd)],
                          capture_output=True, text=True, timeout=180)
    assert done.returncode == 0, done.stderr
    assert "identical" in done.stderr and rrd.stat().st_size > 10_000


@pytest.mark.clients
def test_a_recorded_mavsdk_offboard_session_replays_byte_for_byte(tmp_path):
    pytest.importorskip("mavsdk")
    from tests.test_clients_mavsdk import CLIENT, run_client

    path = tmp_path / "mavsdk.tape"
    res = run_client(tmp_path, CLIENT, "--tape", str(path))
    assert res["offboard"] and res["disarmed"]
    result = tape.replay(str(path))
    assert result.identical, result.difference
    assert result.compared > 5000


def test_a_recorded_session_of_tcp_clients_coming_and_going_replays_byte_for_byte(tmp_path):
    from tests.test_sitl_tcp import free_tcp_port

    path, port = tmp_path / "tcp.tape", free_tcp_port()
    with SimProcess("--mavlink", f"tcpin:127.0.0.1:{port}", "--speed", "2", "--tape", str(path)) as sim:
        sim.wait_banner(60)
        a, b = (mavutil.mavlink_connection(f"tcp:127.0.0.1:{port}", source_system=s, source_component=190)
                for s in (255, 254))
        try:
            assert a.wait_heartbeat(timeout=5) is not None and b.wait_heartbeat(timeout=5) is not None
            a.mav.command_long_send(1, 1, 511, 0, 30, -1, 0, 0, 0, 0, 0)  # no ATTITUDE on a's link
            wait(a, "COMMAND_ACK", 5.0)
            a.close()
            time.sleep(0.3)
            c = mavutil.mavlink_connection(f"tcp:127.0.0.1:{port}", source_system=253, source_component=190)
            assert c.wait_heartbeat(timeout=5) is not None and wait(c, "ATTITUDE", 2.0)  # a's link, afresh
            c.close()
        finally:
            a.close()
            b.close()
        sim.stop()
    header, records = tape.read(str(path))
    assert [r["link"] for r in records if "open" in r] == [0, 1, 0] and sum("close" in r for r in records) >= 1
    result = tape.replay(str(path))
    assert result.identical, result.difference
