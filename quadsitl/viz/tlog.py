"""Replay a MAVLink telemetry log (.tlog: ours, PX4's or ArduPilot's) into the recording layout.

A .tlog is, per message, an 8-byte big-endian µs timestamp then the raw MAVLink bytes; pymavlink
reads it (v1 and v2 frames). Time on the "sim_time" timeline is the vehicle's `time_boot_ms`.
Messages without it (HEARTBEAT, STATUSTEXT) or stamped by another clock (setpoints sent by a ground
station or offboard program) are placed by the log's own timestamps, relative to the last vehicle
message that carried `time_boot_ms`.

What is read, from the vehicle (its system id; by default the first autopilot heartbeat's):
ATTITUDE, LOCAL_POSITION_NED, GLOBAL_POSITION_INT, ATTITUDE_TARGET, POSITION_TARGET_LOCAL_NED,
HEARTBEAT (arming and mode changes), STATUSTEXT and HOME_POSITION; from anyone: SET_ATTITUDE_TARGET
and SET_POSITION_TARGET_LOCAL_NED addressed to the vehicle; from either side of a mission transfer
(upload or download): MISSION_COUNT, MISSION_ITEM_INT / MISSION_ITEM and MISSION_CLEAR_ALL, of the
mission and the fence lists — the last list transferred of each is the one the map draws.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import rerun as rr

from quadsitl.core.params import Plant
from quadsitl.viz import layout as L
from quadsitl.viz.geometry import euler_to_quat, quat_to_euler, wxyz_to_xyzw
from quadsitl.viz.rerun_log import new_stream, open_stream

_ATT_IGNORE_ATTITUDE = 128  # ATTITUDE_TARGET_TYPEMASK_ATTITUDE_IGNORE
_ATT_IGNORE_THRUST = 64  # ATTITUDE_TARGET_TYPEMASK_THROTTLE_IGNORE
_POS_IGNORE_X, _POS_IGNORE_Y, _POS_IGNORE_VZ = 1, 2, 32  # POSITION_TARGET_TYPEMASK bits
_ARMED = 128  # MAV_MODE_FLAG_SAFETY_ARMED
_AUTOPILOT_INVALID = 8
_SEVERITY = {0: "CRITICAL", 1: "CRITICAL", 2: "CRITICAL", 3: "ERROR", 4: "WARN", 5: "INFO",
             6: "INFO", 7: "DEBUG"}
_TIMED = {"ATTITUDE", "LOCAL_POSITION_NED", "GLOBAL_POSITION_INT", "ATTITUDE_TARGET",
          "POSITION_TARGET_LOCAL_NED"}
_SETPOINTS = {"SET_ATTITUDE_TARGET", "SET_POSITION_TARGET_LOCAL_NED"}
_MISSION = {"MISSION_COUNT", "MISSION_ITEM_INT", "MISSION_ITEM", "MISSION_CLEAR_ALL"}
_WANTED = sorted(_TIMED | _SETPOINTS | _MISSION | {"HEARTBEAT", "STATUSTEXT", "HOME_POSITION"})
_MISSION_TYPE, _FENCE_TYPE, _ALL_TYPES = 0, 1, 255  # MAV_MISSION_TYPE_MISSION, _FENCE, _ALL
_ARDUPILOT = 3  # MAV_AUTOPILOT_ARDUPILOTMEGA: mission item 0 is home


@dataclass
class Telemetry:
    """What a .tlog held, as arrays with time (s, vehicle boot clock) in column 0."""

    sysid: int | None = None
    attitude: np.ndarray = field(default_factory=lambda: np.empty((0, 4)))  # t, φ, θ, ψ (rad)
    position: np.ndarray = field(default_factory=lambda: np.empty((0, 7)))  # t, x y z, vx vy vz
    attitude_sp: np.ndarray = field(default_factory=lambda: np.empty((0, 6)))
    """t, qw qx qy qz (nan when the attitude is not set), thrust 0..1 (nan when not set)"""
    position_sp: np.ndarray = field(default_factory=lambda: np.empty((0, 4)))
    """t, x, y (m), vz (m/s); nan where the type mask ignores the field"""
    global_position: np.ndarray = field(default_factory=lambda: np.empty((0, 4)))
    """t, lat, lon (deg), alt (m AMSL)"""
    events: list[tuple[float, str, str]] = field(default_factory=list)  # t, text, level
    counts: dict[str, int] = field(default_factory=dict)
    autopilot: int | None = None  # MAV_AUTOPILOT of the vehicle's first heartbeat
    home: tuple[float, float, float, float, float] | None = None
    """the last HOME_POSITION: lat, lon (deg), alt (m AMSL), and x, y of home in the local frame (m)"""
    items: dict[int, list] = field(default_factory=lambda: {_MISSION_TYPE: [], _FENCE_TYPE: []})
    """mission type → the items (mission_protocol.Item) of the last list transferred, by seq"""

    def home_geo(self) -> tuple[float, float, float, float] | None:
        """(lat, lon, x, y) of home: HOME_POSITION, else where the local origin was by the first
        GLOBAL_POSITION_INT and LOCAL_POSITION_NED, else ArduPilot's mission item 0."""
        if self.home is not None:
            return self.home[0], self.home[1], self.home[3], self.home[4]
        if len(self.global_position) and len(self.position):
            from quadsitl.autopilot.telemetry import Home

            g = self.global_position[0]
            k = int(np.argmin(np.abs(self.position[:, 0] - g[0])))
            origin = Home(g[1], g[2], g[3]).offset(-self.position[k, 1], -self.position[k, 2])
            return origin.lat_deg, origin.lon_deg, 0.0, 0.0
        first = next((i for i in self.items[_MISSION_TYPE] if i.seq == 0 and (i.x or i.y)), None)
        if first is not None and self.autopilot == _ARDUPILOT:
            return first.x * 1e-7, first.y * 1e-7, 0.0, 0.0
        return None

    def track_ne(self) -> np.ndarray:
        """The track (north, east) over home, (n, 2) m."""
        geo = self.home_geo()
        hx, hy = (geo[2], geo[3]) if geo else (0.0, 0.0)
        return self.position[:, 1:3] - [hx, hy]

    def plan(self):
        """The map's Plan (waypoints, fence) over home; empty without a way to place them."""
        from quadsitl.viz.plan import Plan, plan_from_items

        geo = self.home_geo()
        if geo is None:
            return Plan()
        return plan_from_items(self.items[_MISSION_TYPE], self.items[_FENCE_TYPE], geo[0], geo[1],
                               skip_home_item=self.autopilot == _ARDUPILOT)

    @property
    def t_range(self) -> tuple[float, float] | None:
        ts = [a[:, 0] for a in (self.attitude, self.position, self.global_position) if len(a)]
        if not ts:
            return None
        allt = np.concatenate(ts)
        return float(allt.min()), float(allt.max())


