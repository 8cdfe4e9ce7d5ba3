"""The asyncio runner in-process: pacing against the loop's clock, overruns reported, sockets closed."""

from __future__ import annotations

import asyncio
import gc
import socket
import threading
import time

import pytest

from quadsitl.cli import main as cli_main
from quadsitl.mavlink.endpoints import parse_url
from quadsitl.mavlink.protocol import Link
from quadsitl.runtime.udp import PortInUse
from quadsitl.runtime import server as server_mod
from quadsitl.runtime.server import Server
from quadsitl.autopilot.simulator import SimOptions, Simulator
from quadsitl.runtime.testing import free_udp_ports

pytestmark = pytest.mark.network


def make_server(speed: float, port: int, logs: list[str]) -> Server:
    ep = parse_url(f"udpin:127.0.0.1:{port}")
    sim = Simulator(SimOptions(), [Link(ep.name, ep.remote)])
    return Server(sim, [ep], speed, log=logs.append)


def run(server: Server, duration_s: float) -> float:
    async def main():
        await server.run(asyncio.Event(), duration_s)
    t = time.monotonic()
    asyncio.run(main())
    return time.monotonic() - t


@pytest.mark.exclusive
def test_real_time_pacing_holds_the_rate():
    (port,) = free_udp_ports(1)
    server = make_server(4.0, port, [])
    wall = run(server, 2.0)  # 2 s simulated at 4× = 0.5 s wall
    assert server.sim.counters.ticks == 200
    assert 0.45 <= wall <= 1.5  # 0.5 s on schedule; a loaded host may add a clock slip


def test_slow_ticks_are_counted_and_reported(monkeypatch):
    monkeypatch.setattr(server_mod, "REPORT_EVERY_S", 0.05)
    (port,) = free_udp_ports(1)
    logs: list[str] = []
    server = make_server(1.0, port, logs)

    class Slow:
        def on_tick(self, t, fleet):
            time.sleep(0.02)  # each tick takes twice its period

    server.sim.sinks.append(Slow())
    run(server, 0.3)
    assert server.pacer.stats.overruns >= 10
    assert any("ran late" in line for line in logs)
    summary, st = server.summary(), server.pacer.stats
    assert f"{st.overruns} late ticks (worst {st.worst_lateness_s * 1e3:.0f} ms)" in summary
    assert st.worst_lateness_s >= 0.01


def test_the_sim_command_takes_its_start_up_heap_out_of_the_collectors_view(monkeypatch):
    """`quadsitl sim` owns its process: the objects built before the clock starts (imports, compiled
    code, the fleet) are frozen, so a full collection during the run walks only what the run made."""
    seen = {}

    def serve(server, duration_s=None):
        seen["frozen"], seen["tracked"] = gc.get_freeze_count(), len(gc.get_objects())

    monkeypatch.setattr(server_mod, "serve", serve)
    (port,) = free_udp_ports(1)
    try:
        assert cli_main(["sim", "--quiet", "--mavlink", f"udpout:127.0.0.1:{port}"]) == 0
    finally:
        gc.unfreeze()  # this process is pytest's
    assert seen["frozen"] > 50_000 and seen["tracked"] < seen["frozen"] / 20


def test_a_slow_warm_up_says_it_is_compiling_and_how_long_it_took():
    from quadsitl.runtime.cli import COMPILING, compile_with_notice

    said, told = [], threading.Event()

    def say(text):
        said.append(text)
        told.set()

    # still compiling when the notice is due: the work waits (bounded) until it has been said
    compile_with_notice(lambda: told.wait(10.0), say, after_s=0.0)
    assert said[0] == COMPILING and said[1].startswith("quadsitl sim: compiled in ")
    # a warm cache: done long before the notice, so nothing is said
    said.clear()
    compile_with_notice(lambda: None, say, after_s=60.0)
    assert said == []


def test_sockets_are_closed_after_the_run_and_busy_ports_refused():
    (port,) = free_udp_ports(1)
    run(make_server(10.0, port, []), 0.1)
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", port))  # free again
    try:
        with pytest.raises(PortInUse, match=f"UDP port {port} on 127.0.0.1 is already in use"):
            run(make_server(10.0, port, []), 0.1)
    finally:
        s.close()
