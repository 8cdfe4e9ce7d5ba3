"""Bad links on purpose: a transport wrapper that loses, delays, duplicates, reorders and rate-limits
one link's datagrams on simulated time, reproducibly.

`Runner.impair(link, impairment)` wraps the link's transport in an `ImpairedTransport`. What the
vehicle sends (down) is scheduled for delivery to the wrapped transport through `Runner.at`; what a
client sends (up) is scheduled for dispatch the same way (`Runner.receive`). So every driver — the
UDP server, the Loopback, the deterministic runner — impairs alike, and the same seed gives the
same losses whatever the wall clock does.

Every random draw is counter-based (core/streams.py), keyed by (seed, link, direction): draw j of
datagram n is `uniform(key, 8n + j)`, so a run replays exactly and one link's draws never shift
another's. A rate cap is a serial line: datagrams wait in a queue of `queue` bytes and leave at
`rate` bytes per second; a datagram that would overflow the queue is dropped (counted), as a SiK
radio's serial buffer overflows. While a cap is set on the down direction the link reports its queue
once a second in RADIO_STATUS (system 51, component 68, as SiK radios do): `txbuf` is the free share
of the queue, in percent. The radio at the vehicle's end says the same to the vehicle, whose
personality paces the link's streams on it (radio_pace.py).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pymavlink.dialects.v20 import common as C

from quadsitl.core import streams
from quadsitl.mavlink.impairment import Direction, LinkImpairment

RADIO_SYSID, RADIO_COMPID = 51, 68  # SiK's '3', 'D'
LINK_COMMAND = 31010  # MAV_CMD_USER_1: set a link's impairment at run time (command_query)
_COMMAND_KEYS = ("loss", "delay", "jitter", "rate", "dup")  # params 3..7, in these units:
_COMMAND_UNITS = ("%", "ms", "ms", "", "%")
RADIO_STATUS_PERIOD_S = 1.0
_DRAWS = 8  # uniforms reserved per datagram
_GE, _LOSS, _JITTER, _DUP, _REORDER = range(5)


@dataclass
class DirectionStats:
    datagrams: int = 0  # handed to this direction
    bytes: int = 0
    lost: int = 0  # dropped by independent loss (the good state's)
    burst_lost: int = 0  # dropped in a Gilbert–Elliott bad state
    overflow: int = 0  # dropped because the rate cap's queue was full
    duplicated: int = 0
    reordered: int = 0
    queue_peak: int = 0  # bytes
    worst_latency_s: float = 0.0

    def describe(self) -> str:
        return (f"{self.datagrams} datagrams ({self.bytes} B), {self.lost} lost, {self.burst_lost} lost in bursts, "
                f"{self.overflow} over the queue, {self.duplicated} duplicated, {self.reordered} reordered, "
                f"queue peak {self.queue_peak} B, worst latency {self.worst_latency_s * 1e3:.0f} ms")


class DirectionModel:
    """One direction's state: the Gilbert–Elliott state, the queue, the last arrival, the counters."""

    def __init__(self, d: Direction, key) -> None:
        self.d, self.key = d, key
        self.stats = DirectionStats()
        self._n = 0  # datagrams drawn for so far
        self._bad = False
        self._free_at = 0.0  # when the rate-capped line has sent everything queued
        self._last = 0.0  # latest in-order arrival: jitter never reorders

    def backlog(self, now: float) -> int:
        """Bytes still waiting for the rate-capped line at `now`."""
        return round(max(0.0, self._free_at - now) * self.d.rate) if self.d.rate else 0

    def arrivals(self, now: float, nbytes: int) -> list[float]:
        """When a datagram of nbytes handed over at `now` arrives: [] lost, two times duplicated."""
        d, st = self.d, self.stats
        base = self._n * _DRAWS
        self._n += 1
        u = lambda j: streams.uniform(self.key, base + j)  # noqa: E731
        st.datagrams += 1
        st.bytes += nbytes
        if d.ge_p or self._bad:  # a burst goes on until ge_r ends it, even once ge_p is 0
            self._bad = u(_GE) >= d.ge_r if self._bad else u(_GE) < d.ge_p
        if u(_LOSS) < (d.ge_loss if self._bad else d.loss):
            if self._bad:
                st.burst_lost += 1
            else:
                st.lost += 1
            return []
        leave = now
        if d.rate:
            queued = self.backlog(now)
            if queued + nbytes > d.queue:
                st.overflow += 1
                return []
            self._free_at = max(now, self._free_at) + nbytes / d.rate
            st.queue_peak = max(st.queue_peak, queued + nbytes)
            leave = self._free_at
        t = max(now, leave + d.delay_s + (2.0 * u(_JITTER) - 1.0) * d.jitter_s)
        if d.reorder and u(_REORDER) < d.reorder:
            st.reordered += 1
            t += d.reorder_s  # held back: the in-order stream behind it overtakes
        else:
            t = self._last = max(t, self._last)
        st.worst_latency_s = max(st.worst_latency_s, t - now)
        if d.dup and u(_DUP) < d.dup:
            st.duplicated += 1
            return [t, t]
        return [t]

    def reconfigure(self, d: Direction, key) -> None:
        """New settings from now on; the queue, the counters and the draw count carry on."""
        self.d, self.key = d, key


