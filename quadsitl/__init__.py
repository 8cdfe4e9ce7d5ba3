"""quadsitl: a MAVLink SITL quadrotor simulator built on a 12-state Quad(+) model and its PID controller."""

__version__ = "0.1.0"

# Before any compiled stage is first called, in whatever module a process starts from: drop numba's
# cached machine code if a compiled source changed since it was cached (core/jit_cache.py).
from quadsitl.core import jit_cache as _jit_cache  # noqa: E402

_jit_cache.drop_if_stale()
