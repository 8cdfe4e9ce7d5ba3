"""Missions with the real clients over UDP: pymavlink for the protocol's errors and timeouts, MAVSDK
(mission: upload, download equals upload, start, progress to the last item, clear; mission_raw:
import of a QGroundControl .plan, upload, fly) with the px4 personality, and MAVProxy's `wp load`,
`wp list` and `mode auto` with the ardupilot personality. Every wait is bounded."""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap
import time

import pytest
from pymavlink import mavutil

from quadsitl.autopilot.telemetry import Home
from quadsitl.runtime.testing import SimProcess, free_udp_ports

pytestmark = [pytest.mark.network]
HOME = Home()


def _connect(port: int):
    m = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=255, source_component=190)
    assert m.wait_heartbeat(timeout=10) is not None
    return m


def _recv(m, types, timeout: float, cond=lambda msg: True):
    """The first message of these types satisfying cond within timeout seconds (wall), or None."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        msg = m.recv_match(type=types, blocking=True, timeout=0.2)
        if msg is not None and cond(msg):
            return msg
    return None


def _item(m, seq, command, north=0.0, frame=6, current=0):
    g = HOME.offset(north, 0.0)
    return m.mav.mission_item_int_encode(1, 1, seq, frame, command, current, 1, 0, 0, 0, float("nan"),
                                         round(g.lat_deg * 1e7), round(g.lon_deg * 1e7), 10.0, 0)


@pytest.mark.parametrize("personality", ["px4", "ardupilot"])
def test_pymavlink_unsupported_item_and_frame_get_their_results(personality):
    (port,) = free_udp_ports(1)
    with SimProcess("--speed", "4", "--personality", personality, "--mavlink", f"udpout:127.0.0.1:{port}") as sim:
        sim.wait_banner()
        m = _connect(port)
        try:
            cases = [(_item(m, 1, 16, 10, frame=1), 2)]  # MAV_FRAME_LOCAL_NED: UNSUPPORTED_FRAME
            cases.append((_item(m, 1, 31000, 10), 3))  # a command neither autopilot knows: UNSUPPORTED
            for bad, result in cases:
                m.mav.mission_count_send(1, 1, 2, 0)
                req = _recv(m, ["MISSION_REQUEST", "MISSION_REQUEST_INT"], 5)
                assert req is not None and req.seq == 0
                m.mav.send(_item(m, 0, 16, 0, current=1))
                req = _recv(m, ["MISSION_REQUEST", "MISSION_REQUEST_INT"], 5, lambda r: r.seq == 1)
                assert req is not None
                m.mav.send(bad)
                ack = _recv(m, "MISSION_ACK", 5)
                assert ack is not None and (ack.type, ack.mission_type) == (result, 0)
        finally:
            m.close()


@pytest.mark.parametrize("personality,timeout_s,retry_s,result", [("px4", 5.0, 0.25, None), ("ardupilot", 8.0, 1.0, 15)])
def test_pymavlink_upload_timeout(personality, timeout_s, retry_s, result):
    """A client that sends MISSION_COUNT and then nothing: requested again every retry_s, then the
    upload is given up after timeout_s of simulated time (PX4: "Operation timeout", no ACK;
    ArduCopter: MAV_MISSION_OPERATION_CANCELLED)."""
    speed = 4
    (port,) = free_udp_ports(1)
    with SimProcess("--speed", str(speed), "--personality", personality, "--mavlink", f"udpout:127.0.0.1:{port}") as sim:
        sim.wait_banner()
        m = _connect(port)
        try:
            m.mav.mission_count_send(1, 1, 3, 0)
            requests, texts, ack = [], [], None
            deadline = time.monotonic() + timeout_s / speed + 3
            while time.monotonic() < deadline and ack is None and not any("timeout" in t for t in texts):
                msg = m.recv_match(type=["MISSION_REQUEST", "MISSION_REQUEST_INT", "MISSION_ACK", "STATUSTEXT"],
                                   blocking=True, timeout=0.2)
                if msg is None:
                    continue
                kind = msg.get_type()
                if kind == "MISSION_ACK":
                    ack = msg
                elif kind == "STATUSTEXT":
                    texts.append(msg.text)
                else:
                    requests.append(msg)
            assert len(requests) == pytest.approx(timeout_s / retry_s, abs=2) and {r.seq for r in requests} == {0}
            if result is None:
                assert "Operation timeout" in texts
                assert _recv(m, "MISSION_ACK", 1.0) is None
            else:
                ack = ack or _recv(m, "MISSION_ACK", 2.0)
                assert ack is not None and ack.type == result
        finally:
            m.close()


MAVSDK_IMPORTS = textwrap.dedent('''
    import asyncio, json, math, sys
    from mavsdk.asyncio import Mavsdk, Configuration, ComponentType
    from mavsdk.asyncio.plugins.action import ActionAsync
    from mavsdk.asyncio.plugins.mission import MissionAsync, MissionItem, MissionPlan
    from mavsdk.asyncio.plugins.mission_raw import MissionRawAsync
    from mavsdk.asyncio.plugins.telemetry import TelemetryAsync

    PLAN = sys.argv[2]

    async def session(fly):
        """Connect, wait for a healthy vehicle, fly(action, mission, mission_raw, telemetry), report."""
        cfg = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
        async with Mavsdk(cfg) as sdk:
            await sdk.add_any_connection(f"udpin://127.0.0.1:{PORT}")
            drone = await sdk.first_autopilot(timeout_s=15.0)
            tel = TelemetryAsync(drone)
            await first(tel.subscribe_health(), lambda h: h.is_global_position_ok and h.is_home_position_ok, 15)
            await fly(ActionAsync(drone), MissionAsync(drone), MissionRawAsync(drone), tel)
        print("RESULT " + json.dumps(out), flush=True)

    def item(lat, lon):
        return MissionItem(latitude_deg=lat, longitude_deg=lon, relative_altitude_m=10.0, speed_m_s=5.0,
                           is_fly_through=True, camera_action=MissionItem.CameraAction.NONE,
                           vehicle_action=MissionItem.VehicleAction.NONE)
''')
MAVSDK_CLIENT = textwrap.dedent('''

    async def fly(action, mission, raw, tel):
        lat0, lon0 = 47.397742, 8.545594
        plan = [item(lat0 + 2.7e-4, lon0), item(lat0 + 2.7e-4, lon0 + 4e-4), item(lat0, lon0 + 4e-4)]
        await asyncio.wait_for(mission.upload_mission(MissionPlan(plan)), 20)
        log("uploaded")
        got = (await asyncio.wait_for(mission.download_mission(), 20)).mission_items
        log("download_equals_upload", [(round(i.latitude_deg, 7), round(i.longitude_deg, 7), i.relative_altitude_m)
                                       for i in got] == [(round(i.latitude_deg, 7), round(i.longitude_deg, 7),
                                                          i.relative_altitude_m) for i in plan])
        await asyncio.wait_for(action.arm(), 10)
        await asyncio.wait_for(mission.start_mission(), 10)
        log("started")
        p = await first(mission.subscribe_mission_progress(), lambda p: p.current == p.total == 3, 90)
        log("progress", [p.current, p.total])
        log("finished", await mission.is_mission_finished())
        await asyncio.wait_for(mission.clear_mission(), 10)
        left = (await asyncio.wait_for(raw.download_mission(), 10))
        log("cleared", len(left) == 0)
        imported = await raw.import_qgroundcontrol_mission(PLAN)
        items = imported.mission_items
        log("imported", [i.command for i in items])
        await asyncio.wait_for(raw.upload_mission(items), 20)
        back = await asyncio.wait_for(raw.download_mission(), 20)
        log("raw_roundtrip", [(b.command, b.frame, b.x, b.y, b.z) for b in back]
            == [(i.command, i.frame, i.x, i.y, i.z) for i in items])
        await asyncio.wait_for(raw.start_mission(), 10)
        p = await first(raw.subscribe_mission_progress(), lambda p: p.current == p.total == len(items), 90)
        log("raw_progress", [p.current, p.total])

    asyncio.run(session(fly))
''')

# The ardupilot personality: MAVSDK's mission plugin writes its first item where ArduPilot keeps home
# (item 0) and cannot download a mission whose item 0 is home in MAV_FRAME_GLOBAL ("Waypoint frame
# 0 not supported": UNSUPPORTED), as with ArduCopter itself; mission_raw (the .plan import puts home
# first for ArduPilot) uploads, downloads and flies it, started in the air (MAVSDK sends no
# MISSION_START, which AUTO on the ground waits for).
MAVSDK_ARDUPILOT_CLIENT = textwrap.dedent('''

    async def fly(action, mission, raw, tel):
        lat0, lon0 = 47.397742, 8.545594
        await asyncio.wait_for(mission.upload_mission(MissionPlan([item(lat0 + 2.7e-4, lon0), item(lat0, lon0 + 4e-4)])), 20)
        stored = await asyncio.wait_for(raw.download_mission(), 20)
        log("mission_plugin_first_item_is_home", [(i.seq, i.command) for i in stored])
        try:
            await asyncio.wait_for(mission.download_mission(), 20)
            log("mission_plugin_download", "ok")
        except Exception as e:
            log("mission_plugin_download", type(e).__name__ + ": " + str(e).split(";")[0])
        imported = (await raw.import_qgroundcontrol_mission(PLAN)).mission_items
        log("imported", [i.command for i in imported])
        await asyncio.wait_for(raw.upload_mission(imported), 20)
        back = await asyncio.wait_for(raw.download_mission(), 20)
        log("raw_roundtrip", [(b.command, b.frame, b.x, b.y, b.z) for b in back[1:]]
            == [(i.command, i.frame, i.x, i.y, i.z) for i in imported[1:]])
        await asyncio.wait_for(action.arm(), 10)
        await asyncio.wait_for(action.set_takeoff_altitude(10.0), 10)
        await asyncio.wait_for(action.takeoff(), 10)
        await first(tel.subscribe_position(), lambda p: p.relative_altitude_m > 8.0, 20)
        await asyncio.wait_for(raw.start_mission(), 10)
        log("started")
        # MISSION_COUNT counts home (item 0): the last item is current at total - 1
        p = await first(raw.subscribe_mission_progress(), lambda p: p.current == p.total - 1, 60)
        log("raw_progress", [p.current, p.total])

    asyncio.run(session(fly))
''')


def qgc_plan(path):
    """A QGroundControl .plan: takeoff to 10 m, two waypoints (the second with a 2 s hold), return."""
    def simple(jump_id, command, frame, params):
        return {"type": "SimpleItem", "autoContinue": True, "command": command, "doJumpId": jump_id,
                "frame": frame, "params": params, "Altitude": 10, "AltitudeMode": 1, "AMSLAltAboveTerrain": None}
    a, b = HOME.offset(30, 0), HOME.offset(30, 30)
    items = [simple(1, 22, 3, [0, 0, 0, None, HOME.lat_deg, HOME.lon_deg, 10]),
             simple(2, 16, 3, [0, 0, 0, None, a.lat_deg, a.lon_deg, 10]),
             simple(3, 16, 3, [2, 0, 0, None, b.lat_deg, b.lon_deg, 10]),
             simple(4, 20, 2, [0, 0, 0, 0, 0, 0, 0])]
    path.write_text(json.dumps({
        "fileType": "Plan", "version": 1, "groundStation": "QGroundControl",
        "geoFence": {"circles": [], "polygons": [], "version": 2}, "rallyPoints": {"points": [], "version": 2},
        "mission": {"version": 2, "firmwareType": 12, "vehicleType": 2, "cruiseSpeed": 15, "hoverSpeed": 5,
                    "plannedHomePosition": [HOME.lat_deg, HOME.lon_deg, HOME.alt_m], "items": items}}))
    return path


@pytest.mark.clients
@pytest.mark.parametrize("personality", ["px4", "ardupilot"])
def test_mavsdk_uploads_flies_downloads_clears_and_imports_a_plan(tmp_path, personality):
    pytest.importorskip("mavsdk")
    from test_clients_mavsdk import HELPERS

    (port,) = free_udp_ports(1)
    script = tmp_path / "mavsdk_mission.py"
    client = MAVSDK_CLIENT if personality == "px4" else MAVSDK_ARDUPILOT_CLIENT
    script.write_text(MAVSDK_IMPORTS + HELPERS + client)
    plan = qgc_plan(tmp_path / "square.plan")
    with SimProcess("--speed", "4", "--personality", personality, "--mavlink", f"udpout:127.0.0.1:{port}") as sim:
        sim.wait_banner()
        r = subprocess.run([sys.executable, str(script), str(port), str(plan)], capture_output=True, text=True,
                           timeout=240)
        sim.stop()
    line = next((x for x in r.stdout.splitlines() if x.startswith("RESULT ")), None)
    assert line is not None, f"MAVSDK client failed:\n{r.stdout}\n{r.stderr[-3000:]}\nsim:\n{sim.stderr[-2000:]}"
    res = json.loads(line[7:])
    if personality == "ardupilot":
        # the mission plugin's first waypoint (seq 0) is taken as home, its DO_CHANGE_SPEEDs follow
        assert res["mission_plugin_first_item_is_home"] == [[0, 16], [1, 178], [2, 16], [3, 178]]
        assert res["mission_plugin_download"] == "MissionError: UNSUPPORTED"
        assert res["imported"] == [16, 22, 16, 16, 20]  # MAVSDK puts the plan's home first
        assert res["raw_roundtrip"] and res["started"] and res["raw_progress"] == [4, 5]
        return
    assert res["uploaded"] and res["download_equals_upload"] and res["started"]
    assert res["progress"] == [3, 3] and res["finished"] and res["cleared"]
    assert res["imported"] == [22, 16, 16, 20] and res["raw_roundtrip"] and res["raw_progress"] == [4, 4]


def wpl_file(path):
    """A MAVProxy/QGC WPL 110 file: home, takeoff to 10 m, two waypoints (the first with a 2 s hold), land."""
    a, b = HOME.offset(30, 0), HOME.offset(30, 30)
    rows = [(0, 1, 0, 16, 0, HOME.lat_deg, HOME.lon_deg, HOME.alt_m), (1, 0, 3, 22, 0, 0.0, 0.0, 10.0),
            (2, 0, 3, 16, 2, a.lat_deg, a.lon_deg, 10.0), (3, 0, 3, 16, 0, b.lat_deg, b.lon_deg, 10.0),
            (4, 0, 3, 21, 0, b.lat_deg, b.lon_deg, 0.0)]
    lines = ["QGC WPL 110"] + [f"{i}\t{cur}\t{frame}\t{cmd}\t{p1}\t0\t0\t0\t{lat:.8f}\t{lon:.8f}\t{alt:.2f}\t1"
                               for i, cur, frame, cmd, p1, lat, lon, alt in rows]
    path.write_text("\n".join(lines) + "\n")
    return path


@pytest.mark.clients
def test_mavproxy_wp_load_list_and_mode_auto_in_the_ardupilot_personality(tmp_path):
    from test_clients_mavproxy import Console, armed_in_guided, connected

    (port,) = free_udp_ports(1)
    mission = wpl_file(tmp_path / "mission.txt")
    with SimProcess("--speed", "4", "--personality", "ardupilot", "--mavlink", f"udpout:127.0.0.1:{port}") as sim:
        sim.wait_banner()
        mp = Console(port, tmp_path)
        try:
            connected(mp)
            mp.send(f"wp load {mission}")
            mp.expect(r"Flight plan received", 20)
            mp.send("wp list")
            mp.expect(r"Requesting 5 waypoints", 20)
            listed = [mp.expect(r"^\d+ \d+ -?\d+\.\d+ ", 10).split()[0] for _ in range(5)]
            assert listed == ["16", "22", "16", "16", "21"]  # item 0 is home (ArduPilot)
            armed_in_guided(mp)
            mp.send("takeoff 10")
            mp.expect(r"Taking off to 10\.0 m", 10)
            time.sleep(16 / 4)  # up at 10 m
            mp.send("mode auto")
            mp.expect(r"Mode AUTO|AUTO>", 15)
            for seq in (1, 2, 3):
                mp.expect(rf"Reached command #{seq}\b", 60)
            mp.expect(r"Landed: disarmed|^DISARMED", 60)
        finally:
            mp.close()
