"""One simulated autopilot: arming, modes, setpoint handling and the failsafes, on top of one row of
the Fleet. It decides *what* the kernel should track and writes that into the row; the kernel (and
its outer loop) does the flying. Everything here runs on simulated time passed in as `t`.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from quadsitl.core import record as rec
from quadsitl.core.fleet import Fleet
from quadsitl.core.params import Config, wind_without_effect
from quadsitl.autopilot.battery_failsafe import BatteryFailsafe
from quadsitl.autopilot.ekf_failsafe import EkfFailsafe
from quadsitl.autopilot import land_detector as ld
from quadsitl.autopilot import legs, prearm
from quadsitl.autopilot import readings as rd
from quadsitl.autopilot import setpoints as sp
from quadsitl.autopilot.failsafe import Failsafe
from quadsitl.autopilot.manual_control import ManualControl
from quadsitl.autopilot.orbit import Orbit
from quadsitl.autopilot.modes import Activity, Mode, Personality

ACCEPTED = mavlink.MAV_RESULT_ACCEPTED
DENIED = mavlink.MAV_RESULT_DENIED
TEMP_REJECTED = mavlink.MAV_RESULT_TEMPORARILY_REJECTED
FAILED = mavlink.MAV_RESULT_FAILED

FORCE_MAGIC = (21196.0, 2989.0)  # PX4/MAVSDK and ArduPilot/MAVProxy/QGC "force" values of p2
TAKEOFF_DONE_M = 0.1
ALT_REACHED_M = 0.8  # RTL's climb is done this close to its altitude (PX4's NAV_MC_ALT_RAD default)
# Landing slows down near the ground: PX4 from MPC_Z_V_AUTO_DN above MPC_LAND_ALT1 to MPC_LAND_SPEED
# below MPC_LAND_ALT2 (their defaults); ArduCopter from WPNAV_SPEED_DN to LAND_SPEED by LAND_ALT_LOW.
PX4_LAND_ALT1_M, PX4_LAND_ALT2_M = 10.0, 5.0
ARDUCOPTER_LAND_ALT_LOW_M = 10.0
REJECT_REPORT_S = 1.0  # at most one STATUSTEXT per second about rejected setpoints

Emit = Callable[[int, str], None]  # (MAV_SEVERITY, text)


# The activities as module names for the tick's dispatch: reading an Enum's member from its class
# costs ≈ 0.1 µs, and the tick of every vehicle reads several.
_OFFBOARD, _HOLD, _TAKEOFF, _RTL, _LAND, _MISSION, _ORBIT = (
    Activity.OFFBOARD, Activity.HOLD, Activity.TAKEOFF, Activity.RTL, Activity.LAND, Activity.MISSION,
    Activity.ORBIT)
_NEEDS_POSITION = (_HOLD, _RTL, _MISSION, _TAKEOFF)  # (a tuple: an Enum hashes slowly)


def _nothing() -> None:
    pass


class Vehicle:
    """Autopilot logic for vehicle `index` of `fleet`, reporting as `sysid`."""

    def __init__(self, fleet: Fleet, index: int, sysid: int, personality: Personality,
                 emit: Emit) -> None:
        self.fleet = fleet
        self.i = index
        self._ws = self._row = None  # the record the row view is of, and the view (row)
        self.sysid = sysid
        self.p = personality
        self.emit = emit
        self.mode: Mode = personality.mode(personality.start_mode)
        self.activity = self.mode.activity
        # Called whenever mode or activity changes: what a simulator watching many vehicles looks at
        # instead of every vehicle's mode every tick.
        self.on_change: Callable[[], None] = _nothing
        self.setpoint: sp.AttitudeSetpoint | sp.PositionSetpoint | None = None
        self.setpoint_t = -math.inf
        self.setpoints_accepted = 0
        self.setpoints_rejected = 0
        self._reject_reported_t = -math.inf
        self._reject_pending = 0
        self._stale = False
        self._takeoff_z = 0.0
        self._rtl_phase = ""
        self._leg: legs.Leg | None = None  # the straight flight under way (RTL, a goto), if any
        # The ground, as the autopilot infers it (land_detector.py), and as the physics has it.
        self.detector = ld.LandDetector(landed=fleet.landed(index))
        self._limits: tuple[Config, tuple[ld.Limits, float]] | None = None  # _ground_limits' cache
        self._watching: tuple = (None, (True, True, True))  # _watchers' cache: (config, its answer)
        # Resting (update): until when the update has nothing to do, and what it must still see
        # unchanged each tick: (the low-thrust level, the mode, the configuration).
        # The rest: (until, low thrust), a row of an (N, 2) board that a simulator of many vehicles
        # reads for all of them at once (Simulator.step; a board of its own until attached), and
        # the mode and configuration it holds for.
        self._rest = np.array([-math.inf, math.inf])
        self._rest_for: tuple = (None, None)
        self._crash = ld.CrashCheck()
        self._in_contact = fleet.landed(index)
        self._descent_m_s = 0.0  # vertical speed on the last tick before touchdown
        # Airborne since arming (until then PX4's preflight auto-disarm applies).
        self._taken_off = fleet.armed(index) and not fleet.landed(index)
        self._landed_t: float | None = None  # when landing was detected, armed
        self.home_ned = (0.0, 0.0, 0.0)  # where home is in the local frame (DO_SET_HOME moves it)
        self.mission = None  # its MissionExecutor (mission_exec.py), attached by the simulator
        self.manual = ManualControl(self)  # the sticks and how the manual modes fly them
        self.failsafe = Failsafe(self)  # manual-input and GCS-link loss
        self.geofence = None  # its Geofence (geofence.py), attached by the simulator
        self.rally = None  # its Rally points (rally.py), attached by the simulator
        self._rtl_target, self._rtl_label = (0.0, 0.0), "home"  # where RTL is going
        self.orbit = Orbit(self)  # the circle of PX4's Orbit and ArduCopter's CIRCLE
        self._air_note: str | None = None  # the last "wind has no effect" said (tell_air)
        self.battery = BatteryFailsafe(self)  # the battery's failsafe levels and actions
        self.ekf_failsafe = EkfFailsafe(self)  # ArduCopter's EKF failsafe (FS_EKF_THRESH, FS_EKF_ACTION)
        self._hold()

    # --- views ---------------------------------------------------------------------------
    @property
    def row(self):
        # A view made once per record (Fleet.ws is replaced only when the fleet grows): the
        # autopilot reads its row many times a tick.
        ws = self.fleet.ws
        if ws is not self._ws:
            self._ws, self._row = ws, ws[self.i]
        return self._row

    @property
    def nav(self):
        """The state as the autopilot knows it (Fleet.nav_state): what its decisions read."""
        return self.fleet.nav_state(self.i)

    @property
    def reported_row(self):
        """The row as the autopilot reports it: the true one, or a copy with the estimate."""
        if not self.fleet.flies_on_estimate(self.i):
            return self.row
        row = self.row.copy()
        row[rec.STATE] = self.nav
        return row

    @property
    def config(self) -> Config:
        return self.fleet.configs[self.i]

    @property
    def armed(self) -> bool:
        return bool(self.row[rec.S_ARMED])  # (Fleet.armed, without a call: read several times a tick)

    @property
    def landed(self) -> bool:
        """What the land detector says (and what EXTENDED_SYS_STATE reports)."""
        return self.detector.landed

    @property
    def in_mission_mode(self) -> bool:
        return self.activity is Activity.MISSION

    def _landing(self) -> bool:
        """Landing in LAND, or on a mission's landing item (NAV_LAND, the end of NAV_RETURN_TO_LAUNCH)."""
        return self.activity is Activity.LAND or (self.in_mission_mode and self.mission.landing)

    def landed_state(self) -> int:
        if self.landed:
            return mavlink.MAV_LANDED_STATE_ON_GROUND
        if self.activity is Activity.TAKEOFF:
            return mavlink.MAV_LANDED_STATE_TAKEOFF
        if self._landing():
            return mavlink.MAV_LANDED_STATE_LANDING
        return mavlink.MAV_LANDED_STATE_IN_AIR

    def _fresh(self, t: float) -> bool:
        """Recent enough to be flown on entering OFFBOARD/GUIDED: newer than COM_OF_LOSS_T (PX4) or
        GUID_TIMEOUT (ArduCopter, for every kind of target: an old position target is not flown)."""
        return t - self.setpoint_t <= self._timeout_s()

    def _timeout_s(self) -> float:
        """COM_OF_LOSS_T (PX4) or GUID_TIMEOUT (ArduCopter): one quantity, each personality's name."""
        return self.config.setpoints.offboard_loss_s

    def _expired(self, t: float) -> bool:
        """PX4 OFFBOARD: every setpoint expires after COM_OF_LOSS_T. ArduCopter GUIDED: velocity,
        yaw-rate and attitude targets after GUID_TIMEOUT; a position target is held until replaced."""
        if not (self.p.offboard_needs_fresh_setpoint or sp.expires(self.setpoint)):
            return False
        return t - self.setpoint_t > self._timeout_s()

    # --- arming ----------------------------------------------------------------------------
    def arm(self, arm: bool, force: bool, t: float) -> int:
        if arm:
            if self.armed:
                return ACCEPTED
            if self.fleet.status(self.i) != rec.STATUS_OK:
                self.emit(mavlink.MAV_SEVERITY_CRITICAL, "Arming denied: " + rec.STATUS_TEXT[self.fleet.status(self.i)])
                return DENIED
            if not force:
                refused = prearm.failure(self)
                if refused is not None:
                    self.emit(mavlink.MAV_SEVERITY_CRITICAL, refused)
                    return DENIED
            # ArduCopter AUTO is not armable either (AUTO_OPTIONS 0, ModeAuto::allows_arming)
            not_armable = (Activity.LAND, Activity.RTL) + ((Activity.MISSION,) if self.p.name != "px4" else ())
            if self.activity in not_armable and not force:
                self.emit(mavlink.MAV_SEVERITY_WARNING, f"Arming denied: not armable in {self.mode.name}")
                return TEMP_REJECTED
            fence = self.geofence.arming_refusal() if self.geofence is not None and not force else None
            if fence is not None:
                prefix = "Arming denied: " if self.p.name == "px4" else "PreArm: "
                self.emit(mavlink.MAV_SEVERITY_CRITICAL, prefix + fence)
                return DENIED
            self.fleet.arm(self.i, True)
            self._taken_off = not self.landed
            self._landed_t = t if self.landed else None
            if self.activity is Activity.HOLD:
                self._hold()
            elif self.activity is Activity.MISSION:  # PX4 flies the mission once armed in its mode
                self.mission.enter(t)
            self.emit(mavlink.MAV_SEVERITY_INFO, "Armed")
            return ACCEPTED
        if not self.armed:
            return ACCEPTED
        if not self.landed and not force:
            self.emit(mavlink.MAV_SEVERITY_WARNING, "Disarming denied: not landed (force to override)")
            return DENIED
        self._disarm("Disarmed")
        return ACCEPTED

    def _disarm(self, text: str) -> None:
        self.fleet.arm(self.i, False)
        self.emit(mavlink.MAV_SEVERITY_INFO, text)
        if self.mission is not None:  # both autopilots reset the mission on disarming
            self.mission.reset()

    disarm = _disarm

    # --- modes -----------------------------------------------------------------------------
    def set_mode(self, mode: Mode, t: float) -> int:
        if mode == self.mode:
            return ACCEPTED
        if mode.activity is Activity.OFFBOARD and self.p.offboard_needs_fresh_setpoint \
                and not self._fresh(t):
            self.emit(mavlink.MAV_SEVERITY_WARNING, f"{mode.name} rejected: no recent setpoint")
            return TEMP_REJECTED
        if mode.activity is Activity.TAKEOFF:
            return self.takeoff(None, t)
        if mode.activity in (Activity.RTL, Activity.ORBIT) and self.landed:
            self.emit(mavlink.MAV_SEVERITY_WARNING, f"{mode.name} rejected: landed")
            return TEMP_REJECTED
        if mode.activity is Activity.MISSION and self.mission is not None:
            refusal = self.mission.refusal()
            if refusal is not None:  # PX4: mode requirements not met; ArduCopter: ModeAuto::init false
                self.emit(mavlink.MAV_SEVERITY_WARNING, f"{mode.name} rejected: {refusal}")
                return TEMP_REJECTED if self.p.name == "px4" else FAILED
        self._enter(mode, t)
        return ACCEPTED

    def _enter(self, mode: Mode, t: float, activity: Activity | None = None) -> None:
        if self.activity is Activity.MISSION and self.mission is not None:
            self.mission.leave()
        self.mode = mode
        self.activity = activity or mode.activity
        self.on_change()
        self.wake()
        self._leg = None
        self.manual.reset()
        w = self.row
        if self.activity is Activity.OFFBOARD:
            fresh = self.setpoint is not None and self._fresh(t)
            self._stale = not fresh  # an old setpoint is not applied, and its loss not reported
            if fresh:
                self._apply_setpoint()
            else:
                self._hold()
        elif self.activity is Activity.LAND:
            sp.hold_here(w)
            self._descend()
        elif self.activity is Activity.RTL:
            self._start_rtl()
        elif self.activity is Activity.HOLD:
            self._hold()
        elif self.activity is Activity.MISSION:
            self.mission.enter(t)
        elif self.activity is Activity.ORBIT:
            self.orbit.enter()

    def hold_position(self) -> None:
        """Hold where it is, in the current mode (the sticks stopped flying it)."""
        self._hold()

    def _hold(self) -> None:
        """Hold where it is; on the ground that means idle, not hovering at z = 0 (which would
        lift it off by round-off and defeat the landed check)."""
        self._leg = None
        if self.landed:
            sp.ground_idle(self.row)
        else:
            sp.hold_here(self.row)

    def takeoff(self, altitude_m: float | None, t: float) -> int:
        """Climb to altitude_m above the ground (None: not given), then hold. PX4 climbs at least
        MIS_TAKEOFF_ALT above where it is, and that far when no altitude is given (navigator
        takeoff.cpp); ArduCopter refuses an altitude not above the vehicle (Mode::do_user_takeoff)."""
        if not self.armed:
            self.emit(mavlink.MAV_SEVERITY_WARNING, "Takeoff denied: disarmed")
            return TEMP_REJECTED
        if self.p.takeoff_mode is None and self.mode.activity is not Activity.OFFBOARD:
            self.emit(mavlink.MAV_SEVERITY_WARNING, "Takeoff denied: switch to GUIDED first")
            return TEMP_REJECTED
        height = -float(self.nav[rec.Z])
        given = altitude_m if altitude_m is not None and math.isfinite(altitude_m) else -math.inf
        if self.p.name == "px4":
            alt = max(given, height + self.config.nav.takeoff_alt_m)
        elif given > height:
            alt = given
        else:
            self.emit(mavlink.MAV_SEVERITY_WARNING, "Takeoff denied: the altitude must be above the vehicle")
            return FAILED
        mode = self.p.mode(self.p.takeoff_mode) if self.p.takeoff_mode else self.mode
        self._enter(mode, t, Activity.TAKEOFF)
        self._takeoff_z = -alt
        w = self.row
        sp.hold_here(w)
        self._leg = legs.leg_to(w, (float(w[rec.X]), float(w[rec.Y]), -alt))
        self.emit(mavlink.MAV_SEVERITY_INFO, f"Taking off to {alt:.1f} m")
        return ACCEPTED

    def land(self, t: float) -> int:
        if self.landed and not self.armed:
            return ACCEPTED  # already down: nothing to do, and the vehicle stays armable
        if self.activity is not Activity.LAND:
            self._enter(self.p.mode(self.p.land_mode), t)
            self.emit(mavlink.MAV_SEVERITY_INFO, "Landing")
        return ACCEPTED

    def return_to_launch(self, t: float) -> int:
        return self.set_mode(self.p.mode(self.p.rtl_mode), t)

    def resume_mission(self, t: float) -> int:
        """In the mission mode already (MISSION_START): start or resume the mission if it is not flying."""
        self.mission.enter(t)
        return ACCEPTED

    def hold(self, t: float) -> int:
        return self.set_mode(self.p.mode(self.p.hold_mode), t)

    # --- setpoints -------------------------------------------------------------------------
    def on_attitude_target(self, msg, t: float) -> None:
        guard = math.radians(self.config.plant.tilt_guard_deg)
        self._take(lambda: sp.decode_attitude_target(msg, guard), t)

    def on_position_target(self, msg, t: float) -> None:
        self._take(lambda: sp.decode_position_target(msg, self.row), t)

    def on_global_position_target(self, msg, t: float, to_ned) -> None:
        self._take(lambda: sp.decode_global_position_target(msg, self.row, to_ned), t)

    def _take(self, decode, t: float) -> None:
        try:
            setpoint = decode()
        except sp.SetpointRejected as exc:
            self.setpoints_rejected += 1
            self._reject_pending += 1
            if t - self._reject_reported_t >= REJECT_REPORT_S:
                self.emit(mavlink.MAV_SEVERITY_WARNING,
                          f"Setpoint rejected: {exc} ({self.setpoints_rejected} so far)")
                self._reject_reported_t = t
                self._reject_pending = 0
            return
        self.setpoints_accepted += 1
        self._use(setpoint, t)

    def goto(self, target: tuple[float, float, float], yaw: float | None, t: float) -> int:
        """Fly to a local NED point in the personality's goto mode (DO_REPOSITION, a MISSION_ITEM
        goto): PX4 holds there in Hold; ArduCopter flies there in GUIDED, the point becoming its
        position target (held until replaced)."""
        mode = self.p.mode(self.p.goto_mode)
        result = self.set_mode(mode, t)
        if result != ACCEPTED:
            return result
        if mode.activity is Activity.OFFBOARD:
            self._use(sp.PositionSetpoint(target[:2], target[2], None, None, yaw, None), t)
        else:
            self._leg = legs.leg_to(self.row, target, self._leg)  # PX4: at MPC_XY_CRUISE, MPC_Z_V_AUTO_*
            sp.hold_here(self.row, psi=yaw)
        return result

    def _use(self, setpoint: sp.AttitudeSetpoint | sp.PositionSetpoint, t: float) -> None:
        self.setpoint = setpoint
        self.setpoint_t = t
        if self.activity is Activity.TAKEOFF and self.mode.activity is Activity.OFFBOARD:
            # An ArduCopter GUIDED takeoff: a new target replaces it (ModeGuided::set_destination
            # and set_velaccel switch the submode), so it is flown at once, never lost at the end
            self._enter(self.mode, t)
        if self.activity is Activity.OFFBOARD:
            self._stale = False
            self._apply_setpoint()

    def _apply_setpoint(self) -> None:
        self.wake()  # (a new leg: the next tick runs whole)
        target = self.setpoint
        goal = None
        if isinstance(target, sp.PositionSetpoint) and self.p.guided_positions_at_auto_speeds \
                and target.pos_xy is not None and target.pos_z is not None \
                and target.vel_xy is None and target.vel_z is None:
            goal = (*target.pos_xy, target.pos_z)
        leg = self._leg if self._leg is not None and self._leg.goal == goal else \
            legs.leg_to(self.row, goal, self._leg) if goal is not None else None
        if isinstance(target, sp.AttitudeSetpoint):
            sp.apply_attitude(self.row, target, self.config)
        elif isinstance(target, sp.PositionSetpoint):
            sp.apply_position(self.row, target)
        self._leg = leg

    def params_changed(self, t: float) -> None:
        """Re-map the current setpoint, so e.g. a new ATT_THR_MODE applies at once; say when a wind
        set has no effect on this airframe."""
        self.tell_air()
        if self.activity is Activity.OFFBOARD and self.setpoint is not None and not self._stale:
            self._apply_setpoint()

    def tell_air(self) -> None:
        """STATUSTEXT when a wind is set that cannot move this airframe (once per reason)."""
        note = wind_without_effect(self.config)
        if note is not None and note != self._air_note:
            self.emit(mavlink.MAV_SEVERITY_WARNING, note)
        self._air_note = note

    # --- per tick --------------------------------------------------------------------------
    def update(self, t: float, dt: float) -> None:
        """Advance the mode logic to time t, before the physics step from t to t + dt."""
        w = self.row
        rest = self._rest
        if t < rest[0] and w[rec.U_T] > rest[1] and not w[rec.S_LANDED] and w[rec.S_ARMED] \
                and self.mode is self._rest_for[0] and self.activity is _HOLD and self._leg is None \
                and self.fleet.configs[self.i] is self._rest_for[1]:
            self._descent_m_s = float(w[rec.VZ])  # (the ground watch's memo, kept while resting)
            return
        rest[0] = -math.inf
        self._tick(w, t, dt)
        rest[0] = self._rest_horizon(t)

    def wake(self) -> None:
        """Something from outside may have changed what the next tick does (a message, an event):
        the next update runs whole."""
        self._rest[0] = -math.inf

    def attach_rest_board(self, board: np.ndarray, row: int) -> None:
        """Keep the rest in row `row` of board ((N, 2): until, low thrust) from now on."""
        board[row] = self._rest
        self._rest = board[row]  # (a view: the vehicle writes its rest there)

    def rested(self, vz_m_s: float) -> None:
        """The simulator skipped this vehicle's last tick, as update would have rested through it:
        what the ground watch would have kept of it (the vertical speed then)."""
        self._descent_m_s = float(vz_m_s)

    def _rest_horizon(self, t: float) -> float:
        """Until when (exclusive) this vehicle's update would change nothing, as long as nothing
        wakes it (wake) and it stays as it is now: armed, in the air, its thrust above the land
        detector's low level, in the same mode, with the same configuration (update checks these
        every tick). Only a vehicle holding still in Hold, with nothing to watch but the clock,
        rests: no leg, no sticks, no fence, battery, position or EKF watcher, no crash check, the
        land detector idle; the link failsafes say until when they have nothing to do."""
        if self.activity is not _HOLD or self._leg is not None or self.p.crash_check \
                or self.manual.first_source is not None or self._in_contact:
            return -math.inf
        detector = self.detector
        if detector.landed or detector.since is not None or any(self._watching[1]):
            return -math.inf
        if self.geofence is not None and self.geofence.enabled():
            return -math.inf
        cfg = self.fleet.configs[self.i]
        if self._watching[0] is not cfg:
            return -math.inf
        self._rest[1] = self._ground_limits()[1]
        self._rest_for = (self.mode, cfg)
        return self.failsafe.idle_until(t)

    def _tick(self, w, t: float, dt: float) -> None:
        """update's work: the watchers, then the activity's tick."""
        battery, position, ekf = self._watchers()
        self._watch_ground(w, t, dt)
        self.failsafe.update(t)
        if self.geofence is not None:
            self.geofence.update(t)
        if battery:
            self.battery.update(t)
        if position:
            self._check_position(t)
        if ekf:
            self.ekf_failsafe.update(t)
        act = self.activity
        if act is _OFFBOARD:
            if self.setpoint is not None and not self._stale and self._expired(t):
                self._setpoint_lost(t)
            elif isinstance(self.setpoint, sp.PositionSetpoint) and self.setpoint.yaw_rate \
                    and not self._stale:
                w[rec.C_PSI] = math.remainder(w[rec.C_PSI] + self.setpoint.yaw_rate * dt, 2 * math.pi)
            self._fly_leg(dt)
        elif act is _HOLD:
            if not self.manual.fly(t, dt):
                self._fly_leg(dt)
        elif act is _TAKEOFF:
            self._fly_leg(dt, climb=self._takeoff_speed())
            if abs(self.nav[rec.Z] - self._takeoff_z) < TAKEOFF_DONE_M:
                self.emit(mavlink.MAV_SEVERITY_INFO, "Takeoff complete")
                if self.p.takeoff_mode is not None:
                    self._enter(self.p.mode(self.p.hold_mode), t)
                    sp.hold_here(w, z=self._takeoff_z)  # loiter at the target, not where it was
                else:
                    self.activity = Activity.OFFBOARD
                    self.on_change()
                    self.setpoint = None
                    self._leg = None
                    sp.hold_here(w, z=self._takeoff_z)
        elif act is _RTL:
            self._rtl_step(t, dt)
        elif act is _LAND:
            self._land_step(t, dt)
        elif act is _MISSION:
            self.mission.step(t, dt)
        elif act is _ORBIT:
            self.orbit.step(t, dt)

    def _watchers(self) -> tuple[bool, bool, bool]:
        """Which of the watchers that only some configurations need can act: the battery's (a
        battery modelled), the position's (PX4 with sensors: the fix can be lost) and the EKF
        failsafe's (ArduCopter with sensors). Worked out again when the configuration changes, and
        on that tick every watcher runs, so that one switched off leaves nothing half-done."""
        cfg = self.fleet.configs[self.i]
        found = self._watching
        if found[0] is cfg:
            return found[1]
        w = self.row
        sensed = w[rec.K_SENSORS] != 0.0
        self._watching = (cfg, (w[rec.K_BATT_CAP] > 0.0, self.p.name == "px4" and sensed,
                                self.p.name == "ardupilot" and sensed))
        return True, True, True

    def _auto_speeds(self) -> tuple[float, float, float]:
        """Horizontal, climb and descent speed of auto flight: MPC_XY_CRUISE, MPC_Z_V_AUTO_UP/DN
        (PX4), WPNAV_SPEED, WPNAV_SPEED_UP/DN (ArduCopter)."""
        o = self.config.outer
        return o.xy_cruise, o.z_auto_up, o.z_auto_dn

    def _takeoff_speed(self) -> float:
        """PX4 climbs at MPC_TKO_SPEED; ArduCopter's GUIDED takeoff at WPNAV_SPEED_UP (takeoff.cpp)."""
        o = self.config.outer
        return o.takeoff_speed if self.p.name == "px4" else o.z_auto_up

    def _fly_leg(self, dt: float, vertical: bool = True, climb: float | None = None) -> None:
        """Fly the leg under way one tick at the auto speeds (climb: another climb rate)."""
        if self._leg is not None:
            cruise, up, down = self._auto_speeds()
            self._leg.step(self.row, dt, cruise, up if climb is None else climb, down, vertical=vertical)

    def _setpoint_lost(self, t: float) -> None:
        loss = self._timeout_s()
        if self.p.offboard_needs_fresh_setpoint:
            self.emit(mavlink.MAV_SEVERITY_WARNING,
                      f"Failsafe: no setpoint for {loss:g} s, switching to Hold")
            self._enter(self.p.mode(self.p.hold_mode), t)
            return
        # ArduCopter stays in GUIDED (mode_guided.cpp): a velocity target brakes to zero, an
        # attitude target levels and holds the altitude; the next target takes over again.
        self._stale = True
        if isinstance(self.setpoint, sp.AttitudeSetpoint):
            sp.level_holding_altitude(self.row)
            what = "level, hold altitude"
        else:
            sp.apply_position(self.row, sp.stopped(self.setpoint))
            what = "stopping"
        self.emit(mavlink.MAV_SEVERITY_WARNING, f"Setpoints timed out ({loss:g} s): {what}")

    def _land_step(self, t: float, dt: float) -> None:
        """Descend at the landing speed for the height (RTL's last leg still closing on home);
        landing goes on until the land detector and auto-disarm (_watch_ground) end it."""
        self._fly_leg(dt, vertical=False)
        self._descend()

    def _descend(self) -> None:
        w = self.row
        w[rec.C_VZ] = self._descent_speed()
        xy = int(w[rec.C_MODE]) & (rec.MODE_POS_XY | rec.MODE_VEL_XY) if self._leg else rec.MODE_POS_XY
        if rd.gnss_lost(self.fleet, self.i):  # PX4's Descend: level, no horizontal position control
            xy = 0
            w[rec.C_PHI] = w[rec.C_THETA] = 0.0
        w[rec.C_MODE] = xy | rec.MODE_VEL_Z

    def _check_position(self, t: float) -> None:
        """PX4 1.15 without a position (no GNSS fused for EKF2_NOAID_TOUT): the auto modes cannot
        run, their fallback RTL cannot either, and the failsafe descends (commander failsafe.cpp
        checkModeFallback; framework.cpp says "Failsafe activated"). Descend reports as AUTO_LAND."""
        if (self.p.name != "px4" or self.activity not in _NEEDS_POSITION or self.landed
                or not rd.gnss_lost(self.fleet, self.i) or not self.armed):
            return
        self.emit(mavlink.MAV_SEVERITY_CRITICAL, "Failsafe activated")
        self._enter(self.p.mode(self.p.land_mode), t)
        self._descend()

    def _descent_speed(self) -> float:
        """PX4: MPC_Z_V_AUTO_DN above MPC_LAND_ALT1, MPC_LAND_SPEED below MPC_LAND_ALT2, linear
        between (FlightTaskAuto::_prepareLandSetpoints). ArduCopter: WPNAV_SPEED_DN, braking to
        LAND_SPEED by LAND_ALT_LOW (Mode::land_run_vertical_control), never slower than LAND_SPEED."""
        o = self.config.outer
        height = max(0.0, -float(self.nav[rec.Z]))
        if self.p.name == "px4":
            f = min(1.0, max(0.0, (height - PX4_LAND_ALT2_M) / (PX4_LAND_ALT1_M - PX4_LAND_ALT2_M)))
            return o.land_speed + f * (o.z_auto_dn - o.land_speed)
        braking = math.sqrt(2.0 * legs.ACCEL_Z * max(0.0, height - ARDUCOPTER_LAND_ALT_LOW_M))
        return min(max(o.z_auto_dn, o.land_speed), max(o.land_speed, braking))

    # --- the ground ------------------------------------------------------------------------
    def _ground_limits(self) -> tuple[ld.Limits, float]:
        """The land detector's limits for this personality, and the low-thrust level (N): derived
        from the configuration, so computed again only when it changes (a Config is immutable)."""
        cfg = self.config
        cached = self._limits
        if cached is not None and cached[0] is cfg:
            return cached[1]
        self._limits = (cfg, self._limits_of(cfg))
        return self._limits[1]

    def _limits_of(self, cfg: Config) -> tuple[ld.Limits, float]:
        if self.p.name == "px4":
            limits = ld.Limits(cfg.landing.z_vel_max, ld.PX4_XY_VEL_MAX, cfg.landing.trigger_s)
        else:
            limits = ld.Limits(ld.ARDUCOPTER_Z_VEL_MAX, math.inf, ld.ARDUCOPTER_TRIGGER_S)
        plant = cfg.plant
        return limits, ld.low_thrust_n(plant.thrust_max_n, plant.mass_kg * plant.gravity_m_s2)

    def _watch_ground(self, w, t: float, dt: float) -> None:
        """Touchdown reports, the land detector, auto-disarm and (ArduCopter) the crash check."""
        contact = bool(w[rec.S_LANDED])  # the physics: resting on the ground
        if contact and not self._in_contact:
            limit = self.config.landing.hard_landing_m_s
            if self._descent_m_s > limit:
                self.emit(mavlink.MAV_SEVERITY_CRITICAL,
                          f"Hard landing: touched down at {self._descent_m_s:.1f} m/s "
                          f"(limit {limit:g} m/s)")
        elif not contact:
            self._descent_m_s = float(w[rec.VZ])
        self._in_contact = contact
        detector = self.detector
        if not w[rec.S_ARMED]:
            detector.force(contact)
            return
        limits, low = self._ground_limits()
        thrust = float(w[rec.U_T])  # in flight the thrust alone says "not quiet": read the rest only then
        quiet = False
        if thrust <= low:
            nav = self.nav
            # Without a position the horizontal velocity is not valid, and PX4's land detector
            # leaves it out (MulticopterLandDetector: v_xy_valid).
            speed = 0.0 if rd.gnss_lost(self.fleet, self.i) else math.hypot(nav[rec.VX], nav[rec.VY])
            quiet = ld.quiet(limits, nav[rec.VZ], speed, thrust, low)
        # In flight, not quiet and not timing a touchdown: the detector has nothing to change.
        if (quiet or detector.landed or detector.since is not None) and \
                detector.update(t, quiet, limits.trigger_s):
            if detector.landed:
                self._landed_t = t
                self.emit(mavlink.MAV_SEVERITY_INFO, "Landing detected")
                if self.activity is Activity.HOLD:
                    sp.ground_idle(w)  # landed: idle thrust, as PX4's position controller
            else:
                self._taken_off = True
                self._landed_t = None
        if detector.landed:
            self._auto_disarm(t)
        elif self.p.crash_check:
            self._check_crash(w, t, dt)

    def _auto_disarm(self, t: float) -> None:
        """PX4: COM_DISARM_LAND after a landing, COM_DISARM_PRFLT if it never took off since
        arming (≤ 0: never). ArduCopter: at once in LAND, else DISARM_DELAY (0: never)."""
        if self._landed_t is None:  # landed without a detection, e.g. armed on the ground
            self._landed_t = t
        landing = self.config.landing
        in_land = self.activity is Activity.LAND
        if self.p.name == "px4":
            delay = landing.disarm_land_s if self._taken_off else landing.disarm_preflight_s
            if delay <= 0.0:
                return
        else:
            landing_now = self._landing()  # LAND and AUTO's landings disarm at touchdown
            delay = 0.0 if landing_now else landing.disarm_land_s
            if delay <= 0.0 and not landing_now:
                return
        if t - self._landed_t < delay - 1e-9:
            return
        if self._taken_off:
            self._disarm("Landed: disarmed")
        else:
            self._disarm(f"Disarmed: no takeoff within {delay:g} s of arming")
        if in_land:
            self._enter(self.p.mode(self.p.after_landing_mode), t)

    def _check_crash(self, w, t: float, dt: float) -> None:
        nav = self.nav
        lean = ld.lean_deg(nav[rec.PHI], nav[rec.THETA])
        if lean < ld.CRASH_LEAN_MIN_DEG or self.mode.name == "ACRO":
            self._crash.reset()
            return
        error = ld.attitude_error_deg((w[rec.C_PHI], w[rec.C_THETA], w[rec.C_PSI]),
                                      (nav[rec.PHI], nav[rec.THETA], nav[rec.PSI]))
        if self._crash.update(t, dt, (nav[rec.VX], nav[rec.VY], nav[rec.VZ]), lean, error, True):
            self.emit(mavlink.MAV_SEVERITY_EMERGENCY,
                      f"Crash: Disarming: AngErr={error:.0f}>{ld.CRASH_ANGLE_ERROR_DEG:.0f}, "
                      f"Accel={self._crash.accel:.1f}<{ld.CRASH_ACCEL_MAX:.1f}")
            self._crash.reset()
            self.fleet.arm(self.i, False)

    def _start_rtl(self) -> None:
        """RTL: climb to RTL_RETURN_ALT / RTL_ALT above home if lower, fly home (or to the rally
        point rally.py picks) at the auto speed, land there (navigator rtl_direct.cpp, ArduCopter mode_rtl.cpp; without their cones)."""
        self.wake()  # (a new leg: the next tick runs whole)
        w, nav = self.row, self.nav
        self._rtl_target, self._rtl_label = self.rally.rtl_destination() if self.rally is not None \
            else ((self.home_ned[0], self.home_ned[1]), "home")
        return_z = self.home_ned[2] - self.config.nav.return_alt_m
        if nav[rec.Z] > return_z:
            self._rtl_phase = "climb"
            self._leg = legs.leg_to(w, (float(nav[rec.X]), float(nav[rec.Y]), return_z))
        else:
            self._rtl_return(float(nav[rec.Z]))

    def _rtl_return(self, z: float) -> None:
        self._rtl_phase = "return"
        self._leg = legs.leg_to(self.row, (*self._rtl_target, z), self._leg)

    def _rtl_step(self, t: float, dt: float) -> None:
        """Climb, then return; home is reached within the acceptance radius (NAV_ACC_RAD /
        WPNAV_RADIUS), where the landing begins while the leg goes on closing on home."""
        nav = self.nav
        self._fly_leg(dt)
        if self._rtl_phase == "climb":
            if self._leg.done and abs(nav[rec.Z] - self._leg.goal[2]) < ALT_REACHED_M:
                self._rtl_return(self._leg.goal[2])
        elif math.hypot(nav[rec.X] - self._rtl_target[0], nav[rec.Y] - self._rtl_target[1]) \
                < self.config.nav.acceptance_radius_m:
            self._rtl_phase = "land"
            self.activity = Activity.LAND
            self.on_change()
            self._descend()
            self.emit(mavlink.MAV_SEVERITY_INFO, f"RTL: landing at {self._rtl_label}")
