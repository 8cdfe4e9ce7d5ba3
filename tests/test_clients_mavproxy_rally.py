"""MAVProxy's `rally` in the ardupilot personality: `rally load` of a QGC WPL file with two rally
points, `rally list`, then `mode RTL` from near the second flies there and lands on it."""

from __future__ import annotations

import math

import pytest

from test_clients_mavproxy import _wait_position, ardupilot_with_api, armed_in_guided

pytestmark = [pytest.mark.network, pytest.mark.clients]


def rally_file(path, lat0, lon0, points):
    """QGC WPL 110 lines of NAV_RALLY_POINT (5100) items at (north, east) metres from lat0, lon0."""
    lines = ["QGC WPL 110"]
    for k, (n, e) in enumerate(points):
        lat = lat0 + n / 111320.0
        lon = lon0 + e / (111320.0 * math.cos(math.radians(lat0)))
        lines.append(f"{k}\t0\t3\t5100\t0\t0\t0\t0\t{lat:.7f}\t{lon:.7f}\t15.0\t1")
    path.write_text("\n".join(lines) + "\n")
    return path


def test_mavproxy_rally_load_list_and_rtl_to_the_nearest(tmp_path):
    with ardupilot_with_api(tmp_path, "4") as (mp, api, home):
        lat0, lon0 = home.latitude / 1e7, home.longitude / 1e7
        mp.send(f"rally load {rally_file(tmp_path / 'rally.txt', lat0, lon0, [(-40.0, 0.0), (40.0, 20.0)])}")
        mp.expect(r"Loaded 2 rally", 10)
        mp.expect(r"Got MISSION_ACK: TYPE_RALLY: ACCEPTED", 15)
        mp.send("rally list")
        mp.expect(r"Requesting 2 rally", 15)
        armed_in_guided(mp)
        mp.send("takeoff 10")
        _wait_position(api, lambda g: g.relative_alt > 9800, 20)
        lat = lat0 + 30.0 / 111320.0  # 30 m north: the second rally point is the nearest
        mp.send(f"guided {lat:.7f} {lon0:.7f} 10")
        _wait_position(api, lambda g: abs((g.lat / 1e7 - lat) * 111320.0) < 1.0, 30)
        mp.send("mode RTL")
        mp.expect(r"RTL: landing at rally point 2", 60)
        g = _wait_position(api, lambda g: g.relative_alt < 300, 60)
        north = (g.lat / 1e7 - lat0) * 111320.0
        east = (g.lon / 1e7 - lon0) * 111320.0 * math.cos(math.radians(lat0))
        assert math.dist((north, east), (40.0, 20.0)) < 2.5
