"""COMMAND_LONG / COMMAND_INT: every command gets a COMMAND_ACK, unknown ones MAV_RESULT_UNSUPPORTED.

Each handler takes the command's seven parameters (unused ones may be NaN: MAVSDK sends NaN for
every parameter it does not set) and returns the result plus the message ids to send after the ACK
(e.g. AUTOPILOT_VERSION after REQUEST_MESSAGE(148)).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from quadsitl.core import record as rec
from quadsitl.core.params import ConfigError
from quadsitl.autopilot.setpoints import MAX_POSITION
from quadsitl.autopilot.modes import Activity
from quadsitl.autopilot.telemetry import ALT_ABOVE_HOME, GLOBAL_FRAMES, Streams, Telemetry
from quadsitl.autopilot.vehicle import ACCEPTED, DENIED, FAILED, FORCE_MAGIC, TEMP_REJECTED, Vehicle

M = mavlink
UNSUPPORTED = M.MAV_RESULT_UNSUPPORTED


@dataclass
class CommandContext:
    """What a command handler may touch: the vehicle, its telemetry, and the requesting link's streams."""

    vehicle: Vehicle
    telemetry: Telemetry
    streams: Streams
    t: float
    now_us: int
    frame: int | None = None  # COMMAND_INT's MAV_FRAME (params 5, 6 are then degrees · 1e7); None: COMMAND_LONG
    reboot_requested: bool = False  # done by the simulator after the ACK has gone out
    followups: list = field(default_factory=list)  # messages to send after the ACK
    params: Any = None  # the vehicle's params_protocol.ParamTable
    calibration: Any = None  # the vehicle's calibration.Px4Calibration / ArduCopterCalibration
    link: int = 0  # index of the link the command came in on


def _int(p: float, default: int = 0) -> int:
    return default if not math.isfinite(p) else int(p)


def _arm(c: CommandContext, p: list[float]) -> int:
    return c.vehicle.arm(_int(p[0]) == 1, p[1] in FORCE_MAGIC, c.t)


def _set_mode(c: CommandContext, p: list[float]) -> int:
    mode = c.vehicle.p.from_command(_int(p[0]), _int(p[1]), _int(p[2]))
    if mode is None:
        return DENIED
    return c.vehicle.set_mode(mode, c.t)


def _frame_ok(c: CommandContext, what: str, frame: int, allowed: tuple[int, ...]) -> bool:
    """False, with a STATUSTEXT saying why, when a position comes in a frame the command cannot use."""
    if frame in allowed:
        return True
    c.vehicle.emit(M.MAV_SEVERITY_WARNING,
                   f"{what}: frame {frame} refused (use {','.join(map(str, sorted(allowed)))})")
    return False


def _point(c: CommandContext, what: str, frame: int, lat: float, lon: float, alt: float):
    """The local NED point of a global position in frame (NaN keeps the vehicle's own coordinate),
    or None, with a STATUSTEXT, if it lies beyond MAX_POSITION."""
    w = c.vehicle.row
    goal = c.telemetry.to_ned(frame, lat, lon, alt)
    point = tuple(g if math.isfinite(g) else float(w[col]) for g, col in zip(goal, (rec.X, rec.Y, rec.Z)))
    if any(abs(x) > MAX_POSITION for x in point):
        c.vehicle.emit(M.MAV_SEVERITY_WARNING, f"{what}: point beyond {MAX_POSITION / 1000:g} km refused")
        return None
    return point


def _params_point(c: CommandContext, p: list[float], what: str):
    """Params 5-7 as a local NED point, in the COMMAND_INT's frame (a COMMAND_LONG's altitude is
    AMSL, as both autopilots read it); None if the frame is refused or the point out of range."""
    frame = M.MAV_FRAME_GLOBAL if c.frame is None else c.frame
    if not _frame_ok(c, what, frame, GLOBAL_FRAMES):
        return None
    scale = 1.0 if c.frame is None else 1e-7
    return _point(c, what, frame, p[4] * scale, p[5] * scale, p[6])


