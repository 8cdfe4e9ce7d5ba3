"""TCP endpoints: `tcpin:HOST:PORT` serves clients as ArduPilot SITL's tcp:5760 does, `tcp:HOST:PORT`
connects to a server. MAVLink frames are cut out of each connection's byte stream (mavlink/framing.py)
and handed on, one frame a datagram, to the same callback a UDP socket feeds (the runner's receive).

A connecting client becomes a peer of the link at once and is sent telemetry without having to
speak first (what a serial port does); every client of a `tcpin` is a peer of the one link, with its
own connection and framing. A `tcp` client retries every RECONNECT_S while the server is away.
"""

from __future__ import annotations

import asyncio
import errno
from collections.abc import Callable

from quadsitl.mavlink.endpoints import Endpoint
from quadsitl.mavlink.framing import FrameSplitter
from quadsitl.mavlink.protocol import Addr, Link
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
        for frame in self.splitter.feed(data):
            self.owner.on_datagram(frame, self.addr)

    def connection_lost(self, exc) -> None:
        self.owner.closed(self.addr)


class TcpTransport:
    """The runner's transport for a TCP link: what is sent to a peer's address goes down its
    connection (a `tcp` client's one connection takes everything)."""

    coalesce = True

    def __init__(self, link: Link, on_datagram: Callable[[bytes, Addr], None], now: Callable[[], float],
                 client: bool) -> None:
        self.link, self.on_datagram, self.now, self.client = link, on_datagram, now, client
        self.connections: dict[Addr, asyncio.Transport] = {}
        self.send_errors = 0
        self.accepted = 0
        self._server: asyncio.AbstractServer | None = None
        self._dialer: asyncio.Task | None = None

    def opened(self, addr: Addr, transport) -> None:
        self.connections[addr] = transport
        self.accepted += 1
        if not self.client:
            self.link.connected(addr, self.now())

    def closed(self, addr: Addr) -> None:
        self.connections.pop(addr, None)
        if not self.client:
            self.link.connected(addr, self.now(), up=False)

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


async def open_tcp(loop: asyncio.AbstractEventLoop, endpoint: Endpoint, link: Link,
                   on_datagram: Callable[[bytes, Addr], None], now: Callable[[], float]) -> TcpTransport:
    tr = TcpTransport(link, on_datagram, now, client=endpoint.kind == "tcp")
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
