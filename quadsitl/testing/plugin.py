"""pytest plugin (registered by quadsitl's `pytest11` entry point): the `quadsitl_vehicle` fixture.

    @pytest.mark.quadsitl(start_altitude=5, speed=10)
    def test_my_offboard_logic(quadsitl_vehicle):
        my_client.connect(quadsitl_vehicle.mavsdk_url)
        ...
        quadsitl_vehicle.wait_attitude(roll_deg=-10, tol_deg=1, within_s=3)

Options of the `quadsitl` marker are those of quadsitl.testing.SimulatorThread.
"""

from __future__ import annotations

import pytest


def pytest_configure(config) -> None:
    config.addinivalue_line(
        "markers", "quadsitl(**options): options for the quadsitl_vehicle fixture "
        "(start_altitude, speed, personality, config, rate_hz, count)")


@pytest.fixture
def quadsitl_vehicle(request):
    from quadsitl.testing import SimulatorThread

    marker = request.node.get_closest_marker("quadsitl")
    options = dict(marker.kwargs) if marker else {}
    sim = SimulatorThread(**options).start()
    try:
        yield sim
    finally:
        sim.stop()
