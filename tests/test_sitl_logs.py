"""What the simulator records and says: the .tlog (each message once), STATUSTEXT (ASCII only),
the console's flight events (rate-limited), the banner (only once the sockets are bound)."""

from __future__ import annotations

import math
import socket
import subprocess
import sys
import time
from collections import Counter

import pytest
from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as M

from quadsitl.core.attitude import quat_from_euler
from quadsitl.mavlink.protocol import Link
from quadsitl.mavlink.tlog import TlogWriter
from quadsitl.autopilot.loopback import Loopback
from quadsitl.runtime.server import CONSOLE_LINES, Console, Server
from quadsitl.autopilot.simulator import SimOptions, Simulator
from quadsitl.runtime.testing import SimProcess, free_udp_ports


def two_link_sim(tlog_path=None, **opts):
    """A Simulator with a GCS and an API link, one client on each, wired to a .tlog the way the
    server wires it."""
    sim = Simulator(SimOptions(**opts), [Link("gcs"), Link("api")])
    tlog = TlogWriter(tlog_path, 0.0) if tlog_path else None
    server = Server(sim, [], 1.0, tlog, log=lambda text: None)
    net = Loopback(sim)
    gcs, api = net.peer(0), net.peer(1)
    for c in (gcs, api):
        c.send(M.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3))
    return sim, server, net, gcs, api


def read_tlog(path) -> list:
    log = mavutil.mavlink_connection(str(path))
    out = []
    while (msg := log.recv_match()) is not None:
        if msg.get_type() != "BAD_DATA":
            out.append(msg)
    log.close()
    return out


# --- the .tlog -----------------------------------------------------------------------------------
def test_the_tlog_holds_each_message_once_however_many_links_carry_it(tmp_path):
    path = tmp_path / "run.tlog"
    sim, server, net, gcs, api = two_link_sim(path)
    net.run(2.0)
    api.send(M.MAVLink_param_request_read_message(1, 1, b"ATT_ROLL_P", -1))  # answered on api only
    gcs.send(M.MAVLink_param_set_message(1, 1, b"ATT_ROLL_P", -5.0, M.MAV_PARAM_TYPE_REAL32))  # refused
    net.run(0.05)
    server.tlog.close()
    texts = [m.text for m in gcs.inbox if m.get_type() == "STATUSTEXT"]
    got = {name: Counter(m.get_type() for m in c.take()) for name, c in (("gcs", gcs), ("api", api))}
    logged = read_tlog(path)
    sent = Counter(m.get_type() for m in logged if m.get_srcSystem() == 1)
    received = Counter(m.get_type() for m in logged if m.get_srcSystem() == 255)
    assert abs(sent["ATTITUDE"] - 50 * 2.05) <= 1.5  # 50 Hz for 2.05 s, not twice that
    assert sent["ATTITUDE"] == got["gcs"]["ATTITUDE"] == got["api"]["ATTITUDE"]
    for kind in set(got["gcs"]) | set(got["api"]):  # each message once: as many as the busier link had
        assert sent[kind] == max(got["gcs"][kind], got["api"][kind]), kind
    # the reply to api's read, then the refused value echoed on both links; the refusal once
    assert sent["PARAM_VALUE"] == 2
    assert [m.text for m in logged if m.get_type() == "STATUSTEXT"] == texts
    assert "".join(texts).startswith("Param refused: ATT_ROLL_P")
    # what arrived is there once per message received
    assert received == Counter({"HEARTBEAT": 2, "PARAM_REQUEST_READ": 1, "PARAM_SET": 1})


# --- STATUSTEXT ----------------------------------------------------------------------------------
def text_bytes(msg) -> bytes:
    """A STATUSTEXT's text as on the wire: the payload after the severity, up to 50 bytes (MAVLink 2
    drops the payload's trailing zeros, so it may be shorter)."""
    buf = msg.get_msgbuf()
    return bytes(buf[11 : 10 + min(buf[1], 51)])


def test_statustext_is_plain_ascii_whatever_the_text_held():
    sim, _server, net, gcs, _api = two_link_sim()
    gcs.take()
    gcs.send(M.MAVLink_param_set_message(1, 1, b"ATT_ROLL_P", -5.0, M.MAV_PARAM_TYPE_REAL32))
    msgs = gcs.take("STATUSTEXT")
    assert msgs and all(text_bytes(m).isascii() for m in msgs)
    assert "".join(m.text for m in msgs) == \
        "Param refused: ATT_ROLL_P: -5.0 is out of range (must be >= 0 and <= 100 N*m/rad)"
    # a setpoint at the Euler singularity guard: its reason is in degrees ("°")
    q = quat_from_euler(0.0, math.radians(89.5), 0.0)
    gcs.send(M.MAVLink_set_attitude_target_message(0, 1, 1, 7, q, 0, 0, 0, 0.5))
    msgs = gcs.take("STATUSTEXT")
    assert all(text_bytes(m).isascii() for m in msgs)
    assert "".join(m.text for m in msgs).startswith(
        "Setpoint rejected: pitch 89.5 deg is at the Euler singularity guard")