def _read_all(path: str | os.PathLike) -> list:
    from pymavlink import mavutil  # imported here: `quadsitl view` is the only user

    conn = mavutil.mavlink_connection(str(path), robust_parsing=True)
    try:
        out = []
        while True:
            msg = conn.recv_match(type=_WANTED, blocking=False)
            if msg is None:
                break
            out.append(msg)
        return out
    finally:
        conn.close()


def _mode_string(msg) -> str:
    from pymavlink import mavutil

    try:
        return str(mavutil.mode_string_v10(msg))
    except Exception:  # noqa: BLE001 - unknown autopilots: show the raw numbers
        return f"base {msg.base_mode} custom {msg.custom_mode}"


def read_tlog(path: str | os.PathLike, sysid: int | None = None) -> Telemetry:
    """Parse a .tlog into Telemetry; sysid picks the vehicle (default: the first autopilot)."""
    msgs = _read_all(path)
    counts: dict[str, int] = {}
    for m in msgs:
        counts[m.get_type()] = counts.get(m.get_type(), 0) + 1
    if sysid is None:
        for m in msgs:
            if m.get_type() == "HEARTBEAT" and m.autopilot != _AUTOPILOT_INVALID:
                sysid = m.get_srcSystem()
                break
        else:
            sysid = next((m.get_srcSystem() for m in msgs if m.get_type() in _TIMED), None)
    tel = Telemetry(sysid=sysid, counts=counts)
    tel.autopilot = next((m.autopilot for m in msgs if m.get_type() == "HEARTBEAT"
                          and m.get_srcSystem() == sysid), None)
    _read_lists(tel, msgs)

    # Anchors pair a log timestamp with the vehicle's boot clock, to place untimed messages.
    first_anchor = next(
        ((m._timestamp, m.time_boot_ms / 1e3) for m in msgs
         if m.get_type() in _TIMED and m.get_srcSystem() == sysid), None)
    anchor = first_anchor or ((msgs[0]._timestamp, 0.0) if msgs else (0.0, 0.0))

    att, pos, asp, psp, gpos = [], [], [], [], []
    armed, mode = None, None
    for m in msgs:
        kind, src = m.get_type(), m.get_srcSystem()
        from_vehicle = src == sysid
        if kind in _TIMED and from_vehicle:
            t = m.time_boot_ms / 1e3
            anchor = (m._timestamp, t)
        elif kind in _SETPOINTS and getattr(m, "target_system", sysid) in (sysid, 0):
            t = anchor[1] + (m._timestamp - anchor[0])
        elif kind in ("HEARTBEAT", "STATUSTEXT") and from_vehicle:
            t = anchor[1] + (m._timestamp - anchor[0])
        else:
            continue
        if kind == "ATTITUDE":
            att.append((t, m.roll, m.pitch, m.yaw))
        elif kind == "LOCAL_POSITION_NED":
            pos.append((t, m.x, m.y, m.z, m.vx, m.vy, m.vz))
        elif kind == "GLOBAL_POSITION_INT":
            gpos.append((t, m.lat / 1e7, m.lon / 1e7, m.alt / 1e3))
        elif kind in ("ATTITUDE_TARGET", "SET_ATTITUDE_TARGET"):
            q = list(m.q) if not m.type_mask & _ATT_IGNORE_ATTITUDE else [math.nan] * 4
            thrust = m.thrust if not m.type_mask & _ATT_IGNORE_THRUST else math.nan
            asp.append((t, *q, thrust))
        elif kind in ("POSITION_TARGET_LOCAL_NED", "SET_POSITION_TARGET_LOCAL_NED"):
            tm = m.type_mask
            psp.append((t, math.nan if tm & _POS_IGNORE_X else m.x,
                        math.nan if tm & _POS_IGNORE_Y else m.y,
                        math.nan if tm & _POS_IGNORE_VZ else m.vz))
        elif kind == "HEARTBEAT":
            now_armed, now_mode = bool(m.base_mode & _ARMED), _mode_string(m)
            if now_armed != armed:
                tel.events.append((t, "armed" if now_armed else "disarmed", "INFO"))
            if now_mode != mode:
                tel.events.append((t, f"mode {now_mode}", "INFO"))
            armed, mode = now_armed, now_mode
        elif kind == "STATUSTEXT":
            tel.events.append((t, str(m.text), _SEVERITY.get(m.severity, "INFO")))

    def arr(rows: list, width: int) -> np.ndarray:
        a = np.array(rows, dtype=float).reshape(-1, width)
        return a[np.argsort(a[:, 0], kind="stable")] if len(a) else a

    tel.attitude, tel.position = arr(att, 4), arr(pos, 7)
    tel.attitude_sp, tel.position_sp = arr(asp, 6), arr(psp, 4)
    tel.global_position = arr(gpos, 4)
    return tel


