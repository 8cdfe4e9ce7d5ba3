"""MAVSDK-Python's manual_control plugin flies quadsitl's Position mode: full throttle and full yaw
stick climb at MPC_Z_VEL_MAX_UP (3 m/s) and turn at MPC_MAN_Y_MAX (150 deg/s), read back
through MAVSDK's own telemetry. The client runs in its own process, every step bounded."""

from __future__ import annotations

import math

import pytest

from test_clients_mavsdk import gcs_script, run_client

pytestmark = [pytest.mark.network, pytest.mark.clients]
mavsdk = pytest.importorskip("mavsdk")

CLIENT = gcs_script('''
    from mavsdk.asyncio.plugins.action import ActionAsync
    from mavsdk.asyncio.plugins.manual_control import ManualControlAsync
''', '''
    action, manual = ActionAsync(drone), ManualControlAsync(drone)
    await asyncio.wait_for(action.arm(), 10)
    await asyncio.wait_for(action.set_takeoff_altitude(TAKEOFF_M), 10)
    await asyncio.wait_for(action.takeoff(), 10)
    await first(tel.subscribe_position(), lambda p: p.relative_altitude_m > TAKEOFF_M - 0.5, 20)
    log("took_off")
    sticks = [0.0, 0.0, 0.5, 0.0]  # x, y, z (throttle, 0.5 mid), r

    async def send():
        while True:  # 50 Hz of wall clock, as the MAVSDK example's loop
            await manual.set_manual_control_input(*sticks)
            await asyncio.sleep(0.02)
    sender = asyncio.ensure_future(send())
    await asyncio.sleep(0.5)
    await asyncio.wait_for(manual.start_position_control(), 10)
    log("position_control")
    sticks[:] = [0.0, 0.0, 1.0, 1.0]  # full throttle, full yaw right
    await asyncio.sleep(3.0)  # 6 s simulated at --speed 2: on the rates by then
    pv = await first(tel.subscribe_position_velocity_ned(), lambda p: True, 5)
    av = await first(tel.subscribe_attitude_angular_velocity_body(), lambda a: True, 5)
    log("climb_m_s", -pv.velocity.down_m_s)
    log("yaw_rate_rad_s", av.yaw_rad_s)
    sticks[:] = [0.0, 0.0, 0.5, 0.0]
    await asyncio.sleep(3.0)
    pv = await first(tel.subscribe_position_velocity_ned(), lambda p: True, 5)
    log("centred_climb_m_s", -pv.velocity.down_m_s)
    mode = await first(tel.subscribe_flight_mode(), lambda m: True, 5)
    log("mode", mode.name)
    sender.cancel()
''')


def test_mavsdk_manual_control_climbs_and_yaws_at_the_mapped_rates(tmp_path):
    res = run_client(tmp_path, CLIENT, speed="2")
    assert res["took_off"] and res["position_control"]
    assert res["climb_m_s"] == pytest.approx(3.0, abs=0.1)  # MPC_Z_VEL_MAX_UP
    assert res["yaw_rate_rad_s"] == pytest.approx(math.radians(150.0), abs=0.05)  # MPC_MAN_Y_MAX
    assert abs(res["centred_climb_m_s"]) < 0.1  # mid-stick holds the altitude
    assert res["mode"] == "POSCTL"
