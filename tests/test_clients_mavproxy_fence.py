"""MAVProxy's `fence` in the ardupilot personality: `fence load` of a fence file (a return point
and a square), `fence list`, `fence enable` (DO_FENCE_ENABLE); flying out of the square in GUIDED
is a breach, and FENCE_ACTION 1 returns. Positions are read by pymavlink on a second link."""

from __future__ import annotations

import math
import time

import pytest

from test_clients_mavproxy import _wait_position, ardupilot_with_api, armed_in_guided

pytestmark = [pytest.mark.network, pytest.mark.clients]


def fence_file(path, lat0, lon0, half_m):
    """The old FENCE_POINT format MAVProxy loads: return point, the vertices, the closing point."""
    dlat = half_m / 111320.0
    dlon = dlat / math.cos(math.radians(lat0))
    corners = [(lat0 - dlat, lon0 - dlon), (lat0 + dlat, lon0 - dlon), (lat0 + dlat, lon0 + dlon),
               (lat0 - dlat, lon0 + dlon)]
    points = [(lat0, lon0)] + corners + corners[:1]
    path.write_text("".join(f"{a:.7f} {b:.7f}\n" for a, b in points))
    return path


def test_mavproxy_fence_load_list_enable_and_breach(tmp_path):
    with ardupilot_with_api(tmp_path, "2") as (mp, api, home):
        path = fence_file(tmp_path / "fence.txt", home.latitude / 1e7, home.longitude / 1e7, 20.0)
        mp.send(f"fence load {path}")
        mp.expect(r"Loaded 5 fence items", 10)
        mp.expect(r"Got MISSION_ACK: TYPE_FENCE: ACCEPTED", 15)
        mp.send("fence list")
        mp.expect(r"Requesting 5 fence items", 15)
        mp.expect(r"^5000 ", 10)  # the return point, then the four vertices with their count
        for _ in range(4):
            mp.expect(r"^5001 .* p1=4\.0 ", 10)
        mp.send("fence enable")
        mp.expect(r"DO_FENCE_ENABLE: ACCEPTED", 10)
        mp.expect(r"fence enabled", 10)  # from SYS_STATUS
        armed_in_guided(mp)
        mp.send("takeoff 5")
        _wait_position(api, lambda g: g.relative_alt > 4900, 20)
        lat = home.latitude / 1e7 + 40.0 / 111320.0  # 40 m north, out of the square
        mp.send(f"guided {lat:.7f} {home.longitude / 1e7:.7f} 5")
        # read every position as it comes (a backlog would overflow the socket) until the mode is RTL
        north, at_rtl, deadline = 0.0, None, time.monotonic() + 40
        while at_rtl is None and time.monotonic() < deadline:
            msg = api.recv_match(type=["GLOBAL_POSITION_INT", "HEARTBEAT"], blocking=True, timeout=0.2)
            if msg is not None and msg.get_type() == "GLOBAL_POSITION_INT":
                north = (msg.lat - home.latitude) / 1e7 * 111320.0
            elif msg is not None and msg.custom_mode == 6 and north > 15.0:  # RTL
                at_rtl = north
        mp.expect(r"Geofence breached \(inclusion zone\): Return", 10)
        # the edge at 20 m, within one GLOBAL_POSITION_INT (10 Hz) at WPNAV_SPEED (10 m/s)
        assert at_rtl == pytest.approx(20.0, abs=1.0), at_rtl
