"""The .tlog format of QGroundControl, MAVProxy and pymavlink: every message, both directions, each
prefixed by its time as a big-endian uint64 of microseconds since the Unix epoch."""

from __future__ import annotations

import struct
from pathlib import Path

_STAMP = struct.Struct(">Q")


class TlogWriter:
    """Appends messages to a .tlog. Times are `epoch_s + t` for simulated time t, so a recording
    replays at simulated speed whatever --speed it was made at."""

    def __init__(self, path: str | Path, epoch_s: float) -> None:
        self.path = Path(path)
        self._f = open(self.path, "wb")
        self.epoch_s = epoch_s
        self.messages = 0

    def write(self, buf: bytes, direction: str, t: float) -> None:
        self._f.write(_STAMP.pack(int((self.epoch_s + t) * 1e6)) + buf)
        self.messages += 1

    def close(self) -> None:
        if not self._f.closed:
            self._f.flush()
            self._f.close()
