"""The asyncio side of a Link: a DatagramProtocol that only moves bytes.

Arriving datagrams go to a callback (which feeds the sans-I/O core at the current simulated time,
through the runner); `send()` puts a datagram on the socket.
"""

from __future__ import annotations

import asyncio
import errno
import socket
from collections.abc import Callable

from quadsitl.mavlink.endpoints import Endpoint
from quadsitl.mavlink.protocol import Addr, Link


RCVBUF_BYTES = 4 << 20  # room for a burst of datagrams while a tick runs (the kernel caps it at rmem_max)


class PortInUse(OSError):
    """Binding an endpoint failed; str() is the one-line explanation for the user."""


class LinkTransport(asyncio.DatagramProtocol):
    """One UDP socket: a runner's transport for its link (autopilot/runner.py) — what the link queued goes
    out packed into datagrams — and the source of the datagrams it receives."""

    coalesce = True

    def __init__(self, link: Link, on_datagram: Callable[[bytes, Addr], None]) -> None:
        self.link = link
        self.on_datagram = on_datagram
        self.transport: asyncio.DatagramTransport | None = None
        self.send_errors = 0

    def connection_made(self, transport) -> None:
        self.transport = transport

    def datagram_received(self, data: bytes, addr) -> None:
        self.on_datagram(data, (addr[0], addr[1]))

    def error_received(self, exc: Exception) -> None:
        # ICMP "port unreachable" from a peer that is not (yet) listening: normal for udpout.
        self.send_errors += 1

    def send(self, datagram: bytes, addr: Addr) -> None:
        if self.transport is None:
            return
        try:
            self.transport.sendto(datagram, addr)
        except OSError:
            self.send_errors += 1

    def close(self) -> None:
        if self.transport is not None:
            self.transport.close()


async def open_endpoint(loop: asyncio.AbstractEventLoop, endpoint: Endpoint, link: Link,
                        on_datagram: Callable[[bytes, Addr], None]) -> LinkTransport:
    try:
        _, proto = await loop.create_datagram_endpoint(
            lambda: LinkTransport(link, on_datagram), local_addr=endpoint.bind)
    except OSError as exc:
        host, port = endpoint.bind
        if exc.errno == errno.EADDRINUSE:
            raise PortInUse(f"UDP port {port} on {host} is already in use ({endpoint.name} link): is another "
                            f"simulator running? Try --instance 1 or --mavlink URLs.") from None
        raise PortInUse(f"cannot bind UDP {host}:{port} for the {endpoint.name} link: {exc.strerror}") from None
    sock = proto.transport.get_extra_info("socket") if proto.transport is not None else None
    if sock is not None:
        try:
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, RCVBUF_BYTES)
        except OSError:
            pass  # the default buffer still works; floods just drop sooner
    return proto
