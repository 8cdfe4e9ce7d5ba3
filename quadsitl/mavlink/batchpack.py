"""Compiled MAVLink 2 framing primitives, byte for byte what pymavlink writes.

The field writers put one value into a payload buffer the way pymavlink's struct layout packs it
(little endian) and say False where they cannot be sure struct would pack the same bytes (a finite
value beyond float32, an integer out of its field's range or not integral): the caller then takes
the Python path, which raises or packs exactly as pymavlink does. `write_frame` frames a payload:
trailing-zero truncation (at least one byte stays), header, sequence number, X.25 checksum
(CRC-16/MCRF4XX) with the message's crc_extra. The telemetry framer that `autopilot/messages.py`
generates from the message definitions is built from these.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit


@njit(cache=True, inline="always")
def put_f32(buf, pos, x):
    """x as struct's "<f" packs it (round to nearest); False for a finite x beyond float32, which
    struct refuses (OverflowError)."""
    y = np.float32(x)
    if math.isinf(y) and math.isfinite(x):
        return False
    v = y.view(np.uint32)
    for j in range(4):
        buf[pos + j] = (v >> (8 * j)) & 0xFF
    return True


@njit(cache=True, inline="always")
def put_f64(buf, pos, x):
    v = np.float64(x).view(np.uint64)
    for j in range(8):
        buf[pos + j] = (v >> np.uint64(8 * j)) & np.uint64(0xFF)
    return True


@njit(cache=True, inline="always")
def put_int(buf, pos, x, nbytes, lo, hi):
    """The integer x (a float holding an integer, as round() gives it) into a little-endian field of
    nbytes, two's complement; False unless x is an integer in [lo, hi]."""
    if not (lo <= x <= hi) or x != math.floor(x):
        return False  # NaN fails the range test too
    v = np.int64(x)
    for j in range(nbytes):
        buf[pos + j] = (v >> (8 * j)) & 0xFF
    return True


@njit(cache=True, inline="always")
def _x25(crc, b):
    tmp = b ^ (crc & 0xFF)
    tmp = (tmp ^ (tmp << 4)) & 0xFF
    return ((crc >> 8) ^ (tmp << 8) ^ (tmp << 3) ^ (tmp >> 4)) & 0xFFFF


@njit(cache=True, inline="always")
def write_frame(out, pos, payload, size, seq, sysid, compid, msg_id, crc_extra):
    """The MAVLink 2 frame of payload[:size] at out[pos:], trailing zero bytes of the payload
    dropped (at least one byte stays, as pymavlink does). Returns the frame's end offset."""
    n = size
    while n > 1 and payload[n - 1] == 0:
        n -= 1
    out[pos] = 0xFD
    out[pos + 1] = n
    out[pos + 2] = 0
    out[pos + 3] = 0
    out[pos + 4] = seq
    out[pos + 5] = sysid
    out[pos + 6] = compid
    out[pos + 7] = msg_id & 0xFF
    out[pos + 8] = (msg_id >> 8) & 0xFF
    out[pos + 9] = (msg_id >> 16) & 0xFF
    for j in range(n):
        out[pos + 10 + j] = payload[j]
    crc = 0xFFFF
    for j in range(pos + 1, pos + 10 + n):
        crc = _x25(crc, out[j])
    crc = _x25(crc, crc_extra)
    out[pos + 10 + n] = crc & 0xFF
    out[pos + 11 + n] = crc >> 8
    return pos + 12 + n


class Frames:
    """Frames queued together for one address: their bytes back to back and each one's end offset.
    `coalesce` splits them into datagrams at frame boundaries exactly as it would the frames one by
    one; `split()` gives the frames one by one."""

    __slots__ = ("buf", "ends")

    def __init__(self, buf: bytes, ends: list[int]) -> None:
        self.buf, self.ends = buf, ends

    def split(self) -> list[bytes]:
        buf, start, out = self.buf, 0, []
        for end in self.ends:
            out.append(buf[start:end])
            start = end
        return out

    def __len__(self) -> int:
        return len(self.buf)


__all__ = ["put_f32", "put_f64", "put_int", "write_frame", "Frames"]