def _read_lists(tel: Telemetry, msgs: list) -> None:
    """The mission and fence lists of the last transfer of each (either direction), and home."""
    from quadsitl.autopilot.mission_protocol import item_from_message

    lists: dict[int, dict[int, object]] = {_MISSION_TYPE: {}, _FENCE_TYPE: {}}
    for m in msgs:
        kind = m.get_type()
        ours = m.get_srcSystem() == tel.sysid or getattr(m, "target_system", None) == tel.sysid
        if kind == "HOME_POSITION" and m.get_srcSystem() == tel.sysid:
            tel.home = (m.latitude * 1e-7, m.longitude * 1e-7, m.altitude * 1e-3, m.x, m.y)
        if kind not in _MISSION or not ours:
            continue
        mtype = getattr(m, "mission_type", _MISSION_TYPE)
        if kind == "MISSION_COUNT" and mtype in lists:
            lists[mtype] = {}
        elif kind == "MISSION_CLEAR_ALL":
            for t in lists:
                if mtype in (t, _ALL_TYPES):
                    lists[t] = {}
        elif kind in ("MISSION_ITEM_INT", "MISSION_ITEM") and mtype in lists:
            lists[mtype][m.seq] = item_from_message(m)
    tel.items = {t: [items[k] for k in sorted(items)] for t, items in lists.items()}


def _scalars(stream: rr.RecordingStream, entity: str, t: np.ndarray, v: np.ndarray) -> None:
    ok = np.isfinite(v)
    if ok.any():
        idx = [rr.TimeColumn(L.TIMELINE, duration=t[ok])]
        stream.send_columns(entity, idx, rr.Scalars.columns(scalars=v[ok]))


