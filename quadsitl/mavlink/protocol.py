"""The sans-I/O MAVLink core of one link: bytes and the current time in, messages and bytes out.

A `Link` owns no socket and no clock. The transport hands it each datagram with the sender's address
and the current simulated time (`receive`); the link parses it with pymavlink (robust parsing on, so
garbage becomes a counted bad-data event instead of an exception), remembers the sender as a peer,
and returns the messages. Messages to send are encoded with the sender's system id into datagrams
that the transport collects with `datagrams_to_send()`. The same object therefore runs under the
asyncio UDP adapter, under an in-memory test harness and under a virtual-clock runner.

A link speaks one MAVLink dialect (`mavlink/dialects.py`): the Simulator gives each of its links its
personality's with `use_dialect`; a message id outside it is counted (`rx_unknown`) and not acted on.
"""

from __future__ import annotations

import dataclasses
from collections import OrderedDict
from collections.abc import Callable
from dataclasses import dataclass, field
from types import ModuleType

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from quadsitl.mavlink import dialects
from quadsitl.mavlink.batchpack import Frames
from quadsitl.mavlink.fastpack import MAX_DATAGRAM_BYTES, coalesce, sign
from quadsitl.mavlink.signing import Signing, Verdict

Addr = tuple[str, int]
MAX_PEERS = 8  # per link; the oldest is forgotten first


@dataclass
class Received:
    """One message that arrived, with where it came from and when (simulated seconds)."""

    msg: mavlink.MAVLink_message
    addr: Addr
    t: float


@dataclass
class LinkStats:
    rx_datagrams: int = 0
    rx_messages: int = 0
    rx_bad: int = 0  # datagrams or fragments that were not valid MAVLink (all of the next two too)
    rx_bad_crc: int = 0  # whole frames whose checksum is wrong
    rx_truncated: int = 0  # datagrams ending in an incomplete frame
    rx_mavlink1: int = 0  # MAVLink 1 frames (accepted unless signing is required: they cannot be signed)
    rx_unknown: int = 0  # frames with a message id the dialect does not know
    rx_rejected: int = 0  # frames the signing policy refused (see signing.stats for why)
    tx_messages: int = 0
    tx_bytes: int = 0


def _parser(dialect: ModuleType) -> mavlink.MAVLink:
    p = dialect.MAVLink(None)
    p.robust_parsing = True
    return p


