"""The telemetry streams of a tick, packed once per vehicle and message and framed per link.

Which messages are due stays per link and per vehicle (`Streams`); what goes on the wire is what
`Telemetry`'s builders produce, encoded as pymavlink encodes it. The difference is the cost: a due
message is packed once per vehicle per tick (`fastpack.Packed`) and each link only adds its own
sequence number and checksum. The high-rate messages are packed straight from the Fleet's state
(`FAST`), without a pymavlink message object, from one read of the columns they need for all
vehicles at once; the others are built by `Telemetry` and packed by pymavlink once.
Each `FAST` packer mirrors its `Telemetry` builder, and the tests hold the two byte-identical.
"""

from __future__ import annotations

import math
import struct
from collections.abc import Callable
from typing import TYPE_CHECKING

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from quadsitl.core import record as rec
from quadsitl.mavlink.fastpack import Packed, layout, trim
from quadsitl.sitl.setpoints import quat_from_euler
from quadsitl.sitl.telemetry import Telemetry

if TYPE_CHECKING:
    from quadsitl.sitl.simulator import Simulator

M = mavlink
COMPID = M.MAV_COMP_ID_AUTOPILOT1
ERRORS = (OverflowError, struct.error, ValueError)  # a value MAVLink cannot carry

# The record columns the fast packers read, and where each lands in the per-vehicle list.
COLUMNS = (rec.X, rec.Y, rec.Z, rec.VX, rec.VY, rec.VZ, rec.PHI, rec.THETA, rec.PSI, rec.P, rec.Q, rec.R,
           rec.C_PHI, rec.C_THETA, rec.C_PSI, rec.C_P, rec.C_Q, rec.C_R, rec.U_T,
           rec.W_1, rec.W_2, rec.W_3, rec.W_4)
(X, Y, Z, VX, VY, VZ, PHI, THETA, PSI, P, Q, R, C_PHI, C_THETA, C_PSI, C_P, C_Q, C_R, U_T,
 W_1, W_2, W_3, W_4) = range(len(COLUMNS))
TWO_PI = 2 * math.pi

_ATTITUDE = layout(M.MAVLink_attitude_message)
_ATTITUDE_Q = layout(M.MAVLink_attitude_quaternion_message)
_LOCAL = layout(M.MAVLink_local_position_ned_message)
_TARGET = layout(M.MAVLink_attitude_target_message)
_GLOBAL = layout(M.MAVLink_global_position_int_message)
_SERVO = layout(M.MAVLink_servo_output_raw_message)
_HUD = layout(M.MAVLink_vfr_hud_message)


def _ms(t: float) -> int:
    return int(round(t * 1e3)) & 0xFFFFFFFF


def _us(t: float) -> int:
    return int(round(t * 1e6))


# --- the fast packers: (telemetry, state columns, t) → trimmed payload -------------------------
# Arguments in the wire order of the message class (pymavlink's `unpacker`), arrays expanded.

def _attitude(tel: Telemetry, w: list, t: float) -> bytes:
    return trim(_ATTITUDE.pack(_ms(t), w[PHI], w[THETA], math.remainder(w[PSI], TWO_PI), w[P], w[Q], w[R]))


def _attitude_quaternion(tel: Telemetry, w: list, t: float) -> bytes:
    q1, q2, q3, q4 = quat_from_euler(w[PHI], w[THETA], w[PSI])
    return trim(_ATTITUDE_Q.pack(_ms(t), q1, q2, q3, q4, w[P], w[Q], w[R], 0, 0, 0, 0))


def _local_position_ned(tel: Telemetry, w: list, t: float) -> bytes:
    return trim(_LOCAL.pack(_ms(t), w[X], w[Y], w[Z], w[VX], w[VY], w[VZ]))


def _attitude_target(tel: Telemetry, w: list, t: float) -> bytes:
    q1, q2, q3, q4 = quat_from_euler(w[C_PHI], w[C_THETA], w[C_PSI])
    thrust = w[U_T] / tel.v.config.plant.thrust_max_n
    return trim(_TARGET.pack(_ms(t), q1, q2, q3, q4, w[C_P], w[C_Q], w[C_R], thrust, 0))


def _global_position_int(tel: Telemetry, w: list, t: float) -> bytes:
    home = tel.home
    g = home.offset(w[X], w[Y])
    return trim(_GLOBAL.pack(
        _ms(t), int(round(g.lat_deg * 1e7)), int(round(g.lon_deg * 1e7)), int(round((home.alt_m - w[Z]) * 1e3)),
        int(round(-w[Z] * 1e3)), int(round(w[VX] * 100)), int(round(w[VY] * 100)), int(round(w[VZ] * 100)),
        int(round(math.degrees(w[PSI]) * 100)) % 36000))


