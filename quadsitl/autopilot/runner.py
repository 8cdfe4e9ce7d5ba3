"""The one runner on simulated time: a Simulator, its links' transports, and an event queue.

Every way of driving the simulator — the UDP server, the in-memory Loopback of the tests, the
deterministic mission runner, the soak and the fuzzer — goes through a Runner, so they share one
notion of time and one order of things within a tick:

1. the events due at the current simulated time t, in the order they were scheduled (a datagram
   arriving, a setpoint or parameter change a script scheduled, a delayed delivery);
2. one Simulator tick (autopilot logic at t, the compiled physics chain, telemetry at t + dt);
3. everything the tick queued on each link handed to that link's transport (or, for a burst of
   ticks run back to back, `step(hold=True)`, once after the last of them: `flush`).

A datagram received with no delay is dispatched at once and the replies it caused are flushed at
once (a client's command is acknowledged before the next tick, as from a real autopilot whose
receive thread runs between control loops). The runner never reads a clock: pacing against the wall
clock is the runtime's business (runtime/server.py), which calls `step` when a tick is due.

A transport is anything with `send(datagram, addr)`; one that sets `coalesce = True` (a UDP socket)
receives the link's messages packed into datagrams (`Link.coalesced`), others one message per
datagram. A link without a transport drops what it sends, counted in `undelivered`. `impair(link, ...)`
puts a link's transport behind a bad link on purpose (autopilot/impair.py): its deliveries both ways
are then scheduled here, on simulated time, and the SIM_LNKn_* parameters set and read them. The
queue (core/events.py) is the one the offline scenario and the Monte-Carlo fly their timelines on.
`open_link(home, addr)` gives a connecting client (a `tcpin`'s) a link of its own; `close_link` frees it.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Sequence
from typing import Protocol

from quadsitl.core.events import EventQueue
from quadsitl.core.params import LINK_PARAMS, LINK_SLOTS, ConfigError, link_param
from quadsitl.mavlink.impairment import LinkImpairment, parse as parse_impairment
from quadsitl.mavlink.protocol import Addr
from quadsitl.autopilot.impair import LINK_COMMAND, ImpairedTransport, command_query
from quadsitl.mavlink.impairment import ImpairmentError
from quadsitl.autopilot.simulator import Simulator


class Transport(Protocol):
    """Where one link's outbound datagrams go."""

    coalesce: bool

    def send(self, datagram: bytes, addr: Addr) -> None: ...


