"""Deterministic mode: the simulator and a mission in one process on a virtual clock.

Every message still goes through the real MAVLink byte path — the mission encodes with pymavlink,
the simulator's link parses the same bytes it would read from a socket, and the telemetry the
mission judges is the bytes the simulator encoded — but there is no socket and no wall clock: the
one runner (autopilot/runner.py) ticks, the mission reads what the tick sent, and what it answers is
received before the next tick. The same mission therefore always produces the same bytes and the same trajectory.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass, field

import numpy as np

from quadsitl.mavlink.impairment import LinkImpairment
from quadsitl.mavlink.protocol import Link
from quadsitl.scripted.engine import MissionClient
from quadsitl.scripted.spec import Mission
from quadsitl.autopilot.runner import Callback, Runner
from quadsitl.autopilot.simulator import Simulator, SimOptions

CLIENT_ADDR = ("127.0.0.1", 14540)  # where the API link would send; only a label here


@dataclass
class DeterministicRun:
    client: MissionClient
    sim: Simulator
    telemetry_sha256: str  # of every byte the simulator sent, in order
    tx_bytes: int
    states: np.ndarray  # (ticks + 1, 12): the vehicle's true state before tick 0, then after each
    rows_before: list[np.ndarray] = field(default_factory=list)  # vehicle record before each tick


def fly_deterministic(mission: Mission, options: SimOptions | None = None,
                      keep_rows: bool = False, impairment: LinkImpairment | str | None = None) -> DeterministicRun:
    """impairment: the API link made bad on purpose (mavlink/impairment.py), on the same virtual clock."""
    if options is None:
        options = SimOptions(personality=mission.personality,
                             start_altitude_m=mission.start_altitude or 0.0)
    link = Link("api", remote=CLIENT_ADDR)
    sim = Simulator(options, [link])
    client = MissionClient(mission, target_system=options.sysid)
    digest = hashlib.sha256()
    tx = 0
    states = [sim.fleet.state[0].copy()]
    rows = []
    max_ticks = int((mission.timeout_s + 1.0) / sim.dt) + 1

    def to_client(data: bytes, addr) -> None:
        nonlocal tx
        digest.update(data)
        tx += len(data)
        client.feed(data)

    runner = Runner(sim, [Callback(to_client)])
    if impairment is not None:
        runner.impair(0, impairment)

    def answer() -> None:  # what the client answered arrives before the next tick
        for data in client.take_outgoing():
            runner.receive(0, data, CLIENT_ADDR)

    runner.announce()
    answer()
    while not client.done and sim.counters.ticks < max_ticks:
        if keep_rows:
            rows.append(sim.fleet.ws[0].copy())
        runner.step()
        states.append(sim.fleet.state[0].copy())
        answer()
    if not client.done:
        client.error = f"mission did not finish within {mission.timeout_s:g} s of simulated time"
    return DeterministicRun(client, sim, digest.hexdigest(), tx, np.array(states), rows)