def _orbit(c: CommandContext, p: list[float]) -> int:
    """DO_ORBIT (px4; MAVSDK do_orbit, QGC "orbit"): radius, speed, yaw behaviour, and the centre in
    params 5-7 (NaN: where the vehicle is), flown in Orbit (orbit.py). ArduCopter does not take it."""
    v = c.vehicle
    if v.p.name != "px4":
        return UNSUPPORTED
    if not v.armed or v.landed:
        v.emit(M.MAV_SEVERITY_WARNING, "Orbit denied: not flying")
        return TEMP_REJECTED
    centre = _params_point(c, p, "DO_ORBIT")
    if centre is None:
        return DENIED
    v.orbit.px4_command(p[0], p[1], p[2], centre)
    return v.set_mode(v.p.mode("ORBIT"), c.t)


def _takeoff(c: CommandContext, p: list[float]) -> int:
    """NAV_TAKEOFF to param 7. PX4 reads it AMSL whatever the frame (as PX4 does); ArduCopter reads
    it above home and takes a COMMAND_INT takeoff only in GLOBAL_RELATIVE_ALT(_INT). Vehicle.takeoff
    gets metres above the ground (the local origin)."""
    v = c.vehicle
    alt = p[6]
    if v.p.name == "px4":
        alt -= c.telemetry.origin.alt_m
    else:
        if c.frame is not None and not _frame_ok(c, "NAV_TAKEOFF", c.frame, ALT_ABOVE_HOME):
            return DENIED
        alt -= v.home_ned[2]
    return v.takeoff(alt if math.isfinite(alt) else None, c.t)


def _land(c: CommandContext, p: list[float]) -> int:
    """NAV_LAND lands where the vehicle is, as PX4 and ArduCopter do: its position is not used, but a
    COMMAND_INT in a local frame is refused like any other positional command (MAV_FRAME_MISSION,
    "no position", is taken: a landing is not refused for want of a frame)."""
    if c.frame is not None and not _frame_ok(c, "NAV_LAND", c.frame, GLOBAL_FRAMES + (M.MAV_FRAME_MISSION,)):
        return DENIED
    return c.vehicle.land(c.t)


def _reposition(c: CommandContext, p: list[float]) -> int:
    """DO_REPOSITION (QGC "go to location", MAVSDK goto_location, MAVProxy `guided`): fly to params
    5-7 in the command's frame; NaN keeps the current value. PX4: Hold there, p4 the yaw (deg).
    ArduCopter: a GUIDED position target (p4 ignored), refused outside GUIDED unless p2 has the
    CHANGE_MODE flag (GCS_MAVLINK_Copter::handle_command_int_do_reposition)."""
    v = c.vehicle
    target = _params_point(c, p, "DO_REPOSITION")
    if target is None:
        return DENIED
    if not v.armed or v.landed:
        return TEMP_REJECTED
    goto = v.p.mode(v.p.goto_mode)
    guided = goto.activity is Activity.OFFBOARD
    if guided and v.mode != goto and not _int(p[1]) & M.MAV_DO_REPOSITION_FLAGS_CHANGE_MODE:
        v.emit(M.MAV_SEVERITY_WARNING, f"DO_REPOSITION: not in {goto.name}, no CHANGE_MODE flag")
        return DENIED
    yaw = None if guided or not math.isfinite(p[3]) else math.remainder(math.radians(p[3]), 2 * math.pi)
    return v.goto(target, yaw, c.t)


def _set_home(c: CommandContext, p: list[float]) -> int:
    """DO_SET_HOME: p1 = 1 takes the current position, else params 5-7 in the frame (all three
    needed, as PX4). It moves the home that HOME_POSITION reports, RTL returns to and relative
    altitudes refer to; the local NED origin stays where it is, as in PX4 and ArduPilot."""
    v = c.vehicle
    if math.isfinite(p[0]) and p[0] > 0.5:
        w = v.row
        v.home_ned = (float(w[rec.X]), float(w[rec.Y]), float(w[rec.Z]))
    else:
        if not all(math.isfinite(x) for x in p[4:7]):
            v.emit(M.MAV_SEVERITY_WARNING, "DO_SET_HOME: lat, lon and alt needed")
            return DENIED
        home = _params_point(c, p, "DO_SET_HOME")
        if home is None:
            return DENIED
        v.home_ned = home
    c.followups.append(c.telemetry.build(M.MAVLINK_MSG_ID_HOME_POSITION, c.t))
    return ACCEPTED


