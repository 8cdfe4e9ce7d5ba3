"""MAVLink 2 message signing (https://mavlink.io/en/guide/message_signing.html), sans-I/O.

A signed frame ends in a 13-byte block: link id (1 byte), timestamp (6 bytes, little-endian, units of
10 µs since 2015-01-01 00:00 UTC) and the first 6 bytes of SHA-256(secret key + the frame up to and
including the timestamp). A receiver that requires signing accepts a frame only when

1. it is a MAVLink 2 frame with the signed flag (incompat_flags bit 0) and a whole signature block,
2. the signature matches the key (compared in constant time), and
3. its timestamp is newer than the last one accepted on the same stream (link id, system id,
   component id), or, for a stream not seen before, at most one minute behind our own clock.

The checks run in that order and a stream's timestamp is recorded only after the signature has
matched, so a forged frame with a far-future timestamp cannot lock out the real sender (pymavlink's
own check records the timestamp first). Our clock is the wall clock at start, then the newest of
our own next timestamp and every accepted timestamp, as the spec says; every frame we sign advances
it by one.

Messages the policy lets through unsigned (`ALLOWED_UNSIGNED`): RADIO_STATUS only, as ArduPilot does
(radios inject it and cannot sign). HEARTBEAT is *not* allowed unsigned: an unsigned sender is not
answered, so it learns nothing about the vehicle.
"""

from __future__ import annotations

import hashlib
import hmac
import struct
from collections import OrderedDict
from dataclasses import dataclass, field
from enum import Enum
from pathlib import Path

from pymavlink.dialects.v20 import ardupilotmega as mavlink

KEY_LEN = 32
SIGNATURE_LEN = 13  # link id + 6-byte timestamp + 6-byte signature
EPOCH_2015 = 1420070400  # Unix time of the signing epoch
ONE_MINUTE = 60 * 100_000  # in 10 µs units
MAX_STREAMS = 256  # remembered (link, system, component) streams; the oldest is forgotten first
ALLOWED_UNSIGNED = frozenset({mavlink.MAVLINK_MSG_ID_RADIO_STATUS})
IFLAG_SIGNED = 0x01


class SigningKeyError(ValueError):
    """A --signing-key file that cannot be used; the message says why."""


def key_from_passphrase(passphrase: str) -> bytes:
    """The spec's (and MAVProxy's `signing setup PASSPHRASE`) key: SHA-256 of the passphrase."""
    return hashlib.sha256(passphrase.encode("utf-8")).digest()


def load_key(path: str | Path) -> bytes:
    """A key file: exactly 32 bytes is the raw key; 64 hex digits (newline allowed) are the raw key
    in hex; anything else is a passphrase (one trailing newline dropped), hashed with SHA-256."""
    path = Path(path)
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise SigningKeyError(f"--signing-key {path}: {exc.strerror}") from None
    if len(data) == KEY_LEN:
        return data
    text = data[:-1] if data.endswith(b"\n") else data
    text = text[:-1] if text.endswith(b"\r") else text
    if len(text) == 2 * KEY_LEN:
        try:
            return bytes.fromhex(text.decode("ascii"))
        except (UnicodeDecodeError, ValueError):
            pass
    if not text:
        raise SigningKeyError(f"--signing-key {path}: the file is empty")
    try:
        return key_from_passphrase(text.decode("utf-8"))
    except UnicodeDecodeError:
        raise SigningKeyError(f"--signing-key {path}: neither a 32-byte key nor a UTF-8 passphrase") from None


def now_timestamp(unix_s: float) -> int:
    """The signing clock (10 µs since 2015) at a Unix time."""
    return max(0, int((unix_s - EPOCH_2015) * 100_000))


class Verdict(Enum):
    OK = "ok"
    ALLOWED_UNSIGNED = "allowed unsigned"
    UNSIGNED = "unsigned"
    BAD_SIGNATURE = "bad signature"
    REPLAYED = "replayed"


