"""MAVLink 2 frames in Python, byte for byte what pymavlink sends: payloads packed from a message's
fields without its object (`Layout.pack_fields`), framing (`frame`), signing an unsigned frame
(`sign`), reading the frames of a datagram (`frames_in`), and datagrams of several frames
(`coalesce`).

The telemetry's fast path frames compiled (`batchpack`, driven by `autopilot/messages.py`); this is the
path for everything else and the reference the compiled one is tested against.
"""

from __future__ import annotations

import hashlib
import inspect
import struct
from bisect import bisect_right
from operator import itemgetter

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from quadsitl.mavlink.batchpack import Frames

try:  # the C implementation pymavlink itself prefers
    from fastcrc.crc16 import mcrf4xx as _mcrf4xx
except Exception:  # pragma: no cover - pymavlink's pure-Python checksum
    _mcrf4xx = None

ERRORS = (OverflowError, struct.error, ValueError)  # what packing raises for a value MAVLink cannot carry
_SEQ_BYTES = [bytes((s,)) for s in range(256)]
_HEADER = struct.Struct("<BBBBBBBHB")  # start, length, incompat, compat, seq, sysid, compid, msg id (24 bits)
_CRC = struct.Struct("<H")
_STAMP = struct.Struct("<BQ")  # link id, then the 48-bit timestamp (the first 7 bytes are used)
IFLAG_SIGNED = 0x01


def crc16(data: bytes, crc: int = 0xFFFF) -> int:
    """CRC-16/MCRF4XX (MAVLink's X.25 checksum) of data, continuing from crc."""
    if _mcrf4xx is not None:
        return _mcrf4xx(data, crc)
    for b in data:
        tmp = b ^ (crc & 0xFF)
        tmp = (tmp ^ (tmp << 4)) & 0xFF
        crc = (crc >> 8) ^ (tmp << 8) ^ (tmp << 3) ^ (tmp >> 4)
    return crc


_crc16 = _mcrf4xx if _mcrf4xx is not None else crc16


def trim(payload: bytes) -> bytes:
    """MAVLink 2 payload truncation: trailing zero bytes go, at least one byte stays."""
    return payload.rstrip(b"\x00") or payload[:1]


class Layout:
    """What packing a message type takes, read from pymavlink's message class."""

    __slots__ = ("cls", "msg_id", "crc_extra", "struct", "pack", "_wire", "_flat", "_defaults")

    def __init__(self, cls: type[mavlink.MAVLink_message]) -> None:
        self.cls = cls
        self.msg_id = cls.id
        self.crc_extra = cls.crc_extra
        self.struct = cls.unpacker
        self.pack = cls.unpacker.pack  # arguments in wire order, arrays expanded
        # The constructor's argument order (cls.fieldnames) against the wire order
        # (cls.ordered_fieldnames), which arrays are expanded, and the extension fields' defaults.
        # Text fields (char[N], one struct item packed from the encoded string) are not handled.
        lengths = dict(zip(cls.ordered_fieldnames, cls.array_lengths))
        text = any(kind == "char" for kind in cls.fieldtypes)
        self._wire = None if text else [(cls.fieldnames.index(name), lengths[name])
                                        for name in cls.ordered_fieldnames]
        self._flat = None  # wire order as one item getter, for a message without arrays
        if not text and not any(n for _, n in self._wire):
            self._flat = itemgetter(*(k for k, _ in self._wire)) if len(self._wire) > 1 else None
        params = list(inspect.signature(cls.__init__).parameters.values())[1:]
        self._defaults = tuple(p.default for p in params if p.default is not p.empty)

    def pack_fields(self, fields: tuple) -> bytes:
        """The untrimmed payload of cls(*fields), as pymavlink packs it, without the object:
        fields in the constructor's order; extension fields left out take the constructor's
        defaults."""
        if self._wire is None:
            raise TypeError(f"{self.cls.__name__} has a text field: build the pymavlink message")
        missing = len(self.cls.fieldnames) - len(fields)
        if missing:
            fields = fields + self._defaults[len(self._defaults) - missing:]
        if self._flat is not None:
            return self.pack(*self._flat(fields))
        values = []
        for k, n in self._wire:
            if n:
                values.extend(fields[k][:n])
            else:
                values.append(fields[k])
        return self.pack(*values)


_layouts: dict[int, Layout] = {}


def layout(cls: type[mavlink.MAVLink_message]) -> Layout:
    found = _layouts.get(cls.id)
    if found is None:
        found = _layouts[cls.id] = Layout(cls)
    return found


_scratch = mavlink.MAVLink(None, 0, 0)


def payload_of(msg: mavlink.MAVLink_message) -> bytes:
    """The trimmed payload pymavlink packs for msg (any message type, text fields too)."""
    _scratch.seq = 0
    buf = msg.pack(_scratch)
    return buf[10:-2]


def frame(msg_id: int, payload: bytes, seq: int, sysid: int, compid: int) -> bytes:
    """The unsigned MAVLink 2 frame of an (untrimmed or trimmed) payload."""
    payload = trim(payload)
    head = _HEADER.pack(0xFD, len(payload), 0, 0, seq, sysid, compid, msg_id & 0xFFFF, msg_id >> 16)
    crc = _crc16(b"".join((head[1:], payload, _SEQ_BYTES[_crc_extras[msg_id]])), 0xFFFF)
    return b"".join((head, payload, _CRC.pack(crc)))


