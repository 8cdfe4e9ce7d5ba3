"""The asyncio runner: UDP sockets for the links, the wall-clock pacer, signals, the .tlog.

Everything that decides anything lives in the Simulator; this file moves bytes, keeps time and
reports. One tick per loop pass: wait for the tick's deadline, step, flush every link (at --speed max
without lockstep, up to 0.5 ms of ticks per pass, flushed together: their frames share datagrams,
in the order they were sent). Datagrams are handled the moment they arrive, at
the current simulated time, and answered at once.
"""

from __future__ import annotations

import asyncio
import gc
import math
import signal
import sys
import time
from collections.abc import Callable

from quadsitl.mavlink.endpoints import Endpoint
from quadsitl.mavlink.tlog import TlogWriter
from quadsitl.runtime.tcp import open_tcp
from quadsitl.runtime.udp import LinkTransport, open_endpoint
from quadsitl.runtime.clock import Pacer
from quadsitl.autopilot.runner import Runner
from quadsitl.autopilot.simulator import Simulator

REPORT_EVERY_S = 5.0  # wall seconds between overrun reports
LOCKSTEP_WAIT_S = 1.0  # wall seconds a lockstep tick waits for its client
MAX_BURST_S = 0.0005  # --speed max (without lockstep): wall seconds of ticks run back to back


CONSOLE_LINES = 10  # flight-event lines the console prints per CONSOLE_PERIOD_S, all vehicles together
CONSOLE_PERIOD_S = 1.0  # wall seconds


class Console:
    """The simulator's flight events (arming, modes, takeoff, landing, failsafes, refusals: every
    STATUSTEXT and mode change) on the terminal, one line each, "[sysid] text". A sink: it only
    prints. At most `lines` per `period_s` of wall time in total, so a swarm (--count 250 arming at
    once) stays readable; the rest are counted, and the count is printed once at the end of the
    period (when the server next polls, or at close)."""

    def __init__(self, write: Callable[[str], None], lines: int = CONSOLE_LINES,
                 period_s: float = CONSOLE_PERIOD_S, clock: Callable[[], float] = time.monotonic) -> None:
        self.write = write
        self.lines = lines
        self.period_s = period_s
        self.clock = clock
        self._period_start = -math.inf
        self._shown = 0
        self.suppressed = 0  # in the current period

    def on_event(self, t: float, text: str, level: str = "INFO") -> None:
        self.poll()
        if self._shown < self.lines:
            self._shown += 1
            self.write(text)
        else:
            self.suppressed += 1

    def poll(self) -> None:
        """End the period if it is over: report what it did not show, start counting afresh."""
        now = self.clock()
        if now - self._period_start >= self.period_s:
            self._report()
            self._period_start, self._shown = now, 0

    def close(self) -> None:
        self._report()

    def _report(self) -> None:
        if self.suppressed:
            self.write(f"quadsitl sim: {self.suppressed} more flight events not shown (at most "
                       f"{self.lines} lines per {self.period_s:g} s)")
            self.suppressed = 0


