"""TCP endpoints: `tcpin:HOST:PORT` serves clients as ArduPilot SITL's tcp:5760 does, `tcp:HOST:PORT`
connects to a server. MAVLink frames are cut out of each connection's byte stream (mavlink/framing.py)
and handed on, one frame a datagram, to the same callback a UDP socket feeds (the runner's receive).

A client connecting to a `tcpin` gets a link of its own, as from PX4's or ArduPilot's TCP port
(`Runner.open_link`: its own sequence numbers, stream rates, signing state), and is sent telemetry
on it at once, without having to speak first (what a serial port does); when it closes, the link is
freed (`Runner.close_link`) for the next client. A `tcp` client is the one peer of its link and
retries every RECONNECT_S while the server is away.
"""

from __future__ import annotations

import asyncio
import errno
from collections.abc import Callable
from typing import Protocol

from quadsitl.mavlink.endpoints import Endpoint
from quadsitl.mavlink.framing import FrameSplitter
from quadsitl.mavlink.protocol import Addr
from quadsitl.runtime.udp import PortInUse

RECONNECT_S = 1.0  # wall seconds between a TCP client's connection attempts


class _Connection(asyncio.Protocol):
    def __init__(self, owner: TcpTransport) -> None:
        self.owner = owner
        self.splitter = FrameSplitter()
        self.addr: Addr | None = None

    def connection_made(self, transport) -> None:
        peer = transport.get_extra_info("peername")
        self.addr = (peer[0], peer[1])
        self.owner.opened(self.addr, transport)

    def data_received(self, data: bytes) -> None:
        link = self.owner.links.get(self.addr, self.owner.home)
        for frame in self.splitter.feed(data):
            self.owner.on_datagram(link, frame, self.addr)

    def connection_lost(self, exc) -> None:
        self.owner.closed(self.addr)


class Clients(Protocol):
    """Where a `tcpin`'s clients get their links (the server, through Runner.open_link)."""

    def opened(self, home: int, addr: Addr) -> int: ...

    def closed(self, link: int, addr: Addr) -> None: ...


class TcpTransport:
    """The runner's transport for the links of one TCP endpoint: what is sent to a peer's address
    goes down its connection (a `tcp` client's one connection takes everything)."""

    coalesce = True

    def __init__(self, home: int, on_datagram: Callable[[int, bytes, Addr], None], clients: Clients | None) -> None:
        """home: the endpoint's link (a `tcp` client's only one); on_datagram(link, frame, addr);
        clients: None for a `tcp` client."""
        self.home, self.on_datagram, self.clients = home, on_datagram, clients
        self.client = clients is None
        self.connections: dict[Addr, asyncio.Transport] = {}
        self.links: dict[Addr, int] = {}  # a tcpin client → its link
        self.send_errors = 0
        self.accepted = 0
        self._server: asyncio.AbstractServer | None = None
        self._dialer: asyncio.Task | None = None

    def opened(self, addr: Addr, transport) -> None:
        self.connections[addr] = transport
        self.accepted += 1
        if self.clients is not None:
            self.links[addr] = self.clients.opened(self.home, addr)

    def closed(self, addr: Addr) -> None:
        self.connections.pop(addr, None)
        link = self.links.pop(addr, None)
        if link is not None:
            self.clients.closed(link, addr)

    def send(self, datagram: bytes, addr: Addr) -> None:
        conn = self.connections.get(addr)
        if conn is None and self.client and self.connections:
            conn = next(iter(self.connections.values()))
        if conn is None or conn.is_closing():
            self.send_errors += 1
            return
        conn.write(datagram)

    def close(self) -> None:
        if self._dialer is not None:
            self._dialer.cancel()
        if self._server is not None:
            self._server.close()
        for conn in list(self.connections.values()):
            conn.close()


async def open_tcp(loop: asyncio.AbstractEventLoop, endpoint: Endpoint, home: int,
                   on_datagram: Callable[[int, bytes, Addr], None], clients: Clients) -> TcpTransport:
    tr = TcpTransport(home, on_datagram, None if endpoint.kind == "tcp" else clients)
    if tr.client:
        tr._dialer = loop.create_task(_dial(loop, tr, endpoint.remote))
        return tr
    host, port = endpoint.bind
    try:
        tr._server = await loop.create_server(lambda: _Connection(tr), host, port, reuse_address=True)
    except OSError as exc:
        if exc.errno == errno.EADDRINUSE:
            raise PortInUse(f"TCP port {port} on {host} is already in use ({endpoint.name} link): is another "
                            f"simulator running?") from None
        raise PortInUse(f"cannot listen on TCP {host}:{port} for the {endpoint.name} link: {exc.strerror}") from None
    return tr


async def _dial(loop, tr: TcpTransport, remote: Addr) -> None:
    """Connect, and connect again whenever the connection is gone (a server restarted)."""
    while True:
        if not tr.connections:
            try:
                await loop.create_connection(lambda: _Connection(tr), *remote)
            except OSError:
                tr.send_errors += 1
        await asyncio.sleep(RECONNECT_S)
