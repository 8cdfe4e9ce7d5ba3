"""Cutting a byte stream (a TCP connection) into MAVLink frames, whatever its segment boundaries.

The link layer (mavlink/protocol.py) parses datagrams, each holding whole frames; a stream holds
frames split anywhere. `FrameSplitter.feed` keeps the bytes of an unfinished frame until the rest
arrives and returns the finished pieces: whole frames, and any bytes between frames that cannot
start one (handed on as they are, so the link counts them as bad data, as it would a bad datagram).
Only the header is read (magic, length, signature flag); the checksum is the link's business.
"""

from __future__ import annotations

V1, V2 = 0xFE, 0xFD
_SIGNED = 0x01  # MAVLink 2 incompat flag: a 13-byte signature follows the checksum


def frame_length(buf: bytes | bytearray, i: int) -> int | None:
    """The length of the frame starting at buf[i] (a magic byte), None if its header is not all here."""
    if buf[i] == V1:
        return 8 + buf[i + 1] if len(buf) > i + 1 else None
    if len(buf) <= i + 2:
        return None
    return 12 + buf[i + 1] + (13 if buf[i + 2] & _SIGNED else 0)


class FrameSplitter:
    def __init__(self) -> None:
        self._buf = bytearray()

    def feed(self, data: bytes) -> list[bytes]:
        buf = self._buf
        buf += data
        out, i = [], 0
        while i < len(buf):
            if buf[i] not in (V1, V2):  # bytes that start no frame, up to the next magic
                j = i
                while j < len(buf) and buf[j] not in (V1, V2):
                    j += 1
                out.append(bytes(buf[i:j]))
                i = j
                continue
            n = frame_length(buf, i)
            if n is None or i + n > len(buf):
                break  # the rest of this frame is still on its way
            out.append(bytes(buf[i:i + n]))
            i += n
        del buf[:i]
        return out

    @property
    def pending(self) -> int:
        """Bytes held for a frame not yet complete."""
        return len(self._buf)
