"""MAV_CMD_PREFLIGHT_CALIBRATION, played out on simulated time in each autopilot's words.

The simulated sensors are ideal, so nothing is calibrated: what is simulated is the exchange a ground
station drives and parses, with each autopilot's answers and texts.

PX4 (commander/Commander.cpp handle_command; gyro_calibration.cpp, accelerometer_calibration.cpp,
mag_calibration.cpp, calibration_routines.cpp calibrate_from_orientation, calibration_messages.h).
Refused while armed or while a calibration runs (TEMPORARILY_REJECTED). param1 = 1 gyro, param2 = 1
mag, param3 = 1 baro, param5 = 1 accel, param5 = 2 level are ACCEPTED and followed by the "[cal]"
STATUSTEXTs QGroundControl and MAVSDK's calibration plugin parse: "[cal] calibration started: 2
gyro", "[cal] progress <N>", ..., "[cal] calibration done: gyro". Accel and mag ask for the vehicle
to be held on each of six sides; nobody holds a simulated vehicle, so each side is "detected" at once
(down, up, left, right, front, back) and the texts PX4 says around it follow. Durations are shortened
(about 2 s for gyro and level, 1 s per side). All parameters 0 (MAVSDK's cancel) stops a running
calibration with "[cal] calibration cancelled" and, as PX4's routines then do, "[cal] calibration
failed: <sensor>"; with none running it is ACCEPTED and does nothing (PX4's "RC calibration ended").
Calibrations quadsitl does not play (RC, RC trim, airspeed, ESC, temperature, quick) are UNSUPPORTED.

ArduCopter (GCS_Common.cpp handle_command_preflight_calibration and _handle_command_preflight_
calibration, AP_AccelCal.cpp). Armed: "Disarm to allow calibration", FAILED. Gyro (param1 = 1),
level trim (param5 = 2), simple accel (param5 = 4) and the force-saves (param5 = 76, param2 = 76) are
ACCEPTED at once; baro (param3 = 1) says "Updating barometer calibration" and "Barometer calibration
complete". The full accel calibration (param5 = 1) is ACCEPTED and then asks for six positions in
turn: "Place vehicle level and press any key." (CRITICAL) and, every second, a COMMAND_LONG
MAV_CMD_ACCELCAL_VEHICLE_POS with the position to the ground station that started it. The station
confirms a position with MAV_CMD_ACCELCAL_VEHICLE_POS (param1 = the position; Mission Planner) or,
the old way, with any COMMAND_ACK whose command is 1..6 and result 1 (MAVProxy's `accelcal`, QGC); a
confirmation by command turns the "Place vehicle" texts off, as in ArduPilot. Half a second of
samples per position, then "Calibration successful", and from then on ACCELCAL_VEHICLE_POS SUCCESS
every second. Everything else is UNSUPPORTED, as in ArduCopter (its compass calibration is
MAV_CMD_DO_START_MAG_CAL, not this command).
"""

from __future__ import annotations

from collections.abc import Callable

from pymavlink.dialects.v20 import ardupilotmega as mavlink

M = mavlink
ACCEPTED, FAILED = M.MAV_RESULT_ACCEPTED, M.MAV_RESULT_FAILED
TEMP_REJECTED, UNSUPPORTED = M.MAV_RESULT_TEMPORARILY_REJECTED, M.MAV_RESULT_UNSUPPORTED
INFO, CRITICAL = M.MAV_SEVERITY_INFO, M.MAV_SEVERITY_CRITICAL
G = 9.81

Say = Callable[[int, str, bool], None]  # (severity, text, shown on the console too)
Send = Callable[[int, object], None]  # (link index, message)

# --- PX4 ------------------------------------------------------------------------------------------
# detect_orientation_str's names, in its order (the order of the "[cal] pending:" list), with the
# specific force an ideal accelerometer reads on that side (m/s^2, body FRD). PX4 names the side
# facing down: "down" is level, "up" upside down, "front" nose down, "back" tail down.
_SIDES = {"back": (G, 0, 0), "front": (-G, 0, 0), "left": (0, G, 0), "right": (0, -G, 0),
          "up": (0, 0, G), "down": (0, 0, -G)}
SIDE_ORDER = ("down", "up", "left", "right", "front", "back")  # as they are "detected" here
SIDE_S = 1.0  # simulated seconds per side
Line = tuple[float, int, str, bool]  # (time after the start, severity, text, on the console)


def _started(sensor: str) -> Line:
    return (0.0, INFO, f"[cal] calibration started: 2 {sensor}", True)


def _done(at: float, sensor: str) -> Line:
    return (at, INFO, f"[cal] calibration done: {sensor}", True)


