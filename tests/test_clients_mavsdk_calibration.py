"""MAVSDK's calibration plugin (native 4.x) against `quadsitl sim`: calibrate_gyro, calibrate_accelerometer
and calibrate_level_horizon run to SUCCESS on PX4's "[cal]" texts, with progress reported on the way
(each fails on a vehicle that answers UNSUPPORTED).
The client runs in its own process with every step bounded."""

from __future__ import annotations

import textwrap

import pytest

from tests.test_clients_mavsdk import HELPERS, run_client

pytestmark = [pytest.mark.network, pytest.mark.clients]
mavsdk = pytest.importorskip("mavsdk")

CLIENT = textwrap.dedent('''
    import asyncio, json, sys
    from mavsdk.asyncio import Mavsdk, Configuration, ComponentType
    from mavsdk.asyncio.plugins.calibration import CalibrationAsync
    from mavsdk.plugins.calibration import CalibrationResult
''') + HELPERS + textwrap.dedent('''

    async def run(gen, timeout):
        """(final result name, progress values seen, instructions seen) of one calibration."""
        progress, texts, last = [], [], None
        async def scan():
            nonlocal last
            async for result, data in gen:
                last = result
                if data.has_progress:
                    progress.append(round(data.progress, 2))
                if data.has_status_text:
                    texts.append(data.status_text)
        await asyncio.wait_for(scan(), timeout)
        return [last.name, progress, texts]

    async def main():
        cfg = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
        async with Mavsdk(cfg) as sdk:
            await sdk.add_any_connection(f"udpin://127.0.0.1:{PORT}")
            drone = await sdk.first_autopilot(timeout_s=15.0)
            log("connected", drone is not None)
            cal = CalibrationAsync(drone)
            log("gyro", await run(cal.calibrate_gyro(), 20))
            log("accel", await run(cal.calibrate_accelerometer(), 30))
            log("level", await run(cal.calibrate_level_horizon(), 20))
        print("RESULT " + json.dumps(out), flush=True)

    asyncio.run(main())
''')


def test_mavsdk_calibrations_complete(tmp_path):
    res = run_client(tmp_path, CLIENT)
    assert res["connected"]
    # PX4 reports accel progress as 17 % per side: MAVSDK shows 0.85 after the fifth and takes the
    # sixth, "<102>", as an instruction
    for name, last in (("gyro", 1.0), ("accel", 0.85), ("level", 1.0)):
        result, progress, _texts = res[name]
        assert result == "SUCCESS", res
        assert progress == sorted(progress) and progress[-1] == last, res
    assert "down orientation detected" in res["accel"][2], res["accel"]  # instructions reach the user
