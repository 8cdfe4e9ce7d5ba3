"""The MAVLink mission protocol (https://mavlink.io/en/services/mission.html) for one vehicle, without
I/O: upload, download, clear and partial upload of the mission, fence and rally lists, on simulated
time.

`MissionProtocol.handle(msg, now)` takes one message addressed to the vehicle and returns the
messages to send back to its sender; `tick(now)` returns the re-requests and timeout answers due.
Each list has its own state machine (`Transfer`), as each autopilot has one per list type. The
behaviour is the personality's (`Rules`), read from the autopilots' sources:

- PX4 v1.15 (src/modules/mavlink/mavlink_mission.cpp, mavlink_mission.h): re-request the awaited
  item every 0.25 s (MAVLINK_MISSION_RETRY_TIMEOUT_DEFAULT) and give up after 5 s without a message
  (MAVLINK_MISSION_PROTOCOL_TIMEOUT_DEFAULT, "Operation timeout", no MISSION_ACK); requests start as
  MISSION_REQUEST and switch to MISSION_REQUEST_INT when the client sends MISSION_ITEM_INT or
  answers MAV_MISSION_UNSUPPORTED (what MAVSDK does); an item out of sequence is ignored; no partial
  upload.
- ArduCopter 4.5 (libraries/GCS_MAVLink/MissionItemProtocol*.cpp): re-request after 1 s, give up
  after 8 s with MAV_MISSION_OPERATION_CANCELLED and "Mission upload timeout"; requests are
  MISSION_REQUEST; an item out of sequence is answered MAV_MISSION_INVALID_SEQUENCE; a second
  client's upload is MAV_MISSION_DENIED; MISSION_WRITE_PARTIAL_LIST replaces a range; item 0 of the
  mission is home, downloaded as the current home.
"""

from __future__ import annotations

import math
import struct
import zlib
from collections.abc import Callable
from dataclasses import dataclass, field, replace

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from quadsitl.mavlink.mission_ids import MissionAck, MissionCount

M = mavlink
MISSION, FENCE, RALLY = M.MAV_MISSION_TYPE_MISSION, M.MAV_MISSION_TYPE_FENCE, M.MAV_MISSION_TYPE_RALLY
TYPES = (MISSION, FENCE, RALLY)
_TYPE_NAMES = {MISSION: "mission", FENCE: "fence", RALLY: "rally"}

GLOBAL_FRAMES = (M.MAV_FRAME_GLOBAL, M.MAV_FRAME_GLOBAL_RELATIVE_ALT, M.MAV_FRAME_GLOBAL_INT,
                 M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, M.MAV_FRAME_GLOBAL_TERRAIN_ALT,
                 M.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT)
# Commands whose x, y are not a latitude and longitude (ArduPilot's AP_Mission converts all others).
_XY_NOT_POSITION = (M.MAV_CMD_DO_DIGICAM_CONTROL, M.MAV_CMD_DO_DIGICAM_CONFIGURE,
                    M.MAV_CMD_NAV_ATTITUDE_TIME, M.MAV_CMD_DO_GIMBAL_MANAGER_PITCHYAW)


@dataclass(frozen=True)
class Item:
    """One stored item, as MISSION_ITEM_INT carries it (x, y in degrees·1e7 where they are a position)."""

    seq: int
    frame: int
    command: int
    current: int
    autocontinue: int
    param1: float
    param2: float
    param3: float
    param4: float
    x: int
    y: int
    z: float
    mission_type: int

    @property
    def lat_deg(self) -> float:
        return self.x * 1e-7

    @property
    def lon_deg(self) -> float:
        return self.y * 1e-7

    @property
    def params(self) -> tuple[float, float, float, float]:
        return (self.param1, self.param2, self.param3, self.param4)


def _positional(frame: int, command: int) -> bool:
    return frame != M.MAV_FRAME_MISSION and command not in _XY_NOT_POSITION


def item_from_message(msg) -> Item:
    """The Item of a MISSION_ITEM_INT, or of a legacy MISSION_ITEM (its float lat/lon scaled by 1e7)."""
    x, y = msg.x, msg.y
    if msg.get_type() == "MISSION_ITEM":
        if _positional(msg.frame, msg.command) and math.isfinite(x) and math.isfinite(y):
            x, y = round(x * 1e7), round(y * 1e7)
        else:
            x, y = (round(v) if math.isfinite(v) else 0 for v in (x, y))
    return Item(msg.seq, msg.frame, msg.command, msg.current, msg.autocontinue, msg.param1, msg.param2,
                msg.param3, msg.param4, int(x), int(y), msg.z, getattr(msg, "mission_type", MISSION))


