"""The mission runner's protocol core: flies a Mission as a MAVLink client, sans I/O.

Bytes from the vehicle go in with `feed(datagram)`; bytes to send come out of `take_outgoing()`.
The only clock is the vehicle's own simulated time, read from the telemetry it sends
(`time_boot_ms`), so a mission behaves the same at `--speed 1`, `--speed 50` or on a virtual clock.

The timeline is a generator: each action is a small sequential routine that sends messages and
yields a condition to wait for; `feed` resumes it whenever new telemetry makes the condition true.
"""

from __future__ import annotations

import math
import struct
from collections.abc import Callable, Generator
from dataclasses import dataclass, field
from typing import Any

from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from quadsitl.core.attitude import quat_from_euler
from quadsitl.scripted import plans
from quadsitl.scripted.spec import Action, Mission

Wait = Callable[[], bool]
ACK_TIMEOUT_S = 1.0  # simulated seconds before a command is sent again
ACK_TRIES = 3
_INT_TYPES = (mavlink.MAV_PARAM_TYPE_INT8, mavlink.MAV_PARAM_TYPE_INT16, mavlink.MAV_PARAM_TYPE_INT32,
              mavlink.MAV_PARAM_TYPE_UINT8, mavlink.MAV_PARAM_TYPE_UINT16, mavlink.MAV_PARAM_TYPE_UINT32)


class MissionError(RuntimeError):
    """The mission could not be flown (no ACK, command refused, timeout); the message says which."""


@dataclass
class Series:
    t: list[float] = field(default_factory=list)
    v: list[Any] = field(default_factory=list)

    def add(self, t: float, v: Any) -> None:
        self.t.append(t)
        self.v.append(v)