class Server:
    def __init__(self, sim: Simulator, endpoints: list[Endpoint], speed: float,
                 tlog: TlogWriter | None = None, log: Callable[[str], None] | None = None,
                 lockstep: bool = False, console: Console | None = None,
                 on_ready: Callable[[], None] | None = None, tape=None) -> None:
        """console: where flight events are printed (None: nowhere); on_ready: called once every
        socket is bound, before the vehicles' first heartbeat (the CLI prints its banner there);
        tape: a runtime/tape.py TapeWriter recording the session."""
        self.sim = sim
        self.console = console
        self.on_ready = on_ready
        if console is not None:
            sim.sinks.append(console)
        self.lockstep = lockstep
        self.lockstep_timeouts = 0
        self._lockstep_released_at = -2.0
        self.endpoints = endpoints
        self.speed = speed
        self.tlog = tlog
        self.log = log or (lambda text: print(text, file=sys.stderr, flush=True))
        self.transports: list[LinkTransport] = []
        self.runner: Runner | None = None
        self.pacer: Pacer | None = None
        self.wall_elapsed_s = 0.0
        self.ready = asyncio.Event()
        if tlog is not None:
            for li, link in enumerate(sim.links):
                link.on_bytes = tlog.tap(li)
        self.tape = tape
        if tape is not None:
            tape.attach(sim)

    async def run(self, stop: asyncio.Event, duration_s: float | None = None) -> None:
        loop = asyncio.get_running_loop()
        sim = self.sim
        try:
            runner = self.runner = Runner(sim)
            runner.link_hooks.append(self._tap)
            for li, (ep, link) in enumerate(zip(self.endpoints, sim.links)):
                if ep.kind == "udp":
                    self.transports.append(await open_endpoint(
                        loop, ep, link, lambda data, addr, li=li: self._received(li, data, addr)))
                else:
                    self.transports.append(await open_tcp(loop, ep, li, self._received, self))
            runner.transports = list(self.transports)
            for li, ep in enumerate(self.endpoints):
                if ep.impairment is not None:
                    runner.impair(li, ep.impairment)
            if self.on_ready is not None:
                self.on_ready()
            pacer = self.pacer = Pacer(sim.dt, self.speed, loop.time)
            started = loop.time()
            if self.tape is not None:
                self.tape.announce()
            runner.announce()
            self.ready.set()
            reported_overruns, next_report = 0, started + REPORT_EVERY_S
            end_ticks = math.inf if duration_s is None else round(duration_s / sim.dt)
            burst = math.isinf(self.speed) and not self.lockstep
            while not stop.is_set() and sim.counters.ticks < end_ticks:
                delay = pacer.delay()
                await asyncio.sleep(delay)  # 0 at --speed max: still lets the sockets be served
                if self.lockstep:
                    await self._wait_for_client(loop, stop)
                pacer.started()
                runner.step(hold=burst)
                if burst:  # --speed max: a few ticks (MAX_BURST_S) between visits to the sockets,
                    # whose frames leave together, packed into as few datagrams as they fit
                    until = loop.time() + MAX_BURST_S
                    while sim.counters.ticks < end_ticks and loop.time() < until and not stop.is_set():
                        runner.step(hold=True)
                    runner.flush()
                if self.console is not None:
                    self.console.poll()
                if pacer.stats.overruns != reported_overruns and loop.time() >= next_report:
                    st = pacer.stats
                    self.log(f"quadsitl sim: {st.overruns} ticks ran late so far (worst "
                             f"{st.worst_lateness_s * 1e3:.0f} ms, {st.slips} clock slips)")
                    reported_overruns, next_report = st.overruns, loop.time() + REPORT_EVERY_S
            self.wall_elapsed_s = loop.time() - started
        finally:
            for tr in self.transports:
                tr.close()
            if self.tlog is not None:
                self.tlog.close()
            if self.tape is not None:
                self.tape.close()
            if self.console is not None:
                self.console.close()

    def _received(self, li: int, data: bytes, addr) -> None:
        if self.tape is not None:
            self.tape.rx(li, addr, data)
        self.runner.receive(li, data, addr)  # dispatched and answered at once

    def opened(self, home: int, addr) -> int:
        """A tcpin's client connected: its own link (Runner.open_link), on the tape too."""
        li = self.runner.open_link(home, addr)
        if self.tape is not None:
            self.tape.opened(home, li, addr)
        return li

    def closed(self, li: int, addr) -> None:
        if self.tape is not None:
            self.tape.closed(li)
        self.runner.close_link(li)

    def _tap(self, li: int) -> None:
        """A link the runner added records into the .tlog and the tape as the first ones do."""
        link = self.sim.links[li]
        if self.tlog is not None:
            link.on_bytes = self.tlog.tap(li)
        if self.tape is not None:
            self.tape.attach_link(li, link)

    async def _wait_for_client(self, loop, stop: asyncio.Event) -> None:
        """Lockstep: before the next tick, wait until a client that acknowledges vehicle time
        (TIMESYNC with ts1 = our clock) has acted on the telemetry sent so far. Bounded: after
        LOCKSTEP_WAIT_S of wall clock the client counts as gone and the clock runs free until it
        acknowledges again."""
        sim = self.sim
        behind = lambda: sim.client_time_s < sim.attitude_sent_t - 1e-9  # noqa: E731
        if sim.client_time_s < 0 or not behind() or self._lockstep_released_at == sim.client_time_s:
            return
        deadline = loop.time() + LOCKSTEP_WAIT_S
        while behind() and not stop.is_set():
            if loop.time() > deadline:
                self.lockstep_timeouts += 1
                self._lockstep_released_at = sim.client_time_s
                self.log(f"quadsitl sim: lockstep client silent for {LOCKSTEP_WAIT_S:g} s at "
                         f"t = {sim.t:.2f} s; running free until it acknowledges again")
                return
            await asyncio.sleep(0 if self.speed == math.inf else 0.0005)

    def summary(self) -> str:
        sim, st = self.sim, self.pacer.stats if self.pacer else None
        rtf = sim.t / self.wall_elapsed_s if self.wall_elapsed_s > 0 else math.nan
        text = (f"quadsitl sim: stopped at t = {sim.t:.2f} s simulated after {self.wall_elapsed_s:.2f} s "
                f"wall ({rtf:.1f}× real time), {sim.counters.ticks} ticks")
        if st is not None:
            text += f", {st.overruns} late ticks"
            if st.overruns:
                text += f" (worst {st.worst_lateness_s * 1e3:.0f} ms)"
            text += f", {st.slips} clock slips"
            median = st.median_lateness_s()
            if median is not None:
                text += f", median lateness {median * 1e3:.2f} ms"
        bad = sum(link.stats.rx_bad for link in sim.links)
        rejected = sum(v.setpoints_rejected for v in sim.vehicles)
        return (text + f", {bad} bad datagrams, {rejected} setpoints rejected\n"
                + "quadsitl sim: " + sim.health.summary()
                + f"\nquadsitl sim: {sum(link.stats.rx_messages for link in sim.links)} messages accepted, "
                + f"{sum(link.stats.tx_messages for link in sim.links)} sent"
                + f"\nquadsitl sim: dropped on purpose (not implemented): {_by_name(sim.counters.dropped)}; "
                + f"not handled: {_by_name(sim.counters.unhandled)}"
                + "".join(f"\nquadsitl sim: impaired link {sim.links[tr.link].name}: {tr.describe()}"
                          for tr in (self.runner.impaired() if self.runner else ())))


