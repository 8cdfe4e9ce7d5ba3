"""MAVSDK-Python, native 4.x and gRPC (bundled mavsdk_server), flies quadsitl: connect, health, arm,
set_takeoff_altitude and takeoff, offboard attitude
setpoints read back through telemetry, stop, land, disarm. The client runs in its own process with
every step bounded, so a hang fails the test instead of stalling the suite."""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap

import pytest

from quadsitl.runtime.testing import SimProcess, free_udp_ports

pytestmark = [pytest.mark.network, pytest.mark.clients]
mavsdk = pytest.importorskip("mavsdk")

# Both client scripts start with these: the port, a result log and a bounded wait on a stream.
HELPERS = textwrap.dedent('''
    PORT = int(sys.argv[1])
    TAKEOFF_M = 7.0  # not PX4's default MIS_TAKEOFF_ALT (2.5 m)
    out = {}

    def log(key, value=True):
        out[key] = value
        print(key, value, flush=True)

    async def first(gen, cond, timeout):
        async def scan():
            async for item in gen:
                if cond(item):
                    return item
        return await asyncio.wait_for(scan(), timeout)

    async def ready(sdk, telemetry_cls):
        """Connected as a ground station to the autopilot, its health good: (drone, telemetry)."""
        await sdk.add_any_connection(f"udpin://127.0.0.1:{PORT}")
        drone = await sdk.first_autopilot(timeout_s=15.0)
        tel = telemetry_cls(drone)
        await first(tel.subscribe_health(), lambda h: h.is_global_position_ok and h.is_home_position_ok, 15)
        return drone, tel

    async def settle(gen, target, timeout):
        """The first attitude sample within tolerance of target (roll, pitch, yaw in degrees), or
        the last one seen when timeout seconds of wall clock have passed."""
        last = None
        def close(e):
            dyaw = (e.yaw_deg - target[2] + 180.0) % 360.0 - 180.0
            return abs(e.roll_deg - target[0]) <= 0.5 and abs(e.pitch_deg - target[1]) <= 0.5 and abs(dyaw) <= 1.0
        async def scan():
            nonlocal last
            async for e in gen:
                last = e
                if close(e):
                    return e
        try:
            return await asyncio.wait_for(scan(), timeout)
        except asyncio.TimeoutError:
            return last
''')

CLIENT = textwrap.dedent('''
    import asyncio, json, sys
    from mavsdk.asyncio import Mavsdk, Configuration, ComponentType
    from mavsdk.asyncio.plugins.action import ActionAsync
    from mavsdk.asyncio.plugins.offboard import OffboardAsync, Attitude
    from mavsdk.asyncio.plugins.telemetry import TelemetryAsync
''') + HELPERS + textwrap.dedent('''

    async def poll(get, cond, timeout):
        """Current values (native 4.x getters) until cond holds; subscriptions only report changes."""
        async def scan():
            while True:
                value = await get()
                if cond(value):
                    return value
                await asyncio.sleep(0.05)
        return await asyncio.wait_for(scan(), timeout)

    async def main():
        cfg = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
        async with Mavsdk(cfg) as sdk:
            await sdk.add_any_connection(f"udpin://127.0.0.1:{PORT}")
            drone = await sdk.first_autopilot(timeout_s=15.0)
            log("connected", drone is not None)
            action, offboard, tel = ActionAsync(drone), OffboardAsync(drone), TelemetryAsync(drone)
            await first(tel.subscribe_health(), lambda h: h.is_global_position_ok and h.is_home_position_ok, 15)
            log("health_ok")
            await asyncio.wait_for(action.arm(), 10)
            await poll(tel.armed, lambda a: a, 10)
            log("armed")
            await asyncio.wait_for(action.set_takeoff_altitude(TAKEOFF_M), 10)  # writes MIS_TAKEOFF_ALT
            await asyncio.wait_for(action.takeoff(), 10)
            p = await first(tel.subscribe_position(), lambda p: p.relative_altitude_m > TAKEOFF_M - 0.5, 20)
            await asyncio.sleep(1.0)
            p = await first(tel.subscribe_position(), lambda p: True, 5)
            log("took_off_m", p.relative_altitude_m)
            await offboard.set_attitude(Attitude(0.0, 0.0, 0.0, 0.52))
            await asyncio.wait_for(offboard.start(), 10)
            await poll(tel.flight_mode, lambda m: m.name == "OFFBOARD", 10)
            log("offboard")
            seen = []
            for roll, pitch, yaw in ((10.0, 0.0, 0.0), (0.0, -10.0, 0.0), (0.0, 0.0, 30.0), (0.0, 0.0, 0.0)):
                await offboard.set_attitude(Attitude(roll, pitch, yaw, 0.52))
                # tracked within 5 s of wall clock (20 s simulated at --speed 4; it settles in ≈ 2 s)
                e = await settle(tel.subscribe_attitude_euler(), (roll, pitch, yaw), 5)
                seen.append([roll, pitch, yaw, e.roll_deg, e.pitch_deg, e.yaw_deg])
            log("attitude", seen)
            await asyncio.wait_for(offboard.stop(), 10)
            m = await poll(tel.flight_mode, lambda m: m.name != "OFFBOARD", 10)
            log("stopped_mode", m.name)
            await asyncio.wait_for(action.land(), 10)
            await poll(tel.armed, lambda a: not a, 40)
            log("disarmed")
            in_air = await tel.in_air()
            log("in_air_at_end", in_air)
        print("RESULT " + json.dumps(out), flush=True)

    asyncio.run(main())
''')


