"""The manual-input and GCS-link failsafes, on simulated time (docs/sitl.md, "Failsafes").

Manual input is lost COM_RC_LOSS_T after the last stick message (PX4), or RC_FS_TIMEOUT after the
RC overrides have expired (ArduCopter: with no receiver, the overrides are its radio). PX4 arms it
only if stick input was there at arming or came since (a vehicle armed without sticks flies on,
failsafe.cpp's _manual_control_lost_at_arming), and skips it in the modes COM_RCL_EXCEPT names;
ArduCopter once an override has been seen (has_had_rc_override). The GCS link is lost COM_DL_LOSS_T
after the last HEARTBEAT of a MAV_TYPE_GCS component (PX4) or FS_GCS_TIMEOUT after the last message
from SYSID_MYGCS (ArduCopter), once one has been heard.

Actions: NAV_RCL_ACT / NAV_DLL_ACT (PX4: Hold, Return, Land, Terminate, Disarm; after COM_FAIL_ACT_T
in Hold) and FS_THR_ENABLE / FS_GCS_ENABLE (ArduCopter: RTL, LAND, SmartRTL, BRAKE). Landed, both
disarm instead; a vehicle already landing goes on landing.
"""

from __future__ import annotations

import math

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from quadsitl.autopilot.modes import Activity

HOLD, RETURN, LAND, TERMINATE, DISARM, SMART_RTL, BRAKE = "Hold", "Return", "Land", "Terminate", "Disarm", \
    "SmartRTL", "Brake"
PX4_ACTIONS = {1: HOLD, 2: RETURN, 3: LAND, 5: TERMINATE, 6: DISARM}  # NAV_RCL_ACT, NAV_DLL_ACT
# FS_THR_ENABLE and FS_GCS_ENABLE (2, "continue the mission", is gone from ArduCopter 4: RTL)
ARDU_RC_ACTIONS = {1: RETURN, 2: RETURN, 3: LAND, 4: SMART_RTL, 5: SMART_RTL, 6: RETURN, 7: BRAKE}
ARDU_GCS_ACTIONS = {1: RETURN, 2: RETURN, 3: SMART_RTL, 4: SMART_RTL, 5: LAND, 6: RETURN, 7: RETURN}
# COM_RCL_EXCEPT / COM_DLL_EXCEPT bits: the activities they exempt
RCL_EXCEPT = {0: (Activity.MISSION,), 1: (Activity.HOLD, Activity.TAKEOFF, Activity.LAND, Activity.RTL,
                                           Activity.ORBIT),
              2: (Activity.OFFBOARD,)}
DLL_EXCEPT = {0: (Activity.MISSION,), 1: (Activity.HOLD,), 2: (Activity.OFFBOARD,)}


NEVER = -math.inf  # the time of what was never heard


