"""In-process clients for the Simulator: the same byte path as UDP, without sockets or a clock.

A `Loopback` joins a Simulator to any number of `Peer`s, each standing for one client socket on one
link, through the one runner (autopilot/runner.py): each link's transport hands a datagram to the peer
it is addressed to. Peers encode real MAVLink 2 bytes with pymavlink and parse what the simulator
sends them; `run(seconds)` advances simulated time tick by tick. Tests use it with a hand-driven
clock, and the soak flies through it.
"""

from __future__ import annotations

from collections import defaultdict

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from quadsitl.mavlink.protocol import Addr
from quadsitl.autopilot.runner import Runner
from quadsitl.autopilot.simulator import Simulator


class Peer:
    def __init__(self, net: Loopback, link_index: int, addr: tuple[str, int], sysid: int, compid: int) -> None:
        self.net = net
        self.link_index = link_index
        self.addr = addr
        self.mav = mavlink.MAVLink(None, sysid, compid)
        self.mav.robust_parsing = True
        self.inbox: list = []

    def send_bytes(self, data: bytes, at: float | None = None) -> None:
        """One datagram to the simulator, arriving now (answered at once) or at simulated time at."""
        self.net.runner.receive(self.link_index, data, self.addr, at)

    def send(self, msg, at: float | None = None) -> None:
        buf = msg.pack(self.mav)
        self.mav.seq = (self.mav.seq + 1) % 256
        self.send_bytes(buf, at)

    def deliver(self, data: bytes) -> None:
        self.inbox.extend(m for m in (self.mav.parse_buffer(data) or []) if m.get_type() != "BAD_DATA")

    def take(self, *types: str) -> list:
        """Remove and return the received messages of these types (all if none given)."""
        keep, out = [], []
        for m in self.inbox:
            (out if not types or m.get_type() in types else keep).append(m)
        self.inbox = keep
        return out

    def last(self, msg_type: str):
        got = self.take(msg_type)
        return got[-1] if got else None


class _LinkPeers:
    """The transport of one link: each datagram to the peer at its address."""

    coalesce = False

    def __init__(self, net: Loopback, link_index: int) -> None:
        self.net = net
        self.link_index = link_index

    def send(self, datagram: bytes, addr: Addr) -> None:
        p = self.net._peers.get((self.link_index, addr))
        if p is None:
            self.net.undelivered[(self.link_index, addr)] += 1
        else:
            p.deliver(datagram)


class Loopback:
    def __init__(self, sim: Simulator) -> None:
        self.sim = sim
        self.runner = Runner(sim, [_LinkPeers(self, li) for li in range(len(sim.links))])
        self._peers: dict[tuple[int, tuple[str, int]], Peer] = {}
        self.undelivered: dict[tuple[int, tuple[str, int]], int] = defaultdict(int)

    def peer(self, link_index: int = 0, port: int = 50000, sysid: int = 255, compid: int = 190) -> Peer:
        p = Peer(self, link_index, ("127.0.0.1", port), sysid, compid)
        self._peers[(link_index, p.addr)] = p
        return p

    def pump(self) -> None:
        """Deliver what the simulator has queued (after a call made on it directly)."""
        self.runner.flush()

    def run(self, seconds: float) -> None:
        self.runner.run(seconds)
