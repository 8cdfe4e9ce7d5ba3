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
from collections.abc import Callable
from typing import TYPE_CHECKING

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from quadsitl.core import record as rec
from quadsitl.mavlink import batchpack
from quadsitl.mavlink.fastpack import ERRORS, Packed, layout, trim
from quadsitl.sitl import fleet_telemetry, vehicle_frames
from quadsitl.core.attitude import quat_from_euler
from quadsitl.sitl.telemetry import FROM_FIELDS, Telemetry

if TYPE_CHECKING:
    from quadsitl.sitl.simulator import Simulator

M = mavlink
COMPID = M.MAV_COMP_ID_AUTOPILOT1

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
    origin = tel.origin
    g = origin.offset(w[X], w[Y])
    return trim(_GLOBAL.pack(
        _ms(t), int(round(g.lat_deg * 1e7)), int(round(g.lon_deg * 1e7)), int(round((origin.alt_m - w[Z]) * 1e3)),
        int(round((tel.v.home_ned[2] - w[Z]) * 1e3)),  # relative_alt: above home
        int(round(w[VX] * 100)), int(round(w[VY] * 100)), int(round(w[VZ] * 100)),
        int(round(math.degrees(w[PSI]) * 100)) % 36000))


def _servo_output_raw(tel: Telemetry, w: list, t: float) -> bytes:
    omega_max = tel.v.config.plant.omega_max_rad_s
    pwm = [int(round(1000 + 1000 * min(max(o / omega_max, 0.0), 1.0))) for o in (w[W_1], w[W_2], w[W_3], w[W_4])]
    return trim(_SERVO.pack(_us(t) & 0xFFFFFFFF, *pwm, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0))


def _vfr_hud(tel: Telemetry, w: list, t: float) -> bytes:
    speed = math.hypot(w[VX], w[VY])
    throttle = int(round(100 * w[U_T] / tel.v.config.plant.thrust_max_n))
    heading = int(round(math.degrees(w[PSI]) * 100)) % 36000
    return trim(_HUD.pack(speed, speed, tel.origin.alt_m - w[Z], -w[VZ], heading // 100, max(0, min(throttle, 100))))


def _packer_from_fields(cls, fields: Callable[[Telemetry, float], tuple]) -> Callable:
    """The packer of a low-rate message: the fields its Telemetry builder makes the object from,
    packed in wire order, without the object (one Python call instead of pymavlink's several)."""
    pack_fields = layout(cls).pack_fields

    def packer(tel: Telemetry, w: list, t: float) -> bytes:
        return trim(pack_fields(fields(tel, t)))

    return packer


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
        *((layout(cls), _packer_from_fields(cls, fields), builder) for cls, fields, builder in FROM_FIELDS),
    )
}


_COLUMN_INDEX = np.array(COLUMNS)


def state_columns(fleet, i: int | None = None) -> list:
    """The COLUMNS of every vehicle (a list of lists of floats), or of vehicle i."""
    if i is not None:
        return fleet.ws[i, _COLUMN_INDEX].tolist()
    return fleet.ws.take(_COLUMN_INDEX, axis=1).tolist()  # take: half the cost of fancy indexing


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


# Vehicles on a link's shared timers from which one batch beats the compiled call per vehicle
# (measured, both links' telemetry per tick: 123 against 131 µs at 32 vehicles, 181 against 146 at 48).
BATCH_MIN = 34


