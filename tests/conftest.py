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


@pytest.fixture(scope="session", autouse=True)
def _compiled_code_in_the_cache():
    """Compile once, in this process, everything a `quadsitl sim` compiles at start-up, so that the
    subprocesses the tests start find it in numba's on-disk cache (a cold start compiles for
    ≈ 40 s, beyond the tests' bounded wait for the start-up banner); a warm cache costs < 1 s."""
    from quadsitl.sitl.simulator import warm_up

    warm_up()