class MissionClient:
    """Flies one Mission against one vehicle (system `target_system`, component 1)."""

    def __init__(self, mission: Mission, target_system: int = 1, system_id: int = 255,
                 component_id: int = 190) -> None:
        self.mission = mission
        self.target = target_system
        self._mav = mavlink.MAVLink(None, srcSystem=system_id, srcComponent=component_id)
        self._mav.robust_parsing = True
        self._out: list[bytes] = []
        self.vehicle_t: float | None = None  # latest simulated time seen (s)
        self.t0: float | None = None  # vehicle time at mission start
        self.series: dict[str, Series] = {k: Series() for k in (
            "roll_deg", "pitch_deg", "yaw_deg", "x_m", "y_m", "z_m", "altitude_m", "vz_m_s",
            "vx_m_s", "vy_m_s", "armed", "landed", "mode", "mission_item", "mission_reached")}
        self.events: list[tuple[float, str]] = []
        self.acks: dict[int, int] = {}  # command → last result
        self.params: dict[str, float] = {}
        self.heartbeat: Any = None
        self.landed_now: bool | None = None  # from the last EXTENDED_SYS_STATE
        self.home_alt_m: float | None = None  # AMSL, from HOME_POSITION
        self.autopilot: int | None = None
        self.rx_messages = 0
        self.setpoints_sent = 0
        self.stream_starts: list[float] = []  # mission time at which each stream action began
        self.action_starts: list[float] = []  # mission time at which action[i] began, in order
        self.error: str | None = None
        self._upload: list | None = None  # the MISSION_ITEM_INTs of an upload in progress
        self.mission_ack: int | None = None  # the result of the last mission upload
        self.done = False
        self._waiting: Wait | None = None
        self._run = self._timeline()
        self._pump()

    # --- I/O surface ---------------------------------------------------------------------
    @property
    def mission_time(self) -> float:
        if self.vehicle_t is None or self.t0 is None:
            return 0.0
        return self.vehicle_t - self.t0

    def feed(self, datagram: bytes) -> None:
        try:
            msgs = self._mav.parse_buffer(datagram) or []
        except Exception:  # a garbled datagram is the vehicle's problem, not the mission's
            msgs = []
        seen_attitude = False
        for msg in msgs:
            if msg.get_srcSystem() == self.target:
                self._on_message(msg)
                seen_attitude |= msg.get_type() == "ATTITUDE"
        self._pump()
        if seen_attitude and self.vehicle_t is not None:
            # "I have acted on everything up to vehicle time t": a TIMESYNC request whose ts1 is
            # the vehicle's own clock. A simulator in lockstep (`quadsitl sim --lockstep`) waits
            # for it before the next tick; any other vehicle just answers it.
            self._send(self._mav.timesync_encode(0, round(self.vehicle_t * 1e9)))

    def _pump(self) -> None:
        while not self.done and (self._waiting is None or self._waiting()):
            self._resume()

    def take_outgoing(self) -> list[bytes]:
        out, self._out = self._out, []
        return out

    # --- telemetry -------------------------------------------------------------------------
    def _on_message(self, msg: Any) -> None:
        self.rx_messages += 1
        kind = msg.get_type()
        boot = getattr(msg, "time_boot_ms", None)
        if boot is not None and kind in ("ATTITUDE", "LOCAL_POSITION_NED", "GLOBAL_POSITION_INT",
                                         "SYSTEM_TIME", "ATTITUDE_QUATERNION"):
            t = boot / 1000.0
            self.vehicle_t = t if self.vehicle_t is None else max(self.vehicle_t, t)
        mt = self.mission_time
        if kind == "ATTITUDE" and self.t0 is not None:
            for name, v in (("roll_deg", msg.roll), ("pitch_deg", msg.pitch), ("yaw_deg", msg.yaw)):
                self.series[name].add(msg.time_boot_ms / 1000.0 - self.t0, math.degrees(v))
        elif kind == "LOCAL_POSITION_NED" and self.t0 is not None:
            t = msg.time_boot_ms / 1000.0 - self.t0
            for name, v in (("x_m", msg.x), ("y_m", msg.y), ("z_m", msg.z), ("altitude_m", -msg.z),
                            ("vz_m_s", msg.vz), ("vx_m_s", msg.vx), ("vy_m_s", msg.vy)):
                self.series[name].add(t, v)
        elif kind == "HEARTBEAT" and msg.get_srcComponent() == 1:
            self.heartbeat = msg
            self.autopilot = msg.autopilot
            if self.t0 is not None:
                self._record_status(mt)
        elif kind == "EXTENDED_SYS_STATE":
            self.landed_now = msg.landed_state == mavlink.MAV_LANDED_STATE_ON_GROUND
            if self.t0 is not None:
                self.series["landed"].add(mt, self.landed_now)
        elif kind == "HOME_POSITION":
            self.home_alt_m = msg.altitude / 1000.0
        elif kind == "COMMAND_ACK":
            self.acks[msg.command] = msg.result
        elif kind == "PARAM_VALUE":
            value = msg.param_value
            if (self.autopilot == mavlink.MAV_AUTOPILOT_PX4
                    and msg.param_type in _INT_TYPES):
                # PX4 sends integers bytewise: the int's four bytes in the float field.
                value = float(struct.unpack("<i", struct.pack("<f", value))[0])
            self.params[msg.param_id] = value
        elif kind == "STATUSTEXT":
            self.events.append((mt, f"vehicle: {msg.text}"))
        elif kind in ("MISSION_REQUEST", "MISSION_REQUEST_INT", "MISSION_ACK", "MISSION_CURRENT",
                      "MISSION_ITEM_REACHED"):
            self._on_mission_message(msg, mt)

    def _on_mission_message(self, msg: Any, mt: float) -> None:
        """The upload's requests and result, and the mission's progress (as series)."""
        kind = msg.get_type()
        if kind == "MISSION_ITEM_REACHED" and self.t0 is not None:
            reached = self.latest("mission_reached") or []
            self.series["mission_reached"].add(mt, reached + [msg.seq])
        elif kind == "MISSION_CURRENT" and self.t0 is not None:
            self.series["mission_item"].add(mt, msg.seq)
        elif getattr(msg, "mission_type", 0) != mavlink.MAV_MISSION_TYPE_MISSION:
            return
        elif kind == "MISSION_ACK":
            self.mission_ack = msg.type
        elif self._upload is not None and msg.seq < len(self._upload):
            self._send(self._upload[msg.seq])  # MISSION_ITEM_INT, whichever request (as MAVSDK)

    def _record_status(self, mt: float) -> None:
        """The armed and mode samples at mission time mt, from the last HEARTBEAT."""
        self.series["armed"].add(mt, self._is_armed())
        self.series["mode"].add(mt, self.mode_name())

    def mode_name(self) -> str:
        hb = self.heartbeat
        if hb is None:
            return "?"
        if hb.autopilot == mavlink.MAV_AUTOPILOT_PX4:
            return mavutil.interpret_px4_mode(hb.base_mode, hb.custom_mode)
        return mavutil.mode_mapping_acm.get(hb.custom_mode, str(hb.custom_mode))

    def latest(self, name: str) -> Any:
        s = self.series[name]
        return s.v[-1] if s.v else None

    # --- the timeline ----------------------------------------------------------------------
    def _resume(self) -> None:
        try:
            self._waiting = next(self._run)
        except StopIteration:
            self.done = True
            self._waiting = None
        except MissionError as exc:
            self.error = str(exc)
            self.done = True
            self._waiting = None
            self.events.append((self.mission_time, f"mission error: {exc}"))

    def _timeline(self) -> Generator[Wait, None, None]:
        yield lambda: self.heartbeat is not None and self.vehicle_t is not None
        self.t0 = self.vehicle_t
        # What the vehicle said before the mission started is its state at t = 0: an expectation
        # whose window opens then compares against it, not against a sample up to 1 s later.
        self._record_status(0.0)
        if self.landed_now is not None:
            self.series["landed"].add(0.0, self.landed_now)
        self.events.append((0.0, f"vehicle {self.target} found, mode {self.mode_name()}"))
        for action in self.mission.actions:
            if action.at is not None:
                at = action.at
                yield lambda: self.mission_time >= at
            self.action_starts.append(self.mission_time)
            self.events.append((self.mission_time, f"action {action.do} {action.args or ''}".rstrip()))
            yield from getattr(self, f"_do_{action.do}")(action)
            self._check_timeout()
        end = self.mission.timeout_s
        last = max([e.end for e in self.mission.expectations] + [self.mission_time])
        stop_at = min(end, last)
        yield lambda: self.mission_time >= stop_at

    def _check_timeout(self) -> None:
        if self.mission_time > self.mission.timeout_s:
            raise MissionError(f"mission timeout: {self.mission.timeout_s} s of simulated time passed")

    def _until(self, cond: Wait, what: str, timeout_s: float) -> Generator[Wait, None, None]:
        deadline = self.mission_time + timeout_s
        yield lambda: cond() or self.mission_time >= deadline or self.mission_time > self.mission.timeout_s
        if not cond():
            raise MissionError(f"{what}: not reached within {timeout_s:g} s of simulated time")

    def _send(self, msg: Any) -> None:
        self._out.append(msg.pack(self._mav))

    def _command(self, command: int, *params: float, name: str) -> Generator[Wait, None, None]:
        p = list(params) + [0.0] * (7 - len(params))
        for _ in range(ACK_TRIES):
            self.acks.pop(command, None)
            self._send(self._mav.command_long_encode(self.target, 1, command, 0, *p))
            deadline = self.mission_time + ACK_TIMEOUT_S
            yield lambda: command in self.acks or self.mission_time >= deadline
            if command in self.acks:
                result = self.acks[command]
                if result != mavlink.MAV_RESULT_ACCEPTED:
                    label = mavlink.enums["MAV_RESULT"][result].name if result in mavlink.enums["MAV_RESULT"] else result
                    raise MissionError(f"{name}: refused by the vehicle ({label})")
                return
        raise MissionError(f"{name}: no COMMAND_ACK after {ACK_TRIES} tries")

    # --- actions -----------------------------------------------------------------------------
    def _do_wait_vehicle(self, a: Action):
        yield from self._until(lambda: self.latest("roll_deg") is not None, "telemetry", 10.0)

    def _do_wait(self, a: Action):
        end = self.mission_time + a.args["duration"]
        yield lambda: self.mission_time >= end

    def _do_set_param(self, a: Action):
        name = a.args["name"].upper()
        value = float(a.args["value"])
        for _ in range(ACK_TRIES):
            self.params.pop(name, None)
            self._send(self._mav.param_set_encode(self.target, 1, name.encode(), value,
                                                  mavlink.MAV_PARAM_TYPE_REAL32))
            deadline = self.mission_time + ACK_TIMEOUT_S
            yield lambda: name in self.params or self.mission_time >= deadline
            if name in self.params:
                got = self.params[name]
                if abs(got - value) > 1e-6 * max(1.0, abs(value)):
                    raise MissionError(f"set_param {name}={value:g}: the vehicle kept {got:g}")
                return
        raise MissionError(f"set_param {name}: no PARAM_VALUE after {ACK_TRIES} tries")

    def _is_armed(self) -> bool:
        hb = self.heartbeat
        return bool(hb and hb.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)

    def _do_arm(self, a: Action):
        force = 21196.0 if a.args.get("force") else 0.0
        yield from self._command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1.0, force, name="arm")
        yield from self._until(self._is_armed, "armed in HEARTBEAT", 3.0)

    def _do_disarm(self, a: Action):
        force = 21196.0 if a.args.get("force") else 0.0
        yield from self._command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0.0, force, name="disarm")
        yield from self._until(lambda: not self._is_armed(), "disarmed in HEARTBEAT", 3.0)

    def _mode_params(self, name: str) -> tuple[float, float, float]:
        name = name.upper()
        if self.autopilot == mavlink.MAV_AUTOPILOT_PX4:
            aliases = {"HOLD": "LOITER", "POSITION": "POSCTL"}
            name = aliases.get(name, name)
            if name not in mavutil.px4_map:
                raise MissionError(f"mode {name}: not a PX4 mode ({', '.join(mavutil.px4_map)})")
            base, main, sub = mavutil.px4_map[name]
            return float(base | mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED), float(main), float(sub)
        aliases = {"HOLD": "LOITER", "OFFBOARD": "GUIDED_NOGPS"}
        name = aliases.get(name, name)
        by_name = {v: k for k, v in mavutil.mode_mapping_acm.items()}
        if name not in by_name:
            raise MissionError(f"mode {name}: not an ArduCopter mode")
        return float(mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED), float(by_name[name]), 0.0

    def _set_mode(self, name: str):
        base, main, sub = self._mode_params(name)
        yield from self._command(mavlink.MAV_CMD_DO_SET_MODE, base, main, sub, name=f"mode {name}")

    def _do_mode(self, a: Action):
        yield from self._set_mode(a.args["name"])

    def _do_hold(self, a: Action):
        yield from self._set_mode("HOLD")

    def _do_takeoff(self, a: Action):
        alt = float(a.args["altitude"])
        target = alt
        if self.autopilot == mavlink.MAV_AUTOPILOT_PX4:
            # PX4 reads NAV_TAKEOFF param 7 as altitude above mean sea level.
            if self.home_alt_m is None:
                yield from self._command(mavlink.MAV_CMD_REQUEST_MESSAGE,
                                         mavlink.MAVLINK_MSG_ID_HOME_POSITION, name="home position")
                yield from self._until(lambda: self.home_alt_m is not None, "HOME_POSITION", 2.0)
            target = alt + self.home_alt_m
        yield from self._command(mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, math.nan, math.nan,
                                 math.nan, target, name="takeoff")
        if a.args.get("wait", True):
            yield from self._until(lambda: (self.latest("altitude_m") or 0.0) >= alt - 0.3,
                                   f"altitude {alt:g} m", max(30.0, 4 * alt))

    def _do_land(self, a: Action):
        yield from self._command(mavlink.MAV_CMD_NAV_LAND, 0, 0, 0, math.nan, math.nan, math.nan,
                                 math.nan, name="land")
        if a.args.get("wait", True):
            yield from self._until(lambda: bool(self.latest("landed")), "landed", 60.0)

    def _do_upload_mission(self, a: Action):
        """The plan's items, uploaded as QGroundControl would for this autopilot (plans.py), then
        (start = true) MISSION_START."""
        items = plans.upload_items(a.args["plan"], ardupilot=self.autopilot != mavlink.MAV_AUTOPILOT_PX4)
        self._upload = [self._mission_item(k, it) for k, it in enumerate(items)]
        try:
            for _ in range(ACK_TRIES):
                self.mission_ack = None
                self._send(self._mav.mission_count_encode(self.target, 1, len(items), 0))
                deadline = self.mission_time + 2.0 + 0.5 * len(items)
                yield lambda: self.mission_ack is not None or self.mission_time >= deadline
                if self.mission_ack is not None:
                    break
        finally:
            self._upload = None
        if self.mission_ack is None:
            raise MissionError(f"upload_mission {a.args['file']}: no MISSION_ACK after {ACK_TRIES} tries")
        if self.mission_ack != mavlink.MAV_MISSION_ACCEPTED:
            name = mavlink.enums["MAV_MISSION_RESULT"][self.mission_ack].name
            raise MissionError(f"upload_mission {a.args['file']}: refused by the vehicle ({name})")
        self.events.append((self.mission_time, f"mission of {len(items)} items uploaded"))
        if a.args.get("start"):
            yield from self._command(mavlink.MAV_CMD_MISSION_START, 0, 0, name="mission start")

    def _mission_item(self, seq: int, it: plans.PlanItem):
        scale = 1e7 if plans.positional(it) else 1.0
        x, y = (round(v * scale) if math.isfinite(v) else 0 for v in (it.lat, it.lon))
        return self._mav.mission_item_int_encode(self.target, 1, seq, it.frame, it.command, int(seq == 0),
                                                 it.autocontinue, *it.params, x, y, it.alt, 0)

    def _do_stream(self, a: Action):
        args = a.args
        period = 1.0 / args.get("rate_hz", 50.0)
        start = self.mission_time
        end = start + args["duration"]
        offboard = args.get("offboard", True)
        mode_pending = offboard
        n = 0
        self.stream_starts.append(start)
        while True:
            next_t = start + n * period
            if next_t >= end:
                break
            yield lambda: self.mission_time >= next_t
            self._send(self._setpoint(args))
            self.setpoints_sent += 1
            n += 1
            if mode_pending and n >= 2:
                mode_pending = False
                base, main, sub = self._mode_params(
                    "OFFBOARD" if args["kind"] in ("attitude", "rates") or self.autopilot == mavlink.MAV_AUTOPILOT_PX4
                    else "GUIDED")
                self.acks.pop(mavlink.MAV_CMD_DO_SET_MODE, None)
                self._send(self._mav.command_long_encode(self.target, 1, mavlink.MAV_CMD_DO_SET_MODE,
                                                         0, base, main, sub, 0, 0, 0, 0))
        if offboard:
            result = self.acks.get(mavlink.MAV_CMD_DO_SET_MODE)
            if result is not None and result != mavlink.MAV_RESULT_ACCEPTED:
                raise MissionError(f"stream: the vehicle refused OFFBOARD/GUIDED (result {result})")

    def _setpoint(self, args: dict[str, Any]) -> Any:
        boot_ms = int(self.mission_time * 1000) & 0xFFFFFFFF
        kind = args["kind"]
        yaw = math.radians(args.get("yaw_deg", 0.0))
        if kind in ("attitude", "rates"):
            thrust = args.get("thrust", 0.5)
            if kind == "attitude":
                q = quat_from_euler(math.radians(args.get("roll_deg", 0.0)),
                                        math.radians(args.get("pitch_deg", 0.0)), yaw)
                mask = 0b00000111  # body rates ignored
                rates = [0.0, 0.0, 0.0]
            else:
                q = [1.0, 0.0, 0.0, 0.0]
                mask = 0b10000000  # attitude ignored
                rates = [math.radians(args.get(k, 0.0)) for k in
                         ("roll_rate_dps", "pitch_rate_dps", "yaw_rate_dps")]
            return self._mav.set_attitude_target_encode(boot_ms, self.target, 1, mask, q, *rates, thrust)
        ignore_acc = 0b111000000
        if kind == "velocity":
            mask = 0b000000111 | ignore_acc | 0b010000000000  # position and yaw rate ignored
            values = (0, 0, 0, args.get("vx", 0.0), args.get("vy", 0.0), args.get("vz", 0.0))
        else:
            mask = 0b000111000 | ignore_acc | 0b010000000000  # velocity and yaw rate ignored
            values = (args.get("x", 0.0), args.get("y", 0.0), args.get("z", 0.0), 0, 0, 0)
        return self._mav.set_position_target_local_ned_encode(
            boot_ms, self.target, 1, mavlink.MAV_FRAME_LOCAL_NED, mask, *values, 0, 0, 0, yaw, 0)
