"""What the simulator records and says: the .tlog (each message once), STATUSTEXT (ASCII only),
the console's flight events (rate-limited), the banner (only once the sockets are bound)."""

from __future__ import annotations

import math
import socket
import subprocess
import sys
from collections import Counter

import pytest
from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as M

from quadsitl.core.attitude import quat_from_euler
from quadsitl.mavlink.protocol import Link
from quadsitl.mavlink.tlog import TlogWriter
from quadsitl.sitl.loopback import Loopback
from quadsitl.sitl.server import Server
from quadsitl.sitl.simulator import SimOptions, Simulator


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