class Runner:
    """Simulated time for one Simulator: events, ticks, and the transports of its links."""

    def __init__(self, sim: Simulator, transports: Sequence[Transport | None] = ()) -> None:
        self.sim = sim
        self.transports: list[Transport | None] = list(transports) + [None] * (len(sim.links) - len(transports))
        self.undelivered = 0  # datagrams sent on a link that has no transport
        self._queue = EventQueue()
        sim.command_hooks[LINK_COMMAND] = self._link_command
        sim.param_hooks.append(self._link_param)
        self.link_hooks: list[Callable[[int], None]] = []  # f(link) for each link open_link adds
        self._families: dict[int, list[int]] = {}  # an endpoint's link → the links of its clients
        self._open: set[int] = set()  # links a client holds

    @property
    def t(self) -> float:
        return self.sim.t

    # --- events ----------------------------------------------------------------------------
    def at(self, t: float, action: Callable[[], None]) -> None:
        """Run action before the first tick that starts at or after simulated time t (at once, then
        flushed, if t is not in the future)."""
        due = self._tick_of(t)
        if due <= self.sim.counters.ticks:
            action()
            self.flush()
        else:
            self._queue.at(due, action)

    def receive(self, link: int, datagram: bytes, addr: Addr, at: float | None = None) -> None:
        """A datagram from addr on link `link`, arriving now or at simulated time `at` (later, or
        never, on an impaired link)."""
        t = self.sim.t if at is None else at
        tr = self.transports[link]
        for t in (tr.inbound(t, len(datagram)) if isinstance(tr, ImpairedTransport) else (t,)):
            self.at(t, lambda: self.sim.receive(link, datagram, addr))

    def deliver_at(self, t: float, action: Callable[[], None]) -> None:
        """A transport's delivery at simulated time t: scheduled, or done now if t is not in the
        future (without the flush `at` does: a transport may call this while being flushed)."""
        if self._tick_of(t) <= self.sim.counters.ticks:
            action()
        else:
            self._queue.at(self._tick_of(t), action)

    def impair(self, link: int, impairment: LinkImpairment | str) -> ImpairedTransport:
        """Make link `link` bad on purpose (autopilot/impair.py), or change how bad it is: a
        LinkImpairment, or URL-query text (`loss=20%&down.delay=100ms`) applied over its current
        settings. Call it after the link's transport is set; it can be called at any time."""
        tr = self.transports[link]
        if tr is None:
            raise ValueError(f"link {link} has no transport to impair")
        current = tr.impairment if isinstance(tr, ImpairedTransport) else LinkImpairment()
        if isinstance(impairment, str):
            impairment = parse_impairment(impairment, current)
        if isinstance(tr, ImpairedTransport):
            tr.configure(impairment)
        else:
            tr = self.transports[link] = ImpairedTransport(self, link, tr, impairment)
        self._show_link_params(link)
        return tr

    def impairment(self, link: int) -> LinkImpairment:
        """Link `link`'s settings in force (none: LinkImpairment())."""
        tr = self.transports[link]
        return tr.impairment if isinstance(tr, ImpairedTransport) else LinkImpairment()

    def _link_param(self, v, name: str) -> None:
        """A PARAM_SET of SIM_LNKn_<suffix> (core/params.py LINK_PARAMS): link n's impairment,
        both directions, changed to it; the PARAM_VALUE that answers goes out under it."""
        for n, suffix, fld, scale in _link_params():
            if name == link_param(n, suffix):
                break
        else:
            return
        if n >= len(self.sim.links) or self.transports[n] is None:
            self.sim.event(4, f"{name}: there is no link {n} to impair", v.i)  # MAV_SEVERITY_WARNING
            return
        value = v.config.get_param(name) / scale
        imp = self.impairment(n)
        self.impair(n, dataclasses.replace(imp, up=dataclasses.replace(imp.up, **{fld: value}),
                                           down=dataclasses.replace(imp.down, **{fld: value})))

    def _show_link_params(self, link: int) -> None:
        """Every vehicle's SIM_LNKn_* parameters read link n's down direction as it now is (the
        URL's, the command's or a script's settings too)."""
        if link >= LINK_SLOTS:
            return
        down = self.impairment(link).down
        for v in self.sim.vehicles:
            config = v.config
            for n, suffix, fld, scale in _link_params(link):
                value = round(getattr(down, fld) * scale, 9)
                if config.get_param(link_param(n, suffix)) != value:
                    try:
                        config = config.replace_param(link_param(n, suffix), value)
                    except ConfigError:  # beyond what the parameter takes (a URL's delay of minutes)
                        pass
            if config is not v.config:
                self.sim.fleet.set_config(v.i, config)

    # --- links per client -------------------------------------------------------------------
    def open_link(self, home: int, addr: Addr) -> int:
        """A client at addr connecting to link `home`'s endpoint (a `tcpin`'s TCP client), as to
        PX4's or ArduPilot's TCP port: it gets a link of its own (its own sequence numbers, stream
        rates, signing state and impairment draws), sent telemetry at once. That is the first of
        the endpoint's links no client holds (`home` itself first), or a new one like `home` (its
        transport, its impairment settings), numbered after every other. Returns its index."""
        family = self._families.setdefault(home, [home])
        li = next((li for li in family if li not in self._open), None)
        if li is None:
            template = self.sim.links[home]
            li = self.sim.add_link(template.spawn(f"{template.name}#{len(family)}"))
            family.append(li)
            tr = self.transports[home]
            self.transports.append(tr.inner if isinstance(tr, ImpairedTransport) else tr)
            if isinstance(tr, ImpairedTransport):
                self.impair(li, tr.impairment)
            for hook in self.link_hooks:
                hook(li)
        self._open.add(li)
        self.sim.links[li].connected(addr, self.t)
        return li

    def held(self) -> list[int]:
        """The links open_link handed to a client that has not closed."""
        return sorted(self._open)

    def close_link(self, li: int) -> None:
        """The client of link li is gone: the link is free, and starts afresh for the next one."""
        self._open.discard(li)
        self.sim.restart_link(li)

    def _link_command(self, link: int, msg) -> int:
        """MAV_CMD_USER_1 from a client: change a link's impairment (impair.command_query). The
        COMMAND_ACK goes out under the new settings."""
        if msg.get_type() != "COMMAND_LONG":
            return 3  # MAV_RESULT_UNSUPPORTED: seven float parameters are needed
        asked = command_query(link, [msg.param1, msg.param2, msg.param3, msg.param4, msg.param5,
                                     msg.param6, msg.param7], len(self.sim.links))
        if asked is None or self.transports[asked[0]] is None:
            return 2  # MAV_RESULT_DENIED
        try:
            self.impair(*asked)
        except ImpairmentError:
            return 2
        return 0  # MAV_RESULT_ACCEPTED

    def impaired(self) -> list[ImpairedTransport]:
        return [tr for tr in self.transports if isinstance(tr, ImpairedTransport)]

    def pending(self) -> int:
        """Events scheduled and not yet run."""
        return len(self._queue)

    def _tick_of(self, t: float) -> int:
        # The first tick index whose start time is ≥ t (to a nanosecond: 0.3 s is tick 30 at 100 Hz).
        return max(self.sim.counters.ticks, math.ceil(round(t / self.sim.dt, 9)))

    # --- ticks -----------------------------------------------------------------------------
    def step(self, hold: bool = False) -> None:
        """The events due now, one tick, and what it sent handed to the transports. hold: keep it
        queued until the next flush() instead (what goes through an impaired transport excepted:
        when it leaves decides when it arrives), so that the ticks of a burst share datagrams."""
        queue, ticks = self._queue, self.sim.counters.ticks
        due = queue.next_tick()
        if due is not None and due <= ticks:
            queue.run_due(ticks)
            self.sim.wake()  # an event may change any vehicle
        self.sim.step()
        self.flush(held=hold)

    def run(self, seconds: float | None = None, *, ticks: int | None = None,
            until: Callable[[], bool] | None = None) -> int:
        """Tick for `seconds` of simulated time (or `ticks` ticks), stopping early once `until()`
        is true (checked before each tick). Returns the ticks run."""
        n = ticks if ticks is not None else round((seconds or 0.0) / self.sim.dt)
        for k in range(n):
            if until is not None and until():
                return k
            self.step()
        return n

    def flush(self, held: bool = False) -> None:
        """Hand every link's queued datagrams to its transport (held: only an impaired one's)."""
        for link, tr in zip(self.sim.links, self.transports):
            if (held and type(tr) is not ImpairedTransport) or not link.queued:
                continue
            if tr is None:
                self.undelivered += len(link.datagrams_to_send())
                continue
            for buf, addr in (link.coalesced() if tr.coalesce else link.datagrams_to_send()):
                tr.send(buf, addr)

    def announce(self) -> None:
        """The vehicles' first heartbeats (they speak first), flushed; the SIM_LNKn_* parameters
        read the links as they start (a stored value is not applied by itself)."""
        for link in range(min(LINK_SLOTS, len(self.sim.links))):
            self._show_link_params(link)
        self.sim.announce()
        self.flush()


def _link_params(link: int | None = None):
    """(link, suffix, impairment field, scale) of every SIM_LNKn_* parameter (of one link)."""
    return [(n, suffix, fld, scale) for n in (range(LINK_SLOTS) if link is None else (link,))
            for suffix, fld, scale, *_ in LINK_PARAMS]


class Discard:
    """A transport that drops everything, counting it (the fuzzer's: it judges only what the
    simulator survives)."""

    coalesce = False

    def __init__(self) -> None:
        self.datagrams = 0

    def send(self, datagram: bytes, addr: Addr) -> None:
        self.datagrams += 1


class Callback:
    """A transport that hands each datagram to a function (a scripted client, a digest)."""

    coalesce = False

    def __init__(self, deliver: Callable[[bytes, Addr], None]) -> None:
        self.send = deliver


__all__ = ["Runner", "Transport", "Discard", "Callback"]