def item_message(item: Item, target: tuple[int, int], legacy: bool, current: bool):
    """item as MISSION_ITEM_INT (or MISSION_ITEM when legacy) to target, flagged current if so."""
    fields = (item.seq, item.frame, item.command, int(current), item.autocontinue, item.param1,
              item.param2, item.param3, item.param4)
    if legacy:
        scale = 1e-7 if _positional(item.frame, item.command) else 1.0
        return M.MAVLink_mission_item_message(*target, *fields, item.x * scale, item.y * scale, item.z,
                                              item.mission_type)
    return M.MAVLink_mission_item_int_message(*target, *fields, item.x, item.y, item.z, item.mission_type)


# --- what each autopilot accepts -------------------------------------------------------------------
# PX4 (MavlinkMissionManager::parse_mavlink_mission_item): commands in a global frame (0, 3, 5, 6;
# no terrain frame) and commands in MAV_FRAME_MISSION; anything else MAV_MISSION_UNSUPPORTED, a
# frame outside both MAV_MISSION_UNSUPPORTED_FRAME.
PX4_GLOBAL_FRAMES = (M.MAV_FRAME_GLOBAL, M.MAV_FRAME_GLOBAL_RELATIVE_ALT, M.MAV_FRAME_GLOBAL_INT,
                     M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT)
PX4_GLOBAL_COMMANDS = frozenset((
    M.MAV_CMD_NAV_WAYPOINT, M.MAV_CMD_NAV_LOITER_UNLIM, M.MAV_CMD_NAV_LOITER_TIME, M.MAV_CMD_NAV_LAND,
    M.MAV_CMD_NAV_TAKEOFF, M.MAV_CMD_NAV_LOITER_TO_ALT, M.MAV_CMD_NAV_ROI, M.MAV_CMD_DO_SET_ROI,
    M.MAV_CMD_DO_SET_ROI_LOCATION, M.MAV_CMD_NAV_VTOL_TAKEOFF, M.MAV_CMD_NAV_VTOL_LAND,
    M.MAV_CMD_CONDITION_GATE, M.MAV_CMD_NAV_FENCE_RETURN_POINT, M.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION,
    M.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION, M.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION,
    M.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION, M.MAV_CMD_NAV_RALLY_POINT,
))
PX4_MISSION_FRAME_COMMANDS = frozenset((
    M.MAV_CMD_DO_JUMP, M.MAV_CMD_NAV_ROI, M.MAV_CMD_DO_SET_ROI, M.MAV_CMD_DO_WINCH, M.MAV_CMD_DO_GRIPPER,
    M.MAV_CMD_DO_CHANGE_SPEED, M.MAV_CMD_DO_SET_HOME, M.MAV_CMD_DO_LAND_START, M.MAV_CMD_DO_TRIGGER_CONTROL,
    M.MAV_CMD_DO_DIGICAM_CONTROL, M.MAV_CMD_DO_MOUNT_CONFIGURE, M.MAV_CMD_DO_MOUNT_CONTROL,
    M.MAV_CMD_DO_GIMBAL_MANAGER_PITCHYAW, M.MAV_CMD_SET_CAMERA_FOCUS, M.MAV_CMD_DO_GIMBAL_MANAGER_CONFIGURE,
    M.MAV_CMD_IMAGE_START_CAPTURE, M.MAV_CMD_IMAGE_STOP_CAPTURE, M.MAV_CMD_VIDEO_START_CAPTURE,
    M.MAV_CMD_VIDEO_STOP_CAPTURE, M.MAV_CMD_DO_CONTROL_VIDEO, M.MAV_CMD_DO_SET_CAM_TRIGG_DIST,
    M.MAV_CMD_OBLIQUE_SURVEY, M.MAV_CMD_DO_SET_CAM_TRIGG_INTERVAL, M.MAV_CMD_SET_CAMERA_MODE,
    M.MAV_CMD_SET_CAMERA_SOURCE, M.MAV_CMD_DO_VTOL_TRANSITION, M.MAV_CMD_NAV_DELAY,
    M.MAV_CMD_NAV_RETURN_TO_LAUNCH, M.MAV_CMD_DO_SET_ROI_WPNEXT_OFFSET, M.MAV_CMD_DO_SET_ROI_NONE,
    M.MAV_CMD_CONDITION_DELAY, M.MAV_CMD_CONDITION_DISTANCE, M.MAV_CMD_DO_SET_ACTUATOR,
))
_FENCE_COMMANDS = frozenset((M.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION, M.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION,
                             M.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION, M.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION,
                             M.MAV_CMD_NAV_FENCE_RETURN_POINT))