def _mission_start(c: CommandContext, p: list[float]) -> int:
    """MISSION_START: into the mission mode and fly. PX4 (Commander) needs a valid mission and arms the
    vehicle; p1 the first item. ArduCopter sets AUTO and may then take off from the ground (it sets
    auto_armed, which a throttle stick would otherwise)."""
    v = c.vehicle
    mode = v.p.mode(v.p.mission_mode)
    refusal = v.mission.refusal()
    if refusal is not None:
        v.emit(M.MAV_SEVERITY_WARNING, f"MISSION_START rejected: {refusal}")
        return DENIED if v.p.name == "px4" else FAILED
    v.mission.start_command(p[0])
    result = v.set_mode(mode, c.t) if v.mode != mode else v.resume_mission(c.t)
    if result == ACCEPTED and v.p.name == "px4" and not v.armed:
        result = v.arm(True, False, c.t)
    return result


def _set_mission_current(c: CommandContext, p: list[float]) -> int:
    """DO_SET_MISSION_CURRENT: p1 the item to fly next."""
    ok = math.isfinite(p[0]) and c.vehicle.mission.set_current(int(p[0]))
    return ACCEPTED if ok else DENIED


def _reboot(c: CommandContext, p: list[float]) -> int:
    """PREFLIGHT_REBOOT_SHUTDOWN p1 = 1 reboots the autopilot: refused while armed, as PX4 does,
    unless the vehicle has failed (the kernel froze it): then the reboot is the way back."""
    if _int(p[0]) != 1:
        return UNSUPPORTED
    if c.vehicle.armed and c.vehicle.fleet.status(c.vehicle.i) == rec.STATUS_OK:
        return DENIED
    c.reboot_requested = True
    return ACCEPTED


def _preflight_storage(c: CommandContext, p: list[float]) -> int:
    """MAV_CMD_PREFLIGHT_STORAGE, answered as each autopilot does; parameters whose value changed
    are sent (PARAM_VALUE) after the ACK.
    PX4 (Commander::handle_command): refused while armed (TEMPORARILY_REJECTED); p1 = 0 puts the
    stored parameters in force, 1 stores those in force, 2 and 4 reset every parameter to its
    default (stored so), 3 (sensor calibration) has nothing to reset here; all ACCEPTED.
    ArduPilot (GCS_MAVLINK): only p1 = 2, which erases the storage ("All parameters reset, reboot
    board") and leaves the values in force until a reboot; anything else FAILED."""
    v, table, action = c.vehicle, c.params, _int(p[0], -1)
    if table is None:
        return UNSUPPORTED
    if v.p.name != "px4":
        if action != 2:
            return FAILED
        try:
            table.storage.erase()
        except OSError as exc:
            v.emit(M.MAV_SEVERITY_ERROR, f"Parameters not erased: {exc.strerror or exc}")
            return FAILED
        v.emit(M.MAV_SEVERITY_WARNING, "All parameters reset, reboot board")
        return ACCEPTED
    if v.armed:
        return TEMP_REJECTED
    if action == 1:
        return ACCEPTED if table.save() else FAILED
    if action == 0:
        try:
            changed = table.load(c.t)
        except ConfigError as exc:
            v.emit(M.MAV_SEVERITY_CRITICAL, f"Error loading settings: {str(exc).splitlines()[0]}")
            return FAILED
    elif action in (2, 4):
        changed = table.reset(c.t)
    elif action == 3:
        changed = []
    else:
        return UNSUPPORTED
    c.followups.extend(table.value_message(name) for name in changed)
    return ACCEPTED