def _progress(at: float, percent: int) -> Line:
    return (at, INFO, f"[cal] progress <{percent}>", False)


def _side_done(at: float, side: str) -> Line:
    return (at, INFO, f"[cal] {side} side done, rotate to a different side", False)


def _ramp(sensor: str, seconds: float, step: int) -> list[Line]:
    """gyro, level, baro: started, progress 0..100 in `step`s over `seconds`, done 0.2 s later."""
    n = 100 // step
    return [_started(sensor)] + [_progress(seconds * k / n, k * step) for k in range(n + 1)] \
        + [_done(seconds + 0.2, sensor)]


def _side_lines(at: float, side: str, pending: list[str]) -> list[Line]:
    """calibrate_from_orientation's texts as one side is found (PX4 sends "detected" twice)."""
    detected = (at, INFO, f"[cal] {side} orientation detected", False)
    return [(at, INFO, "[cal] pending: " + " ".join(pending), False),
            (at, INFO, "[cal] hold vehicle still on a pending side", False), detected, detected]


def _oriented(sensor: str, worker: Callable[[float, str, int], list[Line]]) -> list[Line]:
    """accel, mag: the six sides in SIDE_ORDER, each found at once, `worker` measuring it."""
    lines = [_started(sensor)]
    done: set[str] = set()
    for k, side in enumerate(SIDE_ORDER):
        at = 0.1 + k * (SIDE_S + 0.1)
        lines += _side_lines(at, side, [s for s in _SIDES if s not in done])
        lines += worker(at, side, k + 1)
        lines.append(_side_done(at + SIDE_S, side))
        done.add(side)
    return lines + [_done(0.1 + 6 * (SIDE_S + 0.1) + 0.2, sensor)]


def _accel_side(at: float, side: str, count: int) -> list[Line]:
    result = " ".join(f"{x:.3f}" for x in _SIDES[side])
    # accel_calibration_worker reports 17 % per side (so 102 after the sixth), as PX4 does
    return [(at, INFO, f"[cal] Hold still, measuring {side} side", False),
            (at + SIDE_S, INFO, f"[cal] {side} side result: [{result}]", False), _progress(at + SIDE_S, 17 * count)]