def _servo_output_raw(tel: Telemetry, w: list, t: float) -> bytes:
    omega_max = tel.v.config.plant.omega_max_rad_s
    pwm = [int(round(1000 + 1000 * min(max(o / omega_max, 0.0), 1.0))) for o in (w[W_1], w[W_2], w[W_3], w[W_4])]
    return trim(_SERVO.pack(_us(t) & 0xFFFFFFFF, *pwm, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0))


def _vfr_hud(tel: Telemetry, w: list, t: float) -> bytes:
    speed = math.hypot(w[VX], w[VY])
    throttle = int(round(100 * w[U_T] / tel.v.config.plant.thrust_max_n))
    heading = int(round(math.degrees(w[PSI]) * 100)) % 36000
    return trim(_HUD.pack(speed, speed, tel.home.alt_m - w[Z], -w[VZ], heading // 100, max(0, min(throttle, 100))))


# message id → (packer, the Telemetry builder it stands for, crc_extra)
FAST: dict[int, tuple[Callable[[Telemetry, list, float], bytes], Callable, int]] = {
    lay.msg_id: (fn, builder, lay.crc_extra) for lay, fn, builder in (
        (_ATTITUDE, _attitude, Telemetry.attitude),
        (_ATTITUDE_Q, _attitude_quaternion, Telemetry.attitude_quaternion),
        (_LOCAL, _local_position_ned, Telemetry.local_position_ned),
        (_TARGET, _attitude_target, Telemetry.attitude_target),
        (_GLOBAL, _global_position_int, Telemetry.global_position_int),
        (_SERVO, _servo_output_raw, Telemetry.servo_output_raw),
        (_HUD, _vfr_hud, Telemetry.vfr_hud),
    )
}


def state_columns(fleet, i: int | None = None) -> list:
    """The COLUMNS of every vehicle (a list of lists of floats), or of vehicle i."""
    if i is not None:
        return fleet.ws[i, list(COLUMNS)].tolist()
    return fleet.ws[:, list(COLUMNS)].tolist()


def pack(tel: Telemetry, msg_id: int, t: float, sysid: int, w: list | None = None) -> Packed:
    """Message msg_id of this vehicle at t, packed. w: its state_columns (read if None).
    Raises what the pymavlink path raises for a value MAVLink cannot carry (ERRORS)."""
    builder = tel.builders[msg_id]
    fast = FAST.get(msg_id)
    if fast is not None and getattr(builder, "__func__", None) is fast[1]:
        if w is None:
            w = state_columns(tel.v.fleet, tel.v.i)
        return Packed(msg_id, fast[2], fast[0](tel, w, t), sysid, COMPID, lambda: builder(t))
    return Packed.of(builder(t), sysid, COMPID)


class Streamer:
    """Sends the telemetry due at the current tick on every link (Simulator._stream)."""

    def __init__(self, sim: Simulator) -> None:
        self.sim = sim

    def stream(self) -> None:
        sim = self.sim
        now_us, t = sim.now_us, sim.t
        cache: dict[tuple[int, int], Packed | None] = {}
        rows = None
        counters = sim.counters
        for li, link in enumerate(sim.links):
            if not link.peers:
                continue
            for vi, streams in enumerate(sim.streams[li]):
                due = streams.due(now_us)
                if not due:
                    continue
                tel = None
                sysid = sim.vehicles[vi].sysid
                packs = []
                for msg_id in due:
                    key = (vi, msg_id)
                    packed = cache.get(key, _MISSING)
                    if packed is _MISSING:
                        if tel is None:
                            tel = sim.telemetry[vi]
                        if rows is None and msg_id in FAST:
                            rows = state_columns(sim.fleet)
                        try:
                            packed = pack(tel, msg_id, t, sysid, rows[vi] if rows is not None else None)
                        except ERRORS:
                            packed = None
                        cache[key] = packed
                    if packed is None:
                        counters.telemetry_errors += 1
                    else:
                        packs.append(packed)
                if packs:
                    if link.signing is None:
                        link.send_packed_all(packs, sysid, COMPID, t)
                    else:
                        for packed in packs:
                            try:  # a signing link packs the pymavlink message itself
                                link.send_packed(packed, t)
                            except ERRORS:
                                counters.telemetry_errors += 1
                if M.MAVLINK_MSG_ID_ATTITUDE in due:
                    sim.attitude_sent_t = t


_MISSING = object()


__all__ = ["Streamer", "pack", "state_columns", "FAST", "COLUMNS"]
