"""One message type for many senders at once: payload rows as a numpy array, frames by a compiled loop.

With a few hundred vehicles streaming the same messages in the same tick, packing each message in
Python costs more than everything else the tick does. Here the payloads of one message type for all
vehicles are one structured array (`row_dtype`: pymavlink's struct layout, field for field, little
endian, no padding), filled from whole state columns; `frames` then writes the MAVLink 2 frames of
every vehicle's due messages into one buffer in a single compiled pass: trailing-zero truncation per
payload (at least one byte stays, as pymavlink does), header, each sender's own sequence number,
and the X.25 checksum (CRC-16/MCRF4XX) with the message's crc_extra. Unsigned frames only; a link
that signs keeps the per-message pymavlink path.
"""

from __future__ import annotations

import re
from functools import cache

import numpy as np
from numba import njit

# struct format codes → numpy scalar types of the same size and encoding (little endian)
_CODES = {"B": "u1", "b": "i1", "H": "<u2", "h": "<i2", "I": "<u4", "i": "<i4", "Q": "<u8",
          "q": "<i8", "f": "<f4", "d": "<f8", "c": "S1"}


@cache
def row_dtype(cls) -> np.dtype:
    """A structured dtype with one field per argument of `cls.unpacker.pack` (arrays expanded),
    named a0, a1, …, in wire order; its bytes are the struct's bytes."""
    fmt = cls.unpacker.format
    if isinstance(fmt, bytes):
        fmt = fmt.decode()
    assert fmt[0] == "<", fmt
    types = []
    for count, code in re.findall(r"(\d*)([a-zA-Z])", fmt[1:]):
        if code == "s":  # char[n]: one field of n bytes
            types.append(f"S{count or 1}")
        else:
            types.extend([_CODES[code]] * int(count or 1))
    dtype = np.dtype([(f"a{k}", t) for k, t in enumerate(types)])
    assert dtype.itemsize == cls.unpacker.size, (cls, dtype)
    return dtype


@njit(cache=True)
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


@njit(cache=True)
def frames(payloads, sizes, ok, msg_ids, crc_extras, sysids, compid, seqs, out, ends):
    """Frames of K messages for each of V senders, sender by sender, message by message.

    payloads: uint8 (V, K, S), row v's message k in its first sizes[k] bytes (untrimmed);
    ok: bool (V, K), False skips that message (it takes no sequence number);
    seqs: uint8 (V,), each sender's next sequence number, advanced in place;
    out: uint8 buffer of at least V·K·(12 + S) bytes; ends: int64 (V·K,), each frame's end offset.
    Returns (bytes written, frames written)."""
    pos = 0
    nf = 0
    for v in range(payloads.shape[0]):
        seq = np.int64(seqs[v])
        sysid = np.int64(sysids[v])
        for k in range(payloads.shape[1]):
            if not ok[v, k]:
                continue
            pos = write_frame(out, pos, payloads[v, k], sizes[k], seq, sysid, compid, msg_ids[k],
                              crc_extras[k])
            ends[nf] = pos
            nf += 1
            seq = (seq + 1) & 0xFF
        seqs[v] = seq
    return pos, nf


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


__all__ = ["row_dtype", "frames", "write_frame", "Frames"]