GRPC_CLIENT = textwrap.dedent('''
    import asyncio, json, socket, sys
    from mavsdk_grpc import System
    from mavsdk_grpc.offboard import Attitude
''') + HELPERS + textwrap.dedent('''

    def free_tcp_port():
        s = socket.socket()
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
        s.close()
        return port

    async def main():
        drone = System(port=free_tcp_port())
        try:
            await asyncio.wait_for(drone.connect(system_address=f"udpin://127.0.0.1:{PORT}"), 20)
            await first(drone.core.connection_state(), lambda s: s.is_connected, 15)
            log("connected")
            await first(drone.telemetry.health(), lambda h: h.is_global_position_ok and h.is_home_position_ok, 15)
            log("health_ok")
            await asyncio.wait_for(drone.action.arm(), 10)
            await first(drone.telemetry.armed(), lambda a: a, 10)
            log("armed")
            await asyncio.wait_for(drone.action.set_takeoff_altitude(TAKEOFF_M), 10)  # writes MIS_TAKEOFF_ALT
            await asyncio.wait_for(drone.action.takeoff(), 10)
            p = await first(drone.telemetry.position(), lambda p: p.relative_altitude_m > TAKEOFF_M - 0.5, 20)
            await asyncio.sleep(1.0)
            p = await first(drone.telemetry.position(), lambda p: True, 5)
            log("took_off_m", p.relative_altitude_m)
            await drone.offboard.set_attitude(Attitude(0.0, 0.0, 0.0, 0.52))
            await asyncio.wait_for(drone.offboard.start(), 10)
            await first(drone.telemetry.flight_mode(), lambda m: m.name == "OFFBOARD", 10)
            log("offboard")
            seen = []
            for roll, pitch, yaw in ((10.0, 0.0, 0.0), (0.0, -10.0, 0.0), (0.0, 0.0, 30.0), (0.0, 0.0, 0.0)):
                await drone.offboard.set_attitude(Attitude(roll, pitch, yaw, 0.52))
                e = await settle(drone.telemetry.attitude_euler(), (roll, pitch, yaw), 5)
                seen.append([roll, pitch, yaw, e.roll_deg, e.pitch_deg, e.yaw_deg])
            log("attitude", seen)
            await asyncio.wait_for(drone.offboard.stop(), 10)
            m = await first(drone.telemetry.flight_mode(), lambda m: m.name != "OFFBOARD", 10)
            log("stopped_mode", m.name)
            await asyncio.wait_for(drone.action.land(), 10)
            await first(drone.telemetry.armed(), lambda a: not a, 40)
            log("disarmed")
            log("in_air_at_end", await first(drone.telemetry.in_air(), lambda a: True, 5))
            print("RESULT " + json.dumps(out), flush=True)
        finally:
            drone._stop_mavsdk_server()  # the bundled server is our child: end and reap it

    asyncio.run(main())
''')


def gcs_script(imports: str, body: str) -> str:
    """A client script: MAVSDK's asyncio API and the telemetry plugin, `imports`, HELPERS, then
    `body` run inside `async with Mavsdk(...) as sdk:` with `drone` and `tel` ready (connected,
    healthy), then the RESULT line."""
    head = textwrap.dedent('''
        import asyncio, json, math, sys
        from mavsdk.asyncio import Mavsdk, Configuration, ComponentType
        from mavsdk.asyncio.plugins.telemetry import TelemetryAsync
    ''') + textwrap.dedent(imports)
    main = textwrap.dedent('''

        async def main():
            cfg = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
            async with Mavsdk(cfg) as sdk:
                drone, tel = await ready(sdk, TelemetryAsync)
    ''') + textwrap.indent(textwrap.dedent(body), " " * 8) + textwrap.dedent('''
            print("RESULT " + json.dumps(out), flush=True)

        asyncio.run(main())
    ''')
    return head + HELPERS + main


def run_client(tmp_path, source: str, *sim_args: str, speed: str = "4") -> dict:
    """Run a client script (its port as argv[1]) against `quadsitl sim --speed SPEED SIM_ARGS`; its
    RESULT line."""
    (port,) = free_udp_ports(1)
    script = tmp_path / "mavsdk_client.py"
    script.write_text(source)
    with SimProcess("--speed", speed, "--mavlink", f"udpout:127.0.0.1:{port}", *sim_args) as sim:
        sim.wait_banner()
        r = subprocess.run([sys.executable, str(script), str(port)], capture_output=True, text=True, timeout=120)
        sim.stop()
    line = next((x for x in r.stdout.splitlines() if x.startswith("RESULT ")), None)
    assert line is not None, f"MAVSDK client failed:\n{r.stdout}\n{r.stderr[-3000:]}\nsim:\n{sim.stderr}"
    return json.loads(line[7:])


@pytest.mark.parametrize("client", ["native", "grpc"])
def test_mavsdk_flies_offboard_attitude(tmp_path, client):
    if client == "grpc":
        pytest.importorskip("mavsdk_grpc")
    res = run_client(tmp_path, CLIENT if client == "native" else GRPC_CLIENT)
    assert res["connected"] and res["health_ok"] and res["armed"] and res["offboard"]
    assert res["took_off_m"] == pytest.approx(7.0, abs=0.3)  # set_takeoff_altitude(7), then takeoff()
    for roll, pitch, yaw, r_deg, p_deg, y_deg in res["attitude"]:  # each command tracked
        assert r_deg == pytest.approx(roll, abs=0.5), res["attitude"]
        assert p_deg == pytest.approx(pitch, abs=0.5), res["attitude"]
        assert y_deg == pytest.approx(yaw, abs=1.0), res["attitude"]
    assert "HOLD" in res["stopped_mode"].upper()
    assert res["disarmed"] and res["in_air_at_end"] is False
