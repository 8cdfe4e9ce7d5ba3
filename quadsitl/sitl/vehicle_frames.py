"""One vehicle's high-rate telemetry, packed and framed in one compiled call.

At 100 Hz physics every other tick of a vehicle sends ATTITUDE, ATTITUDE_QUATERNION and
LOCAL_POSITION_NED, every tenth ATTITUDE_TARGET, GLOBAL_POSITION_INT and SERVO_OUTPUT_RAW too; at
`--speed max` those ticks are most of the simulator's time, and packing them message by message in
Python (`telemetry_batch.FAST`, then a `Packed` per message) costs several times the rest of the
tick. `frames` writes the payloads of whichever of these six are due, straight from the vehicle's
record row with the scalar packers' expressions in their order, and frames them
(`batchpack.write_frame`) — one call, one buffer.

It handles only the plain case and says so: a non-finite value in any column it reads, a value
beyond float32, or an integer beyond its field returns -1, and the caller takes the Python path,
which raises and counts exactly as pymavlink would. For finite inputs the bytes are pymavlink's
(the same libm calls, the same operation order, the same float32 rounding, round half to even);
the tests hold them byte-identical.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from quadsitl.core import record as rec
from quadsitl.core.attitude import quat_from_euler_compiled
from quadsitl.mavlink.batchpack import write_frame
from quadsitl.sitl.fleet_telemetry import RAD_TO_DEG, TWO_PI
from quadsitl.sitl.telemetry import EARTH_RADIUS_M

M = mavlink
ATTITUDE = M.MAVLINK_MSG_ID_ATTITUDE
ATTITUDE_QUATERNION = M.MAVLINK_MSG_ID_ATTITUDE_QUATERNION
LOCAL_POSITION_NED = M.MAVLINK_MSG_ID_LOCAL_POSITION_NED
ATTITUDE_TARGET = M.MAVLINK_MSG_ID_ATTITUDE_TARGET
GLOBAL_POSITION_INT = M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT
SERVO_OUTPUT_RAW = M.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW
_CLASSES = (M.MAVLink_attitude_message, M.MAVLink_attitude_quaternion_message,
            M.MAVLink_local_position_ned_message, M.MAVLink_attitude_target_message,
            M.MAVLink_global_position_int_message, M.MAVLink_servo_output_raw_message)
MESSAGES = frozenset(cls.id for cls in _CLASSES)
_CRC_EXTRA = np.zeros(max(MESSAGES) + 1, dtype=np.int64)
for _cls in _CLASSES:
    _CRC_EXTRA[_cls.id] = _cls.crc_extra
_PAYLOAD_MAX = max(cls.unpacker.size for cls in _CLASSES)
MAX_BYTES = len(_CLASSES) * (12 + _PAYLOAD_MAX)  # what one call can write
# The vehicle's constants the packers read (`constants`): the local origin's geodetic point, and
# the home's NED down coordinate (relative_alt is above home)
THRUST_MAX, OMEGA_MAX, ORIGIN_LAT, ORIGIN_LON, ORIGIN_ALT, ORIGIN_EAST_SCALE, HOME_DOWN = range(7)
N_CONSTANTS = 7
# The record columns they read: state, attitude and rate commands, thrust, rotor speeds
_READ = np.array([*range(rec.X, rec.R + 1), *range(rec.C_PHI, rec.C_R + 1), rec.U_T,
                  *range(rec.W_1, rec.W_4 + 1)], dtype=np.int64)


@njit(cache=True, inline="always")
def _u32(buf, pos, v):
    buf[pos] = v & 0xFF
    buf[pos + 1] = (v >> 8) & 0xFF
    buf[pos + 2] = (v >> 16) & 0xFF
    buf[pos + 3] = (v >> 24) & 0xFF


@njit(cache=True, inline="always")
def _u16(buf, pos, v):
    buf[pos] = v & 0xFF
    buf[pos + 1] = (v >> 8) & 0xFF


@njit(cache=True, inline="always")
def _int(buf, pos, x, bits):
    """int(round(x)) into a signed little-endian field of `bits` bits; False where struct would
    refuse it (out of range)."""
    r = np.rint(x)
    lim = 2.0 ** (bits - 1)
    if not (-lim <= r < lim):
        return False
    v = np.int64(r)
    for j in range(bits // 8):
        buf[pos + j] = (v >> (8 * j)) & 0xFF
    return True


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
def _quaternion_and_rates(buf, pos, w, angle0, rate0):
    """q1..q4 of the Euler angles at columns angle0.., then the rates at rate0.., as float32."""
    q1, q2, q3, q4 = quat_from_euler_compiled(w[angle0], w[angle0 + 1], w[angle0 + 2])
    ok = _f32(buf, pos, q1) & _f32(buf, pos + 4, q2) & _f32(buf, pos + 8, q3) & _f32(buf, pos + 12, q4)
    for j in range(3):
        ok &= _f32(buf, pos + 16 + 4 * j, w[rate0 + j])
    return ok


@njit(cache=True, inline="always")
def _payload(w, k, t_ms, t_us, msg_id, buf):
    """The payload of msg_id from row w (vehicle constants k) into buf, untrimmed; its size, or -1
    if refused. Each branch is its `telemetry_batch.FAST` packer."""
    ok = True
    if msg_id == ATTITUDE:
        _u32(buf, 0, t_ms)
        ok &= _f32(buf, 4, w[rec.PHI])
        ok &= _f32(buf, 8, w[rec.THETA])
        ok &= _f32(buf, 12, _remainder(w[rec.PSI], TWO_PI))
        for j in range(3):
            ok &= _f32(buf, 16 + 4 * j, w[rec.P + j])
        size = 28
    elif msg_id == ATTITUDE_QUATERNION:
        _u32(buf, 0, t_ms)
        ok &= _quaternion_and_rates(buf, 4, w, rec.PHI, rec.P)
        buf[32:48] = 0  # repr_offset_q
        size = 48
    elif msg_id == LOCAL_POSITION_NED:
        _u32(buf, 0, t_ms)
        for j in range(6):
            ok &= _f32(buf, 4 + 4 * j, w[rec.X + j])
        size = 28
    elif msg_id == ATTITUDE_TARGET:
        _u32(buf, 0, t_ms)
        ok &= _quaternion_and_rates(buf, 4, w, rec.C_PHI, rec.C_P)
        ok &= _f32(buf, 32, w[rec.U_T] / k[THRUST_MAX])
        buf[36] = 0  # type_mask
        size = 37
    elif msg_id == GLOBAL_POSITION_INT:
        _u32(buf, 0, t_ms)
        lat = k[ORIGIN_LAT] + (w[rec.X] / EARTH_RADIUS_M) * RAD_TO_DEG  # Home.offset
        lon = k[ORIGIN_LON] + (w[rec.Y] / k[ORIGIN_EAST_SCALE]) * RAD_TO_DEG
        ok &= _int(buf, 4, lat * 1e7, 32)
        ok &= _int(buf, 8, lon * 1e7, 32)
        ok &= _int(buf, 12, (k[ORIGIN_ALT] - w[rec.Z]) * 1e3, 32)
        ok &= _int(buf, 16, (k[HOME_DOWN] - w[rec.Z]) * 1e3, 32)
        for j in range(3):
            ok &= _int(buf, 20 + 2 * j, w[rec.VX + j] * 100, 16)
        heading = np.rint(w[rec.PSI] * RAD_TO_DEG * 100)
        ok &= abs(heading) < 2.0 ** 62  # else Python's unbounded int (the Python path has it)
        if ok:
            _u16(buf, 26, np.int64(heading) % 36000)
        size = 28
    else:  # SERVO_OUTPUT_RAW: rotor speeds as PWM, 1000 µs stopped, 2000 µs at Ω_max
        _u32(buf, 0, t_us)
        for j in range(4):
            _u16(buf, 4 + 2 * j, np.int64(np.rint(1000 + 1000 * min(max(w[rec.W_1 + j] / k[OMEGA_MAX], 0.0), 1.0))))
        buf[12:37] = 0  # servo5..8, port, servo9..16
        size = 37
    return size if ok else -1


@njit(cache=True)
def frames(w, k, t_ms, t_us, msg_ids, sysid, compid, seq, out, ends):
    """The frames of msg_ids (each one of MESSAGES) for vehicle row w with its constants k
    (`constants`), numbered from seq, into out (at least MAX_BYTES); each frame's end offset into
    ends. Returns the bytes written, or -1 if the Python path must take this tick (a non-finite
    value read, or one its field cannot hold)."""
    for c in _READ:
        if not math.isfinite(w[c]):
            return -1
    buf = np.empty(_PAYLOAD_MAX, dtype=np.uint8)
    pos = 0
    for j in range(msg_ids.shape[0]):
        mid = msg_ids[j]
        size = _payload(w, k, t_ms, t_us, mid, buf)
        if size < 0:
            return -1
        pos = write_frame(out, pos, buf, size, seq, sysid, compid, mid, _CRC_EXTRA[mid])
        ends[j] = pos
        seq = (seq + 1) & 0xFF
    return pos


def constants(tel, due: tuple[int, ...]) -> np.ndarray:
    """The constants of one vehicle's packers (THRUST_MAX …), as its Telemetry has them now
    (only the messages that read them need them)."""
    if _TEN_HZ.isdisjoint(due):
        return _NO_CONSTANTS
    plant, origin = tel.v.config.plant, tel.origin
    return np.array([plant.thrust_max_n, plant.omega_max_rad_s, origin.lat_deg, origin.lon_deg, origin.alt_m,
                     EARTH_RADIUS_M * math.cos(math.radians(origin.lat_deg)), tel.v.home_ned[2]])


_NO_CONSTANTS = np.zeros(N_CONSTANTS)
_TEN_HZ = frozenset((ATTITUDE_TARGET, GLOBAL_POSITION_INT, SERVO_OUTPUT_RAW))
_due_arrays: dict[tuple[int, ...], np.ndarray | None] = {}


def due_array(due: tuple[int, ...]) -> np.ndarray | None:
    """due as the int64 array `frames` takes, or None if a message in it is not one of MESSAGES."""
    found = _due_arrays.get(due, False)
    if found is False:
        found = _due_arrays[due] = (np.array(due, dtype=np.int64) if due and MESSAGES.issuperset(due)
                                    else None)
    return found


__all__ = ["frames", "constants", "due_array", "MESSAGES", "MAX_BYTES"]