_NOT_IN_A_MISSION = _FENCE_COMMANDS | {M.MAV_CMD_NAV_RALLY_POINT}


def px4_check(item: Item) -> int:
    """PX4's verdict on one uploaded item (a MAV_MISSION_RESULT)."""
    if item.frame in PX4_GLOBAL_FRAMES:
        if item.command not in PX4_GLOBAL_COMMANDS:
            return M.MAV_MISSION_UNSUPPORTED
        if item.command in (M.MAV_CMD_NAV_ROI, M.MAV_CMD_DO_SET_ROI) \
                and int(item.param1) not in (M.MAV_ROI_LOCATION, M.MAV_ROI_NONE):
            return M.MAV_MISSION_INVALID_PARAM1
    elif item.frame == M.MAV_FRAME_MISSION:
        if item.command not in PX4_MISSION_FRAME_COMMANDS:
            return M.MAV_MISSION_UNSUPPORTED
    else:
        return M.MAV_MISSION_UNSUPPORTED_FRAME
    if item.mission_type == MISSION and item.command in _NOT_IN_A_MISSION:
        return M.MAV_MISSION_ERROR  # a fence or rally item in a mission: PX4's hardening check
    return M.MAV_MISSION_ACCEPTED


# ArduCopter (AP_Mission::mavlink_int_to_mission_cmd): the commands it can store; those with a
# location (stored_in_location) need a global frame or MAV_FRAME_MISSION (read as AMSL) and a valid
# latitude, longitude and altitude.
ARDUPILOT_COMMANDS = frozenset((
    M.MAV_CMD_NAV_WAYPOINT, M.MAV_CMD_NAV_LOITER_UNLIM, M.MAV_CMD_NAV_LOITER_TURNS, M.MAV_CMD_NAV_LOITER_TIME,
    M.MAV_CMD_NAV_RETURN_TO_LAUNCH, M.MAV_CMD_NAV_LAND, M.MAV_CMD_NAV_TAKEOFF,
    M.MAV_CMD_NAV_CONTINUE_AND_CHANGE_ALT, M.MAV_CMD_NAV_LOITER_TO_ALT, M.MAV_CMD_NAV_SPLINE_WAYPOINT,
    M.MAV_CMD_NAV_GUIDED_ENABLE, M.MAV_CMD_NAV_DELAY, M.MAV_CMD_CONDITION_DELAY, M.MAV_CMD_CONDITION_DISTANCE,
    M.MAV_CMD_CONDITION_YAW, M.MAV_CMD_DO_JUMP, M.MAV_CMD_DO_CHANGE_SPEED, M.MAV_CMD_DO_SET_HOME,
    M.MAV_CMD_DO_SET_RELAY, M.MAV_CMD_DO_REPEAT_RELAY, M.MAV_CMD_DO_SET_SERVO, M.MAV_CMD_DO_REPEAT_SERVO,
    M.MAV_CMD_DO_LAND_START, M.MAV_CMD_DO_GO_AROUND, M.MAV_CMD_DO_SET_ROI, M.MAV_CMD_DO_DIGICAM_CONFIGURE,
    M.MAV_CMD_DO_DIGICAM_CONTROL, M.MAV_CMD_DO_MOUNT_CONTROL, M.MAV_CMD_DO_SET_CAM_TRIGG_DIST,
    M.MAV_CMD_DO_FENCE_ENABLE, M.MAV_CMD_DO_AUX_FUNCTION, M.MAV_CMD_DO_PARACHUTE, M.MAV_CMD_DO_INVERTED_FLIGHT,
    M.MAV_CMD_DO_GRIPPER, M.MAV_CMD_DO_GUIDED_LIMITS, M.MAV_CMD_DO_AUTOTUNE_ENABLE, M.MAV_CMD_NAV_ALTITUDE_WAIT,
    M.MAV_CMD_NAV_VTOL_TAKEOFF, M.MAV_CMD_NAV_VTOL_LAND, M.MAV_CMD_DO_VTOL_TRANSITION, M.MAV_CMD_DO_SET_REVERSE,
    M.MAV_CMD_DO_ENGINE_CONTROL, M.MAV_CMD_NAV_PAYLOAD_PLACE, M.MAV_CMD_NAV_SET_YAW_SPEED, M.MAV_CMD_DO_WINCH,
    M.MAV_CMD_DO_SET_RESUME_REPEAT_DIST, M.MAV_CMD_DO_SPRAYER, M.MAV_CMD_DO_SEND_SCRIPT_MESSAGE,
    M.MAV_CMD_NAV_SCRIPT_TIME, M.MAV_CMD_NAV_ATTITUDE_TIME, M.MAV_CMD_DO_PAUSE_CONTINUE,
    M.MAV_CMD_DO_GIMBAL_MANAGER_PITCHYAW,
))
ARDUPILOT_LOCATION_COMMANDS = frozenset((
    M.MAV_CMD_NAV_WAYPOINT, M.MAV_CMD_NAV_LOITER_UNLIM, M.MAV_CMD_NAV_LOITER_TURNS, M.MAV_CMD_NAV_LOITER_TIME,
    M.MAV_CMD_NAV_LAND, M.MAV_CMD_NAV_TAKEOFF, M.MAV_CMD_NAV_CONTINUE_AND_CHANGE_ALT,
    M.MAV_CMD_NAV_LOITER_TO_ALT, M.MAV_CMD_NAV_SPLINE_WAYPOINT, M.MAV_CMD_NAV_GUIDED_ENABLE,
    M.MAV_CMD_DO_SET_HOME, M.MAV_CMD_DO_LAND_START, M.MAV_CMD_DO_GO_AROUND, M.MAV_CMD_DO_SET_ROI,
    M.MAV_CMD_NAV_VTOL_TAKEOFF, M.MAV_CMD_NAV_VTOL_LAND, M.MAV_CMD_NAV_PAYLOAD_PLACE,
))
_ARDUPILOT_LOCATION_FRAMES = (M.MAV_FRAME_MISSION,) + GLOBAL_FRAMES
LOCATION_ALT_MAX_M = 83000.0  # ArduPilot's Location limit


