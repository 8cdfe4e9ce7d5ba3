"""Numerical faults are contained to their vehicle, and failsafes run on simulated time."""

from __future__ import annotations

import asyncio
import math
import threading
import time

import pytest
from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as M

from quadsitl.core import record as rec
from quadsitl.mavlink.endpoints import parse_url
from quadsitl.mavlink.protocol import Link
from quadsitl.autopilot.loopback import Loopback
from quadsitl.runtime.server import Server
from quadsitl.autopilot.simulator import SimOptions, Simulator
from quadsitl.runtime.testing import free_udp_ports

REBOOT = M.MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN


def two_vehicles():
    sim = Simulator(SimOptions(start_altitude_m=5, count=2), [Link("api")])
    net = Loopback(sim)
    return sim, net, net.peer(0)


def by_sys(msgs, sysid):
    return [m for m in msgs if m.get_srcSystem() == sysid]


def command(peer, sysid, cmd, *p):
    p = list(p) + [0.0] * (7 - len(p))
    peer.send(M.MAVLink_command_long_message(sysid, 1, cmd, 0, *p))
    acks = [a for a in by_sys(peer.take("COMMAND_ACK"), sysid) if a.command == cmd]
    assert len(acks) == 1
    return acks[0].result


def failed_then_reset(sim, net, peer, fault):
    """Apply `fault` to vehicle 0; check containment, reporting, and the reset."""
    peer.send(M.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3))
    fault()
    net.run(1.0)
    assert sim.fleet.status(0) != rec.STATUS_OK and sim.fleet.status(1) == rec.STATUS_OK
    got = peer.take()
    texts = [m.text for m in by_sys(got, 1) if m.get_type() == "STATUSTEXT"]
    assert any(t.startswith("Vehicle stopped") for t in texts)
    hb1 = [m for m in by_sys(got, 1) if m.get_type() == "HEARTBEAT"]
    hb2 = [m for m in by_sys(got, 2) if m.get_type() == "HEARTBEAT"]
    assert hb1 and all(h.system_status == M.MAV_STATE_CRITICAL for h in hb1[1:])
    assert hb2 and all(h.system_status == M.MAV_STATE_ACTIVE for h in hb2)
    # telemetry keeps flowing for both; the healthy one still hovers and obeys
    assert len([m for m in by_sys(got, 1) if m.get_type() == "ATTITUDE"]) >= 49
    assert len([m for m in by_sys(got, 2) if m.get_type() == "ATTITUDE"]) >= 49
    assert abs(sim.vehicles[1].row[rec.Z] + 5.0) < 0.05
    assert command(peer, 2, M.MAV_CMD_NAV_LAND) == M.MAV_RESULT_ACCEPTED
    # the documented reset: reboot, accepted even armed because the vehicle has failed
    assert command(peer, 1, REBOOT, 1) == M.MAV_RESULT_ACCEPTED
    net.run(1.0)
    assert sim.fleet.status(0) == rec.STATUS_OK and abs(sim.vehicles[0].row[rec.Z] + 5.0) < 0.05
    hb1 = [m for m in by_sys(peer.take("HEARTBEAT"), 1)]
    assert hb1 and hb1[-1].system_status == M.MAV_STATE_ACTIVE
    assert sim.counters.handler_errors == 0


def test_nan_in_the_state():
    sim, net, peer = two_vehicles()
    failed_then_reset(sim, net, peer, lambda: sim.fleet.ws.__setitem__((0, rec.VX), math.nan))


def test_euler_singularity():
    sim, net, peer = two_vehicles()
    failed_then_reset(sim, net, peer, lambda: sim.fleet.ws.__setitem__((0, rec.THETA), math.radians(89.99)))


def test_divergent_gains():
    sim, net, peer = two_vehicles()

    def diverge():
        for name in ("ATT_PITCH_P", "ATT_PITCH_D", "ATT_ROLL_D"):
            peer.send(M.MAVLink_param_set_message(1, 1, name.encode(), 100.0, M.MAV_PARAM_TYPE_REAL32))
        sim.fleet.ws[0, rec.Q] = 0.5  # a nudge for the unstable loop to grow
    failed_then_reset(sim, net, peer, diverge)
    assert sim.vehicles[0].config.gains.pitch_d == 100.0  # parameters survive the reset


def test_reboot_of_a_healthy_armed_vehicle_is_still_refused():
    _sim, _net, peer = two_vehicles()
    assert command(peer, 1, REBOOT, 1) == M.MAV_RESULT_DENIED


def test_gcs_heartbeat_loss_changes_nothing():
    """PX4's default NAV_DLL_ACT = 0: data-link loss is not a failsafe. A vehicle that heard one GCS
    heartbeat and then nothing for 30 s stays in its mode, armed, where it was."""
    sim, net, peer = two_vehicles()
    peer.send(M.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3))
    before = [(v.mode, v.armed) for v in sim.vehicles]
    net.run(30.0)
    assert [(v.mode, v.armed) for v in sim.vehicles] == before
    assert abs(sim.vehicles[0].row[rec.Z] + 5.0) < 0.05