def _gps_global_origin(c: CommandContext):
    """GPS_GLOBAL_ORIGIN: the local NED origin (the start home), altitude AMSL in mm. time_usec is
    when the origin was set for PX4 (vehicle_local_position.ref_timestamp: the start, 0) and the
    current time for ArduPilot (send_gps_global_origin stamps it with micros64)."""
    o = c.telemetry.origin
    stamp = 0 if c.vehicle.p.name == "px4" else c.now_us
    return M.MAVLink_gps_global_origin_message(int(round(o.lat_deg * 1e7)), int(round(o.lon_deg * 1e7)),
                                               int(round(o.alt_m * 1e3)), stamp)


# Messages sent on request only (REQUEST_MESSAGE), beyond the telemetry builders.
ON_REQUEST: dict[int, Callable[[CommandContext], Any]] = {
    M.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN: _gps_global_origin,
}


def _request_message(c: CommandContext, p: list[float]) -> int:
    msg_id = _int(p[0], -1)
    if msg_id in ON_REQUEST:
        c.followups.append(ON_REQUEST[msg_id](c))
        return ACCEPTED
    if msg_id not in c.telemetry.builders:
        return UNSUPPORTED
    c.followups.append(c.telemetry.build(msg_id, c.t))
    return ACCEPTED


def _get_home_position(c: CommandContext, p: list[float]) -> int:
    """HOME_POSITION; ArduCopter also sends GPS_GLOBAL_ORIGIN (handle_command_get_home_position)."""
    c.followups.append(c.telemetry.build(M.MAVLINK_MSG_ID_HOME_POSITION, c.t))
    if c.vehicle.p.name == "ardupilot":
        c.followups.append(_gps_global_origin(c))
    return ACCEPTED


def _calibrate(c: CommandContext, p: list[float]) -> int:
    """PREFLIGHT_CALIBRATION in the personality's way (autopilot/calibration.py); unset (NaN) is 0."""
    return c.calibration.command([_int(x) for x in p], c.t, c.vehicle.armed, c.link)


def _accelcal_vehicle_pos(c: CommandContext, p: list[float]) -> int:
    """ArduPilot's MAV_CMD_ACCELCAL_VEHICLE_POS: the station says the vehicle is in position p1."""
    return c.calibration.vehicle_position(p[0], c.t)


def _send(msg_id: int) -> Callable[[CommandContext, list[float]], int]:
    def handler(c: CommandContext, p: list[float]) -> int:
        c.followups.append(c.telemetry.build(msg_id, c.t))
        return ACCEPTED
    return handler


def _set_message_interval(c: CommandContext, p: list[float]) -> int:
    msg_id, interval = _int(p[0], -1), p[1]
    if msg_id not in c.telemetry.builders or not math.isfinite(interval) or interval < -1:
        return UNSUPPORTED if msg_id not in c.telemetry.builders else DENIED
    c.streams.set_interval(msg_id, interval, c.now_us)
    return ACCEPTED


def _get_message_interval(c: CommandContext, p: list[float]) -> int:
    msg_id = _int(p[0], -1)
    if msg_id not in c.telemetry.builders:
        return UNSUPPORTED
    c.followups.append(M.MAVLink_message_interval_message(msg_id, c.streams.interval_us.get(msg_id, -1)))
    return ACCEPTED