def _mag_side(at: float, side: str, count: int) -> list[Line]:
    """mag_calibration_worker's texts; it says "side done" itself, before calibrate_from_orientation
    says it again."""
    lines = [(at, INFO, "[cal] Rotate vehicle around the detected orientation", False),
             (at, INFO, f"[cal] Continue rotation for {side} {SIDE_S:.1f} s", False)]
    base = 100 * (count - 1) // 6
    for k in range(1, 5):  # mag_calibration_worker's per-side progress
        lines.append((at + SIDE_S * k / 4, INFO,
                      f"[cal] {side} side calibration: progress <{base + (100 // 6) * k // 4}>", False))
    return lines + [_side_done(at + SIDE_S, side), _progress(at + SIDE_S, 100 * count // 6)]


def px4_script(p: list[int]) -> tuple[str, list[Line]] | None:
    """(sensor, its lines) for PREFLIGHT_CALIBRATION's parameters, in Commander's order of
    precedence; None for what is not played (UNSUPPORTED)."""
    if p[0] == 1:
        return "gyro", _ramp("gyro", 2.0, 5)
    if p[1] == 1:
        return "mag", _oriented("mag", _mag_side)
    if p[2] == 1:
        return "baro", _ramp("baro", 1.0, 50)
    if p[4] == 1:
        return "accel", _oriented("accel", _accel_side)
    if p[4] == 2:
        return "level", _ramp("level", 2.0, 20)
    return None


class Px4Calibration:
    """One vehicle's PX4 calibration: a script of lines due at simulated times."""

    def __init__(self, say: Say, send: Send) -> None:
        self.say = say
        self._sensor = ""
        self._lines: list[tuple[float, int, str, bool]] = []  # absolute times, in order

    @property
    def busy(self) -> bool:
        return bool(self._lines)

    def command(self, p: list[int], t: float, armed: bool, link: int) -> int:
        if not any(p):  # the cancel (and PX4's "RC calibration ended")
            if self.busy:
                self._lines = []
                self.say(CRITICAL, "[cal] calibration cancelled", True)
                self.say(CRITICAL, f"[cal] calibration failed: {self._sensor}", True)
            return ACCEPTED
        if armed or self.busy:
            return TEMP_REJECTED
        script = px4_script(p)
        if script is None:
            return UNSUPPORTED
        self._sensor, lines = script
        self._lines = sorted(((t + dt, sev, text, con) for dt, sev, text, con in lines), key=lambda x: x[0])
        return ACCEPTED

    def update(self, t: float) -> None:
        while self._lines and self._lines[0][0] <= t + 1e-9:
            _, severity, text, console = self._lines.pop(0)
            self.say(severity, text, console)

    def vehicle_position(self, position: float, t: float) -> int:
        return UNSUPPORTED


# --- ArduCopter ------------------------------------------------------------------------------------
ACCELCAL_POSITIONS = ("level", "on its LEFT side", "on its RIGHT side", "nose DOWN", "nose UP", "on its BACK")
POSITION_REQUEST_S = 1.0  # AP_ACCELCAL_POSITION_REQUEST_INTERVAL_MS
SAMPLE_S = 0.5  # collecting one position's samples
PREFLIGHT_CALIBRATION_ACCELEROMETER_FULL, TRIM, SIMPLE, FORCE_SAVE = 1, 2, 4, 76


class ArduCopterCalibration:
    """One vehicle's ArduCopter calibrations: all immediate except the six-position accel one."""

    def __init__(self, say: Say, send: Send) -> None:
        self.say, self.send = say, send
        self._step = 0  # 1..6 while the accel calibration runs: the position asked for
        self._collecting_until: float | None = None
        self._snoop = True  # confirmations by COMMAND_ACK (and "Place vehicle" texts) until one by command
        self._link = 0  # the link of the station that started it (AP_AccelCal's _gcs)
        self._report_at = 0.0  # next ACCELCAL_VEHICLE_POS
        self._succeeded = False

    @property
    def busy(self) -> bool:
        return self._step > 0

    def command(self, p: list[int], t: float, armed: bool, link: int) -> int:
        if armed:
            self.say(M.MAV_SEVERITY_NOTICE, "Disarm to allow calibration", True)
            return FAILED
        if p[0] == 1:
            return ACCEPTED
        if p[2] == 1:
            self.say(INFO, "Updating barometer calibration", True)
            self.say(INFO, "Barometer calibration complete", True)
            return ACCEPTED
        if p[4] == PREFLIGHT_CALIBRATION_ACCELEROMETER_FULL:
            if not self.busy:  # AP_AccelCal::start does nothing while started
                self._step, self._link, self._snoop, self._succeeded = 0, link, True, False
                self._next_position(t)
            return ACCEPTED
        if p[4] in (TRIM, SIMPLE, FORCE_SAVE) or p[1] == FORCE_SAVE:
            return ACCEPTED
        return UNSUPPORTED

    def _next_position(self, t: float) -> None:
        self._step += 1
        self._collecting_until = None
        if self._snoop:
            self.say(CRITICAL, f"Place vehicle {ACCELCAL_POSITIONS[self._step - 1]} and press any key.", True)
        self._report_at = t  # at once, then every POSITION_REQUEST_S

    def _collect(self, t: float) -> None:
        self._collecting_until = t + SAMPLE_S

    def _waiting(self) -> bool:
        return self.busy and self._collecting_until is None

    def on_command_ack(self, msg, t: float) -> None:
        """The old confirmation (AP_AccelCal::handle_command_ack): any ACK with command 1..6 and
        result 1, whoever sends it."""
        if self._snoop and self._waiting() and msg.command <= 6 and msg.result == TEMP_REJECTED:
            self._collect(t)

    def vehicle_position(self, position: float, t: float) -> int:
        """MAV_CMD_ACCELCAL_VEHICLE_POS from the station (gcs_vehicle_position)."""
        self._snoop = False
        if self._waiting() and position == self._step:
            self._collect(t)
            return ACCEPTED
        return FAILED

    def update(self, t: float) -> None:
        if self.busy and self._collecting_until is not None and t >= self._collecting_until - 1e-9:
            if self._step == len(ACCELCAL_POSITIONS):
                self._step, self._collecting_until, self._succeeded = 0, None, True
                self.say(CRITICAL, "Calibration successful", True)
            else:
                self._next_position(t)
        if (self._waiting() or self._succeeded) and t >= self._report_at - 1e-9:
            self._report_at = t + POSITION_REQUEST_S
            position = self._step if self.busy else M.ACCELCAL_VEHICLE_POS_SUCCESS
            self.send(self._link, M.MAVLink_command_long_message(
                0, 0, M.MAV_CMD_ACCELCAL_VEHICLE_POS, 0, float(position), 0, 0, 0, 0, 0, 0))


def for_personality(name: str, say: Say, send: Send) -> Px4Calibration | ArduCopterCalibration:
    return (Px4Calibration if name == "px4" else ArduCopterCalibration)(say, send)


__all__ = ["ArduCopterCalibration", "Px4Calibration", "for_personality", "px4_script", "SIDE_ORDER"]
