"""MAVSDK-Python's geofence plugin: a polygon inclusion and a circle exclusion uploaded (and
downloaded back) as the fence mission type; a goto past the polygon's edge is a breach, and
GF_ACTION 3 (set through MAVSDK's param plugin) returns. The client runs in its own process."""

from __future__ import annotations

import pytest

from test_clients_mavsdk import gcs_script, run_client

pytestmark = [pytest.mark.network, pytest.mark.clients]
mavsdk = pytest.importorskip("mavsdk")

CLIENT = gcs_script('''
    from mavsdk.asyncio.plugins.action import ActionAsync
    from mavsdk.asyncio.plugins.geofence import GeofenceAsync, Point, Polygon, Circle, GeofenceData, FenceType
    from mavsdk.asyncio.plugins.param import ParamAsync
''', '''
    action, fence, param = ActionAsync(drone), GeofenceAsync(drone), ParamAsync(drone)
    home = await first(tel.subscribe_home(), lambda h: True, 10)
    m_lat = 1 / 111320.0
    m_lon = m_lat / math.cos(math.radians(home.latitude_deg))
    def at(n, e):
        return Point(home.latitude_deg + n * m_lat, home.longitude_deg + e * m_lon)
    square = Polygon([at(-30, -30), at(30, -30), at(30, 30), at(-30, 30)], FenceType.INCLUSION)
    hole = Circle(at(-20, -20), 5.0, FenceType.EXCLUSION)
    await asyncio.wait_for(fence.upload_geofence(GeofenceData([square], [hole])), 20)
    log("uploaded")
    back = await asyncio.wait_for(fence.download_geofence(), 20)
    log("downloaded", [len(back.polygons), len(back.polygons[0].points) if back.polygons else 0,
                       len(back.circles), back.circles[0].radius if back.circles else 0])
    await asyncio.wait_for(param.set_param_int("GF_ACTION", 3), 10)  # Return
    await asyncio.wait_for(action.arm(), 10)
    await asyncio.wait_for(action.set_takeoff_altitude(TAKEOFF_M), 10)
    await asyncio.wait_for(action.takeoff(), 10)
    await first(tel.subscribe_position(), lambda p: p.relative_altitude_m > TAKEOFF_M - 0.5, 20)
    target = at(60, 0)
    await asyncio.wait_for(action.goto_location(target.latitude_deg, target.longitude_deg,
                                                home.absolute_altitude_m + TAKEOFF_M, 0.0), 10)
    mode = await first(tel.subscribe_flight_mode(), lambda m: m.name == "RETURN_TO_LAUNCH", 20)
    p = await first(tel.subscribe_position_velocity_ned(), lambda p: True, 5)
    log("breach_mode", mode.name)
    log("north_at_breach_m", p.position.north_m)
''')


def test_mavsdk_geofence_upload_download_and_breach_returns(tmp_path):
    res = run_client(tmp_path, CLIENT)
    assert res["uploaded"]
    assert res["downloaded"] == [1, 4, 1, 5.0]
    assert res["breach_mode"] == "RETURN_TO_LAUNCH"
    assert 30.0 <= res["north_at_breach_m"] < 34.0  # at the fence, not before it