@dataclass
class Link:
    """One MAVLink link (one UDP socket's worth of protocol state)."""

    name: str
    remote: Addr | None = None  # udpout: where to send before anyone has spoken
    stats: LinkStats = field(default_factory=LinkStats)
    on_bytes: Callable[[bytes, str, float], None] | None = None  # tap: (message bytes, "rx"/"tx", t)
    signing: Signing | None = None  # sign everything sent; with require, check everything received
    dialect: ModuleType = dialects.DEFAULT  # the pymavlink dialect module it parses and encodes with

    def __post_init__(self) -> None:
        self._parser = _parser(self.dialect)
        self._encoders: dict[tuple[int, int], mavlink.MAVLink] = {}
        self._peers: OrderedDict[Addr, float] = OrderedDict()  # addr → last heard (sim s)
        self._out: list[tuple[bytes, Addr]] = []
        if self.remote is not None:
            self._peers[self.remote] = -1.0

    def use_dialect(self, dialect: ModuleType) -> None:
        """Speak `dialect` from now on (before any traffic: the parser and the encoders start afresh)."""
        self.dialect = dialect
        self._parser = _parser(dialect)
        self._encoders.clear()

    # --- in ------------------------------------------------------------------------------
    def receive(self, datagram: bytes, addr: Addr, now: float) -> list[Received]:
        """Parse one datagram; bad bytes are counted, never raised."""
        self.stats.rx_datagrams += 1
        try:
            msgs = self._parser.parse_buffer(datagram) or []
        except Exception:  # pymavlink raises a few odd errors even with robust parsing
            msgs = []
            self.stats.rx_bad += 1
            self._parser = _parser(self.dialect)
        if self._parser.buf_len() > 0:  # a datagram is whole: leftover bytes are a truncated frame
            self.stats.rx_bad += 1
            self.stats.rx_truncated += 1
            self._parser = _parser(self.dialect)
        out: list[Received] = []
        learn = False
        for m in msgs:
            if m.get_type() == "BAD_DATA":
                self.stats.rx_bad += 1
                if "CRC" in str(getattr(m, "reason", "")):
                    self.stats.rx_bad_crc += 1
                continue
            frame = bytes(m.get_msgbuf())
            if dialects.name(m) is None:  # pymavlink's MAVLink_unknown: an id outside the dialect
                self.stats.rx_unknown += 1
            if frame[:1] == b"\xfe":
                self.stats.rx_mavlink1 += 1
            if self.signing is not None:
                verdict = self.signing.check(frame)
                if not self.signing.accepts(verdict):
                    self.stats.rx_rejected += 1
                    continue
                learn = learn or verdict is Verdict.OK or not self.signing.require
            else:
                learn = True
            out.append(Received(m, addr, now))
            if self.on_bytes is not None:
                self.on_bytes(frame, "rx", now)
        if out:
            self.stats.rx_messages += len(out)
        if learn:  # only a sender we would obey becomes a peer (is sent telemetry)
            self._learn(addr, now)
        return out

    def _learn(self, addr: Addr, now: float) -> None:
        self._peers[addr] = now
        self._peers.move_to_end(addr)
        while len(self._peers) > MAX_PEERS:
            self._peers.popitem(last=False)

    def connected(self, addr: Addr, now: float, up: bool = True) -> None:
        """A peer known without having spoken, or gone (a TCP client that connected or closed);
        with signing required it must still speak, signed, to be sent anything."""
        if not up:
            self._peers.pop(addr, None)
        elif self.signing is None or not self.signing.require:
            self._learn(addr, now)

    def spawn(self, name: str) -> Link:
        """Another link like this one, for another client of the same endpoint (a `tcpin`'s): its
        own parser, sequence numbers, peers, counters and signing state (the same key and policy,
        our clock where this one's is)."""
        return Link(name, signing=self._fresh_signing(), dialect=self.dialect)

    def restart(self) -> None:
        """Start afresh for the next client (the last one's connection closed): parser, sequence
        numbers, peers, what was queued and the signing's replay memory; the counters go on."""
        self._parser = _parser(self.dialect)
        self._encoders.clear()
        self._peers.clear()
        self._out.clear()
        if self.remote is not None:
            self._peers[self.remote] = -1.0
        self.signing = self._fresh_signing()

    def _fresh_signing(self) -> Signing | None:
        # dataclasses.replace runs __post_init__: no stream heard yet; the counters are shared
        return dataclasses.replace(self.signing) if self.signing is not None else None

    @property
    def peers(self) -> list[Addr]:
        return list(self._peers)

    @property
    def has_peers(self) -> bool:
        return bool(self._peers)

    # --- out -----------------------------------------------------------------------------
    def encode(self, msg: mavlink.MAVLink_message, sysid: int, compid: int = 1) -> bytes:
        """MAVLink 2 bytes of msg from (sysid, compid), with that sender's own sequence number."""
        enc = self.encoder(sysid, compid)
        if self.signing is not None:
            self.signing.arm_encoder(enc)
        buf = msg.pack(enc)
        if self.signing is not None:
            self.signing.after_pack(enc)
        enc.seq = (enc.seq + 1) % 256
        return buf

    def send(self, msg: mavlink.MAVLink_message, sysid: int, now: float, to: Addr | None = None,
             compid: int = 1) -> None:
        """Queue msg for one peer (`to`) or for every peer of this link."""
        targets = [to] if to is not None else list(self._peers)
        if not targets:
            return
        buf = self.encode(msg, sysid, compid)
        self.stats.tx_messages += 1
        if self.on_bytes is not None:
            self.on_bytes(buf, "tx", now)
        for addr in targets:
            self._out.append((buf, addr))
            self.stats.tx_bytes += len(buf)

    def encoder(self, sysid: int, compid: int) -> mavlink.MAVLink:
        """The encoder of one sender on this link (its `seq`: the sender's next sequence number)."""
        enc = self._encoders.get((sysid, compid))
        if enc is None:
            enc = self._encoders[(sysid, compid)] = self.dialect.MAVLink(None, sysid, compid)
        return enc

    def encoders(self, sysids: list[int], compid: int) -> list[mavlink.MAVLink]:
        """The per-sender encoders (their `seq` is the sender's next sequence number on this link)
        of these system ids, created as needed: a caller that frames messages itself reads and
        advances the same sequence numbers send() uses."""
        return [self.encoder(sysid, compid) for sysid in sysids]

    def send_frames(self, buf: bytes, ends: list[int], now: float) -> None:
        """Queue finished unsigned frames (back to back in buf, each ending at its `ends` offset,
        sequence numbers already taken from encoders()) for every peer, as one run. A link that
        signs sends each frame signed instead: the same frame, signed as pymavlink would sign it."""
        self.send_run(Frames(buf, ends), now)

    def send_run(self, run: Frames, now: float) -> None:
        """send_frames of frames already made into a run (several links may queue the same one)."""
        if not run.ends or not self._peers:
            return
        if self.signing is not None:
            run = self._signed(run)
        stats = self.stats
        stats.tx_messages += len(run.ends)
        if self.on_bytes is not None:  # the tap (.tlog) records each frame on its own
            for frame in run.split():
                self.on_bytes(frame, "tx", now)
        for addr in self._peers:
            self._out.append((run, addr))
            stats.tx_bytes += len(run.buf)

    def _signed(self, run: Frames) -> Frames:
        signing, out, ends, end = self.signing, [], [], 0
        for unsigned in run.split():
            enc = self.encoder(unsigned[5], unsigned[6])
            stamp = max(enc.signing.timestamp, signing.timestamp)  # as Signing.arm_encoder and pymavlink
            enc.signing.timestamp = stamp + 1
            signing.timestamp = max(signing.timestamp, stamp + 1)
            out.append(sign(unsigned, signing.key, signing.link_id, stamp))
            end += len(out[-1])
            ends.append(end)
        return Frames(b"".join(out), ends)

    @property
    def queued(self) -> bool:
        """True while something is queued to send."""
        return bool(self._out)

    def datagrams_to_send(self) -> list[tuple[bytes, Addr]]:
        """Everything queued since the last call, one (frame, address) pair per message."""
        out, self._out = self._out, []
        if any(type(buf) is Frames for buf, _ in out):
            out = [(frame, addr) for buf, addr in out
                   for frame in (buf.split() if type(buf) is Frames else (buf,))]
        return out

    def coalesced(self, limit: int = MAX_DATAGRAM_BYTES) -> list[tuple[bytes, Addr]]:
        """Everything queued since the last call as datagrams: `coalesce(datagrams_to_send())`,
        without splitting runs of frames first."""
        out, self._out = self._out, []
        return coalesce(out, limit)
