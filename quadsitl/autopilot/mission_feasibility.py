"""PX4's mission feasibility checks for a multicopter (PX4 v1.15 navigator,
MissionFeasibility/FeasibilityChecker.cpp and mission_feasibility_checker.cpp), without I/O.

PX4 accepts the upload (MISSION_ACK ACCEPTED) and then checks the stored mission: each failed check
says why in a STATUSTEXT (CRITICAL), and a mission that fails one is not flown (AUTO_MISSION and
MISSION_START are refused). The checks, in PX4's order for each item:

- the command is one PX4 flies (the upload already refused the others);
- item 1 is not a NAV_LAND while the vehicle is landed ("Mission rejected: starts with landing");
- two consecutive items with a position no more than MIS_DIST_WPS apart;
- the first item with a position within MIS_DIST_1WP of home;
- a NAV_TAKEOFF above home, and before every item with a position;
- at the end, MIS_TKO_LAND_REQ (1 a takeoff, 2 a landing, 3 both, 4 both or neither);
- then every item with a position inside the geofence ("Geofence violation for waypoint N").
"""

from __future__ import annotations

import math
from collections.abc import Callable

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from quadsitl.autopilot.mission_protocol import Item

M = mavlink
# MissionBlock::item_contains_position
HAS_POSITION = frozenset((
    M.MAV_CMD_NAV_WAYPOINT, M.MAV_CMD_NAV_LOITER_UNLIM, M.MAV_CMD_NAV_LOITER_TIME, M.MAV_CMD_NAV_LAND,
    M.MAV_CMD_NAV_TAKEOFF, M.MAV_CMD_NAV_LOITER_TO_ALT, M.MAV_CMD_NAV_VTOL_TAKEOFF, M.MAV_CMD_NAV_VTOL_LAND,
    M.MAV_CMD_CONDITION_GATE,
))
# checkTakeoff's list of items that do not count as "an item with a position" before a takeoff
_BEFORE_TAKEOFF_OK = frozenset((
    M.MAV_CMD_NAV_DELAY, M.MAV_CMD_CONDITION_DELAY, M.MAV_CMD_DO_JUMP, M.MAV_CMD_DO_CHANGE_SPEED,
    M.MAV_CMD_DO_SET_HOME, M.MAV_CMD_DO_SET_SERVO, M.MAV_CMD_DO_LAND_START, M.MAV_CMD_DO_TRIGGER_CONTROL,
    M.MAV_CMD_DO_DIGICAM_CONTROL, M.MAV_CMD_IMAGE_START_CAPTURE, M.MAV_CMD_IMAGE_STOP_CAPTURE,
    M.MAV_CMD_VIDEO_START_CAPTURE, M.MAV_CMD_VIDEO_STOP_CAPTURE, M.MAV_CMD_DO_CONTROL_VIDEO,
    M.MAV_CMD_DO_MOUNT_CONFIGURE, M.MAV_CMD_DO_MOUNT_CONTROL, M.MAV_CMD_DO_GIMBAL_MANAGER_PITCHYAW,
    M.MAV_CMD_DO_GIMBAL_MANAGER_CONFIGURE, M.MAV_CMD_DO_SET_ROI, M.MAV_CMD_DO_SET_ROI_LOCATION,
    M.MAV_CMD_DO_SET_ROI_WPNEXT_OFFSET, M.MAV_CMD_DO_SET_ROI_NONE, M.MAV_CMD_DO_SET_CAM_TRIGG_DIST,
    M.MAV_CMD_OBLIQUE_SURVEY, M.MAV_CMD_DO_SET_CAM_TRIGG_INTERVAL, M.MAV_CMD_SET_CAMERA_MODE,
    M.MAV_CMD_SET_CAMERA_ZOOM, M.MAV_CMD_SET_CAMERA_FOCUS, M.MAV_CMD_DO_VTOL_TRANSITION,
))
_TAKEOFFS = (M.MAV_CMD_NAV_TAKEOFF, M.MAV_CMD_NAV_VTOL_TAKEOFF)
_LAND_REQUIRED = {1: "Mission rejected: Takeoff waypoint required.",
                  2: "Mission rejected: Landing waypoint/pattern required.",
                  3: "Mission rejected: Takeoff or Landing item missing."}


def failures(items: list[Item], nav, home: tuple[float, float, float], landed: bool,
             point: Callable[[Item], tuple[float, float, float]],
             outside: Callable[[float, float, float], str | None]) -> list[str]:
    """PX4's texts for the checks items fail (none: the mission is feasible). nav holds MIS_DIST_1WP,
    MIS_DIST_WPS and MIS_TKO_LAND_REQ; point(item) is an item's local NED position; outside(n, e, z)
    says which geofence a point is outside (None: inside, or no fence)."""
    out: list[str] = []

    def fail(text: str) -> None:
        if text not in out:  # PX4 latches each check: one text per failed check
            out.append(text)

    last = None
    first_found = positioned = has_takeoff = has_landing = False
    for k, item in enumerate(items):
        has_pos = item.command in HAS_POSITION
        where = point(item) if has_pos else None
        if k == 0 and item.command == M.MAV_CMD_NAV_LAND and landed:
            fail("Mission rejected: starts with landing")
        if where is not None:
            if last is not None and nav.dist_wps_m > 0:
                d = math.hypot(where[0] - last[0], where[1] - last[1])
                if d > nav.dist_wps_m:
                    fail(f"Distance between waypoints too far: {int(d)} meters, {int(nav.dist_wps_m)} max.")
            last = where
            if not first_found and nav.dist_1wp_m > 0:
                first_found = True
                d = math.hypot(where[0] - home[0], where[1] - home[1])
                if d >= nav.dist_1wp_m:
                    fail(f"First waypoint too far away: {int(d)}m, {int(nav.dist_1wp_m)} max")
        if item.command in _TAKEOFFS:
            has_takeoff = True
            if home[2] - point(item)[2] < 1e-6:
                fail("Mission rejected: Takeoff altitude below home altitude!")
            if positioned:
                fail("Mission rejected: takeoff not first waypoint item")
        positioned = positioned or item.command not in _BEFORE_TAKEOFF_OK
        has_landing = has_landing or item.command == M.MAV_CMD_NAV_LAND
    req = nav.takeoff_land_req
    if req in _LAND_REQUIRED and not ((req & 1 == 0 or has_takeoff) and (req & 2 == 0 or has_landing)):
        fail(_LAND_REQUIRED[req])
    elif req == 4 and has_takeoff != has_landing:
        fail("Mission rejected: Add Landing item or remove Takeoff." if has_takeoff
             else "Mission rejected: Add Takeoff item or remove Landing.")
    for k, item in enumerate(items):
        if item.command in HAS_POSITION and outside(*point(item)) is not None:
            fail(f"Geofence violation for waypoint {k + 1}")
            break
    return out


__all__ = ["failures", "HAS_POSITION"]