def _key(seed: int, link: int, direction: str):
    # a numpy uint64: half the keys are beyond what numba takes as a Python int (int64)
    return np.uint64(streams.key(seed, link, streams.stage_id("link." + direction)))


class ImpairedTransport:
    """A link's transport behind a bad link (see the module's docstring)."""

    def __init__(self, runner, link: int, inner, impairment: LinkImpairment) -> None:
        self.runner, self.link, self.inner = runner, link, inner
        self.coalesce = getattr(inner, "coalesce", False)
        self.impairment = impairment
        self.up = DirectionModel(impairment.up, _key(impairment.seed, link, "up"))
        self.down = DirectionModel(impairment.down, _key(impairment.seed, link, "down"))
        self._radio = C.MAVLink(None, RADIO_SYSID, RADIO_COMPID)
        self._next_report = 0.0

    def configure(self, impairment: LinkImpairment) -> None:
        """Change the settings at run time (Runner.impair on a link already impaired)."""
        self.impairment = impairment
        self.up.reconfigure(impairment.up, _key(impairment.seed, self.link, "up"))
        self.down.reconfigure(impairment.down, _key(impairment.seed, self.link, "down"))

    def send(self, datagram: bytes, addr) -> None:
        """Down: what the vehicle sends, delivered to the wrapped transport when it arrives."""
        now = self.runner.t
        for t in self.down.arrivals(now, len(datagram)):
            self.runner.deliver_at(t, lambda: self.inner.send(datagram, addr))
        self._report(now)

    def inbound(self, t: float, nbytes: int) -> list[float]:
        """Up: when a datagram a client sent at t reaches the vehicle ([] lost)."""
        return self.up.arrivals(t, nbytes)

    def _report(self, now: float) -> None:
        if not self.down.d.rate or now < self._next_report:
            return
        self._next_report = now + RADIO_STATUS_PERIOD_S
        free = 100.0 * (1.0 - self.down.backlog(now) / self.down.d.queue)
        lost = self.up.stats.lost + self.up.stats.burst_lost + self.up.stats.overflow
        msg = C.MAVLink_radio_status_message(255, 255, max(0, min(100, int(free))), 255, 255, lost % 65536, 0)
        buf = msg.pack(self._radio)
        self._radio.seq = (self._radio.seq + 1) % 256
        for addr in self.runner.sim.links[self.link].peers:
            self.inner.send(buf, addr)
        self.runner.sim.radio_status(self.link, msg.txbuf)  # the radio at the vehicle's end says it too

    def describe(self) -> str:
        return f"up {self.up.stats.describe()}; down {self.down.stats.describe()}"



def command_query(link: int, params: list[float], links: int) -> tuple[int, str] | None:
    """MAV_CMD_USER_1 (LINK_COMMAND) as (link index, URL query): param1 the link (-1: the one the
    command came in on), param2 the direction (0 both, 1 up, 2 down), params 3-7 loss %, delay ms,
    jitter ms, rate bytes/s (0: no cap), duplication %; NaN leaves a setting as it is. None: refused."""
    if params[0] != params[0] or params[1] not in (0, 1, 2):
        return None
    target = link if params[0] < 0 else int(params[0])
    if not 0 <= target < links:
        return None
    prefix = ("", "up.", "down.")[int(params[1])]
    query = "&".join(f"{prefix}{key}={value:g}{unit}" for key, unit, value
                     in zip(_COMMAND_KEYS, _COMMAND_UNITS, params[2:7]) if value == value)
    return target, query
