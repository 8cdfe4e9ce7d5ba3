"""`bin/fuzz`: a long fuzz of the simulator's receive path (bytes → Link → dispatch → vehicles).

With atheris installed (`bin/fuzz` installs it when PyPI has a wheel for this machine), coverage-guided
from a seed corpus of real frames, one for each message the simulator handles; otherwise hypothesis,
mutating the same seeds (byte changes, cuts, insertions, repeats) and mixing in random bytes. Either
way each input is one datagram; every few inputs the simulation steps. A failure is any exception
out of `Simulator.receive`/`step`, or a non-finite value in a vehicle's commands.
"""

from __future__ import annotations

import argparse
import math
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as M

from quadsitl.core import record as rec
from quadsitl.mavlink.protocol import Link
from quadsitl.autopilot.runner import Discard, Runner
from quadsitl.autopilot.simulator import SimOptions, Simulator

ADDR = ("127.0.0.1", 40000)
STEP_EVERY = 8  # inputs between physics steps


def _pack(msg) -> bytes:
    return msg.pack(M.MAVLink(None, 255, 190))


def seeds() -> list[bytes]:
    """One real frame per message the simulator acts on (and a few it only counts)."""
    q = (1.0, 0.0, 0.0, 0.0)
    return [_pack(m) for m in (
        M.MAVLink_set_attitude_target_message(0, 1, 1, 7, q, 0, 0, 0, 0.5),
        M.MAVLink_set_position_target_local_ned_message(0, 1, 1, 1, 0, 1, 2, -3, 0, 0, 0, 0, 0, 0, 0, 0),
        M.MAVLink_set_position_target_global_int_message(0, 1, 1, 6, 0, 473977420, 85455940, 10, 0, 0, 0, 0, 0,
                                                         0, 0, 0),
        M.MAVLink_command_long_message(1, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0),
        M.MAVLink_command_long_message(1, 1, M.MAV_CMD_DO_SET_MODE, 0, 1, 6, 0, 0, 0, 0, 0),
        M.MAVLink_command_long_message(1, 1, M.MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN, 0, 1, 0, 0, 0, 0, 0, 0),
        M.MAVLink_command_int_message(1, 1, 6, M.MAV_CMD_DO_REPOSITION, 0, 0, -1, 0, 0, 0, 473977420, 85455940, 500),
        M.MAVLink_set_mode_message(1, 1, 6 << 16),
        M.MAVLink_param_set_message(1, 1, b"ATT_ROLL_P", 0.3, M.MAV_PARAM_TYPE_REAL32),
        M.MAVLink_param_request_read_message(1, 1, b"SIM_MASS", -1),
        M.MAVLink_param_request_list_message(1, 1),
        M.MAVLink_mission_count_message(1, 1, 3, 0),
        M.MAVLink_file_transfer_protocol_message(0, 1, 1, [0] * 251),
        M.MAVLink_timesync_message(0, 1),
        M.MAVLink_ping_message(1, 2, 0, 0),
        M.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3),
        M.MAVLink_setup_signing_message(1, 1, [0] * 32, 0),
    )]


def mutate(buf: bytes, ops) -> bytes:
    """Apply (position, value, kind) edits: kind 0 sets a byte, 1 cuts there, 2 inserts a byte."""
    b = bytearray(buf)
    for pos, val, kind in ops:
        if not b:
            break
        i = pos % len(b)
        if kind == 0:
            b[i] = val
        elif kind == 1:
            del b[i:]
        else:
            b.insert(i, val)
    return bytes(b)


class Target:
    """The receive path of a two-vehicle simulator, hovering, with its invariants."""

    def __init__(self) -> None:
        self.sim = Simulator(SimOptions(start_altitude_m=5, count=2), [Link("api")])
        self.runner = Runner(self.sim, [Discard()])
        self.inputs = 0

    def __call__(self, data: bytes) -> None:
        sim = self.sim
        before = sim.links[0].stats.rx_datagrams
        self.runner.receive(0, data, ADDR)
        self.inputs += 1
        if self.inputs % STEP_EVERY == 0:
            self.runner.step()
        assert sim.links[0].stats.rx_datagrams == before + 1
        assert sim.counters.handler_errors == 0, sim.events[-3:]
        for v in sim.vehicles:
            assert np.all(np.isfinite(v.row[rec.C_PHI : rec.C_MODE + 1])), v.row[rec.COMMANDS]


def run_atheris(seconds: float) -> int:
    import atheris

    target = Target()
    target.sim.step()  # compile the kernel before instrumenting (numba does not survive it)
    atheris.instrument_all()  # coverage for the already imported pymavlink and quadsitl code
    corpus = Path(tempfile.mkdtemp(prefix="quadsitl-fuzz-"))
    for i, s in enumerate(seeds()):
        (corpus / f"seed{i:02d}").write_bytes(s)
    print(f"fuzz: corpus and any crash-* inputs in {corpus}", flush=True)
    atheris.Setup([sys.argv[0], f"-max_total_time={max(1, int(seconds))}", "-max_len=300",
                   f"-artifact_prefix={corpus}/", str(corpus)], target)
    atheris.Fuzz()  # exits the process with libFuzzer's status
    return 0


def run_hypothesis(seconds: float) -> int:
    from hypothesis import HealthCheck, given, settings
    from hypothesis import strategies as st

    target = Target()
    deadline = time.monotonic() + seconds
    ops = st.lists(st.tuples(st.integers(0, 400), st.integers(0, 255), st.integers(0, 2)), max_size=8)
    data = st.one_of(st.builds(lambda s, o, r: mutate(s, o) * r, st.sampled_from(seeds()), ops, st.integers(1, 3)),
                     st.binary(max_size=300))

    @settings(max_examples=2000, deadline=None, database=None, suppress_health_check=list(HealthCheck))
    @given(data=data)
    def fuzz(data: bytes) -> None:
        target(data)

    while time.monotonic() < deadline:  # fresh random batches until the time is up
        fuzz()
    print(f"fuzz (hypothesis): {target.inputs} inputs in {seconds:g} s, no failure; "
          f"{target.sim.health.summary()}")
    return 0


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="bin/fuzz", description=__doc__.split("\n\n")[0])
    p.add_argument("--seconds", type=float, default=600.0, help="how long to fuzz (default 600)")
    p.add_argument("--engine", choices=("auto", "atheris", "hypothesis"), default="auto")
    args = p.parse_args(argv)
    engine = args.engine
    if engine == "auto":
        try:
            import atheris  # noqa: F401
            engine = "atheris"
        except ImportError:
            engine = "hypothesis"
    print(f"fuzz: {engine}, {args.seconds:g} s", flush=True)
    if not math.isfinite(args.seconds) or args.seconds <= 0:
        p.error("--seconds must be > 0")
    return run_atheris(args.seconds) if engine == "atheris" else run_hypothesis(args.seconds)


if __name__ == "__main__":
    sys.exit(main())
