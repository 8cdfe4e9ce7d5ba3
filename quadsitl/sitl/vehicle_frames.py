"""One vehicle's 50 Hz telemetry, packed and framed in one compiled call.

At 100 Hz physics every other tick of a vehicle sends ATTITUDE, ATTITUDE_QUATERNION and
LOCAL_POSITION_NED and nothing else; at `--speed max` those ticks are most of the simulator's
time, and packing them message by message in Python (`telemetry_batch.FAST`, then a `Packed` per
message) costs several times the rest of the tick. `frames` writes the payloads of whichever of the
three are due, straight from the vehicle's record row with the scalar packers' expressions in their
order, and frames them (`batchpack.write_frame`) — one call, one buffer.

It handles only the plain case and says so: a non-finite value in any column it reads, or a value
beyond float32, returns -1 and the caller takes the Python path, which raises and counts exactly as
pymavlink would. For finite inputs the bytes are pymavlink's (the same libm calls, the same
operation order, the same float32 rounding); the tests hold them byte-identical.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from quadsitl.core import record as rec
from quadsitl.core.attitude import quat_from_euler_compiled
from quadsitl.mavlink.batchpack import write_frame

M = mavlink
ATTITUDE = M.MAVLINK_MSG_ID_ATTITUDE
ATTITUDE_QUATERNION = M.MAVLINK_MSG_ID_ATTITUDE_QUATERNION
LOCAL_POSITION_NED = M.MAVLINK_MSG_ID_LOCAL_POSITION_NED
MESSAGES = frozenset((ATTITUDE, ATTITUDE_QUATERNION, LOCAL_POSITION_NED))
_CRC_ATTITUDE = M.MAVLink_attitude_message.crc_extra
_CRC_ATTITUDE_QUATERNION = M.MAVLink_attitude_quaternion_message.crc_extra
_CRC_LOCAL_POSITION_NED = M.MAVLink_local_position_ned_message.crc_extra
_PAYLOAD_MAX = M.MAVLink_attitude_quaternion_message.unpacker.size  # the longest of the three
MAX_BYTES = 3 * (12 + _PAYLOAD_MAX)  # what one call can write
TWO_PI = 2 * math.pi


@njit(cache=True, inline="always")
def _u32(buf, pos, v):
    buf[pos] = v & 0xFF
    buf[pos + 1] = (v >> 8) & 0xFF
    buf[pos + 2] = (v >> 16) & 0xFF
    buf[pos + 3] = (v >> 24) & 0xFF


@njit(cache=True, inline="always")
def _f32(buf, pos, x):
    """x as struct's "<f" packs it (round to nearest); False where struct would refuse it."""
    y = np.float32(x)
    if math.isinf(y):
        return False  # finite beyond float32: OverflowError (the caller has already refused ±inf)
    _u32(buf, pos, y.view(np.uint32))
    return True


@njit(cache=True, inline="always")
def _remainder(x, y):
    """math.remainder(x, y) for finite x and finite y > 0, as CPython computes it."""
    absx = abs(x)
    m = np.fmod(absx, y)
    c = y - m
    if m < c:
        r = m
    elif m > c:
        r = -c
    else:  # half way: the even quotient
        r = m - 2.0 * np.fmod(0.5 * (absx - m), y)
    return math.copysign(1.0, x) * r


@njit(cache=True, inline="always")
def _payload(w, t_ms, msg_id, buf):
    """The payload of msg_id from row w into buf (untrimmed); its size, or -1 if refused."""
    _u32(buf, 0, t_ms)
    ok = True
    if msg_id == ATTITUDE:
        ok &= _f32(buf, 4, w[rec.PHI])
        ok &= _f32(buf, 8, w[rec.THETA])
        ok &= _f32(buf, 12, _remainder(w[rec.PSI], TWO_PI))
        ok &= _f32(buf, 16, w[rec.P])
        ok &= _f32(buf, 20, w[rec.Q])
        ok &= _f32(buf, 24, w[rec.R])
        size = 28
    elif msg_id == ATTITUDE_QUATERNION:
        q1, q2, q3, q4 = quat_from_euler_compiled(w[rec.PHI], w[rec.THETA], w[rec.PSI])
        ok &= _f32(buf, 4, q1)
        ok &= _f32(buf, 8, q2)
        ok &= _f32(buf, 12, q3)
        ok &= _f32(buf, 16, q4)
        ok &= _f32(buf, 20, w[rec.P])
        ok &= _f32(buf, 24, w[rec.Q])
        ok &= _f32(buf, 28, w[rec.R])
        for j in range(32, 48):  # repr_offset_q: zeros
            buf[j] = 0
        size = 48
    else:  # LOCAL_POSITION_NED
        ok &= _f32(buf, 4, w[rec.X])
        ok &= _f32(buf, 8, w[rec.Y])
        ok &= _f32(buf, 12, w[rec.Z])
        ok &= _f32(buf, 16, w[rec.VX])
        ok &= _f32(buf, 20, w[rec.VY])
        ok &= _f32(buf, 24, w[rec.VZ])
        size = 28
    return size if ok else -1


@njit(cache=True)
def frames(w, t_ms, msg_ids, sysid, compid, seq, out, ends):
    """The frames of msg_ids (each one of MESSAGES) for vehicle row w, numbered from seq, into out
    (at least MAX_BYTES); each frame's end offset into ends. Returns the bytes written, or -1 if
    the Python path must take this tick (a non-finite value read, or one beyond float32)."""
    for c in range(rec.X, rec.R + 1):  # the state columns: all three read only these
        if not math.isfinite(w[c]):
            return -1
    buf = np.empty(_PAYLOAD_MAX, dtype=np.uint8)
    pos = 0
    for k in range(msg_ids.shape[0]):
        mid = msg_ids[k]
        size = _payload(w, t_ms, mid, buf)
        if size < 0:
            return -1
        if mid == ATTITUDE:
            extra = _CRC_ATTITUDE
        elif mid == ATTITUDE_QUATERNION:
            extra = _CRC_ATTITUDE_QUATERNION
        else:
            extra = _CRC_LOCAL_POSITION_NED
        pos = write_frame(out, pos, buf, size, seq, sysid, compid, mid, extra)
        ends[k] = pos
        seq = (seq + 1) & 0xFF
    return pos


_due_arrays: dict[tuple[int, ...], np.ndarray | None] = {}


def due_array(due: tuple[int, ...]) -> np.ndarray | None:
    """due as the int64 array `frames` takes, or None if a message in it is not one of MESSAGES."""
    found = _due_arrays.get(due, False)
    if found is False:
        found = _due_arrays[due] = (np.array(due, dtype=np.int64) if due and MESSAGES.issuperset(due)
                                    else None)
    return found


__all__ = ["frames", "due_array", "MESSAGES", "MAX_BYTES"]