HANDLERS: dict[int, Callable[[CommandContext, list[float]], int]] = {
    M.MAV_CMD_COMPONENT_ARM_DISARM: _arm,
    M.MAV_CMD_DO_SET_MODE: _set_mode,
    M.MAV_CMD_NAV_TAKEOFF: _takeoff,
    M.MAV_CMD_NAV_LAND: _land,
    M.MAV_CMD_NAV_RETURN_TO_LAUNCH: lambda c, p: c.vehicle.return_to_launch(c.t),
    M.MAV_CMD_NAV_LOITER_UNLIM: lambda c, p: c.vehicle.hold(c.t),
    M.MAV_CMD_DO_REPOSITION: _reposition,
    M.MAV_CMD_DO_SET_HOME: _set_home,
    M.MAV_CMD_REQUEST_MESSAGE: _request_message,
    M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES: _send(M.MAVLINK_MSG_ID_AUTOPILOT_VERSION),
    M.MAV_CMD_GET_HOME_POSITION: _get_home_position,
    M.MAV_CMD_SET_MESSAGE_INTERVAL: _set_message_interval,
    M.MAV_CMD_GET_MESSAGE_INTERVAL: _get_message_interval,
    M.MAV_CMD_RUN_PREARM_CHECKS: lambda c, p: ACCEPTED,
    M.MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN: _reboot,
    M.MAV_CMD_PREFLIGHT_STORAGE: _preflight_storage,
    M.MAV_CMD_PREFLIGHT_CALIBRATION: _calibrate,
    M.MAV_CMD_ACCELCAL_VEHICLE_POS: _accelcal_vehicle_pos,
    M.MAV_CMD_MISSION_START: _mission_start,
    M.MAV_CMD_DO_SET_MISSION_CURRENT: _set_mission_current,
    M.MAV_CMD_DO_FENCE_ENABLE: lambda c, p: c.vehicle.geofence.do_fence_enable(p[0]),
    M.MAV_CMD_DO_ORBIT: _orbit,
}


def command_params(msg) -> list[float]:
    """The seven parameters of a COMMAND_LONG or COMMAND_INT, as floats (x, y of COMMAND_INT are
    its scaled integers)."""
    if msg.get_type() == "COMMAND_INT":
        return [msg.param1, msg.param2, msg.param3, msg.param4, float(msg.x), float(msg.y), msg.z]
    return [msg.param1, msg.param2, msg.param3, msg.param4, msg.param5, msg.param6, msg.param7]


def execute(c: CommandContext, msg) -> int:
    handler = HANDLERS.get(msg.command)
    if handler is None:
        return UNSUPPORTED
    return handler(c, command_params(msg))


def mission_item(c: CommandContext, msg) -> int:
    """A MISSION_ITEM(_INT) with current = 2 or 3 in the ardupilot personality, read as ArduCopter's
    GCS_MAVLINK::handle_mission_item does: current = 2 is a guided goto (MAVProxy
    `guided` with guided_use_reposition 0), flown as a GUIDED position target and only in GUIDED
    (ModeAuto::do_guided); current = 3 (MAVProxy `changealt`) is accepted and, as in ArduCopter 4.5,
    not acted on. Returns the MAV_MISSION_RESULT for the MISSION_ACK."""
    v = c.vehicle
    goto = v.p.mode(v.p.goto_mode)
    if msg.mission_type != M.MAV_MISSION_TYPE_MISSION:
        v.emit(M.MAV_SEVERITY_WARNING, "Guided goto: only in a mission item")
        return M.MAV_MISSION_UNSUPPORTED
    if msg.current == 3:
        v.emit(M.MAV_SEVERITY_WARNING, "changealt (current 3) ignored, as ArduCopter")
        return M.MAV_MISSION_ACCEPTED
    if msg.command != M.MAV_CMD_NAV_WAYPOINT:
        v.emit(M.MAV_SEVERITY_WARNING, "Guided goto: only NAV_WAYPOINT is flown")
        return M.MAV_MISSION_ERROR
    if not _frame_ok(c, "Guided goto", msg.frame, GLOBAL_FRAMES):
        return M.MAV_MISSION_UNSUPPORTED_FRAME
    if v.mode != goto or not v.armed or v.landed:
        v.emit(M.MAV_SEVERITY_WARNING, f"Guided goto refused: not flying in {goto.name}")
        return M.MAV_MISSION_ERROR
    scale = 1e-7 if msg.get_type() == "MISSION_ITEM_INT" else 1.0
    target = _point(c, "Guided goto", msg.frame, msg.x * scale, msg.y * scale, msg.z)
    if target is None:
        return M.MAV_MISSION_ERROR
    v.goto(target, None, c.t)
    return M.MAV_MISSION_ACCEPTED


__all__ = ["CommandContext", "execute", "command_params", "mission_item", "HANDLERS"]