def ardupilot_check(item: Item) -> int:
    """ArduCopter's verdict on one uploaded item (a MAV_MISSION_RESULT)."""
    if item.mission_type == FENCE:
        if item.command not in _FENCE_COMMANDS:
            return M.MAV_MISSION_UNSUPPORTED
        return M.MAV_MISSION_ACCEPTED if item.frame in GLOBAL_FRAMES else M.MAV_MISSION_UNSUPPORTED_FRAME
    if item.mission_type == RALLY:
        if item.command != M.MAV_CMD_NAV_RALLY_POINT:
            return M.MAV_MISSION_UNSUPPORTED
        return M.MAV_MISSION_ACCEPTED if item.frame in GLOBAL_FRAMES else M.MAV_MISSION_UNSUPPORTED_FRAME
    if item.command not in ARDUPILOT_COMMANDS:
        return M.MAV_MISSION_UNSUPPORTED
    if item.command in ARDUPILOT_LOCATION_COMMANDS:
        if abs(item.x) > 900_000_000:
            return M.MAV_MISSION_INVALID_PARAM5_X
        if abs(item.y) > 1_800_000_000:
            return M.MAV_MISSION_INVALID_PARAM6_Y
        if not math.isfinite(item.z) or abs(item.z) >= LOCATION_ALT_MAX_M:
            return M.MAV_MISSION_INVALID_PARAM7
        if item.frame not in _ARDUPILOT_LOCATION_FRAMES:
            return M.MAV_MISSION_UNSUPPORTED_FRAME
    return M.MAV_MISSION_ACCEPTED


@dataclass(frozen=True)
class Rules:
    """How one autopilot runs the protocol."""

    retry_s: float  # re-request the awaited item after this long without it
    timeout_s: float  # give up an upload (or a PX4 download) after this long without a message
    max_items: dict[int, int]  # per list type
    check: Callable[[Item], int]
    partial_upload: bool  # MISSION_WRITE_PARTIAL_LIST
    home_is_item_0: bool  # ArduPilot: mission item 0 is home
    legacy_requests: bool  # True: always MISSION_REQUEST (ArduPilot); False: PX4's int mode switch
    plan_ids: tuple[int, ...]  # the list types whose plan id (opaque_id) is reported; the others 0
    px4_style: bool  # PX4's MavlinkMissionManager: a download is a tracked transfer (SENDLIST), an
    #                  item out of sequence is ignored, a busy upload is MAV_MISSION_ERROR, a timeout
    #                  ends in a STATUSTEXT alone; ArduPilot answers each download request alone


