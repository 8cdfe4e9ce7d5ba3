"""QGroundControl's plan upload replayed in memory, message for message and with its timing, as
src/MissionManager/PlanManager.cc sends it: MISSION_COUNT (to 1/1, with the plan type), one
MISSION_ITEM_INT per MISSION_REQUEST(_INT) (current = seq 0; x, y · 1e7 except in
MAV_FRAME_MISSION), the vehicle's MISSION_ACK ending it; every answer awaited 1.5 s
(_ackTimeoutMilliseconds) and a silent vehicle asked at most 5 more times (_maxRetryCount). For PX4
QGC leaves out its home item (sendHomePositionToVehicle false) and shifts DO_JUMP targets by one;
for ArduPilot it sends home as item 0. After the mission come the fence and the rally points
(PlanMasterController), here empty: MISSION_COUNT 0 each. Then the Plan view's download."""

from __future__ import annotations

import math

import pytest
from pymavlink.dialects.v20 import ardupilotmega as M

from test_sitl_core import make

ACK_TIMEOUT_S = 1.5
MAX_RETRIES = 5


class Qgc:
    """PlanManager's write and read sequences on a Loopback peer, with its timeouts."""

    def __init__(self, c):
        self.c, self.net = c, c.net
        self.waits: list[float] = []  # simulated time from each message QGC sent to the answer
        self.retries = 0

    def _await(self, types, send):
        """Send, then wait for one of types up to ACK_TIMEOUT_S, sending again up to MAX_RETRIES times."""
        for _ in range(1 + MAX_RETRIES):
            send()
            t = 0.0
            while t < ACK_TIMEOUT_S:
                got = self.c.take(*types)
                if got:
                    self.waits.append(t)
                    return got[0]
                self.net.run(0.01)
                t += 0.01
            self.retries += 1
        raise AssertionError(f"no {types} within {MAX_RETRIES} retries")

    def write(self, items, plan_type):
        """_writeMissionCount, then _handleMissionRequest until the MISSION_ACK."""
        msg = self._await(("MISSION_REQUEST", "MISSION_REQUEST_INT", "MISSION_ACK"),
                          lambda: self.c.send(M.MAVLink_mission_count_message(1, 1, len(items), plan_type)))
        while msg.get_type() != "MISSION_ACK":
            assert msg.mission_type == plan_type
            frame, command, p, lat, lon, alt = items[msg.seq]
            scale = 1.0 if frame == M.MAV_FRAME_MISSION else 1e7
            item = M.MAVLink_mission_item_int_message(1, 1, msg.seq, frame, command, int(msg.seq == 0), 1, *p,
                                                      round(lat * scale), round(lon * scale), alt, plan_type)
            msg = self._await(("MISSION_REQUEST", "MISSION_REQUEST_INT", "MISSION_ACK"), lambda: self.c.send(item))
        assert msg.mission_type == plan_type
        return msg.type

    def read(self, plan_type):
        """_requestList, _requestNextMissionItem per item, then the closing MISSION_ACK."""
        count = self._await(("MISSION_COUNT",), lambda: self.c.send(M.MAVLink_mission_request_list_message(1, 1, plan_type)))
        assert count.mission_type == plan_type
        items = []
        for seq in range(count.count):
            items.append(self._await(("MISSION_ITEM_INT",), lambda: self.c.send(
                M.MAVLink_mission_request_int_message(1, 1, seq, plan_type))))
        self.c.send(M.MAVLink_mission_ack_message(1, 1, M.MAV_MISSION_ACCEPTED, plan_type))
        return items


def qgc_plan(sim):
    """QGC's visual items: home (0), takeoff, two waypoints, a DO_JUMP to the first waypoint (its
    sequence number counting home, as QGC numbers them), return to launch."""
    home = sim.telemetry[0].home
    a, b = home.offset(30, 0), home.offset(30, 30)
    nan = math.nan
    return [(M.MAV_FRAME_GLOBAL, 16, (0, 0, 0, 0), home.lat_deg, home.lon_deg, home.alt_m),
            (3, 22, (0, 0, 0, nan), home.lat_deg, home.lon_deg, 10.0),
            (3, 16, (0, 0, 0, nan), a.lat_deg, a.lon_deg, 10.0),
            (3, 16, (0, 0, 0, nan), b.lat_deg, b.lon_deg, 10.0),
            (2, 177, (2, 1, 0, 0), 0, 0, 0),
            (2, 20, (0, 0, 0, 0), 0, 0, 0)]


@pytest.mark.parametrize("personality", ["px4", "ardupilot"])
def test_qgc_plan_upload_sequence(personality):
    sim, net, c = make(personality)
    c.take()
    qgc = Qgc(c)
    visual = qgc_plan(sim)
    for plan_type in (0, 1, 2):  # the initial connect: mission, then fence and rally (capability bits)
        qgc.read(plan_type)
    if personality == "px4":  # PlanManager::writeMissionItems: no home, DO_JUMP targets minus one
        upload = [it if it[1] != 177 else (it[0], 177, (it[2][0] - 1,) + it[2][1:], *it[3:]) for it in visual[1:]]
    else:
        upload = visual
    assert qgc.write(upload, 0) == M.MAV_MISSION_ACCEPTED
    assert qgc.write([], 1) == M.MAV_MISSION_ACCEPTED  # no fence
    assert qgc.write([], 2) == M.MAV_MISSION_ACCEPTED  # no rally points
    assert qgc.retries == 0 and max(qgc.waits) <= 0.02  # every answer within the tick, never a retry
    back = qgc.read(0)
    first = 1 if personality == "ardupilot" else 0  # ArduPilot's item 0 is the home it has
    assert [(m.command, m.frame, m.param1) for m in back[first:]] == [(it[1], it[0], it[2][0]) for it in upload[first:]]
    assert [m.current for m in back] == [int(k == first) for k in range(len(back))]
