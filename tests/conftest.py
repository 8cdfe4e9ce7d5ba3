import os
import sys
from pathlib import Path

import pytest
from hypothesis import settings

sys.path.insert(0, str(Path(__file__).parent))

# CI runs the property tests with a fixed seed sequence, so a landing is never decided by a rare
# example drawn that day; local runs explore new examples each time (bin/fuzz explores for longer).
settings.register_profile("ci", derandomize=True, print_blob=True)
if os.environ.get("CI"):
    settings.load_profile("ci")


# The pure-logic tier, `bin/test -m logic`: the test modules that never run the compiled tick (the
# MAVLink core, signing, configuration and parameter files, scripted-flight specs and judges, plans,
# timelines, clocks, random streams, logs), so that after an edit of a stage they run in seconds,
# with nothing to compile. A module belongs here only if none of its tests flies a vehicle; a test of
# another module can carry the mark itself (@pytest.mark.logic). In this tier the compiled tick
# refuses to run, so a test that does fly fails and says so.
LOGIC_MODULES = {
    "test_config", "test_mavlink_core", "test_mission_spec", "test_sitl_clock", "test_streams",
    "test_viz_tlog", "test_trig", "test_events",
}


def _forbid_the_compiled_tick() -> None:
    from quadsitl.core import kernel

    def refuse(*args, **kwargs):
        raise AssertionError("a test of the logic tier ran the compiled tick: take its module out of "
                             "LOGIC_MODULES (tests/conftest.py)")

    for name in ("advance", "advance_traced", "tick", "step", "record", "warm_up"):
        setattr(kernel, name, refuse)


def pytest_collection_modifyitems(config, items):
    for item in items:
        if item.module.__name__ in LOGIC_MODULES:
            item.add_marker(pytest.mark.logic)


@pytest.fixture(scope="session", autouse=True)
def _compiled_code_in_the_cache(request):
    """Compile once, in this process, everything a `quadsitl sim` compiles at start-up, so that the
    subprocesses the tests start find it in numba's on-disk cache (a cold start compiles for
    ≈ 40 s, beyond the tests' bounded wait for the start-up banner); a warm cache costs < 1 s."""
    if all(item.get_closest_marker("logic") for item in request.session.items):
        _forbid_the_compiled_tick()  # the pure-logic tier compiles nothing, and proves it
        return
    from quadsitl.autopilot.simulator import warm_up

    warm_up()
