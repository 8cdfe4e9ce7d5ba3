"""The .tlog format of QGroundControl, MAVProxy and pymavlink: every message, both directions, each
prefixed by its time as a big-endian uint64 of microseconds since the Unix epoch."""

from __future__ import annotations

import struct
import time
from pathlib import Path

_STAMP = struct.Struct(">Q")
FLUSH_EVERY_S = 0.2  # wall seconds: a killed process (SIGKILL) loses at most this much of the log


class TlogWriter:
    """Appends messages to a .tlog. Times are `epoch_s + t` for simulated time t, so a recording
    replays at simulated speed whatever --speed it was made at."""

    def __init__(self, path: str | Path, epoch_s: float) -> None:
        self.path = Path(path)
        self._f = open(self.path, "wb")
        self.epoch_s = epoch_s
        self.messages = 0
        self._flushed = time.monotonic()

    def write(self, buf: bytes, direction: str, t: float) -> None:
        self._f.write(_STAMP.pack(int((self.epoch_s + t) * 1e6)) + buf)
        self.messages += 1
        now = time.monotonic()
        if now - self._flushed >= FLUSH_EVERY_S:
            self._f.flush()
            self._flushed = now

    def close(self) -> None:
        if not self._f.closed:
            self._f.flush()
            self._f.close()
