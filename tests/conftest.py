import contextlib
import fcntl
import os
import sys
import tempfile
from pathlib import Path

import pytest
from hypothesis import settings

import quadsitl  # noqa: F401  (drops stale compiled code once, before the workers start: core/jit_cache.py)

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


# bin/test runs the suite on two pytest-xdist workers. The few tests that measure the wall clock
# (a rate kept up, a deadline met) are marked `exclusive` and run while no other test runs: every
# test holds a shared lock for its duration, an exclusive one the lock alone. A gate taken before
# either keeps a waiting exclusive test from being overtaken by the other worker's next tests.
@contextlib.contextmanager
def _turn(exclusive: bool):
    base = Path(tempfile.gettempdir()) / f"quadsitl-tests-{os.environ['PYTEST_XDIST_TESTRUNUID']}"
    with open(f"{base}.gate", "a") as gate, open(f"{base}.lock", "a") as lock:
        fcntl.flock(gate, fcntl.LOCK_EX)
        try:
            fcntl.flock(lock, fcntl.LOCK_EX if exclusive else fcntl.LOCK_SH)
        finally:
            fcntl.flock(gate, fcntl.LOCK_UN)
        try:
            yield
        finally:
            fcntl.flock(lock, fcntl.LOCK_UN)


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_protocol(item, nextitem):
    if "PYTEST_XDIST_TESTRUNUID" not in os.environ:  # one process: nothing runs beside a test
        yield
        return
    with _turn(item.get_closest_marker("exclusive") is not None):
        yield