PX4_RULES = Rules(retry_s=0.25, timeout_s=5.0, max_items={MISSION: 500, FENCE: 64, RALLY: 32},
                  check=px4_check, partial_upload=False, home_is_item_0=False, legacy_requests=False,
                  plan_ids=TYPES, px4_style=True)
# ArduPilot's limits depend on its storage; these are quadsitl's.
ARDUPILOT_RULES = Rules(retry_s=1.0, timeout_s=8.0, max_items={MISSION: 700, FENCE: 84, RALLY: 20},
                        check=ardupilot_check, partial_upload=True, home_is_item_0=True,
                        legacy_requests=True, plan_ids=(MISSION,), px4_style=False)
RULES = {"px4": PX4_RULES, "ardupilot": ARDUPILOT_RULES}

IDLE, UPLOAD, DOWNLOAD = "idle", "upload", "download"
_CRC_ITEM = struct.Struct("<BHB4fiif")


def plan_id(items: list[Item], nonzero: bool) -> int:
    """A list's opaque_id: the CRC-32 of its items' content, item after item, as PX4's
    MavlinkMissionManager::crc32_for_mission_item chains it (frame, command, autocontinue, the
    seven parameters; 0 for an empty list). nonzero: ArduPilot's 0 is sent as 0xFFFFFFFF (0 in an
    extension field means "not supported")."""
    crc = 0
    for it in items:
        crc = zlib.crc32(_CRC_ITEM.pack(it.frame, it.command, it.autocontinue, *it.params, it.x, it.y, it.z), crc)
    return crc or (0xFFFFFFFF if nonzero and items else 0)


@dataclass
class Reply:
    """A message for the protocol's partner (the sender of what it answers), or a STATUSTEXT."""

    msg: object
    text: tuple[int, str] | None = None  # (severity, text): a STATUSTEXT instead of msg


@dataclass
class Transfer:
    """The state of one list type's transfer."""

    state: str = IDLE
    partner: tuple[int, int] = (0, 0)
    expected: int = 0  # next seq to request (upload) or to be requested (download)
    last: int = -1  # last seq of the range uploaded
    buffer: dict[int, Item] = field(default_factory=dict)
    partial: bool = False
    count: int = 0  # items being downloaded
    last_recv: float = 0.0
    last_sent: float = 0.0
    done_seq: int = -1  # PX4: seq after the last upload's final item (repeat of the final item → ACK)


