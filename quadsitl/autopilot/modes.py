"""Flight modes of the two personalities and what each one makes the vehicle do.

A vehicle has a *mode* (what the heartbeat reports, in the personality's encoding) and an
*activity* (what the outer loop is doing: holding, following external setpoints, taking off,
landing, returning). Several modes share an activity: the manual modes hold position like Hold
does until stick input arrives, and then fly the sticks (manual_control.py, docs/sitl.md). PX4's
AUTO_MISSION and ArduCopter's AUTO fly the stored mission.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass

from pymavlink.dialects.v20 import ardupilotmega as mavlink


class Activity(enum.Enum):
    HOLD = "hold"
    OFFBOARD = "offboard"  # external setpoints (PX4 OFFBOARD, ArduCopter GUIDED / GUIDED_NOGPS)
    TAKEOFF = "takeoff"
    LAND = "land"
    RTL = "rtl"
    MISSION = "mission"  # flying the stored mission (mission_exec.py)
    ORBIT = "orbit"  # circling a point (orbit.py: PX4 Orbit, ArduCopter CIRCLE)


@dataclass(frozen=True)
class Mode:
    name: str
    custom_mode: int
    activity: Activity
    autonomous: bool = True  # reported with the AUTO/GUIDED base_mode flags
    sticks: str = ""  # how it flies manual input (manual_control.py): position, altitude, stabilized, acro


def _px4(main: int, sub: int = 0) -> int:
    return (main << 16) | (sub << 24)


@dataclass(frozen=True)
class Personality:
    """What differs between a PX4 and an ArduPilot vehicle, as data."""

    name: str
    autopilot: int
    modes: tuple[Mode, ...]
    start_mode: str
    takeoff_mode: str | None  # the mode NAV_TAKEOFF switches to (None: stay in the current mode)
    hold_mode: str  # where takeoff ends and the setpoint-loss failsafe goes
    goto_mode: str  # where DO_REPOSITION flies (PX4: Hold; ArduCopter: GUIDED, which also takes
    #                 MISSION_ITEM gotos and holds position targets until replaced)
    land_mode: str
    rtl_mode: str
    mission_mode: str  # the mode that flies the stored mission
    after_landing_mode: str  # the mode after touchdown and disarm
    offboard_needs_fresh_setpoint: bool
    # ArduCopter flies a GUIDED position target at WPNAV_SPEED/_UP/_DN (mode_guided.cpp limits its
    # position controller to them); PX4 flies an OFFBOARD one at MPC_XY_VEL_MAX/MPC_Z_VEL_MAX_*.
    guided_positions_at_auto_speeds: bool
    params_bytewise: bool  # INT32 parameters copied bytewise into the float (PX4) or cast (ArduPilot)
    crash_check: bool  # ArduCopter's: disarm when leaning, far off target and still for 2 s
    flight_sw_version: int

    def mode(self, name: str) -> Mode:
        for m in self.modes:
            if m.name == name:
                return m
        raise KeyError(name)

    def by_custom_mode(self, custom_mode: int) -> Mode | None:
        for m in self.modes:
            if m.custom_mode == custom_mode:
                return m
        return None

    def from_command(self, p1: float, p2: float, p3: float) -> Mode | None:
        """The mode DO_SET_MODE(p1 base_mode, p2, p3) asks for, or None."""
        if not int(p1) & mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            return None
        if self.autopilot == mavlink.MAV_AUTOPILOT_PX4:
            return self.by_custom_mode(_px4(int(p2), int(p3)))
        return self.by_custom_mode(int(p2))


PX4 = Personality(
    name="px4",
    autopilot=mavlink.MAV_AUTOPILOT_PX4,
    modes=(
        Mode("MANUAL", _px4(1), Activity.HOLD, autonomous=False, sticks="stabilized"),
        Mode("ALTCTL", _px4(2), Activity.HOLD, autonomous=False, sticks="altitude"),
        Mode("POSCTL", _px4(3), Activity.HOLD, autonomous=False, sticks="position"),
        Mode("ORBIT", _px4(3, 1), Activity.ORBIT),  # PX4 reports Orbit as POSCTL's sub-mode 1
        Mode("ACRO", _px4(5), Activity.HOLD, autonomous=False, sticks="acro"),
        Mode("AUTO_TAKEOFF", _px4(4, 2), Activity.TAKEOFF),
        Mode("AUTO_LOITER", _px4(4, 3), Activity.HOLD),
        Mode("AUTO_MISSION", _px4(4, 4), Activity.MISSION),
        Mode("AUTO_RTL", _px4(4, 5), Activity.RTL),
        Mode("AUTO_LAND", _px4(4, 6), Activity.LAND),
        Mode("OFFBOARD", _px4(6), Activity.OFFBOARD),
        Mode("STABILIZED", _px4(7), Activity.HOLD, autonomous=False, sticks="stabilized"),
    ),
    start_mode="AUTO_LOITER",
    takeoff_mode="AUTO_TAKEOFF",
    hold_mode="AUTO_LOITER",
    goto_mode="AUTO_LOITER",
    land_mode="AUTO_LAND",
    rtl_mode="AUTO_RTL",
    mission_mode="AUTO_MISSION",
    after_landing_mode="AUTO_LOITER",
    offboard_needs_fresh_setpoint=True,
    guided_positions_at_auto_speeds=False,
    params_bytewise=True,
    crash_check=False,
    flight_sw_version=0x010F00FF,  # 1.15.0 official
)

ARDUPILOT = Personality(
    name="ardupilot",
    autopilot=mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA,
    modes=(
        Mode("STABILIZE", 0, Activity.HOLD, autonomous=False, sticks="stabilized"),
        Mode("ACRO", 1, Activity.HOLD, autonomous=False, sticks="acro"),
        Mode("ALT_HOLD", 2, Activity.HOLD, autonomous=False, sticks="altitude"),
        Mode("AUTO", 3, Activity.MISSION),
        Mode("GUIDED", 4, Activity.OFFBOARD),
        Mode("LOITER", 5, Activity.HOLD, sticks="position"),
        Mode("CIRCLE", 7, Activity.ORBIT),
        Mode("RTL", 6, Activity.RTL),
        Mode("LAND", 9, Activity.LAND),
        Mode("POSHOLD", 16, Activity.HOLD, autonomous=False, sticks="position"),
        Mode("BRAKE", 17, Activity.HOLD),
        Mode("GUIDED_NOGPS", 20, Activity.OFFBOARD),
        Mode("SMART_RTL", 21, Activity.RTL),
    ),
    start_mode="LOITER",
    takeoff_mode=None,  # ArduCopter takes off in GUIDED and stays in GUIDED
    hold_mode="LOITER",
    goto_mode="GUIDED",
    land_mode="LAND",
    rtl_mode="RTL",
    mission_mode="AUTO",
    after_landing_mode="LAND",
    offboard_needs_fresh_setpoint=False,
    guided_positions_at_auto_speeds=True,
    params_bytewise=False,
    crash_check=True,
    flight_sw_version=0x040500FF,  # 4.5.0 official
)

PERSONALITIES = {"px4": PX4, "ardupilot": ARDUPILOT}


def base_mode(mode: Mode, armed: bool) -> int:
    flags = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | mavlink.MAV_MODE_FLAG_STABILIZE_ENABLED
    if mode.autonomous:
        flags |= mavlink.MAV_MODE_FLAG_AUTO_ENABLED | mavlink.MAV_MODE_FLAG_GUIDED_ENABLED
    else:
        flags |= mavlink.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED
    if armed:
        flags |= mavlink.MAV_MODE_FLAG_SAFETY_ARMED
    return flags