@pytest.mark.parametrize("text, wire", [
    ("≥ 0 and ≤ 100 N·m/rad", ">= 0 and <= 100 N*m/rad"),
    ("10° off, 2 kg·m², ±3, Ω → ∞ · é", "10 deg off, 2 kg*m^2, +/-3, ? -> ? * e"),
])
def test_the_statustext_builder_transliterates_what_is_not_ascii(text, wire):
    sim, _server, net, gcs, _api = two_link_sim()
    gcs.take()
    sim.event(M.MAV_SEVERITY_INFO, text)
    net.pump()
    (msg,) = gcs.take("STATUSTEXT")
    assert msg.text == wire


# --- the console ---------------------------------------------------------------------------------
class FakeClock:
    def __init__(self) -> None:
        self.now = 100.0

    def __call__(self) -> float:
        return self.now


def test_the_console_prints_at_most_its_lines_per_period_and_counts_the_rest_once():
    clock, out = FakeClock(), []
    console = Console(out.append, lines=10, period_s=1.0, clock=clock)
    for k in range(25):
        console.on_event(0.0, f"[{k + 1}] Armed")
    assert out == [f"[{k + 1}] Armed" for k in range(10)]
    clock.now += 0.5
    console.poll()  # the period is not over: nothing yet
    assert len(out) == 10
    clock.now += 0.5
    console.poll()
    assert out[10:] == ["quadsitl sim: 15 more flight events not shown (at most 10 lines per 1 s)"]
    console.on_event(0.0, "[1] Disarmed")  # a new period: shown again
    console.close()  # nothing suppressed since: nothing more
    assert out[11:] == ["[1] Disarmed"]


def test_flight_events_and_mode_changes_reach_the_sinks_as_one_line_each():
    sim, _server, net, gcs, _api = two_link_sim(count=2)
    lines: list[str] = []
    sim.sinks.append(Console(lines.append))

    def command(target, cmd, *p):
        gcs.send(M.MAVLink_command_long_message(target, 1, cmd, 0, *(list(p) + [0.0] * (7 - len(p)))))

    command(1, M.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    command(1, M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, math.nan, math.nan, math.nan)
    net.run(5.0)
    gcs.send(M.MAVLink_set_position_target_local_ned_message(0, 2, 1, 1, 0b110111111000, 0, 0, -1,
                                                             0, 0, 0, 0, 0, 0, 0, 0))
    command(2, M.MAV_CMD_DO_SET_MODE, 129, 6, 0)  # vehicle 2 into OFFBOARD: a setpoint is fresh
    command(2, M.MAV_CMD_DO_SET_MODE, 129, 3, 0)
    gcs.send(M.MAVLink_param_set_message(2, 1, b"ATT_ROLL_P", -5.0, M.MAV_PARAM_TYPE_REAL32))
    assert lines == ["[1] Armed", "[1] Taking off to 2.5 m", "[1] Mode: AUTO_TAKEOFF",
                     "[1] Takeoff complete", "[1] Mode: AUTO_LOITER",
                     "[2] Mode: OFFBOARD", "[2] Mode: POSCTL",
                     "[2] Param refused: ATT_ROLL_P: -5.0 is out of range (must be ≥ 0 and ≤ 100 N·m/rad)"]


def client(port: int):
    m = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=255, source_component=190)
    deadline = time.monotonic() + 10
    while time.monotonic() < deadline:  # udpin link: the simulator streams once it has heard us
        m.mav.heartbeat_send(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0)
        if m.recv_match(type="HEARTBEAT", blocking=True, timeout=0.5) is not None:
            return m
    raise TimeoutError("no heartbeat from the simulator")


@pytest.mark.network
def test_the_sim_console_prints_arming_and_mode_changes():
    (port,) = free_udp_ports(1)
    with SimProcess("--speed", "5", "--mavlink", f"udpin:127.0.0.1:{port}") as sim:
        sim.wait_banner()
        m = client(port)
        m.mav.command_long_send(1, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)
        assert sim.read_until("Armed")[-1].strip() == "[1] Armed"
        m.mav.command_long_send(1, 1, M.MAV_CMD_DO_SET_MODE, 0, 129, 3, 0, 0, 0, 0, 0)
        assert sim.read_until("Mode:")[-1].strip() == "[1] Mode: POSCTL"
        m.close()


@pytest.mark.network
def test_a_swarm_arming_at_once_is_rate_limited_on_the_console():
    (port,) = free_udp_ports(1)
    with SimProcess("--count", "250", "--speed", "5", "--mavlink", f"udpin:127.0.0.1:{port}") as sim:
        sim.wait_banner(timeout=60)
        m = client(port)
        m.mav.command_long_send(0, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)  # all 250
        lines = sim.read_until("more flight events not shown")
        m.close()
    armed = [x for x in lines if x.endswith("] Armed\n")]
    assert len(armed) == CONSOLE_LINES
    assert lines[-1].startswith(f"quadsitl sim: {250 - CONSOLE_LINES} more flight events not shown")


@pytest.mark.network
def test_the_banner_is_not_printed_when_a_port_is_taken():
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    try:
        r = subprocess.run([sys.executable, "-m", "quadsitl", "sim", "--mavlink", f"udpin:127.0.0.1:{port}"],
                           capture_output=True, text=True, timeout=60)
    finally:
        s.close()
    assert r.returncode == 1 and "already in use" in r.stderr
    assert r.stdout == ""  # no banner, no "Ctrl-C stops." for a simulator that never ran
