"""MAVSDK-Python's do_orbit flies PX4's Orbit in quadsitl: on the circle within 0.5 m of the radius
and at the angular rate speed / radius, clockwise, read back from MAVSDK's own telemetry (the
rate as speed over distance, so no wall-clock timing is involved). The client runs in its own process."""

from __future__ import annotations

import pytest

from test_clients_mavsdk import gcs_script, run_client

pytestmark = [pytest.mark.network, pytest.mark.clients]
mavsdk = pytest.importorskip("mavsdk")

CLIENT = gcs_script('''
    from mavsdk.asyncio.plugins.action import ActionAsync, OrbitYawBehavior
''', '''
    action = ActionAsync(drone)
    await asyncio.wait_for(action.arm(), 10)
    await asyncio.wait_for(action.set_takeoff_altitude(TAKEOFF_M), 10)
    await asyncio.wait_for(action.takeoff(), 10)
    await first(tel.subscribe_position(), lambda p: p.relative_altitude_m > TAKEOFF_M - 0.5, 20)
    await asyncio.sleep(1.0)
    here = await first(tel.subscribe_position(), lambda p: True, 5)
    centre = await first(tel.subscribe_position_velocity_ned(), lambda p: True, 5)
    await asyncio.wait_for(action.do_orbit(10.0, 2.0, OrbitYawBehavior.HOLD_FRONT_TO_CIRCLE_CENTER,
                                           here.latitude_deg, here.longitude_deg,
                                           here.absolute_altitude_m), 10)
    log("orbit_accepted")
    await asyncio.sleep(8.0)  # 32 s simulated at --speed 4: on the circle
    samples = []
    async def scan():
        async for p in tel.subscribe_position_velocity_ned():
            dn = p.position.north_m - centre.position.north_m
            de = p.position.east_m - centre.position.east_m
            r = math.hypot(dn, de)
            cross = dn * p.velocity.east_m_s - de * p.velocity.north_m_s  # > 0: clockwise
            samples.append([r, cross / (r * r)])
            if len(samples) >= 40:
                return
    await asyncio.wait_for(scan(), 20)
    log("samples", samples)
    mode = await first(tel.subscribe_flight_mode(), lambda m: True, 5)
    log("mode", mode.name)
''')


def test_mavsdk_orbit_keeps_the_radius_and_the_angular_rate(tmp_path):
    res = run_client(tmp_path, CLIENT)
    assert res["orbit_accepted"]
    for r, rate in res["samples"]:
        assert r == pytest.approx(10.0, abs=0.5), res["samples"]
        assert rate == pytest.approx(2.0 / 10.0, rel=0.05), res["samples"]  # rad/s, clockwise
