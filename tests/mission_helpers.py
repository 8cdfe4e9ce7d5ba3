"""Mission items and a scripted mission client for the in-memory tests (Simulator + Loopback)."""

from __future__ import annotations

import math

from pymavlink.dialects.v20 import ardupilotmega as M

NAN = math.nan
REL = M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT


def item(sim, seq, command, north=0.0, east=0.0, alt=10.0, params=(0.0, 0.0, 0.0, NAN), frame=REL,
         current=0, mission_type=0, legacy=False):
    """A MISSION_ITEM_INT (or legacy MISSION_ITEM) at north/east metres from home."""
    g = sim.telemetry[0].home.offset(north, east)
    if frame == M.MAV_FRAME_MISSION:
        x = y = 0
    elif legacy:
        x, y = g.lat_deg, g.lon_deg
    else:
        x, y = round(g.lat_deg * 1e7), round(g.lon_deg * 1e7)
    cls = M.MAVLink_mission_item_message if legacy else M.MAVLink_mission_item_int_message
    return cls(1, 1, seq, frame, command, current, 1, *params, x, y, alt, mission_type)


def wp(sim, seq, north, east, alt=10.0, hold=0.0, **kw):
    return item(sim, seq, M.MAV_CMD_NAV_WAYPOINT, north, east, alt, (hold, 0.0, 0.0, NAN), **kw)


def do(sim, seq, command, *params, **kw):
    p = tuple(params) + (0.0,) * (4 - len(params))
    return item(sim, seq, command, 0.0, 0.0, 0.0, p, frame=M.MAV_FRAME_MISSION, **kw)


def upload(c, items, mission_type=0, answer=None, max_steps=200):
    """Upload items the way a GCS does: MISSION_COUNT, then each requested item. Returns the final
    MISSION_ACK (None if none came) and every request seen. answer(request) may replace the reply."""
    c.take()
    c.send(M.MAVLink_mission_count_message(1, 1, len(items), mission_type))
    requests = []
    for _ in range(max_steps):
        for m in c.take("MISSION_REQUEST", "MISSION_REQUEST_INT", "MISSION_ACK"):
            if m.get_type() == "MISSION_ACK":
                return m, requests
            requests.append(m)
            reply = answer(m) if answer else items[m.seq]
            if reply is not None:
                c.send(reply)
        c.net.run(0.01)
    return None, requests


def download(c, mission_type=0, legacy=False):
    """The stored list, item by item (MISSION_REQUEST_LIST, then MISSION_REQUEST(_INT) per item,
    then MISSION_ACK)."""
    c.take()
    c.send(M.MAVLink_mission_request_list_message(1, 1, mission_type))
    count = c.take("MISSION_COUNT")
    assert len(count) == 1 and count[0].mission_type == mission_type
    got = []
    cls = M.MAVLink_mission_request_message if legacy else M.MAVLink_mission_request_int_message
    for seq in range(count[0].count):
        c.send(cls(1, 1, seq, mission_type))
        answer = c.take("MISSION_ITEM", "MISSION_ITEM_INT")
        assert len(answer) == 1 and answer[0].seq == seq, f"no item {seq}: {answer}"
        got.append(answer[0])
    c.send(M.MAVLink_mission_ack_message(1, 1, 0, mission_type))
    return got


def fields(m):
    """An item's content (what a download must give back), whatever its message type."""
    return (m.seq, m.frame, m.command, m.autocontinue, m.param1, m.param2, m.param3,
            m.param4 if not math.isnan(m.param4) else "nan", m.x, m.y, m.z, m.mission_type)


def texts(c):
    return [m.text for m in c.take("STATUSTEXT")]