def _serve_in_thread(server: Server):
    """Run the server until the returned stop() is called."""
    box: dict = {}

    async def main():
        box["loop"], box["stop"] = asyncio.get_running_loop(), asyncio.Event()
        await server.run(box["stop"])
    th = threading.Thread(target=lambda: asyncio.run(main()), daemon=True)
    th.start()

    def stop():
        if "loop" in box:
            box["loop"].call_soon_threadsafe(box["stop"].set)
        th.join(timeout=30)
    return stop


@pytest.mark.network
@pytest.mark.parametrize("speed", [1.0, math.inf], ids=["speed1", "speedmax"])
def test_offboard_loss_holds_within_timeout_plus_one_step(speed):
    (port,) = free_udp_ports(1)
    ep = parse_url(f"udpin:127.0.0.1:{port}")
    sim = Simulator(SimOptions(start_altitude_m=5), [Link(ep.name)])
    server = Server(sim, [ep], speed, log=lambda text: None)
    arrivals: list[float] = []  # ground truth: simulated time of each setpoint's arrival
    take = sim.vehicles[0].on_attitude_target

    def record(msg, t):
        arrivals.append(t)
        take(msg, t)
    sim.vehicles[0].on_attitude_target = record
    stop = _serve_in_thread(server)
    try:
        deadline = time.monotonic() + 10
        while not server.ready.is_set() and time.monotonic() < deadline:  # the socket is bound
            time.sleep(0.01)
        m = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=255, source_component=190)
        q = (1.0, 0.0, 0.0, 0.0)
        deadline = time.monotonic() + 10
        sent = 0
        while time.monotonic() < deadline and sent < 60:  # setpoints, with OFFBOARD asked for once in
            m.mav.set_attitude_target_send(0, 1, 1, 0b111, q, 0, 0, 0, 0.5)
            sent += 1
            if sent == 5:
                m.mav.command_long_send(1, 1, M.MAV_CMD_DO_SET_MODE, 0, 1, 6, 0, 0, 0, 0, 0)
            time.sleep(0.01 if speed == 1.0 else 0.0005)
        held = None
        deadline = time.monotonic() + 10
        while time.monotonic() < deadline and held is None:
            hb = m.recv_match(type="HEARTBEAT", blocking=True, timeout=0.5)
            if hb is not None and hb.custom_mode == sim.personality.mode("AUTO_LOITER").custom_mode \
                    and any(e[2].startswith("Failsafe") for e in sim.events):
                held = hb
        assert held is not None, "no Hold after the setpoints stopped"
        m.close()
    finally:
        stop()
    v = sim.vehicles[0]
    loss = v.config.setpoints.offboard_loss_s
    assert v.setpoints_accepted == sent == len(arrivals)
    # At full speed the client cannot keep up, so a gap may open while it still sends: every
    # failsafe must come more than COM_OF_LOSS_T, and at most one step more, after the last arrival.
    failsafes = [e[0] for e in sim.events if e[2].startswith("Failsafe")]
    assert failsafes
    for t_failsafe in failsafes:
        last = max(a for a in arrivals if a <= t_failsafe)
        assert loss < t_failsafe - last <= loss + sim.dt + 1e-9


@pytest.mark.parametrize("personality,mode,text", [("px4", "OFFBOARD", "Failsafe"),
                                                   ("ardupilot", "GUIDED", "Setpoints timed out")])
@pytest.mark.parametrize("last_at", [0.5, 0.99])
def test_setpoint_loss_timing_in_memory(personality, mode, text, last_at):
    """The loss reaction comes more than COM_OF_LOSS_T (PX4: Hold) or GUID_TIMEOUT (ArduCopter: stays
    in GUIDED, levels and holds altitude) and at most one step after the last setpoint."""
    sim = Simulator(SimOptions(start_altitude_m=5, personality=personality), [Link("api")])
    net = Loopback(sim)
    peer = net.peer(0)
    v = sim.vehicles[0]
    peer.send(M.MAVLink_set_attitude_target_message(0, 1, 1, 0b111, (1, 0, 0, 0), 0, 0, 0, 0.5))
    assert v.set_mode(sim.personality.mode(mode), sim.t) == M.MAV_RESULT_ACCEPTED
    net.run(last_at)
    peer.send(M.MAVLink_set_attitude_target_message(0, 1, 1, 0b111, (1, 0, 0, 0), 0, 0, 0, 0.5))
    arrived = v.setpoint_t
    loss = v.config.setpoints.offboard_loss_s  # COM_OF_LOSS_T (px4) or GUID_TIMEOUT (ardupilot)
    net.run(loss + 1.0)
    (t_lost,) = [t for t, _, s in sim.events if s.startswith(text)]
    assert loss < t_lost - arrived <= loss + sim.dt + 1e-9
    if personality == "px4":
        assert v.mode.name == "AUTO_LOITER"
    else:
        assert v.mode.name == "GUIDED" and abs(v.row[rec.Z] + 5.0) < 0.1  # ArduCopter holds in GUIDED