class MissionProtocol:
    """The mission, fence and rally lists of one vehicle and the transfers that change them.

    `home_item()` gives ArduPilot's item 0 (the current home) on download; `changed(type)` is
    called after a list changed (the mission executor restarts from the first item)."""

    def __init__(self, personality: str, sysid: int, home_item: Callable[[], Item],
                 changed: Callable[[int], None] = lambda t: None) -> None:
        self.rules = RULES[personality]
        self.sysid = sysid
        self.home_item = home_item
        self.changed = changed
        self.lists: dict[int, list[Item]] = {t: [] for t in TYPES}
        self.transfers = {t: Transfer() for t in TYPES}
        self.int_mode = False  # PX4: MISSION_REQUEST_INT (True) or MISSION_REQUEST; per link in PX4
        self.current = 0  # the current mission item (MISSION_CURRENT.seq), set by the executor
        self.rejected = 0  # uploads and requests answered with an error (counted, reported)
        self.ids = {t: 0 for t in TYPES}  # each list's plan id (opaque_id), 0 where not reported

    # --- the stored lists ------------------------------------------------------------------
    def items(self, mission_type: int = MISSION) -> list[Item]:
        """The items as a download gives them (ArduPilot's item 0 is the current home)."""
        found = self.lists[mission_type]
        if self.rules.home_is_item_0 and mission_type == MISSION:
            return [self.home_item()] + found[1:]
        return found

    def count(self, mission_type: int = MISSION) -> int:
        n = len(self.lists[mission_type])
        if self.rules.home_is_item_0 and mission_type == MISSION:
            return max(n, 1)  # home is always there
        return n

    def _store(self, mission_type: int, items: list[Item]) -> None:
        self.lists[mission_type] = items
        if mission_type in self.rules.plan_ids:
            self.ids[mission_type] = plan_id(items, not self.rules.px4_style)
        self.changed(mission_type)

    # --- messages ----------------------------------------------------------------------------
    def handle(self, msg, now: float) -> list[Reply]:
        kind = msg.get_type()
        mtype = getattr(msg, "mission_type", MISSION)
        if kind == "MISSION_CLEAR_ALL" and mtype == M.MAV_MISSION_TYPE_ALL:
            return self._on_mission_clear_all(msg, mtype, self.transfers[MISSION], now)
        if mtype not in TYPES:
            return self._error(msg, M.MAV_MISSION_UNSUPPORTED, MISSION, f"Mission type {mtype} unknown")
        handler = getattr(self, "_on_" + kind.lower(), None)
        if handler is None:
            return []
        return handler(msg, mtype, self.transfers[mtype], now)

    def tick(self, now: float) -> list[Reply]:
        """Re-requests and timeouts due at now, for every list."""
        out: list[Reply] = []
        for mtype, tr in self.transfers.items():
            if tr.state == IDLE:
                continue
            if now - tr.last_recv >= self.rules.timeout_s - 1e-9:
                out += self._timed_out(mtype, tr)
            elif tr.state == UPLOAD and now - tr.last_sent >= self.rules.retry_s - 1e-9:
                tr.last_sent = now
                out.append(Reply(self._request(tr, mtype)))
        return out

    def _timed_out(self, mtype: int, tr: Transfer) -> list[Reply]:
        partner, state = tr.partner, tr.state
        tr.state = IDLE
        tr.buffer = {}
        if self.rules.px4_style:  # PX4: a message and no ACK, for uploads and downloads
            return [self._text(M.MAV_SEVERITY_CRITICAL, "Operation timeout")]
        if state == UPLOAD:
            return [self._text(M.MAV_SEVERITY_WARNING, "Mission upload timeout"),
                    Reply(self._ack(partner, M.MAV_MISSION_OPERATION_CANCELLED, mtype))]
        return []

    @staticmethod
    def _text(severity: int, text: str) -> Reply:
        return Reply(None, (severity, text))

    @staticmethod
    def _ack(to: tuple[int, int], result: int, mtype: int, opaque_id: int = 0):
        return MissionAck(to[0], to[1], result, mtype, opaque_id)

    @staticmethod
    def _source(msg) -> tuple[int, int]:
        return (msg.get_srcSystem(), msg.get_srcComponent())

    def _error(self, msg, result: int, mtype: int, text: str | None = None) -> list[Reply]:
        """An error MISSION_ACK to msg's sender (with a STATUSTEXT saying why, if text)."""
        self.rejected += 1
        out = [self._text(M.MAV_SEVERITY_WARNING, text)] if text else []
        return out + [Reply(self._ack(self._source(msg), result, mtype))]

    def _request(self, tr: Transfer, mtype: int):
        use_int = not self.rules.legacy_requests and self.int_mode
        cls = M.MAVLink_mission_request_int_message if use_int else M.MAVLink_mission_request_message
        return cls(*tr.partner, tr.expected, mtype)

    def _start_upload(self, msg, mtype: int, tr: Transfer, first: int, last: int, partial: bool,
                      now: float) -> list[Reply]:
        tr.state, tr.partner = UPLOAD, self._source(msg)
        tr.expected, tr.last, tr.partial, tr.buffer = first, last, partial, {}
        tr.last_recv = tr.last_sent = now
        return [Reply(self._request(tr, mtype))]

    # --- upload --------------------------------------------------------------------------------
    def _on_mission_count(self, msg, mtype: int, tr: Transfer, now: float) -> list[Reply]:
        src = self._source(msg)
        if tr.state == DOWNLOAD and self.rules.px4_style:
            return self._error(msg, M.MAV_MISSION_ERROR, mtype, "IGN MISSION_COUNT: Busy")
        if tr.state == UPLOAD:
            if src != tr.partner:
                result = M.MAV_MISSION_ERROR if self.rules.px4_style else M.MAV_MISSION_DENIED
                return self._error(msg, result, mtype, "Mission upload busy: another client is uploading")
            if self.rules.px4_style:  # PX4: a repeated count restarts only before item 0
                if tr.expected != 0:
                    tr.state = IDLE
                    return self._error(msg, M.MAV_MISSION_ERROR, mtype, "WPM: REJ. CMD: Busy")
                tr.last_recv = tr.last_sent = now
                return [Reply(self._request(tr, mtype))]
        if msg.count > self.rules.max_items[mtype]:
            return self._error(msg, M.MAV_MISSION_NO_SPACE, mtype,
                               f"Only {self.rules.max_items[mtype]} items are supported")
        if msg.count == 0:
            tr.state = IDLE
            self._store(mtype, [])
            return self._complete(src, mtype)
        return self._start_upload(msg, mtype, tr, 0, msg.count - 1, False, now)

    def _on_mission_write_partial_list(self, msg, mtype: int, tr: Transfer, now: float) -> list[Reply]:
        if not self.rules.partial_upload:
            return self._error(msg, M.MAV_MISSION_UNSUPPORTED, mtype, "Partial mission upload not supported")
        n = len(self.lists[mtype])
        if msg.start_index > n or msg.end_index > n or msg.end_index < msg.start_index or msg.start_index < 0:
            return self._error(msg, M.MAV_MISSION_ERROR, mtype, "Flight plan update rejected")
        if tr.state == UPLOAD and self._source(msg) != tr.partner:
            return self._error(msg, M.MAV_MISSION_DENIED, mtype)
        return self._start_upload(msg, mtype, tr, msg.start_index, msg.end_index, True, now)

    def _on_mission_item(self, msg, mtype: int, tr: Transfer, now: float) -> list[Reply]:
        if msg.get_type() == "MISSION_ITEM_INT":
            self.int_mode = True
        elif not self.rules.legacy_requests:
            self.int_mode = False
        src = self._source(msg)
        if tr.state != UPLOAD:
            if self.rules.px4_style and src == tr.partner and msg.seq + 1 == tr.done_seq:
                return [Reply(self._ack(src, M.MAV_MISSION_ACCEPTED, mtype, self.ids[mtype]))]  # final ACK lost
            return self._error(msg, M.MAV_MISSION_ERROR, mtype, "IGN MISSION_ITEM: No transfer")
        if src != tr.partner:
            return self._error(msg, M.MAV_MISSION_DENIED, mtype, "REJ. MIS ITEM: partner id mismatch")
        tr.last_recv = now
        if msg.seq != tr.expected:
            if self.rules.px4_style:
                return []  # PX4 ignores an item out of sequence and requests the right one again
            return self._error(msg, M.MAV_MISSION_INVALID_SEQUENCE, mtype)
        item = item_from_message(msg)
        result = self._check(item, tr)
        if result != M.MAV_MISSION_ACCEPTED:
            tr.state = IDLE
            tr.buffer = {}
            name = mavlink.enums["MAV_MISSION_RESULT"][result].name.replace("MAV_MISSION_", "")
            return self._error(msg, result, mtype, f"Mission item {msg.seq} refused: {name}")
        tr.buffer[item.seq] = item
        if item.seq < tr.last:
            tr.expected = item.seq + 1
            tr.last_sent = now
            return [Reply(self._request(tr, mtype))]
        return self._finish(mtype, tr)

    _on_mission_item_int = _on_mission_item

    def _check(self, item: Item, tr: Transfer) -> int:
        result = self.rules.check(item)
        if result != M.MAV_MISSION_ACCEPTED or item.command != M.MAV_CMD_DO_JUMP \
                or not self.rules.home_is_item_0:
            return result
        # ArduPilot (MissionItemProtocol_Waypoints): a jump to item 0 (home) or beyond the upload is an error
        target = int(item.param1) if math.isfinite(item.param1) else 0
        known = max(len(self.lists[MISSION]) if tr.partial else 0, tr.last + 1)
        return M.MAV_MISSION_ERROR if target == 0 or target >= known else result

    def _finish(self, mtype: int, tr: Transfer) -> list[Reply]:
        tr.state = IDLE
        if tr.partial:
            items = list(self.lists[mtype])
            for seq, item in tr.buffer.items():
                if seq < len(items):
                    items[seq] = item
                else:
                    items.append(item)
        else:
            items = [tr.buffer[s] for s in range(tr.last + 1)]
        tr.buffer = {}
        tr.done_seq = tr.last + 1
        self._store(mtype, items)
        return self._complete(tr.partner, mtype)

    def _complete(self, to: tuple[int, int], mtype: int) -> list[Reply]:
        out = []
        if self.rules.home_is_item_0 and mtype == MISSION:
            out.append(self._text(M.MAV_SEVERITY_INFO, "Flight plan received"))
        return out + [Reply(self._ack(to, M.MAV_MISSION_ACCEPTED, mtype, self.ids[mtype]))]

    def _on_mission_ack(self, msg, mtype: int, tr: Transfer, now: float) -> list[Reply]:
        if self._source(msg) != tr.partner:
            return []
        if tr.state == DOWNLOAD:
            tr.state = IDLE  # the client's ACK ends the download, whatever its result
        elif tr.state == UPLOAD and not self.rules.legacy_requests:
            if msg.type == M.MAV_MISSION_UNSUPPORTED:  # PX4: the client wants the other request type
                self.int_mode = not self.int_mode
                tr.last_sent = now
                return [Reply(self._request(tr, mtype))]
            if msg.type == M.MAV_MISSION_OPERATION_CANCELLED:
                tr.state = IDLE
        return []

    # --- download --------------------------------------------------------------------------------
    def _on_mission_request_list(self, msg, mtype: int, tr: Transfer, now: float) -> list[Reply]:
        src = self._source(msg)
        if tr.state == UPLOAD:
            if self.rules.px4_style:
                return [self._text(M.MAV_SEVERITY_INFO, "Mission download request ignored, already active")]
            return self._error(msg, M.MAV_MISSION_DENIED, mtype)
        count = self.count(mtype)
        if self.rules.px4_style:
            tr.state, tr.partner, tr.expected, tr.count = DOWNLOAD, src, 0, count
            tr.last_recv = now
            if count == 0:
                tr.state = IDLE
        return [Reply(MissionCount(*src, count, mtype, self.ids[mtype]))]

    def _on_mission_request(self, msg, mtype: int, tr: Transfer, now: float) -> list[Reply]:
        legacy = msg.get_type() == "MISSION_REQUEST"
        src = self._source(msg)
        if not self.rules.px4_style:
            return self._answer_request(msg, mtype, legacy, tr)
        self.int_mode = not legacy
        if tr.state != DOWNLOAD or src != tr.partner:
            return []  # PX4 ignores requests outside a download (buggy OSDs send them)
        tr.last_recv = now
        if msg.seq == tr.expected and tr.expected < tr.count:
            tr.expected += 1
        elif msg.seq != tr.expected - 1:
            tr.state = IDLE
            return self._error(msg, M.MAV_MISSION_ERROR, mtype, "WPM: REJ. CMD: Req. WP was unexpected")
        return self._answer_request(msg, mtype, legacy, tr)

    _on_mission_request_int = _on_mission_request

    def _answer_request(self, msg, mtype: int, legacy: bool, tr: Transfer) -> list[Reply]:
        src = self._source(msg)
        if tr.state == UPLOAD:
            return self._error(msg, M.MAV_MISSION_DENIED, mtype)
        items = self.items(mtype)
        if msg.seq >= len(items):
            out = [] if self.rules.px4_style else \
                [Reply(MissionCount(*src, len(items), mtype, self.ids[mtype]))]
            tr.state = IDLE
            return out + self._error(msg, M.MAV_MISSION_ERROR, mtype)
        item = replace(items[msg.seq], seq=msg.seq)
        current = mtype == MISSION and msg.seq == self.current
        return [Reply(item_message(item, src, legacy, current))]

    # --- clear and current -------------------------------------------------------------------------
    def _on_mission_clear_all(self, msg, mtype: int, tr: Transfer, now: float) -> list[Reply]:
        types = TYPES if mtype == M.MAV_MISSION_TYPE_ALL else (mtype,)
        if any(self.transfers[t].state != IDLE for t in types):
            if self.rules.px4_style:
                return [self._text(M.MAV_SEVERITY_WARNING, "WPM: IGN CLEAR CMD: Busy")]
            return self._error(msg, M.MAV_MISSION_ERROR, mtype)
        for t in types:
            self._store(t, [])
        return [Reply(self._ack(self._source(msg), M.MAV_MISSION_ACCEPTED, mtype))]


__all__ = ["MissionProtocol", "Item", "Reply", "RULES", "item_from_message", "item_message",
           "px4_check", "ardupilot_check", "MISSION", "FENCE", "RALLY"]
