"""Carry a MissionClient's bytes over UDP to a running simulator, with every wait bounded.

`udpin:HOST:PORT` listens there for the vehicle (which sends first, as PX4 SITL does; the default
is the API link, 127.0.0.1:14540); `udpout:HOST:PORT` sends a heartbeat there first and talks to
whoever answers.
"""

from __future__ import annotations

import select
import socket
import time

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from quadsitl.scripted.engine import MissionClient, MissionError

Addr = tuple[str, int]


def parse_url(url: str) -> tuple[str, Addr]:
    try:
        kind, host, port = url.split(":")
        if kind not in ("udpin", "udpout"):
            raise ValueError
        return kind, (host or "127.0.0.1", int(port))
    except ValueError:
        raise MissionError(f"--connect {url!r}: expected udpin:HOST:PORT or udpout:HOST:PORT") from None


def open_socket(url: str) -> tuple[socket.socket, Addr | None]:
    kind, addr = parse_url(url)
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    if kind == "udpin":
        try:
            sock.bind(addr)
        except OSError as exc:
            sock.close()
            raise MissionError(f"cannot listen on {addr[0]}:{addr[1]}: {exc.strerror}") from None
        return sock, None
    sock.bind(("127.0.0.1", 0))
    return sock, addr


def fly(client: MissionClient, sock: socket.socket, peer: Addr | None = None,
        first_contact_s: float = 10.0, silence_s: float = 5.0, wall_timeout_s: float = 600.0,
        on_datagram=None) -> None:
    """Run the client until it is done. Raises MissionError if no vehicle answers within
    first_contact_s, the link goes silent for silence_s, or wall_timeout_s passes (wall clock)."""
    gcs = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
    sock.setblocking(False)
    start = time.monotonic()
    last_rx = None
    next_hb = start
    while not client.done:
        now = time.monotonic()
        if now >= next_hb and peer is not None:
            # A GCS heartbeat at 1 Hz (wall clock): what PX4 and ArduPilot use for link-loss checks.
            sock.sendto(gcs.heartbeat_encode(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID,
                                             0, 0, 0).pack(gcs), peer)
            next_hb = now + 1.0
        if now - start > wall_timeout_s:
            raise MissionError(f"mission did not finish within {wall_timeout_s:g} s (wall clock)")
        if last_rx is None and now - start > first_contact_s:
            raise MissionError(f"no vehicle answered within {first_contact_s:g} s "
                               f"(is `quadsitl sim` running and sending to this address?)")
        if last_rx is not None and now - last_rx > silence_s:
            raise MissionError(f"the vehicle went silent for {silence_s:g} s")
        ready, _, _ = select.select([sock], [], [], 0.1)
        while ready and not client.done:
            try:
                data, addr = sock.recvfrom(65535)
            except (BlockingIOError, InterruptedError):
                break
            last_rx = time.monotonic()
            peer = addr
            if on_datagram:
                on_datagram(data)
            client.feed(data)
            _flush(client, sock, peer)
        _flush(client, sock, peer)


def _flush(client: MissionClient, sock: socket.socket, peer: Addr | None) -> None:
    for datagram in client.take_outgoing():
        if peer is not None:
            sock.sendto(datagram, peer)
