"""COMMAND_LONG / COMMAND_INT: every command gets a COMMAND_ACK, unknown ones MAV_RESULT_UNSUPPORTED.

Each handler takes the command's seven parameters (unused ones may be NaN: MAVSDK sends NaN for
every parameter it does not set) and returns the result plus the message ids to send after the ACK
(e.g. AUTOPILOT_VERSION after REQUEST_MESSAGE(148)).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from quadsitl.core import record as rec
from quadsitl.sitl import setpoints as sp
from quadsitl.sitl.setpoints import MAX_POSITION
from quadsitl.sitl.telemetry import Streams, Telemetry
from quadsitl.sitl.vehicle import ACCEPTED, DENIED, FORCE_MAGIC, TEMP_REJECTED, Vehicle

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
    scaled_latlon: bool = False  # COMMAND_INT: params 5, 6 are degrees · 1e7
    reboot_requested: bool = False  # done by the simulator after the ACK has gone out
    followups: list = field(default_factory=list)  # messages to send after the ACK


def _int(p: float, default: int = 0) -> int:
    return default if not math.isfinite(p) else int(p)


def _arm(c: CommandContext, p: list[float]) -> int:
    return c.vehicle.arm(_int(p[0]) == 1, p[1] in FORCE_MAGIC, c.t)


def _set_mode(c: CommandContext, p: list[float]) -> int:
    mode = c.vehicle.p.from_command(_int(p[0]), _int(p[1]), _int(p[2]))
    if mode is None:
        return DENIED
    return c.vehicle.set_mode(mode, c.t)


def _takeoff(c: CommandContext, p: list[float]) -> int:
    v = c.vehicle
    alt = p[6]
    if math.isfinite(alt) and v.p.name == "px4":
        alt -= c.telemetry.home.alt_m  # PX4: param 7 is AMSL
    return v.takeoff(alt if math.isfinite(alt) else None, c.t)


def _reposition(c: CommandContext, p: list[float]) -> int:
    """DO_REPOSITION (QGC "go to location", MAVSDK goto_location): hold at lat/lon/alt AMSL, in Hold.
    Unset (NaN) fields keep the current value."""
    v = c.vehicle
    if not v.armed or v.landed:
        return TEMP_REJECTED
    scale = 1e-7 if c.scaled_latlon else 1.0
    w = v.row
    north, east, down = c.telemetry.home.ned(
        p[4] * scale if math.isfinite(p[4]) else math.nan, p[5] * scale if math.isfinite(p[5]) else math.nan,
        p[6] if math.isfinite(p[6]) else math.nan)
    target = (north if math.isfinite(north) else float(w[rec.X]), east if math.isfinite(east) else float(w[rec.Y]),
              down if math.isfinite(down) else float(w[rec.Z]))
    if any(abs(x) > MAX_POSITION for x in target):
        return DENIED
    result = v.hold(c.t)
    if result == ACCEPTED:
        yaw = p[3] if math.isfinite(p[3]) else None
        sp.hold_here(w, *target, psi=yaw)
    return result


def _reboot(c: CommandContext, p: list[float]) -> int:
    """PREFLIGHT_REBOOT_SHUTDOWN p1 = 1 reboots the autopilot: refused while armed, as PX4 does,
    unless the vehicle has failed (the kernel froze it): then the reboot is the way back."""
    if _int(p[0]) != 1:
        return UNSUPPORTED
    if c.vehicle.armed and c.vehicle.fleet.status(c.vehicle.i) == rec.STATUS_OK:
        return DENIED
    c.reboot_requested = True
    return ACCEPTED


def _request_message(c: CommandContext, p: list[float]) -> int:
    msg_id = _int(p[0], -1)
    if msg_id not in c.telemetry.builders:
        return UNSUPPORTED
    c.followups.append(c.telemetry.build(msg_id, c.t))
    return ACCEPTED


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
    M.MAV_CMD_NAV_LAND: lambda c, p: c.vehicle.land(c.t),
    M.MAV_CMD_NAV_RETURN_TO_LAUNCH: lambda c, p: c.vehicle.return_to_launch(c.t),
    M.MAV_CMD_NAV_LOITER_UNLIM: lambda c, p: c.vehicle.hold(c.t),
    M.MAV_CMD_DO_REPOSITION: _reposition,
    M.MAV_CMD_REQUEST_MESSAGE: _request_message,
    M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES: _send(M.MAVLINK_MSG_ID_AUTOPILOT_VERSION),
    M.MAV_CMD_GET_HOME_POSITION: _send(M.MAVLINK_MSG_ID_HOME_POSITION),
    M.MAV_CMD_SET_MESSAGE_INTERVAL: _set_message_interval,
    M.MAV_CMD_GET_MESSAGE_INTERVAL: _get_message_interval,
    M.MAV_CMD_RUN_PREARM_CHECKS: lambda c, p: ACCEPTED,
    M.MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN: _reboot,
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


__all__ = ["CommandContext", "execute", "command_params", "HANDLERS"]