@dataclass
class SigningStats:
    good: int = 0
    allowed_unsigned: int = 0
    unsigned: int = 0
    bad_signature: int = 0
    replayed: int = 0

    @property
    def rejected(self) -> int:
        return self.unsigned + self.bad_signature + self.replayed


def frame_msg_id(frame: bytes) -> int:
    """The message id in a MAVLink 2 or 1 header (-1 if the frame is too short)."""
    if len(frame) >= 10 and frame[0] == mavlink.PROTOCOL_MARKER_V2:
        return frame[7] | frame[8] << 8 | frame[9] << 16
    return frame[5] if len(frame) >= 6 else -1


def signature(key: bytes, frame_without_sig: bytes) -> bytes:
    """The 6-byte signature of a frame up to and including its timestamp."""
    return hashlib.sha256(key + frame_without_sig).digest()[:6]


@dataclass
class Signing:
    """The signing state of one link: the key, our clock, and the streams heard."""

    key: bytes
    require: bool = False  # reject what is not validly signed (except ALLOWED_UNSIGNED)
    link_id: int = 0
    # Our clock: set from the run's start epoch by whoever runs the link (the Simulator: the
    # runtime's wall clock at start, or a fixed epoch in deterministic runs), then moved on by
    # every message signed and every valid one heard — never read from a clock here.
    timestamp: int = 0
    stats: SigningStats = field(default_factory=SigningStats)

    def __post_init__(self) -> None:
        if len(self.key) != KEY_LEN:
            raise ValueError(f"a signing key is {KEY_LEN} bytes, got {len(self.key)}")
        self._streams: OrderedDict[tuple[int, int, int], int] = OrderedDict()

    # --- in ------------------------------------------------------------------------------
    def check(self, frame: bytes) -> Verdict:
        """Judge one whole frame (as parsed, signature block included)."""
        msg_id = frame_msg_id(frame)
        signed = len(frame) > 10 + SIGNATURE_LEN and frame[0] == mavlink.PROTOCOL_MARKER_V2 \
            and frame[2] & IFLAG_SIGNED and len(frame) == 12 + frame[1] + SIGNATURE_LEN
        if not signed:
            if msg_id in ALLOWED_UNSIGNED:
                self.stats.allowed_unsigned += 1
                return Verdict.ALLOWED_UNSIGNED
            self.stats.unsigned += 1
            return Verdict.UNSIGNED
        if not hmac.compare_digest(signature(self.key, frame[:-6]), frame[-6:]):
            self.stats.bad_signature += 1
            return Verdict.BAD_SIGNATURE
        link_id = frame[-SIGNATURE_LEN]
        low, high = struct.unpack_from("<IH", frame, len(frame) - 12)
        stamp = low | (high << 32)
        stream = (link_id, frame[5], frame[6])
        last = self._streams.get(stream)
        if (last is not None and stamp <= last) or (last is None and stamp + ONE_MINUTE < self.timestamp):
            self.stats.replayed += 1
            return Verdict.REPLAYED
        self._streams[stream] = stamp
        self._streams.move_to_end(stream)
        while len(self._streams) > MAX_STREAMS:
            self._streams.popitem(last=False)
        self.timestamp = max(self.timestamp, stamp)
        self.stats.good += 1
        return Verdict.OK

    def accepts(self, verdict: Verdict) -> bool:
        return not self.require or verdict in (Verdict.OK, Verdict.ALLOWED_UNSIGNED)

    # --- out -----------------------------------------------------------------------------
    def arm_encoder(self, enc: mavlink.MAVLink) -> None:
        """Make a pymavlink encoder sign with this key, on our clock (call before each pack)."""
        s = enc.signing
        s.secret_key, s.link_id, s.sign_outgoing = self.key, self.link_id, True
        s.timestamp = max(s.timestamp, self.timestamp)

    def after_pack(self, enc: mavlink.MAVLink) -> None:
        self.timestamp = max(self.timestamp, enc.signing.timestamp)


__all__ = [
    "ALLOWED_UNSIGNED",
    "Signing",
    "SigningKeyError",
    "SigningStats",
    "Verdict",
    "key_from_passphrase",
    "load_key",
    "now_timestamp",
]