def log_telemetry(stream: rr.RecordingStream, tel: Telemetry, trail_period_s: float = 0.1) -> None:
    """Log Telemetry into the recording layout (the static content included)."""
    from quadsitl.viz import plan as plan_mod

    plant = Plant()
    L.log_static(stream, plant.arm_length_m)
    plan = tel.plan()
    track = tel.track_ne()
    half = max(10.0, 1.1 * np.abs(plan_mod.extent(track, plan)).max())
    plan_mod.log_grid(stream, half)
    if tel.t_range is not None:
        stream.set_time(L.TIMELINE, duration=tel.t_range[0])
    plan_mod.log_plan(stream, plan)
    deg = 180.0 / math.pi
    if len(tel.attitude):
        t = tel.attitude[:, 0]
        for j, ch in enumerate(("roll", "pitch", "yaw")):
            _scalars(stream, L.series_entity(ch), t, tel.attitude[:, 1 + j] * deg)
        q = euler_to_quat(tel.attitude[:, 1], tel.attitude[:, 2], tel.attitude[:, 3])
        stream.send_columns(L.BODY, [rr.TimeColumn(L.TIMELINE, duration=t)],
                            rr.Transform3D.columns(quaternion=wxyz_to_xyzw(q)))
    if len(tel.position):
        t = tel.position[:, 0]
        _scalars(stream, L.series_entity("x"), t, tel.position[:, 1])
        _scalars(stream, L.series_entity("y"), t, tel.position[:, 2])
        _scalars(stream, L.series_entity("zdot"), t, tel.position[:, 6])
        stream.send_columns(L.VEHICLE, [rr.TimeColumn(L.TIMELINE, duration=t)],
                            rr.Transform3D.columns(translation=tel.position[:, 1:4]))
        # The trail grows as the time cursor moves: one strip per period, thinned to ≤ 2000 points.
        next_t = -math.inf
        for k in range(len(t)):
            if t[k] >= next_t or k == len(t) - 1:
                thin = math.ceil((k + 1) / 2000)
                stream.set_time(L.TIMELINE, duration=float(t[k]))
                stream.log(L.TRAIL, rr.LineStrips3D([tel.position[: k + 1 : thin, 1:4]],
                                                    colors=[L.TRAIL_COLOR], radii=0.01))
                plan_mod.log_track(stream, track[: k + 1 : thin], L.TRAIL_COLOR)
                next_t = t[k] + trail_period_s
    if len(tel.attitude_sp):
        sp = tel.attitude_sp
        has_q = np.isfinite(sp[:, 1:5]).all(axis=1)
        if has_q.any():
            t = sp[has_q, 0]
            eul = quat_to_euler(sp[has_q, 1:5])
            for j, ch in enumerate(("roll", "pitch", "yaw")):
                _scalars(stream, L.series_entity(ch, "command"), t, eul[:, j] * deg)
            qn = sp[has_q, 1:5] / np.linalg.norm(sp[has_q, 1:5], axis=1, keepdims=True)
            stream.send_columns(L.GHOST, [rr.TimeColumn(L.TIMELINE, duration=t)],
                                rr.Transform3D.columns(quaternion=wxyz_to_xyzw(qn)))
        _scalars(stream, L.THRUST_SETPOINT, sp[:, 0], sp[:, 5])
    if len(tel.position_sp):
        sp = tel.position_sp
        _scalars(stream, L.series_entity("x", "command"), sp[:, 0], sp[:, 1])
        _scalars(stream, L.series_entity("y", "command"), sp[:, 0], sp[:, 2])
        _scalars(stream, L.series_entity("zdot", "command"), sp[:, 0], sp[:, 3])
    if len(tel.global_position):
        g = tel.global_position
        stream.send_columns(L.MAP, [rr.TimeColumn(L.TIMELINE, duration=g[:, 0])],
                            rr.GeoPoints.columns(positions=g[:, 1:3]))
    for t, text, level in tel.events:
        stream.set_time(L.TIMELINE, duration=float(t))
        stream.log(L.EVENTS, rr.TextLog(text, level=level))


def replay(
    tlog: str | os.PathLike,
    *,
    out: str | os.PathLike | None = None,
    spawn: bool = False,
    connect: str | None = None,
    sysid: int | None = None,
    web=None,
) -> tuple[Telemetry, list[str]]:
    """Read a .tlog and log it to an .rrd (out), a spawned viewer, a running one and/or a served
    web viewer (web: a `quadsitl.viz.web.WebViewer`). Returns the telemetry and where it went.
    Raises on an unreadable log or unreachable viewer."""
    tel = read_tlog(tlog, sysid=sysid)
    bp = L.blueprint(with_map=len(tel.global_position) > 0,
                     with_setpoints=bool(np.isfinite(tel.attitude_sp[:, 5]).any())
                     if len(tel.attitude_sp) else False)
    targets = []
    if out is not None:
        targets.append(("save", out))
    if spawn:
        targets.append(("spawn", None))
    if connect:
        targets.append(("connect", connect))
    if web is not None:
        targets.append(("web", web))
    where = []
    for mode, target in targets:
        stream = new_stream(recording_id=f"tlog-{Path(tlog).stem}")
        try:
            where.append(open_stream(stream, mode, target, bp))
            log_telemetry(stream, tel)
            stream.flush()
        finally:
            stream.disconnect()
    return tel, where