class Failsafe:
    """The two link failsafes of one vehicle."""

    def __init__(self, vehicle) -> None:
        self.v = vehicle
        self.gcs_t = NEVER  # when the GCS was last heard
        self.manual_lost = False
        self.gcs_lost = False
        self._was_armed = False
        self._lost_at_arming = False
        self._pending: tuple[float, str, str] | None = None  # PX4: (when, action, cause) after the Hold delay

    @property
    def _px4(self) -> bool:
        return self.v.p.name == "px4"

    def heard(self, msg, t: float) -> None:
        """Any message that arrived: PX4 counts a GCS's HEARTBEAT, ArduCopter anything from SYSID_MYGCS."""
        if self._px4:
            if msg.get_type() == "HEARTBEAT" and msg.type == mavlink.MAV_TYPE_GCS:
                self.gcs_t = t
        elif msg.get_srcSystem() == self.v.config.failsafe.gcs_sysid:
            self.gcs_t = t

    # --- per tick -------------------------------------------------------------------------
    def update(self, t: float) -> None:
        v = self.v
        if not v.armed:
            self._was_armed = False
            self.manual_lost = self.gcs_lost = False
            self._pending = None
            return
        manual = v.manual
        if not self._was_armed:
            self._was_armed = True
            self._lost_at_arming = not manual.fresh(t)
        # What was never heard cannot be lost: most vehicles fly with no sticks, or no GCS link.
        if manual.first_source is not None or self.manual_lost:
            if manual.fresh(t):
                self._lost_at_arming = False
            self._watch_manual(t)
        if self.gcs_t != NEVER or self.gcs_lost:
            self._watch_gcs(t)
        if self._pending is not None and t >= self._pending[0] - 1e-9:
            _, action, cause = self._pending
            self._pending = None
            self.act(action, cause, t)

    def idle_until(self, t: float) -> float:
        """Until when (exclusive) update has nothing to do while the vehicle stays armed and no
        message arrives (a message may be what is heard): the GCS link's deadline, if one was heard;
        −inf if something is pending or lost, or sticks were ever seen (their watch is not timed)."""
        if not self._was_armed or self._pending is not None or self.manual_lost or self.gcs_lost \
                or self.v.manual.first_source is not None:
            return -math.inf
        if self.gcs_t == NEVER:
            return math.inf
        return self.gcs_t + self.v.config.failsafe.dl_loss_s

    def _watch_manual(self, t: float) -> None:
        manual = self.v.manual
        lost = manual.ever_seen and t - manual.last_input_t() > manual.lost_s() + 1e-9
        if not lost:
            if self.manual_lost:
                self.manual_lost = False
                self.v.emit(mavlink.MAV_SEVERITY_INFO,
                            "Manual control regained" if self._px4 else "Radio Failsafe Cleared")
            return
        if self.manual_lost:
            return
        fs = self.v.config.failsafe
        if self._px4:
            if self._lost_at_arming or self.v.config.manual.in_mode == 4 \
                    or self._excepted(fs.rc_loss_except, RCL_EXCEPT):
                return
            action = PX4_ACTIONS.get(fs.rc_loss_act, RETURN)
        else:
            action = ARDU_RC_ACTIONS.get(fs.fs_thr_enable)
        self.manual_lost = True
        self._trigger(action, "manual control lost" if self._px4 else "Radio", t)

    def _watch_gcs(self, t: float) -> None:
        lost = t - self.gcs_t > self.v.config.failsafe.dl_loss_s + 1e-9 and math.isfinite(self.gcs_t)
        if not lost:
            if self.gcs_lost:
                self.gcs_lost = False
                self.v.emit(mavlink.MAV_SEVERITY_INFO, "Connection to ground station regained"
                            if self._px4 else "GCS Failsafe Cleared")
            return
        if self.gcs_lost:
            return
        fs = self.v.config.failsafe
        if self._px4:
            action = PX4_ACTIONS.get(fs.dl_loss_act)
            if self._excepted(fs.dl_loss_except, DLL_EXCEPT):
                return
        else:
            action = ARDU_GCS_ACTIONS.get(fs.fs_gcs_enable)
        if action is None:  # disabled (NAV_DLL_ACT 0, FS_GCS_ENABLE 0): not a failsafe, nothing said
            return
        self.gcs_lost = True
        self._trigger(action, "connection to ground station lost" if self._px4 else "GCS", t)

    def _excepted(self, bits: int, table) -> bool:
        """PX4's COM_RCL_EXCEPT / COM_DLL_EXCEPT: the current activity is exempt. Manual modes are
        never exempt (they hold like Hold, but they are not Hold)."""
        if self.v.mode.sticks:
            return False
        return any(bits & (1 << bit) and self.v.activity in acts for bit, acts in table.items())

    # --- actions --------------------------------------------------------------------------
    def _trigger(self, action: str | None, cause: str, t: float) -> None:
        v = self.v
        if action is None:  # ArduCopter with the failsafe disabled: announced, nothing done
            v.emit(mavlink.MAV_SEVERITY_WARNING, f"{cause} Failsafe: no action (disabled)")
            return
        delay = v.config.failsafe.action_delay_s if self._px4 else 0.0
        if self._px4 and delay > 0 and action not in (HOLD, DISARM, TERMINATE) and not v.landed \
                and v.activity is not Activity.LAND:
            v.emit(mavlink.MAV_SEVERITY_CRITICAL, f"Failsafe: {cause}, Hold, then {action} in {delay:g} s")
            v.set_mode(v.p.mode(v.p.hold_mode), t)
            self._pending = (t + delay, action, cause)
            return
        self.act(action, cause, t)

    def act(self, action: str, cause: str, t: float, say=None) -> None:
        """Take a failsafe action now; say(what) reports it (default: the failsafe's wording)."""
        v = self.v
        say = say or (lambda what: self._say(cause, what))
        if not v.armed:
            return
        if v.landed or action in (DISARM, TERMINATE):
            say("Terminate" if action == TERMINATE else "Disarm")
            v.disarm(f"Failsafe: disarmed ({cause})")
            return
        if v.activity is Activity.LAND:  # already landing: both autopilots go on landing
            say("continue landing")
            return
        if v.activity is Activity.RTL and action in (RETURN, SMART_RTL):
            say("continue returning")
            return
        say(action)
        mode = {HOLD: v.p.hold_mode, RETURN: v.p.rtl_mode, LAND: v.p.land_mode,
                SMART_RTL: "SMART_RTL", BRAKE: "BRAKE"}[action]
        if v.set_mode(v.p.mode(mode), t) != mavlink.MAV_RESULT_ACCEPTED:
            v.set_mode(v.p.mode(v.p.land_mode), t)
        elif action == HOLD:  # here, even if it was in the Hold mode already flying a goto
            v.hold_position()

    def _say(self, cause: str, action: str) -> None:
        text = f"Failsafe: {cause}: {action}" if self._px4 else f"{cause} Failsafe: {action}"
        self.v.emit(mavlink.MAV_SEVERITY_CRITICAL, text)