class Streamer:
    """Sends the telemetry due at the current tick on every link (Simulator._stream).

    On a link that does not sign, the vehicles still on its default timers (`StreamGroup`) are
    sent as one batch: the group's due messages, payloads for all of them at once (vectorised for
    the `fleet_telemetry.VECTOR` messages, per vehicle for the rest), framed in one compiled pass
    (`batchpack.frames`) and queued as one run of frames. The other vehicles — rates of their own,
    or a link that signs — go message by message as before. Every frame is pymavlink's."""

    def __init__(self, sim: Simulator) -> None:
        self.sim = sim
        self._members: dict[int, tuple[int, np.ndarray, list, np.ndarray]] = {}  # link → (version, …)
        self._buf = np.zeros(0, dtype=np.uint8)
        self._frame_buf = np.zeros(vehicle_frames.MAX_BYTES, dtype=np.uint8)
        self._frame_ends = np.zeros(len(vehicle_frames.MESSAGES), dtype=np.int64)

    def stream(self) -> None:
        sim = self.sim
        now_us = sim.now_us
        plan = []  # the links with something to send: most ticks at 100 Hz have nothing due
        for li, link in enumerate(sim.links):
            if not link.has_peers:
                continue
            group = sim.stream_groups[li]
            group_due = group.due(now_us)  # the timers of every vehicle that has not changed its own
            found = self._followers(li, link, group)
            if group_due or found[4]:
                plan.append((li, link, group_due, found))
        if not plan:
            return
        t = sim.t
        tick = _Tick(sim, t)
        for li, link, group_due, (_, members, encoders, sysids, others) in plan:
            batch = link.signing is None and len(members) >= BATCH_MIN
            if batch and group_due:
                self._send_batch(link, group_due, t, tick, members, encoders, sysids)
            streams_of = sim.streams[li]
            # One by one: the vehicles off the group's timers, and the group's too if not batched
            # and due (in vehicle order, as before).
            for vi in (others if batch or not group_due else range(len(sim.vehicles))):
                streams = streams_of[vi]
                due = group_due if streams._group is not None else streams.due(now_us)
                if due:
                    self._send_one(link, vi, due, tick)

    def _send_one(self, link, vi: int, due: list[int], tick: _Tick) -> None:
        """The due messages of vehicle vi on one link, each packed once per tick for all links."""
        sim, t = self.sim, tick.t
        sysid = sim.vehicles[vi].sysid
        if link.signing is None:
            # One run of frames. A link whose sequence number for this sender matches another's
            # sends the very same bytes, so the run is built once per tick for all of them.
            enc = link.encoder(sysid, COMPID)
            key = (vi, enc.seq, tuple(due))
            run = tick.runs.get(key)
            if run is None:
                run = self._compiled_run(vi, sysid, key[2], enc.seq, tick)
                if run is None:
                    packs = tick.packs(vi, sysid, due)
                    run = (*Packed.run(packs, enc.seq), len(due) - len(packs))
                tick.runs[key] = run
            buf, ends, enc.seq, refused = run
            link.send_frames(buf, ends, t)
        else:
            packs = tick.packs(vi, sysid, due)
            refused = len(due) - len(packs)
            for packed in packs:
                try:  # a signing link packs the pymavlink message itself
                    link.send_packed(packed, t)
                except ERRORS:
                    refused += 1
        sim.counters.telemetry_errors += refused
        if M.MAVLINK_MSG_ID_ATTITUDE in due:
            sim.attitude_sent_t = t

    def _compiled_run(self, vi: int, sysid: int, due: tuple[int, ...], seq: int, tick: _Tick):
        """The run of frames from vehicle_frames (one compiled call) when every due message is one
        it packs with Telemetry's own builder in place and the values are plain; else None."""
        ids = vehicle_frames.due_array(due)
        if ids is None:
            return None
        tel = self.sim.telemetry[vi]
        builders = tel.builders
        for msg_id in due:
            if getattr(builders[msg_id], "__func__", None) is not FAST[msg_id][1]:
                return None
        out, ends = self._frame_buf, self._frame_ends
        n = vehicle_frames.frames(self.sim.fleet.ws[vi], vehicle_frames.constants(tel, due), tick.t_ms,
                                  tick.t_us, ids, sysid, COMPID, seq, out, ends)
        if n < 0:
            return None
        k = len(due)
        return out[:n].tobytes(), ends[:k].tolist(), (seq + k) & 0xFF, 0

    def _followers(self, li: int, link, group):
        """(group version, indices of the vehicles on the group's timers, their encoders on this
        link, their system ids, the indices of the others), kept until a vehicle leaves the group."""
        found = self._members.get(li)
        if found is None or found[0] != group.version:
            members = np.flatnonzero(group.following)
            sysids = [self.sim.vehicles[i].sysid for i in members]
            found = self._members[li] = (group.version, members, link.encoders(sysids, COMPID),
                                         np.array(sysids, dtype=np.uint8),
                                         np.flatnonzero(~group.following).tolist())
        return found

    def _send_batch(self, link, due, t, tick: _Tick, members, encoders, sysids) -> None:
        sim = self.sim
        n_all, n = len(sim.vehicles), len(members)
        everyone = n == n_all
        parts = []  # per due message: (payload bytes matrix over the members, accepted rows)
        for msg_id in due:
            vec = fleet_telemetry.VECTOR.get(msg_id)
            if vec is not None and getattr(sim.telemetry[0].builders[msg_id], "__func__", None) is FAST[msg_id][1]:
                found = tick.vector_rows.get(msg_id)
                if found is None:  # once per tick, whatever the number of links
                    payload, ok = vec(sim, t)
                    found = tick.vector_rows[msg_id] = (payload.view(np.uint8).reshape(n_all, -1), ok)
                matrix, ok = found
                parts.append((matrix, ok) if everyone else (matrix[members], ok[members]))
            else:
                parts.append(self._payloads_one_by_one(msg_id, members, t, tick))
        size = max(m.shape[1] for m, _ in parts)
        payloads = np.zeros((n, len(due), size), dtype=np.uint8)
        ok = np.empty((n, len(due)), dtype=bool)
        for k, (matrix, accepted) in enumerate(parts):
            payloads[:, k, : matrix.shape[1]] = matrix
            ok[:, k] = accepted
        sizes = np.array([m.shape[1] for m, _ in parts], dtype=np.int64)
        ids = np.array(due, dtype=np.int64)
        extras = np.array([mavlink.mavlink_map[m].crc_extra for m in due], dtype=np.uint8)
        need = n * len(due) * (12 + size)
        if len(self._buf) < need:
            self._buf = np.zeros(need, dtype=np.uint8)
        ends = np.zeros(n * len(due), dtype=np.int64)
        seqs = np.fromiter((e.seq for e in encoders), dtype=np.uint8, count=n)
        nbytes, nframes = batchpack.frames(payloads, sizes, ok, ids, extras, sysids, COMPID, seqs,
                                           self._buf, ends)
        link.send_frames(self._buf[:nbytes].tobytes(), ends[:nframes].tolist(), t)
        for enc, seq in zip(encoders, seqs.tolist()):
            enc.seq = seq
        sim.counters.telemetry_errors += ok.size - nframes
        if M.MAVLINK_MSG_ID_ATTITUDE in due and n:
            sim.attitude_sent_t = t

    def _payloads_one_by_one(self, msg_id, members, t, tick: _Tick):
        """Payloads of one message for each member, packed as the per-vehicle path packs them."""
        sim = self.sim
        size = mavlink.mavlink_map[msg_id].unpacker.size
        blobs, ok = [], np.ones(len(members), dtype=bool)
        for j, vi in enumerate(members.tolist()):
            packed = tick.pack(vi, sim.vehicles[vi].sysid, msg_id)
            if packed is None:
                ok[j] = False
                blobs.append(bytes(size))
            else:
                blobs.append(packed.payload.ljust(size, b"\x00"))
        matrix = np.frombuffer(b"".join(blobs), dtype=np.uint8).reshape(len(members), size)
        return matrix, ok