def sign(unsigned: bytes, key: bytes, link_id: int, timestamp: int) -> bytes:
    """The signed twin of an unsigned MAVLink 2 frame, as pymavlink signs it: the signed flag set,
    the checksum over the new header, then link id, 48-bit timestamp and the first 6 bytes of
    SHA-256(key + frame + link id + timestamp)."""
    body = bytearray(unsigned[:-2])
    body[2] |= IFLAG_SIGNED
    crc = _crc16(bytes(body[1:]) + _SEQ_BYTES[_crc_extras[frame_msg_id(body)]], 0xFFFF)
    body += _CRC.pack(crc)
    body += _STAMP.pack(link_id, timestamp)[:7]
    return bytes(body) + hashlib.sha256(key + body).digest()[:6]


def frame_msg_id(data) -> int:
    return data[7] | data[8] << 8 | data[9] << 16


def frames_in(data: bytes) -> tuple[list[tuple[int, int, bytes]], int]:
    """The MAVLink 2 frames of one datagram, for a client that only counts and peeks: each valid
    frame as (system id, message id, payload — trimmed as sent), and the number of bytes that were
    not a valid frame (a bad checksum, an unknown message, MAVLink 1, garbage: the walk stops
    there). Several times cheaper per frame than pymavlink's parser, which builds a message object."""
    out = []
    at, n_data = 0, len(data)
    crcs = _crc_extras
    while at + 12 <= n_data and data[at] == 0xFD:
        n = data[at + 1]
        end = at + 12 + n + (13 if data[at + 2] & 1 else 0)  # signed: 13 bytes more
        msg_id = data[at + 7] | data[at + 8] << 8 | data[at + 9] << 16
        extra = crcs.get(msg_id)
        if end > n_data or extra is None:
            break
        crc = _crc16(data[at + 1 : at + 10 + n] + _SEQ_BYTES[extra], 0xFFFF)
        if crc != data[at + 10 + n] | data[at + 11 + n] << 8:
            break
        out.append((data[at + 5], msg_id, data[at + 10 : at + 10 + n]))
        at = end
    return out, n_data - at


_crc_extras = {msg_id: cls.crc_extra for msg_id, cls in mavlink.mavlink_map.items()}


__all__ = ["Layout", "layout", "trim", "crc16", "payload_of", "frame", "sign", "coalesce", "frames_in",
           "MAX_DATAGRAM_BYTES"]


MAX_DATAGRAM_BYTES = 1200  # several frames share a datagram up to this size (well under a 1500-byte MTU)


def coalesce(queue: list[tuple[bytes, object]], limit: int = MAX_DATAGRAM_BYTES) -> list[tuple[bytes, object]]:
    """Queued (frame, address) pairs as datagrams of whole frames, each at most `limit` bytes
    (a longer frame alone), in queue order per address. MAVLink parsers read every frame of a
    datagram, as they do from PX4 and ArduPilot, which pack theirs the same way. An entry may also
    be a `batchpack.Frames` run: it is split as its frames one by one would be."""
    if len(queue) < 2:
        if not queue or type(queue[0][0]) is not Frames:
            return queue
        run, addr = queue[0]
        if len(run.buf) <= limit:  # one run that fits: its bytes are the datagram (most ticks)
            return [(run.buf, addr)]
    pending: dict[object, list] = {}
    out: list[tuple[bytes, object]] = []
    for buf, addr in queue:
        if type(buf) is Frames:
            _coalesce_run(buf, addr, pending, out, limit)
            continue
        group = pending.get(addr)
        if group is None:
            pending[addr] = [len(buf), buf]
        elif group[0] + len(buf) <= limit:
            group[0] += len(buf)
            group.append(buf)
        else:
            out.append((b"".join(group[1:]), addr))
            pending[addr] = [len(buf), buf]
    for addr, group in pending.items():
        out.append((b"".join(group[1:]) if len(group) > 2 else group[1], addr))
    return out


def _coalesce_run(run: Frames, addr, pending: dict, out: list, limit: int) -> None:
    """coalesce()'s greedy rule over a run of frames, as many whole frames per slice as fit."""
    buf, ends = run.buf, run.ends
    i, n = 0, len(ends)
    if n == 0:
        return
    group = pending.get(addr)
    if group is None:
        group = pending[addr] = [0]
    while i < n:
        start = ends[i - 1] if i else 0
        j = bisect_right(ends, start + limit - group[0], i)  # frames i … j-1 still fit
        if j == i:
            if len(group) > 1:  # full: this datagram leaves, the next one starts with frame i
                out.append((b"".join(group[1:]), addr))
                group = pending[addr] = [0]  # (same key: the address keeps its place in the order)
                continue
            j = i + 1  # a frame longer than the limit goes alone
        piece = buf[start:ends[j - 1]]
        group[0] += len(piece)
        group.append(piece)
        i = j
