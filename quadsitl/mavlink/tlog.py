"""The .tlog format of QGroundControl, MAVProxy and pymavlink: every message, both directions, each
prefixed by its time as a big-endian uint64 of microseconds since the Unix epoch."""

from __future__ import annotations

import struct
import time
from collections.abc import Callable
from pathlib import Path

_STAMP = struct.Struct(">Q")
FLUSH_EVERY_S = 0.2  # wall seconds: a killed process (SIGKILL) loses at most this much of the log


def message_identity(frame: bytes) -> bytes:
    """What makes a frame the same message on every link: the sender, the message id and the payload,
    without what each link adds (its sequence number, so also the checksum, and a signature)."""
    if frame[:1] == b"\xfd":  # MAVLink 2: len, flags, seq at 4, sysid compid msgid payload, crc
        return frame[1:2] + frame[5 : 10 + frame[1]]
    return frame[1:2] + frame[3 : 6 + frame[1]]  # MAVLink 1: len, seq at 2, sysid compid msgid payload


def not_a_tlog(path: str | Path) -> str | None:
    """Why the file at path is not a .tlog (None if it starts like one): the first record must be a
    time stamp, then the first byte of a MAVLink 1 or 2 frame."""
    try:
        with open(path, "rb") as f:
            head = f.read(_STAMP.size + 1)
    except OSError as exc:
        return f"cannot read it: {exc.strerror}"
    if not head:
        return "empty file, not a MAVLink .tlog"
    if len(head) <= _STAMP.size or head[-1] not in (0xFD, 0xFE):
        return "not a MAVLink .tlog (each record is an 8-byte time stamp, then a MAVLink frame)"
    return None


class TlogWriter:
    """Appends messages to a .tlog. Times are `epoch_s + t` for simulated time t, so a recording
    replays at simulated speed whatever --speed it was made at.

    A simulator sends the same message on each of its links; `tap(link)` gives each link its own
    recorder so that the log holds such a message once, as a ground station on one link would log
    it, while a message sent on one link only (a reply) is there too."""

    def __init__(self, path: str | Path, epoch_s: float) -> None:
        self.path = Path(path)
        self._f = open(self.path, "wb")
        self.epoch_s = epoch_s
        self.messages = 0
        self._flushed = time.monotonic()
        self._t = None  # the time of the messages counted below: a new time starts them afresh
        self._sent: dict[tuple[bytes, int], int] = {}  # (identity, link) → times sent at _t
        self._logged: dict[bytes, int] = {}  # identity → times recorded at _t

    def write(self, buf: bytes, direction: str, t: float) -> None:
        self._f.write(_STAMP.pack(int((self.epoch_s + t) * 1e6)) + buf)
        self.messages += 1
        now = time.monotonic()
        if now - self._flushed >= FLUSH_EVERY_S:
            self._f.flush()
            self._flushed = now

    def tap(self, link: int) -> Callable[[bytes, str, float], None]:
        """The recorder of one link (a `Link.on_bytes`): what arrives is written as it comes; what
        is sent is written unless another link already sent the same message at the same time.
        Counted per link, so one link sending a message twice (two clients asked) logs it twice."""
        def record(buf: bytes, direction: str, t: float) -> None:
            if direction == "tx" and not self._first_time(message_identity(buf), link, t):
                return
            self.write(buf, direction, t)
        return record

    def _first_time(self, identity: bytes, link: int, t: float) -> bool:
        if t != self._t:
            self._t = t
            self._sent.clear()
            self._logged.clear()
        n = self._sent[identity, link] = self._sent.get((identity, link), 0) + 1
        if n <= self._logged.get(identity, 0):
            return False
        self._logged[identity] = n
        return True

    def close(self) -> None:
        if not self._f.closed:
            self._f.flush()
            self._f.close()