class _Tick:
    """What one tick's telemetry computes once for every link: each vehicle's packed messages
    (None where a value cannot be carried), the state columns they read, the vectorised payloads,
    and the runs of frames already built."""

    __slots__ = ("sim", "t", "t_ms", "t_us", "rows", "packed", "vector_rows", "runs")

    def __init__(self, sim: Simulator, t: float) -> None:
        self.sim, self.t = sim, t
        self.t_ms = _ms(t)
        self.t_us = _us(t) & 0xFFFFFFFF
        self.rows = None
        self.packed: dict[tuple[int, int], Packed | None] = {}
        self.vector_rows: dict[int, tuple[np.ndarray, np.ndarray]] = {}
        self.runs: dict[tuple, tuple[bytes, list[int], int]] = {}

    def pack(self, vi: int, sysid: int, msg_id: int) -> Packed | None:
        key = (vi, msg_id)
        packed = self.packed.get(key, _MISSING)
        if packed is _MISSING:
            sim = self.sim
            if self.rows is None and msg_id in FAST:
                self.rows = state_columns(sim.fleet)
            try:
                packed = pack(sim.telemetry[vi], msg_id, self.t, sysid,
                              self.rows[vi] if self.rows is not None else None)
            except ERRORS:
                packed = None
            self.packed[key] = packed
        return packed

    def packs(self, vi: int, sysid: int, due: list[int]) -> list[Packed]:
        """The due messages of vehicle vi that could be packed, in order."""
        out = []
        for msg_id in due:
            packed = self.pack(vi, sysid, msg_id)
            if packed is not None:
                out.append(packed)
        return out


_MISSING = object()


def warm_up() -> None:
    """Compile (or load from numba's cache) the compiled telemetry paths with the argument types the
    streamer passes, so that the first tick needing one does not stall the clock (several seconds
    on a fresh install)."""
    from quadsitl.core.record import WIDTH

    out, ends = np.zeros(vehicle_frames.MAX_BYTES, np.uint8), np.zeros(len(vehicle_frames.MESSAGES), np.int64)
    ids = np.array([M.MAVLINK_MSG_ID_ATTITUDE], dtype=np.int64)
    vehicle_frames.frames(np.zeros(WIDTH), np.ones(vehicle_frames.N_CONSTANTS), 0, 0, ids, 1, COMPID, 0, out, ends)
    fleet_telemetry._quaternions(np.zeros(1), np.zeros(1), np.zeros(1))
    batchpack.frames(np.zeros((1, 1, 28), np.uint8), np.array([28], np.int64), np.ones((1, 1), bool), ids,
                     np.array([39], np.uint8), np.array([1], np.uint8), COMPID, np.zeros(1, np.uint8),
                     np.zeros(64, np.uint8), np.zeros(1, np.int64))


__all__ = ["Streamer", "pack", "state_columns", "warm_up", "FAST", "COLUMNS"]