def _by_name(counts) -> str:
    """"MANUAL_CONTROL 318, RC_CHANNELS_OVERRIDE 12", most first, or "none"."""
    return ", ".join(f"{name} {n}" for name, n in counts.most_common()) or "none"


def serve(server: Server, duration_s: float | None = None) -> None:
    """Run until Ctrl-C / SIGTERM (or duration_s simulated seconds)."""

    async def main() -> None:
        stop = asyncio.Event()
        loop = asyncio.get_running_loop()
        for sig in (signal.SIGINT, signal.SIGTERM):
            try:
                loop.add_signal_handler(sig, stop.set)
            except (NotImplementedError, RuntimeError):  # not the main thread
                pass
        await server.run(stop, duration_s)

    asyncio.run(main())


def freeze_heap() -> int:
    """Collect once, then take every object alive out of the cyclic collector's view (gc.freeze);
    returns how many were frozen. For a process that is the simulator (`quadsitl sim`), just before
    its clock starts: the ≈ 160 000 objects of the imports, the compiled code and the fleet live as
    long as the process, yet every full collection walks them all — 23–315 ms measured on this
    machine, during which no tick runs. Frozen, they are still freed by reference counting; only the objects the run
    itself creates are scanned. Not for a process that merely hosts a simulator (a test's, a
    notebook's): its heap is not ours to freeze."""
    gc.collect()
    gc.freeze()
    return gc.get_freeze_count()


def wall_epoch() -> float:
    return time.time()
