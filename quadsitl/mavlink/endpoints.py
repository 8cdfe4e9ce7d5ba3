"""MAVLink endpoints: the PX4-SITL default pair and pymavlink-style `udpin:`/`udpout:` URLs.

An endpoint says which local address to bind and, for `udpout`, where to send before anyone has
spoken to us. Every endpoint also answers whoever sends to it (docs/sitl.md, Links).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

from quadsitl.mavlink.impairment import ImpairmentError, LinkImpairment, parse as parse_impairment

GCS_LOCAL_PORT, GCS_REMOTE_PORT = 18570, 14550
API_LOCAL_PORT, API_REMOTE_PORT = 14580, 14540
LOOPBACK = "127.0.0.1"


class EndpointError(ValueError):
    """A --mavlink URL that cannot be used; the message says why."""


@dataclass(frozen=True)
class Endpoint:
    """One UDP socket: bound to `bind`, and (udpout) sending first to `remote`."""

    name: str
    bind: tuple[str, int]
    remote: tuple[str, int] | None = None
    impairment: LinkImpairment | None = None  # `?loss=…&delay=…` (mavlink/impairment.py)
    kind: str = "udp"  # "udp", "tcpin" (a TCP server: every client a peer) or "tcp" (a TCP client)

    def describe(self) -> str:
        local = f"{self.bind[0]}:{self.bind[1] or '*'}"
        if self.kind == "tcpin":
            text = f"{self.name}: listening on TCP {local}"
        elif self.kind == "tcp":
            text = f"{self.name}: TCP client of {self.remote[0]}:{self.remote[1]}"
        else:
            text = (f"{self.name}: {local} → {self.remote[0]}:{self.remote[1]}" if self.remote
                    else f"{self.name}: listening on {local}")
        return text + (f" (impaired: {self.impairment.describe()})" if self.impairment else "")


def default_endpoints(instance: int = 0) -> list[Endpoint]:
    """PX4 SITL's pair: GCS 18570 → 14550 and API 14580 → 14540, every port + instance."""
    return [
        Endpoint("gcs", (LOOPBACK, GCS_LOCAL_PORT + instance), (LOOPBACK, GCS_REMOTE_PORT + instance)),
        Endpoint("api", (LOOPBACK, API_LOCAL_PORT + instance), (LOOPBACK, API_REMOTE_PORT + instance)),
    ]


def _host_port(text: str, url: str) -> tuple[str, int]:
    host, sep, port = text.rpartition(":")
    if not sep or not port.isdigit() or not (0 <= int(port) <= 65535):
        raise EndpointError(f"{url!r}: expected HOST:PORT with a port number 0-65535")
    return host or LOOPBACK, int(port)


def parse_url(url: str, name: str | None = None) -> Endpoint:
    """`udpout:HOST:PORT` (send there, reply to senders) or `udpin:HOST:PORT` (listen, reply);
    `tcpin:HOST:PORT` (a TCP server: each client a peer of the link) or `tcp:HOST:PORT` (a TCP
    client, reconnecting while the server is away).

    `udpin:0.0.0.0:PORT` listens on every interface; a bare `udpin::PORT` or a host left out binds
    127.0.0.1, so nothing is exposed beyond this machine unless asked for. A query after `?`
    impairs the link on purpose (`?loss=5%&delay=80ms`, mavlink/impairment.py).
    """
    url, _, query = url.partition("?")
    endpoint = _parse_address(url, name)
    if not query:
        return endpoint
    try:
        impairment = parse_impairment(query)
    except ImpairmentError as exc:
        raise EndpointError(f"{url!r}: {exc}") from None
    return replace(endpoint, impairment=impairment)


def _parse_address(url: str, name: str | None) -> Endpoint:
    scheme, sep, rest = url.partition(":")
    scheme = scheme.lower()
    if not sep or scheme not in ("udpin", "udpout", "udp", "tcpin", "tcp"):
        raise EndpointError(f"{url!r}: expected udpin:HOST:PORT, udpout:HOST:PORT, tcpin:HOST:PORT "
                            "or tcp:HOST:PORT")
    host, port = _host_port(rest.lstrip("/"), url)
    if scheme.startswith("tcp"):
        if port == 0:
            raise EndpointError(f"{url!r}: {scheme} needs a port")
        if scheme == "tcpin":  # a server, as ArduPilot SITL's tcp:5760: every client a peer of the link
            return Endpoint(name or f"tcpin:{host}:{port}", (host, port), kind="tcpin")
        return Endpoint(name or f"tcp:{host}:{port}", (host, 0), (host, port), kind="tcp")
    if scheme in ("udpin", "udp"):
        if port == 0:
            raise EndpointError(f"{url!r}: udpin needs a port to listen on")
        return Endpoint(name or f"udpin:{host}:{port}", (host, port))
    if port == 0:
        raise EndpointError(f"{url!r}: udpout needs a destination port")
    # Bind where the datagrams can leave from: loopback for a loopback peer, any interface otherwise.
    bind_host = LOOPBACK if host.startswith("127.") or host == "localhost" else "0.0.0.0"
    return Endpoint(name or f"udpout:{host}:{port}", (bind_host, 0), (host, port))


def endpoints_from_args(urls: list[str] | None, instance: int = 0) -> list[Endpoint]:
    """The defaults, or exactly the URLs given (which replace them). `--instance` offsets only the
    defaults: explicit URLs are taken as written."""
    if not urls:
        return default_endpoints(instance)
    return [parse_url(u) for u in urls]
