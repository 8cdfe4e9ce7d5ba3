"""Flying the stored mission: PX4 AUTO_MISSION and ArduCopter AUTO, on simulated time.

`MissionExecutor` is driven by its Vehicle (`enter` on entering the mission mode, `step` every tick
while in it, `reset` on disarming) and writes position targets into the vehicle's row for the
kernel's outer loop, as the other activities do. Each NAV item is flown by a generator that yields
once per tick until the item is done. What it sends (MISSION_CURRENT on a change of the current
item, MISSION_ITEM_REACHED) collects in `outbox` for the simulator to broadcast.

The order of items, read from the autopilots (docs/sitl.md, "Missions"):
- PX4 (navigator/mission*.cpp): items run one after the other; a DO item runs when it is reached.
- ArduCopter (AP_Mission, ArduCopter/mode_auto.cpp): the DO and CONDITION items after a NAV item run
  while that NAV item is flown (a condition holds back the DO items after it until it is met), and
  those still pending when it completes are dropped.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from quadsitl.core import record as rec
from quadsitl.autopilot import setpoints as sp
from quadsitl.autopilot.mission_feasibility import failures
from quadsitl.autopilot.mission_protocol import FENCE, MISSION, RALLY, Item, MissionProtocol
from quadsitl.mavlink.mission_ids import MissionCurrent
from quadsitl.autopilot.legs import leg_to
from quadsitl.autopilot.orbit import ARDU_ACCEL_M_S2, circle_rate, follow_circle

M = mavlink
NAV_LAST = M.MAV_CMD_NAV_LAST  # commands up to this one are NAV items (AP_Mission::is_nav_cmd)
TAKEOFF_DONE_M = 0.1
MIS_TAKEOFF_ALT = 2.5  # m: PX4 climbs at least this high before the first item when started landed
YAW_ACCEPT_PX4_DEG = 12.0  # MIS_YAW_ERR: a waypoint with a yaw is reached once within this
YAW_ACCEPT_ARDUPILOT_DEG = 2.0  # AutoYaw::reached_fixed_yaw_target (CONDITION_YAW)
YAW_RATE_AUTO_DEG_S = 45.0  # PX4 MPC_YAWRAUTO_MAX: the heading target turns at most this fast
LEASH_M = 0.5  # the target runs at most this far ahead of the vehicle (so the speed stays the set one)

# MISSION_CURRENT.mission_state (MISSION_STATE)
NO_MISSION, NOT_STARTED, ACTIVE, PAUSED, COMPLETE = 1, 2, 3, 4, 5


# --- the personality's parameters, one accessor each ----------------------------------------------
def cruise_speed(v) -> float:
    """Horizontal speed between waypoints (m/s): MPC_XY_CRUISE, WPNAV_SPEED (cm/s)."""
    return v.config.outer.xy_cruise  # WPNAV_SPEED for ardupilot, converted by its declaration


def climb_speeds(v) -> tuple[float, float]:
    """(up, down) in missions (m/s): MPC_Z_V_AUTO_UP/DN, WPNAV_SPEED_UP/DN (cm/s)."""
    outer = v.config.outer  # WPNAV_SPEED_UP/DN for ardupilot, converted by their declarations
    return outer.z_auto_up, outer.z_auto_dn


def acceptance(v, item: Item) -> tuple[float, float | None]:
    """(horizontal radius, vertical radius) a waypoint is reached within; a vertical None means one
    3-D radius (ArduCopter's WPNAV_RADIUS). PX4: the item's param 2 if set, else NAV_ACC_RAD, and
    NAV_MC_ALT_RAD."""
    nav = v.config.nav
    if v.p.name == "px4":
        radius = item.param2 if item.command == M.MAV_CMD_NAV_WAYPOINT and math.isfinite(item.param2) \
            and item.param2 > 0.05 else nav.acceptance_radius_m
        return radius, nav.alt_radius_m
    return nav.acceptance_radius_m, None  # WPNAV_RADIUS


def restarts(v) -> bool:
    """ArduCopter MIS_RESTART = 1: re-entering AUTO starts from the first item."""
    return v.p.name != "px4" and v.config.nav.mis_restart == 1


def _finite(x: float, default: float) -> float:
    return x if math.isfinite(x) else default


class MissionExecutor:
    """The mission of one vehicle in flight. to_ned(frame, lat, lon, alt) is Telemetry.to_ned."""

    def __init__(self, vehicle, protocol: MissionProtocol, to_ned: Callable) -> None:
        self.v = vehicle
        self.protocol = protocol
        self.to_ned = to_ned
        self.px4 = vehicle.p.name == "px4"
        self.outbox: list = []
        self.t = 0.0
        self.dt = 0.01
        self.state = NOT_STARTED
        self.seq = 0  # the current item (MISSION_CURRENT.seq)
        self.landing = False  # flying a landing (the vehicle's auto-disarm treats it as LAND)
        self.auto_armed = False  # ArduCopter: allowed to take off (no throttle stick: MISSION_START)
        self._leg: Iterator | None = None
        self._dos: list[int] = []  # ArduCopter: DO/CONDITION items running beside the NAV item
        self._condition: Iterator | None = None
        self._condition_seq = -1
        self._jumps: dict[int, int] = {}
        self._speed_xy: float | None = None  # DO_CHANGE_SPEED overrides
        self._speed_up: float | None = None
        self._speed_dn: float | None = None
        self._yaw: float | None = None  # a heading set by CONDITION_YAW for the current leg
        self._waiting_reported = False
        self.reset()

    # --- the stored mission ----------------------------------------------------------------------
    @property
    def items(self) -> list[Item]:
        return self.protocol.lists[MISSION]

    @property
    def first(self) -> int:
        """The first item flown: ArduPilot's item 0 is home."""
        return 1 if self.protocol.rules.home_is_item_0 else 0

    def has_mission(self) -> bool:
        return len(self.items) > self.first

    def mission_state(self) -> int:
        return NO_MISSION if not self.has_mission() else self.state

    # --- what the vehicle calls ------------------------------------------------------------------
    def refusal(self) -> str | None:
        """Why the mission mode cannot be entered now, or None (PX4: no valid mission; ArduCopter:
        no mission, or armed on the ground without a takeoff first, "Auto: Missing Takeoff Cmd")."""
        if not self.has_mission():
            return "no mission uploaded" if self.px4 else "Auto: no mission"
        infeasible = self.infeasible()
        if infeasible:
            return f"mission check failed ({infeasible[0]})"
        if not self.px4 and self.v.armed and self.v.landed and not self._starts_with_takeoff():
            return "Auto: Missing Takeoff Cmd"
        return None

    def infeasible(self) -> list[str]:
        """PX4: why its feasibility checks refuse the stored mission (mission_feasibility.py);
        ArduCopter has none."""
        if not self.px4 or not self.has_mission():
            return []
        v = self.v
        fence = v.geofence.outside if v.geofence is not None else (lambda n, e, z: None)
        return failures(self.items, v.config.nav, v.home_ned, v.landed,
                        lambda item: self._point(item, self._here()), fence)

    def _starts_with_takeoff(self) -> bool:
        for item in self.items[self.first:]:
            if item.command <= NAV_LAST:
                return item.command in (M.MAV_CMD_NAV_TAKEOFF, M.MAV_CMD_NAV_VTOL_TAKEOFF)
        return False

    def enter(self, t: float) -> None:
        """The mission mode was entered: start, or resume the current item from where the vehicle is
        (PX4 after Hold; ArduCopter with MIS_RESTART 0), or restart (MIS_RESTART 1)."""
        self.t = t
        if self.state == ACTIVE:
            return
        if self.state == NOT_STARTED:
            self._begin(self.seq)
        elif restarts(self.v) or (self.state == COMPLETE and not self.px4):
            self._begin(self.first)  # AP_Mission::start_or_resume: a completed mission starts again
        elif self.state == PAUSED:
            self.state = ACTIVE
            self._start_item(self.seq)
        else:
            self._hold_still()  # PX4: a finished mission holds (or waits, landed)

    def leave(self) -> None:
        """The vehicle left the mission mode: a running mission is paused where it is."""
        if self.state == ACTIVE:
            self.state = PAUSED
        self.landing = False

    def reset(self) -> None:
        """Disarmed, or a new mission: the next start is from the first item, jump counts cleared."""
        self.state = NOT_STARTED
        self._leg = self._condition = None
        self._dos = []
        self._jumps = {}
        self._speed_xy = self._speed_up = self._speed_dn = None
        self.landing = False
        self.auto_armed = False
        self._set_current(self.first if self.has_mission() else 0)

    def mission_changed(self, mission_type: int) -> None:
        """A new mission (or none): PX4 flies it from its first item if in mission mode (navigator);
        ArduCopter restarts if it was flying one ("Auto mission changed, restarted command")."""
        if mission_type == FENCE:
            self._report_infeasible()  # PX4 checks the mission again against a new fence
        if mission_type != MISSION:
            return
        fly = self.v.in_mission_mode and (self.px4 or self.state == ACTIVE)
        self.reset()
        if self._report_infeasible():
            fly = fly and not self.px4
            if self.v.in_mission_mode and self.px4:
                self._hold_still()
        if fly and self.has_mission():
            self._begin(self.first)
        elif fly:
            self._hold_still()

    def _report_infeasible(self) -> bool:
        """PX4 checks a mission when it is stored and says why it will not fly it (STATUSTEXT
        CRITICAL, as mavlink_log_critical); True if it will not."""
        found = self.infeasible()
        for text in found:
            self.v.emit(M.MAV_SEVERITY_CRITICAL, text)
        return bool(found)

    def set_current(self, seq: int) -> bool:
        """MISSION_SET_CURRENT / DO_SET_MISSION_CURRENT: fly item seq next (at once when running)."""
        if not 0 <= seq < len(self.items) or (seq < self.first):
            self.v.emit(M.MAV_SEVERITY_WARNING, f"Mission: item {seq} is not in the mission")
            return False
        if self.state == ACTIVE:
            self._start_item(seq)
        else:
            self.state = NOT_STARTED if self.state == COMPLETE else self.state
            self._set_current(seq)
        return True

    def start_command(self, first: float) -> None:
        """MAV_CMD_MISSION_START: ArduCopter may now take off (it sets auto_armed); PX4 starts at
        param 1 when it names an item."""
        self.auto_armed = True
        if math.isfinite(first) and self.first <= first < len(self.items) and self.px4:
            self._set_current(int(first))
            self.state = NOT_STARTED

    # --- per tick ------------------------------------------------------------------------------
    def step(self, t: float, dt: float) -> None:
        self.t, self.dt = t, dt
        if self.state != ACTIVE:
            return
        if not self.px4 and self.v.landed and not self.auto_armed:
            self._wait_for_start()
            return
        if not self.v.armed and self.px4:
            sp.ground_idle(self.v.row)  # PX4 waits, landed and disarmed, in mission mode
            return
        if not self.v.landed:
            self.auto_armed = True
        self._run_conditions()
        if self._leg is not None and next(self._leg, StopIteration) is StopIteration:
            self._leg = None
            self._reached(self.seq)
            self._advance(self.seq + 1)

    def _wait_for_start(self) -> None:
        sp.ground_idle(self.v.row)
        if not self._waiting_reported:
            self._waiting_reported = True
            self.v.emit(M.MAV_SEVERITY_INFO, "AUTO: waiting for MISSION_START (no throttle to raise)")

    # --- sequencing ------------------------------------------------------------------------------
    def _begin(self, seq: int) -> None:
        self.state = ACTIVE
        self._waiting_reported = False
        if self.px4 and self.v.landed and self.items[seq].command != M.MAV_CMD_NAV_TAKEOFF:
            # PX4 climbs to the minimum altitude before flying the mission from the ground
            self._set_current(seq)
            self._leg = self._then(self._climb(-MIS_TAKEOFF_ALT), lambda: self._start_item(seq))
            return
        self._advance(seq)

    @staticmethod
    def _then(leg: Iterator, after: Callable[[], None]) -> Iterator:
        """leg, then after() (which starts the next leg, flown from the next tick)."""
        yield from leg
        after()
        yield

    def _advance(self, seq: int) -> None:
        """Run items from seq (following jumps, doing DO items as each autopilot does) to the next
        NAV item, and start it; the mission is complete if there is none."""
        for _ in range(10 * len(self.items) + 10):  # a loop of jumps with no NAV item ends
            if seq >= len(self.items):
                return self._complete()
            item = self.items[seq]
            if item.command == M.MAV_CMD_DO_JUMP:
                seq = self._jump(seq, item)
            elif self._is_nav(item):
                return self._start_item(seq)
            elif self.px4:
                self._do(item)
                self._reached(seq)
                seq += 1
            else:
                seq += 1  # ArduCopter ran it beside the previous NAV item (or runs it with the first)
        self.v.emit(M.MAV_SEVERITY_WARNING, "Mission: jumps without a NAV item, mission ended")
        return self._complete()

    def _is_nav(self, item: Item) -> bool:
        # PX4 flies CONDITION_DELAY as NAV_DELAY: the vehicle stops and waits (PX4 mission docs)
        return item.command <= NAV_LAST or (self.px4 and item.command == M.MAV_CMD_CONDITION_DELAY)

    def _jump(self, seq: int, item: Item) -> int:
        target, repeat = int(_finite(item.param1, -1)), int(_finite(item.param2, 0))
        done = self._jumps.get(seq, 0)
        if not self.first <= target < len(self.items) or (repeat >= 0 and done >= repeat):
            return seq + 1
        self._jumps[seq] = done + 1
        return target

    def _start_item(self, seq: int) -> None:
        item = self.items[seq]
        self._set_current(seq)
        self._yaw = None
        self.landing = False
        self._leg = self._nav_leg(item)
        if not self.px4:
            self._dos = self._following_dos(seq)
            if seq == self._first_nav():
                self._dos = self._dos_before(seq) + self._dos
            self._condition = None

    def _first_nav(self) -> int:
        for k in range(self.first, len(self.items)):
            if self._is_nav(self.items[k]):
                return k
        return -1

    def _dos_before(self, seq: int) -> list[int]:
        return [k for k in range(self.first, seq) if self.items[k].command != M.MAV_CMD_DO_JUMP]

    def _following_dos(self, seq: int) -> list[int]:
        out = []
        for k in range(seq + 1, len(self.items)):
            if self._is_nav(self.items[k]) or self.items[k].command == M.MAV_CMD_DO_JUMP:
                break
            out.append(k)
        return out

    def _run_conditions(self) -> None:
        """ArduCopter: the DO items beside the NAV item, each in turn; a CONDITION item holds the
        rest back until it is met."""
        while self._dos or self._condition is not None:
            if self._condition is not None:
                if next(self._condition, StopIteration) is not StopIteration:
                    return
                self._condition = None
                self._reached(self._condition_seq)
                continue
            k = self._dos.pop(0)
            item = self.items[k]
            if M.MAV_CMD_CONDITION_DELAY <= item.command <= M.MAV_CMD_CONDITION_LAST:
                self._condition, self._condition_seq = self._condition_leg(item), k
            else:
                self._do(item)
                self._reached(k)

    def _complete(self) -> None:
        self.state = COMPLETE
        self._leg = None
        self.landing = False
        v = self.v
        v.emit(M.MAV_SEVERITY_INFO, "Mission finished" + ("" if self.px4 else ", loitering"))
        if v.landed:
            sp.ground_idle(v.row)
            if not self.px4 and v.armed:  # ArduCopter exit_mission: landed, it is safe to disarm
                v.disarm("Mission finished: disarmed")
        else:
            self._hold_still()

    def _hold_still(self) -> None:
        w = self.v.row
        if self.v.landed:
            sp.ground_idle(w)
        else:  # hold the target just flown to (a position hold at the vehicle otherwise)
            sp.hold_here(w, float(w[rec.C_X]), float(w[rec.C_Y]), float(w[rec.C_Z]), float(w[rec.C_PSI]))

    def _set_current(self, seq: int) -> None:
        if seq != self.seq or self.protocol.current != seq:
            self.seq = seq
            self.protocol.current = seq
            self.outbox.append(self.current_message())

    def current_fields(self) -> tuple[int, int, int, int]:
        """MISSION_CURRENT: seq, total (65535 with no mission, as PX4), mission_state, mission_mode
        (1 in the mission mode, 2 suspended)."""
        total = len(self.items) if self.items else 0xFFFF
        return (self.seq, total, self.mission_state(), 1 if self.v.in_mission_mode else 2)

    def current_message(self):
        ids = self.protocol.ids
        return MissionCurrent(*self.current_fields(), ids[MISSION], ids[FENCE], ids[RALLY])

    def _reached(self, seq: int) -> None:
        self.outbox.append(M.MAVLink_mission_item_reached_message(seq))
        if not self.px4:
            self.v.emit(M.MAV_SEVERITY_INFO, f"Reached command #{seq}")

    # --- DO items --------------------------------------------------------------------------------
    def _do(self, item: Item) -> None:
        if item.command == M.MAV_CMD_DO_CHANGE_SPEED:
            self._change_speed(item)
        elif item.command == M.MAV_CMD_DO_SET_HOME:
            self._set_home(item)
        # Other DO items (camera, gimbal, servo, ...) have nothing to act on in the simulator.

    def _change_speed(self, item: Item) -> None:
        kind, speed = int(_finite(item.param1, 1)), item.param2
        if not math.isfinite(speed) or (speed <= 0 and not (self.px4 and speed == -1)):
            return
        value = None if speed == -1 else speed  # PX4: -1 restores the default
        if kind in (0, 1):
            self._speed_xy = value
        elif kind == 2 and not self.px4:
            self._speed_up = value
        elif kind == 3 and not self.px4:
            self._speed_dn = value

    def _set_home(self, item: Item) -> None:
        here = self._here()
        use_current = item.param1 >= 0.5 or (item.x == 0 and item.y == 0 and (self.px4 or item.z == 0))
        self.v.home_ned = here if use_current else self._point(item, here)

    # --- geometry ----------------------------------------------------------------------------------
    def _point(self, item: Item, default: tuple[float, float, float]) -> tuple[float, float, float]:
        """The item's position in local NED; lat = lon = 0 is the default's position and (ArduCopter)
        altitude 0 its altitude (ModeAuto::loc_from_cmd)."""
        frame = M.MAV_FRAME_GLOBAL if item.frame == M.MAV_FRAME_MISSION else item.frame
        n, e, d = self.to_ned(frame, item.lat_deg, item.lon_deg, item.z)
        if item.x == 0 and item.y == 0:
            n, e = default[0], default[1]
        if (not self.px4 and item.z == 0) or not math.isfinite(d):
            d = default[2]
        return n, e, d

    def _here(self) -> tuple[float, float, float]:
        """Where the autopilot knows the vehicle is (its estimate, with the filter in the loop)."""
        nav = self.v.nav
        return float(nav[rec.X]), float(nav[rec.Y]), float(nav[rec.Z])

    def _target(self) -> tuple[float, float, float]:
        """Where the vehicle was last sent (a leg starts there, so it continues a track)."""
        w = self.v.row
        if int(w[rec.C_MODE]) & rec.MODE_POS_XY and int(w[rec.C_MODE]) & rec.MODE_POS_Z:
            return float(w[rec.C_X]), float(w[rec.C_Y]), float(w[rec.C_Z])
        return self._here()

    def _speeds(self) -> tuple[float, float, float]:
        v = self.v
        up, dn = climb_speeds(v)
        s = v.config.setpoints
        xy = min(self._speed_xy or cruise_speed(v), v.config.outer.xy_vel_max)
        return xy, min(self._speed_up or up, s.zvel_max_up), min(self._speed_dn or dn, s.zvel_max_dn)

    # --- NAV legs ----------------------------------------------------------------------------------
    def _nav_leg(self, item: Item) -> Iterator:
        c = item.command
        if c in (M.MAV_CMD_NAV_WAYPOINT, M.MAV_CMD_NAV_SPLINE_WAYPOINT, M.MAV_CMD_NAV_LOITER_TO_ALT):
            return self._waypoint(item)
        if c in (M.MAV_CMD_NAV_TAKEOFF, M.MAV_CMD_NAV_VTOL_TAKEOFF):
            return self._takeoff(item)
        if c in (M.MAV_CMD_NAV_LAND, M.MAV_CMD_NAV_VTOL_LAND):
            return self._land(item)
        if c == M.MAV_CMD_NAV_LOITER_UNLIM:
            return self._loiter(item, math.inf)
        if c == M.MAV_CMD_NAV_LOITER_TIME:
            return self._loiter(item, max(0.0, _finite(item.param1, 0.0)))
        if c == M.MAV_CMD_NAV_LOITER_TURNS:
            return self._circle(item)
        if c == M.MAV_CMD_NAV_RETURN_TO_LAUNCH:
            return self._return()
        if c in (M.MAV_CMD_NAV_DELAY, M.MAV_CMD_CONDITION_DELAY):
            return self._delay(item)
        return self._skip(item)

    def _skip(self, item: Item) -> Iterator:
        self.v.emit(M.MAV_SEVERITY_WARNING, f"Skipping cmd #{item.seq}: {item.command} is not simulated")
        return iter(())

    def _goto(self, goal: tuple[float, float, float], radius_xy: float, radius_z: float | None,
              yaw: float | None = None) -> Iterator:
        """Fly a straight track from the last target to goal at the mission speeds: the target runs
        along it (with its velocity fed forward), at most LEASH_M ahead of the vehicle."""
        start = self._target()
        delta = [g - s for g, s in zip(goal, start)]
        dxy, dz = math.hypot(delta[0], delta[1]), delta[2]
        heading = math.atan2(delta[1], delta[0]) if dxy > 1.0 else float(self.v.row[rec.C_PSI])
        s = 0.0
        while True:
            w = self.v.row
            vxy, vup, vdn = self._speeds()
            vz = vdn if dz > 0 else vup
            rate = min(vxy / dxy if dxy > 1e-6 else math.inf, vz / abs(dz) if abs(dz) > 1e-6 else math.inf)
            s = self._progress(s, rate, start, delta)
            feed = [d * rate if s < 1.0 and rate != math.inf else 0.0 for d in delta]
            carrot = [st + s * d for st, d in zip(start, delta)]
            w[rec.C_X], w[rec.C_Y], w[rec.C_Z] = carrot
            w[rec.C_VX], w[rec.C_VY], w[rec.C_VZ] = feed
            self._turn_towards(self._yaw if self._yaw is not None else heading)
            w[rec.C_P] = w[rec.C_Q] = w[rec.C_R] = 0.0
            w[rec.C_MODE] = rec.MODE_POS_XY | rec.MODE_VEL_XY | rec.MODE_POS_Z | rec.MODE_VEL_Z
            if s >= 1.0 or self.px4:
                here = self._here()
                exy = math.hypot(goal[0] - here[0], goal[1] - here[1])
                ez = abs(goal[2] - here[2])
                if (radius_z is None and math.hypot(exy, ez) <= radius_xy) or \
                        (radius_z is not None and exy <= radius_xy and ez <= radius_z):
                    break
            yield
        sp.hold_here(self.v.row, *goal, psi=float(w[rec.C_PSI]))
        if yaw is not None:  # PX4: a waypoint with a heading is reached once the heading is
            yield from self._face(yaw, YAW_ACCEPT_PX4_DEG)

    def _turn_towards(self, psi: float) -> None:
        """The heading target one tick closer to psi, at YAW_RATE_AUTO_DEG_S (a step in the yaw
        reference would shake the paper's attitude loop)."""
        w = self.v.row
        step = math.radians(YAW_RATE_AUTO_DEG_S) * self.dt
        error = math.remainder(psi - float(w[rec.C_PSI]), 2 * math.pi)
        w[rec.C_PSI] = math.remainder(float(w[rec.C_PSI]) + max(-step, min(step, error)), 2 * math.pi)

    def _face(self, psi: float, within_deg: float) -> Iterator:
        """Turn to heading psi; done once the vehicle is within within_deg of it."""
        while abs(math.remainder(float(self.v.nav[rec.PSI]) - psi, 2 * math.pi)) > math.radians(within_deg):
            self._turn_towards(psi)
            yield

    def _progress(self, s: float, rate: float, start, delta) -> float:
        """The target's next fraction of the track: on at the set speed, never behind the vehicle
        (its projection on the track) nor more than LEASH_M ahead of it."""
        length_sq = sum(d * d for d in delta)
        if rate == math.inf or length_sq < 1e-12:
            return 1.0
        here = self._here()
        along = min(1.0, max(0.0, sum((h - st) * d for h, st, d in zip(here, start, delta)) / length_sq))
        return max(along, min(1.0, s + rate * self.dt, along + LEASH_M / math.sqrt(length_sq)))

    def _hold(self, seconds: float) -> Iterator:
        end = self.t + seconds
        while self.t < end - 1e-9:
            yield

    def _waypoint(self, item: Item) -> Iterator:
        goal = self._point(item, self._target())
        radius_xy, radius_z = acceptance(self.v, item)
        yaw = math.radians(item.param4) if self.px4 and math.isfinite(item.param4) else None
        yield from self._goto(goal, radius_xy, radius_z, yaw)
        yield from self._hold(max(0.0, _finite(item.param1, 0.0)))  # hold time (s)

    def _loiter(self, item: Item, seconds: float) -> Iterator:
        goal = self._point(item, self._target())
        radius_xy, radius_z = acceptance(self.v, item)
        yield from self._goto(goal, radius_xy, radius_z)
        yield from self._hold(seconds)

    def _delay(self, item: Item) -> Iterator:
        seconds = _finite(item.param1, 0.0)
        if not self.px4:
            self.v.emit(M.MAV_SEVERITY_INFO, f"Delaying {max(0, int(seconds))} sec")
        self._hold_still()
        yield from self._hold(max(0.0, seconds))

    def _climb(self, z_goal: float) -> Iterator:
        """A vertical takeoff to z_goal (NED) at the climb speed, as the TAKEOFF activity flies it."""
        w = self.v.row
        sp.hold_here(w, z=float(w[rec.Z]))
        w[rec.C_MODE] = rec.MODE_POS_XY | rec.MODE_POS_Z | rec.MODE_VEL_Z
        if self.v.nav[rec.Z] <= z_goal + TAKEOFF_DONE_M:
            return
        self.v.emit(M.MAV_SEVERITY_INFO, f"Mission takeoff to {-z_goal:.1f} m")
        while abs(self.v.nav[rec.Z] - z_goal) >= TAKEOFF_DONE_M:
            up = self._speeds()[1]
            w[rec.C_Z] = max(z_goal, w[rec.C_Z] - up * self.dt)
            w[rec.C_VZ] = -up if w[rec.C_Z] > z_goal else 0.0
            yield
        sp.hold_here(w, z=z_goal)

    def _takeoff(self, item: Item) -> Iterator:
        """PX4: from the ground, climb to the item's altitude (at least MIS_TAKEOFF_ALT), then to its
        position; in the air it is a waypoint. ArduCopter: climb to its altitude where it is (already
        above it: done)."""
        here = self._here()
        goal = self._point(item, here)
        if self.px4:
            if self.v.landed:
                yield from self._climb(min(goal[2], -MIS_TAKEOFF_ALT))
            radius_xy, radius_z = acceptance(self.v, item)
            yield from self._goto(goal, radius_xy, radius_z)
        else:
            yield from self._climb(min(goal[2], here[2] - (1.0 if self.v.landed else 0.0)))

    def _land(self, item: Item) -> Iterator:
        """Fly to the item's position at the current altitude (if it has one), then descend at
        MPC_LAND_SPEED until the land detector says landed."""
        if item.x != 0 or item.y != 0:
            here = self._here()
            goal = self._point(item, here)
            radius_xy, radius_z = acceptance(self.v, item)
            yield from self._goto((goal[0], goal[1], here[2]), radius_xy, radius_z)
        yield from self._descend()

    def _descend(self) -> Iterator:
        w = self.v.row
        sp.hold_here(w, float(w[rec.C_X]), float(w[rec.C_Y]))
        w[rec.C_VZ] = self.v.config.outer.land_speed
        w[rec.C_MODE] = rec.MODE_POS_XY | rec.MODE_VEL_Z
        self.landing = True
        while not self.v.landed:
            yield
        if not self.px4:  # ArduCopter stays on the NAV_LAND item; it disarms (the vehicle does it)
            while self.v.armed:
                yield
        self.landing = False
        sp.ground_idle(w)

    def _return(self) -> Iterator:
        """NAV_RETURN_TO_LAUNCH as the RTL mode flies it: climb to RTL_RETURN_ALT / RTL_ALT above
        home if lower, fly home, land."""
        here = self._here()
        z = min(here[2], self.v.home_ned[2] - self.v.config.nav.return_alt_m)
        yield from self._climb(z)
        home = self.v.home_ned
        radius_xy, radius_z = acceptance(self.v, self.items[self.seq])
        yield from self._goto((home[0], home[1], z), min(radius_xy, 1.0), radius_z)
        yield from self._descend()

    def _circle(self, item: Item) -> Iterator:
        """ArduCopter NAV_LOITER_TURNS: to the circle's edge, then param 1 turns of radius param 3
        (negative counter-clockwise; 0: CIRCLE_RADIUS) at |CIRCLE_RATE| or slower (AC_Circle's
        limits, reached at its angular acceleration), nose to the centre; the target on the circle is orbit.py's, with the centripetal
        acceleration fed forward, so the vehicle flies the item's radius."""
        center = self._point(item, self._target())
        radius = abs(_finite(item.param3, 0.0)) or self.v.config.orbit.circle_radius_m
        sign = -1.0 if item.param3 < 0 else 1.0
        here = self._here()
        angle = math.atan2(here[1] - center[1], here[0] - center[0])
        edge = (center[0] + radius * math.cos(angle), center[1] + radius * math.sin(angle), center[2])
        yield from self._arrive(edge, self.v.config.nav.acceptance_radius_m)
        turns = max(0.0, _finite(item.param1, 1.0))
        swept = rate = 0.0
        while swept < turns * 2 * math.pi:
            limit = abs(circle_rate(math.radians(self.v.config.orbit.circle_rate_deg_s), radius, self._speeds()[0]))
            rate = min(limit, rate + ARDU_ACCEL_M_S2 / radius * self.dt)  # AC_Circle's angular acceleration
            swept += rate * self.dt
            w = self.v.row
            un, ue, *_ = follow_circle(w, center, radius, angle + sign * swept, sign * rate * radius,
                                       self.v.config.outer.xy_vel_p)
            w[rec.C_Z], w[rec.C_VZ] = center[2], 0.0
            w[rec.C_MODE] = rec.MODE_POS_XY | rec.MODE_VEL_XY | rec.MODE_POS_Z
            self._turn_towards(math.atan2(-ue, -un))
            yield
        sp.hold_here(self.v.row, float(self.v.row[rec.C_X]), float(self.v.row[rec.C_Y]), center[2])

    def _arrive(self, goal: tuple[float, float, float], radius: float) -> Iterator:
        """Fly to goal and stop there: legs.py's braking leg (AC_WPNav arrives at rest at a
        destination with no next one, as the circle's edge is), done once the target is there and
        the vehicle within radius."""
        leg = leg_to(self.v.row, goal)
        while not leg.done or math.dist(goal, self._here()) > radius:
            leg.step(self.v.row, self.dt, *self._speeds())
            yield

    # --- CONDITION items (ArduCopter) -----------------------------------------------------------------
    def _condition_leg(self, item: Item) -> Iterator:
        if item.command == M.MAV_CMD_CONDITION_DELAY:
            return self._hold(max(0.0, _finite(item.param1, 0.0)))
        if item.command == M.MAV_CMD_CONDITION_YAW:
            return self._turn(item)
        if item.command == M.MAV_CMD_CONDITION_DISTANCE:
            return self._within(max(0.0, _finite(item.param1, 0.0)))
        return iter(())

    def _turn(self, item: Item) -> Iterator:
        """CONDITION_YAW: param 1 the heading (deg), param 4 = 1 relative (param 3 = -1 to the left),
        held for the rest of the leg; met within 2 deg."""
        psi = float(self.v.row[rec.PSI])
        angle = math.radians(_finite(item.param1, 0.0))
        if item.param4 > 0:
            angle = psi + (-angle if item.param3 < 0 else angle)
        self._yaw = math.remainder(angle, 2 * math.pi)
        yield from self._face(self._yaw, YAW_ACCEPT_ARDUPILOT_DEG)

    def _within(self, metres: float) -> Iterator:
        """CONDITION_DISTANCE: met once within this distance of the current NAV item's target."""
        goal = self._point(self.items[self.seq], self._here())
        while math.dist(goal, self._here()) >= metres:
            yield


__all__ = ["MissionExecutor", "cruise_speed", "climb_speeds", "acceptance", "restarts",
           "NO_MISSION", "NOT_STARTED", "ACTIVE", "PAUSED", "COMPLETE"]
