"""Telemetry: the messages of a vehicle and per-link stream timers on simulated time (so a stream at
50 Hz is 50 Hz of simulated time at any --speed).

The messages computed from the vehicle's record are defined once, in `MESSAGES` below: per field,
an expression over the record's columns, the vehicle's constants and the time. Every encoder is
derived from it (`autopilot/messages.py`): `Telemetry.build`, the compiled framer of every link, and the
Python path of values the compiled one cannot vouch for. The messages that come from the
autopilot's state rather than the record are `Telemetry.*_fields` methods (and AUTOPILOT_VERSION's
builder); they too are packed from those fields on every path.
"""

from __future__ import annotations

import heapq
import math
from dataclasses import dataclass
from functools import partial

import numpy as np
from numba import njit

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from quadsitl.core import record as rec
from quadsitl.core.attitude import quat_from_euler
from quadsitl.autopilot import prearm
from quadsitl.autopilot import readings as rd
from quadsitl.autopilot import battery_failsafe
from quadsitl.autopilot import manual_control as mc
from quadsitl.autopilot.messages import Message, Table, encoders
from quadsitl.autopilot.modes import base_mode
from quadsitl.autopilot.vehicle import Vehicle

M = mavlink
EARTH_RADIUS_M = 6378137.0

# How a global frame's altitude reads (COMMAND_INT, MISSION_ITEM, SET_POSITION_TARGET_GLOBAL_INT)
ALT_AMSL = (M.MAV_FRAME_GLOBAL, M.MAV_FRAME_GLOBAL_INT)
ALT_ABOVE_HOME = (M.MAV_FRAME_GLOBAL_RELATIVE_ALT, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT)
ALT_ABOVE_GROUND = (M.MAV_FRAME_GLOBAL_TERRAIN_ALT, M.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT)
GLOBAL_FRAMES = ALT_AMSL + ALT_ABOVE_HOME + ALT_ABOVE_GROUND

# Default stream rates (Hz), the same on every link; MAV_CMD_SET_MESSAGE_INTERVAL changes them per link.
DEFAULT_RATES_HZ: dict[int, float] = {
    M.MAVLINK_MSG_ID_HEARTBEAT: 1.0,
    M.MAVLINK_MSG_ID_SYS_STATUS: 1.0,
    M.MAVLINK_MSG_ID_ATTITUDE: 50.0,
    M.MAVLINK_MSG_ID_ATTITUDE_QUATERNION: 50.0,
    M.MAVLINK_MSG_ID_LOCAL_POSITION_NED: 50.0,
    M.MAVLINK_MSG_ID_ATTITUDE_TARGET: 10.0,
    M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: 10.0,
    M.MAVLINK_MSG_ID_GPS_RAW_INT: 1.0,
    M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: 1.0,
    M.MAVLINK_MSG_ID_HOME_POSITION: 0.5,
    M.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW: 10.0,
    M.MAVLINK_MSG_ID_SYSTEM_TIME: 1.0,
    M.MAVLINK_MSG_ID_BATTERY_STATUS: 1.0,
    M.MAVLINK_MSG_ID_VFR_HUD: 4.0,
    M.MAVLINK_MSG_ID_RC_CHANNELS: 5.0,  # PX4 mavlink_main's normal mode
}
# What a personality streams at another rate: ArduCopter sends RC_CHANNELS in the RC_CHANNELS stream
# with SERVO_OUTPUT_RAW, so at the rate SERVO_OUTPUT_RAW has here.
PERSONALITY_RATES_HZ: dict[str, dict[int, float]] = {
    "ardupilot": {M.MAVLINK_MSG_ID_RC_CHANNELS: DEFAULT_RATES_HZ[M.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW]},
}
RSSI_UNKNOWN = 255  # RC_CHANNELS: no receiver, no signal strength


def default_rates(personality: str = "px4") -> dict[int, float]:
    """The stream rates (Hz) a vehicle of this personality starts with."""
    return {**DEFAULT_RATES_HZ, **PERSONALITY_RATES_HZ.get(personality, {})}

# SYS_STATUS sensor bits: what the simulated vehicle has (present, enabled, and healthy). The geofence
# bit is present and enabled only while the fence is on (geofence.py); its health bit is set unless
# the fence is breached, because MAVProxy's fence module announces "fence breach" when it is clear.
_SENSORS = (
    M.MAV_SYS_STATUS_SENSOR_3D_GYRO | M.MAV_SYS_STATUS_SENSOR_3D_ACCEL | M.MAV_SYS_STATUS_SENSOR_3D_MAG
    | M.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE | M.MAV_SYS_STATUS_SENSOR_GPS
    | M.MAV_SYS_STATUS_SENSOR_ANGULAR_RATE_CONTROL | M.MAV_SYS_STATUS_SENSOR_ATTITUDE_STABILIZATION
    | M.MAV_SYS_STATUS_SENSOR_YAW_POSITION | M.MAV_SYS_STATUS_SENSOR_Z_ALTITUDE_CONTROL
    | M.MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL | M.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS
    | M.MAV_SYS_STATUS_AHRS | M.MAV_SYS_STATUS_SENSOR_BATTERY | M.MAV_SYS_STATUS_PREARM_CHECK
)
_FENCE = M.MAV_SYS_STATUS_GEOFENCE
# AUTOPILOT_VERSION capabilities: what the vehicle serves. Not MISSION_INT / MISSION_FLOAT (no mission
# is stored: MAVSDK then refuses mission transfers at once instead of uploading into a refusal), not
# FTP (every file operation is answered NAK), no fence, rally, terrain or flight termination.
CAPABILITIES = (
    M.MAV_PROTOCOL_CAPABILITY_MAVLINK2 | M.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
    | M.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT | M.MAV_PROTOCOL_CAPABILITY_SET_ATTITUDE_TARGET
    | M.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
    | M.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_GLOBAL_INT
    # mission_protocol.py: missions as MISSION_ITEM_INT, and the fence and rally lists (stored)
    | M.MAV_PROTOCOL_CAPABILITY_MISSION_INT | M.MAV_PROTOCOL_CAPABILITY_MISSION_FENCE
    | M.MAV_PROTOCOL_CAPABILITY_MISSION_RALLY
)


def _centiamps(current_a: float) -> int:
    return -1 if current_a < 0 else min(round(current_a * 100), 32767)


def _percent(fraction: float) -> int:
    return round(100 * fraction)


def lat_of(lat_deg: float, north_m: float) -> float:
    """The latitude north_m north of lat_deg (flat earth)."""
    return lat_deg + math.degrees(north_m / EARTH_RADIUS_M)


def lon_of(lon_deg: float, east_radius_m: float, east_m: float) -> float:
    """The longitude east_m east of lon_deg, where a radian of longitude is east_radius_m."""
    return lon_deg + math.degrees(east_m / east_radius_m)


# The same, compiled for the compiled telemetry framer (numba's degrees multiplies by CPython's constant)
lat_of_compiled = njit(cache=True, inline="always")(lat_of)
lon_of_compiled = njit(cache=True, inline="always")(lon_of)


@dataclass(frozen=True)
class Home:
    lat_deg: float = 47.397742  # PX4 SITL's default home (Zurich)
    lon_deg: float = 8.545594
    alt_m: float = 488.0  # AMSL

    @property
    def east_radius_m(self) -> float:
        """Metres east per radian of longitude here."""
        return EARTH_RADIUS_M * math.cos(math.radians(self.lat_deg))

    def offset(self, north_m: float, east_m: float, up_m: float = 0.0) -> Home:
        """The geodetic point north_m, east_m (and up_m) from here (flat earth, fine over km)."""
        return Home(lat_of(self.lat_deg, north_m), lon_of(self.lon_deg, self.east_radius_m, east_m),
                    self.alt_m + up_m)

    def ned(self, lat_deg: float, lon_deg: float, alt_m: float) -> tuple[float, float, float]:
        """The inverse of offset: local NED (m) of a geodetic point, altitude AMSL."""
        north = math.radians(lat_deg - self.lat_deg) * EARTH_RADIUS_M
        east = math.radians(lon_deg - self.lon_deg) * EARTH_RADIUS_M * math.cos(math.radians(self.lat_deg))
        return north, east, self.alt_m - alt_m


class Telemetry:
    """Builds the messages of one vehicle. `origin` is the geodetic point of the local NED origin
    (the home at start: the vehicle's `home_ned` moves the home, never the origin); `epoch_s` is the
    Unix time of simulated t = 0; `messages`: the definitions of the record's messages (default
    `MESSAGES`)."""

    def __init__(self, vehicle: Vehicle, origin: Home, epoch_s: float, messages: Table | None = None) -> None:
        self.v = vehicle
        self.origin = origin
        self.epoch_s = epoch_s
        self.builders = {
            M.MAVLINK_MSG_ID_HEARTBEAT: self.heartbeat,
            M.MAVLINK_MSG_ID_SYS_STATUS: self.sys_status,
            M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: self.extended_sys_state,
            M.MAVLINK_MSG_ID_HOME_POSITION: self.home_position,
            M.MAVLINK_MSG_ID_SYSTEM_TIME: self.system_time,
            M.MAVLINK_MSG_ID_BATTERY_STATUS: self.battery_status,
            M.MAVLINK_MSG_ID_RC_CHANNELS: self.rc_channels,
            M.MAVLINK_MSG_ID_MISSION_CURRENT: self.mission_current,
            M.MAVLINK_MSG_ID_AUTOPILOT_VERSION: self.autopilot_version,
        }
        # msg id → the constructor's fields at t, where a message has them (every path packs those)
        self.fields = {cls.id: partial(fields, self) for cls, fields, _ in FROM_FIELDS}
        self.encoders = encoders(MESSAGES if messages is None else messages)
        for msg_id in self.encoders.ids:
            self.builders[msg_id] = partial(self.encoders.build, self, msg_id)
            self.fields[msg_id] = partial(self.encoders.fields, self, msg_id)
        # The sensors' and the filter's messages (off by default: SET_MESSAGE_INTERVAL streams
        # them); GPS_RAW_INT reports the receiver's fixes when the vehicle has one.
        status = (M.MAVLink_estimator_status_message, Telemetry.estimator_status_fields) \
            if vehicle.p.name == "px4" else (M.MAVLink_ekf_status_report_message, Telemetry.ekf_status_report_fields)
        wind = (M.MAVLink_wind_cov_message, Telemetry.wind_cov_fields) if vehicle.p.name == "px4" \
            else (M.MAVLink_wind_message, Telemetry.wind_fields)
        self._gps_raw_int_record = self.fields.get(M.MAVLINK_MSG_ID_GPS_RAW_INT)
        # LOCAL_POSITION_NED_COV only where the vehicle runs the filter (neither autopilot streams it
        # by default: PX4 1.15 has no such stream, ArduCopter never sends it).
        covariance = ((M.MAVLink_local_position_ned_cov_message, Telemetry.local_position_ned_cov_fields),) \
            if vehicle.config.sensors.enabled else ()
        anew = SENSOR_MESSAGES + (status, wind) + covariance
        for cls, fields in anew:
            self.fields[cls.id] = partial(fields, self)
            self.builders[cls.id] = partial(self._from_fields, cls, self.fields[cls.id])
        # What the compiled framer frames: the table's messages not defined anew here (GPS_RAW_INT
        # reads the receiver when there is one); the others are packed from their fields.
        self.compiled = self.encoders.compiled - {cls.id for cls, _ in anew}

    def build(self, msg_id: int, t: float):
        return self.builders[msg_id](t)

    @property
    def home(self) -> Home:
        """The current home: what HOME_POSITION reports, where RTL returns and relative altitudes
        start."""
        north, east, down = self.v.home_ned
        return self.origin.offset(north, east, -down)

    def to_ned(self, frame: int, lat_deg: float, lon_deg: float,
               alt_m: float) -> tuple[float, float, float]:
        """Local NED of a global point whose altitude is in `frame` (one of GLOBAL_FRAMES): AMSL,
        above home, or above the terrain, which is flat at the origin's altitude. NaN stays NaN."""
        north, east, down = self.origin.ned(lat_deg, lon_deg, alt_m)
        if frame in ALT_ABOVE_HOME:
            down = self.v.home_ned[2] - alt_m
        elif frame in ALT_ABOVE_GROUND:
            down = -alt_m
        return north, east, down

    @staticmethod
    def _from_fields(cls, fields, t: float):
        return cls(*fields(t))

    # --- helpers ---------------------------------------------------------------------------
    @staticmethod
    def _ms(t: float) -> int:
        return int(round(t * 1e3)) & 0xFFFFFFFF

    @staticmethod
    def _us(t: float) -> int:
        return int(round(t * 1e6))

    # --- builders --------------------------------------------------------------------------
    # The messages of the autopilot's state come as their fields (the constructor's arguments,
    # extensions left at their defaults may be left out): the builder makes the pymavlink object from
    # them, and the streamer packs them straight into a payload (fastpack.Layout.pack_fields).
    def heartbeat_fields(self, t: float) -> tuple:
        v = self.v
        if v.fleet.status(v.i) != rec.STATUS_OK:
            status = M.MAV_STATE_CRITICAL
        else:
            status = M.MAV_STATE_ACTIVE if v.armed else M.MAV_STATE_STANDBY
        return (M.MAV_TYPE_QUADROTOR, v.p.autopilot, base_mode(v.mode, v.armed), v.mode.custom_mode, status, 3)

    def heartbeat(self, t: float):
        return M.MAVLink_heartbeat_message(*self.heartbeat_fields(t))

    errors = None  # () → (drop_rate_comm, errors_comm, errors_count1..4); see autopilot/health.py

    def sys_status_fields(self, t: float) -> tuple:
        errors = self.errors() if self.errors is not None else (0, 0, 0, 0, 0, 0)
        fence = self.v.geofence.sys_status_bits() if self.v.geofence is not None else (0, 0, _FENCE)
        b = battery_failsafe.pack(self.v)
        return (_SENSORS | fence[0], _SENSORS | fence[1], prearm.health(self.v, _SENSORS, _SENSORS) | fence[2],
                0, round(b.voltage_v * 1e3), _centiamps(b.current_a), _percent(b.remaining), *errors)

    def sys_status(self, t: float):
        return M.MAVLink_sys_status_message(*self.sys_status_fields(t))

    def extended_sys_state_fields(self, t: float) -> tuple:
        return (M.MAV_VTOL_STATE_UNDEFINED, self.v.landed_state())

    def extended_sys_state(self, t: float):
        return M.MAVLink_extended_sys_state_message(*self.extended_sys_state_fields(t))

    def home_position_fields(self, t: float) -> tuple:
        h = self.home
        return (int(round(h.lat_deg * 1e7)), int(round(h.lon_deg * 1e7)), int(round(h.alt_m * 1e3)),
                *self.v.home_ned, (1.0, 0.0, 0.0, 0.0), 0.0, 0.0, 0.0, self._us(t))

    def home_position(self, t: float):
        return M.MAVLink_home_position_message(*self.home_position_fields(t))

    def rc_channels_fields(self, t: float) -> tuple:
        """The sticks the vehicle flies (manual_control.ManualControl.channels); chancount: the
        highest channel that carries one."""
        chans = self.v.manual.channels(t)
        if chans is mc.NO_CHANNELS:  # (most vehicles, most of the time)
            return (self._ms(t), 0, *chans, RSSI_UNKNOWN)
        count = max((k + 1 for k, c in enumerate(chans) if c != mc.RC_UNUSED), default=0)
        return (self._ms(t), count, *chans, RSSI_UNKNOWN)

    def rc_channels(self, t: float):
        return M.MAVLink_rc_channels_message(*self.rc_channels_fields(t))

    def system_time_fields(self, t: float) -> tuple:
        return (int((self.epoch_s + t) * 1e6), self._ms(t))

    def system_time(self, t: float):
        return M.MAVLink_system_time_message(*self.system_time_fields(t))

    def battery_status_fields(self, t: float) -> tuple:
        b = battery_failsafe.pack(self.v)
        used = -1 if b.used_mah < 0 else round(b.used_mah)
        state = battery_failsafe.CHARGE_STATE[self.v.battery.level]
        return (0, M.MAV_BATTERY_FUNCTION_ALL, M.MAV_BATTERY_TYPE_LIPO, 2500,
                (min(round(b.voltage_v * 1e3), 65534),) + (65535,) * 9, _centiamps(b.current_a), used,
                -1, _percent(b.remaining), round(b.time_remaining_s), state)

    def battery_status(self, t: float):
        return M.MAVLink_battery_status_message(*self.battery_status_fields(t))

    # The sensors' messages: the simulated sensors' readings with SIM_SENSORS 1 (perfect readings
    # of the truth without), the filter's status, and the truth itself (SIM_STATE).
    def highres_imu_fields(self, t: float) -> tuple:
        r = rd.readings(self.v.fleet, self.v.i)
        alt = self.origin.alt_m + r.baro_alt_m
        return (self._us(t), *r.accel, *r.gyro, *r.mag, rd.pressure_hpa(alt), 0.0, alt,
                rd.temperature_c(alt), _HIGHRES_ALL, 0)

    def scaled_imu_fields(self, t: float) -> tuple:
        r = rd.readings(self.v.fleet, self.v.i)
        alt = self.origin.alt_m + r.baro_alt_m
        return (self._ms(t), *(_int16(a / G0 * 1e3) for a in r.accel), *(_int16(g * 1e3) for g in r.gyro),
                *(_int16(m * 1e3) for m in r.mag), _int16(rd.temperature_c(alt) * 100))

    def scaled_pressure_fields(self, t: float) -> tuple:
        r = rd.readings(self.v.fleet, self.v.i)
        alt = self.origin.alt_m + r.baro_alt_m
        return (self._ms(t), rd.pressure_hpa(alt), 0.0, _int16(rd.temperature_c(alt) * 100), 0)

    def gps_raw_int_fields(self, t: float) -> tuple:
        """The receiver's last fix with SIM_SENSORS 1 (its noise, its latency, its fix type); the
        record's definition (MESSAGES) otherwise."""
        v = self.v
        if not (v.fleet.aux.shape[1] and v.row[rec.K_SENSORS]) and self._gps_raw_int_record:
            return self._gps_raw_int_record(t)
        r = rd.readings(v.fleet, v.i)
        s = v.config.sensors
        x, y, z, vn, ve, vd = r.gps
        o = self.origin
        alt_mm = round((o.alt_m - z) * 1e3)
        return (self._us(t), r.fix_type, round(lat_of(o.lat_deg, x) * 1e7),
                round(lon_of(o.lon_deg, o.east_radius_m, y) * 1e7), alt_mm, round(s.gps_hdop * 100),
                round(s.gps_vdop * 100), round(math.hypot(vn, ve) * 100),
                round(math.degrees(math.atan2(ve, vn)) * 100) % 36000, r.satellites, alt_mm,
                round(s.gps_h_noise * 1e3), round(s.gps_v_noise * 1e3), round(s.gps_vel_noise * 1e3), 0, 0)

    def sim_state_fields(self, t: float) -> tuple:
        """The truth: attitude, specific force, rates, position, velocity."""
        w, o = self.v.row, self.origin
        phi, theta, psi = (float(w[c]) for c in (rec.PHI, rec.THETA, rec.PSI))
        lat, lon = lat_of(o.lat_deg, float(w[rec.X])), lon_of(o.lon_deg, o.east_radius_m, float(w[rec.Y]))
        return (*quat_from_euler(phi, theta, psi), phi, theta, math.remainder(psi, 2 * math.pi),
                *rd.true_specific_force(self.v.fleet, self.v.i), *(float(w[c]) for c in (rec.P, rec.Q, rec.R)),
                lat, lon, o.alt_m - float(w[rec.Z]), 0.0, 0.0,
                *(float(w[c]) for c in (rec.VX, rec.VY, rec.VZ)), round(lat * 1e7), round(lon * 1e7))

    def _estimator_flags(self) -> tuple[int, rd.FilterStatus]:
        f = rd.filter_status(self.v.fleet, self.v.i)
        flags = _ESTIMATOR_OK
        if rd.gnss_lost(self.v.fleet, self.v.i):
            flags &= ~_ESTIMATOR_GNSS  # no GNSS fused for EKF2_NOAID_TOUT: dead reckoning only
        return flags, f

    def estimator_status_fields(self, t: float) -> tuple:
        """PX4's ESTIMATOR_STATUS: the flags of what the filter provides, its test ratios."""
        flags, f = self._estimator_flags()
        return (self._us(t), flags, f.vel_ratio, f.pos_ratio, f.hgt_ratio, f.mag_ratio, 0.0, 0.0,
                f.pos_horiz_accuracy, f.pos_vert_accuracy)

    def ekf_status_report_fields(self, t: float) -> tuple:
        """ArduPilot's EKF_STATUS_REPORT: the same flags; its "variances" are the square roots of
        the test ratios (NavEKF3 getVariances)."""
        flags, f = self._estimator_flags()
        return (flags, math.sqrt(f.vel_ratio), math.sqrt(f.pos_ratio), math.sqrt(f.hgt_ratio),
                math.sqrt(f.mag_ratio), 0.0, 0.0)

    def local_position_ned_cov_fields(self, t: float) -> tuple:
        """The filter's estimate of now with its covariance (rd.estimate_with_covariance); the
        state the autopilot reports, covariance unknown (NaN first, as the message says), while the
        filter is not running."""
        e = rd.estimate_with_covariance(self.v.fleet, self.v.i)
        if e is None:
            w = self.v.reported_row
            state = tuple(float(w[c]) for c in range(rec.X, rec.VZ + 1))
            return (self._us(t), M.MAV_ESTIMATOR_TYPE_AUTOPILOT, *state, 0.0, 0.0, 0.0, (math.nan,) + (0.0,) * 44)
        return (self._us(t), M.MAV_ESTIMATOR_TYPE_AUTOPILOT, *e.position, *e.velocity, *e.acceleration,
                e.covariance)

    def _true_wind(self) -> tuple[float, float, float]:
        w = self.v.row
        return float(w[rec.WIND_N]), float(w[rec.WIND_E]), float(w[rec.WIND_D])

    def wind_cov_fields(self, t: float) -> tuple:
        """PX4's WIND_COV, with the simulator's TRUE wind of the last tick (the air's NED velocity),
        not an estimate (no estimator here estimates the wind): variances and accuracies 0, the
        altitude AMSL of the vehicle."""
        n, e, d = self._true_wind()
        return (self._us(t), n, e, d, 0.0, 0.0, self.origin.alt_m - float(self.v.row[rec.Z]), 0.0, 0.0)

    def wind_fields(self, t: float) -> tuple:
        """ArduPilot's WIND, with the TRUE wind, as ArduPilot packs its estimate (GCS_MAVLink
        send_wind): the direction it comes from, atan2(−east, −north) in degrees, the speed |wind|
        and the vertical speed, down positive."""
        n, e, d = self._true_wind()
        return math.degrees(math.atan2(-e, -n)), math.sqrt(n * n + e * e + d * d), d

    def mission_current(self, t: float):
        """On request; the mission executor sends it at 1 Hz and on a change (as PX4's mission
        manager does, outside the streams)."""
        return self.v.mission.current_message()

    def autopilot_version(self, t: float):
        v = self.v
        return M.MAVLink_autopilot_version_message(
            CAPABILITIES | (M.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE if v.p.params_bytewise
                            else M.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST),
            v.p.flight_sw_version, 0, 0, 0, [0] * 8, [0] * 8, [0] * 8, 0, 0, v.sysid, [0] * 18)


# The messages Telemetry builds from a tuple of fields: (message class, fields method, builder).
FROM_FIELDS = (
    (M.MAVLink_heartbeat_message, Telemetry.heartbeat_fields, Telemetry.heartbeat),
    (M.MAVLink_sys_status_message, Telemetry.sys_status_fields, Telemetry.sys_status),
    (M.MAVLink_extended_sys_state_message, Telemetry.extended_sys_state_fields, Telemetry.extended_sys_state),
    (M.MAVLink_home_position_message, Telemetry.home_position_fields, Telemetry.home_position),
    (M.MAVLink_system_time_message, Telemetry.system_time_fields, Telemetry.system_time),
    (M.MAVLink_battery_status_message, Telemetry.battery_status_fields, Telemetry.battery_status),
    (M.MAVLink_rc_channels_message, Telemetry.rc_channels_fields, Telemetry.rc_channels),
)


# The sensors' and the filter's messages, from their fields (Telemetry.*_fields), not streamed by
# default; ESTIMATOR_STATUS (px4) or EKF_STATUS_REPORT (ardupilot) beside them.
SENSOR_MESSAGES = (
    (M.MAVLink_highres_imu_message, Telemetry.highres_imu_fields),
    (M.MAVLink_scaled_imu_message, Telemetry.scaled_imu_fields),
    (M.MAVLink_scaled_pressure_message, Telemetry.scaled_pressure_fields),
    (M.MAVLink_gps_raw_int_message, Telemetry.gps_raw_int_fields),
    (M.MAVLink_sim_state_message, Telemetry.sim_state_fields),
)
G0 = 9.80665  # m/s² per g (SCALED_IMU's mG)
_HIGHRES_ALL = 0x1FFF  # HIGHRES_IMU fields_updated: accel, gyro, mag, pressures, altitude, temperature
_ESTIMATOR_GNSS = M.ESTIMATOR_POS_HORIZ_ABS | M.ESTIMATOR_PRED_POS_HORIZ_ABS
_ESTIMATOR_OK = (M.ESTIMATOR_ATTITUDE | M.ESTIMATOR_VELOCITY_HORIZ | M.ESTIMATOR_VELOCITY_VERT
                 | M.ESTIMATOR_POS_HORIZ_REL | M.ESTIMATOR_POS_VERT_ABS | M.ESTIMATOR_PRED_POS_HORIZ_REL
                 | _ESTIMATOR_GNSS)


def _int16(x: float) -> int:
    return max(-32767, min(32767, round(x)))


# The messages computed from the vehicle's record, each defined once: per field of the constructor,
# in order, an expression over the record's columns (lower-case names), the vehicle's constants below,
# the time (t_ms, t_us32 wrapped to 32 bits, t_us) and the named values and derived quantities.
# autopilot/messages.py derives every encoder from these definitions.
MESSAGES = Table(
    messages=(
        Message(M.MAVLink_attitude_message, {
            "time_boot_ms": "t_ms", "roll": "phi", "pitch": "theta", "yaw": "remainder(psi, TWO_PI)",
            "rollspeed": "p", "pitchspeed": "q", "yawspeed": "r"}),
        Message(M.MAVLink_attitude_quaternion_message, {
            "time_boot_ms": "t_ms", ("q1", "q2", "q3", "q4"): "quat(phi, theta, psi)",
            "rollspeed": "p", "pitchspeed": "q", "yawspeed": "r"}),
        Message(M.MAVLink_local_position_ned_message, {
            "time_boot_ms": "t_ms", "x": "x", "y": "y", "z": "z", "vx": "vx", "vy": "vy", "vz": "vz"}),
        Message(M.MAVLink_attitude_target_message, {
            "time_boot_ms": "t_ms", "type_mask": "0", "q": "quat(c_phi, c_theta, c_psi)",
            "body_roll_rate": "c_p", "body_pitch_rate": "c_q", "body_yaw_rate": "c_r",
            "thrust": "u_t / thrust_max"}),
        Message(M.MAVLink_global_position_int_message, {
            "time_boot_ms": "t_ms", "lat": "lat_e7", "lon": "lon_e7", "alt": "alt_mm",
            "relative_alt": "round((home_down - z) * 1e3)",  # above home
            "vx": "round(vx * 100)", "vy": "round(vy * 100)", "vz": "round(vz * 100)", "hdg": "heading_cdeg"}),
        Message(M.MAVLink_gps_raw_int_message, {
            "time_usec": "t_us", "fix_type": "GPS_FIX_TYPE_3D_FIX", "lat": "lat_e7", "lon": "lon_e7",
            "alt": "alt_mm", "eph": "80", "epv": "120", "vel": "round(ground_speed * 100)",
            "cog": "round(degrees(atan2(vy, vx)) * 100) % 36000", "satellites_visible": "12",
            "alt_ellipsoid": "alt_mm", "h_acc": "500", "v_acc": "800", "vel_acc": "100", "hdg_acc": "0",
            "yaw": "0"}),
        # Rotor speeds as PWM: 1000 µs stopped, 2000 µs at Ω_max.
        Message(M.MAVLink_servo_output_raw_message, {
            "time_usec": "t_us32", "port": "0",
            **{f"servo{j}_raw": f"round(1000 + 1000 * min(max(w_{j} / omega_max, 0.0), 1.0))" for j in range(1, 5)},
            **{f"servo{j}_raw": "0" for j in range(5, 9)}}),
        Message(M.MAVLink_vfr_hud_message, {
            "airspeed": "airspeed", "groundspeed": "ground_speed", "heading": "heading_cdeg // 100",
            "throttle": "max(0, min(round(100 * u_t / thrust_max), 100))", "alt": "origin_alt - z",
            "climb": "-vz"}),
    ),
    # The vehicle's constants, as expressions over its Telemetry `tel`.
    constants={
        "thrust_max": "tel.v.config.plant.thrust_max_n",
        "omega_max": "tel.v.config.plant.omega_max_rad_s",
        "origin_lat": "tel.origin.lat_deg",
        "origin_lon": "tel.origin.lon_deg",
        "origin_alt": "tel.origin.alt_m",
        "east_radius": "tel.origin.east_radius_m",
        "home_down": "tel.v.home_ned[2]",  # the home's NED down coordinate
    },
    values={"TWO_PI": 2 * math.pi, "GPS_FIX_TYPE_3D_FIX": M.GPS_FIX_TYPE_3D_FIX},
    derived={
        "lat_e7": "round(lat_of(origin_lat, x) * 1e7)",  # Home.offset from the origin
        "lon_e7": "round(lon_of(origin_lon, east_radius, y) * 1e7)",
        "alt_mm": "round((origin_alt - z) * 1e3)",  # AMSL
        "heading_cdeg": "round(degrees(psi) * 100) % 36000",
        "ground_speed": "hypot(vx, vy)",
    },
    functions={"lat_of": (lat_of, lat_of_compiled), "lon_of": (lon_of, lon_of_compiled)},
)


class Streams:
    """Stream timers of one vehicle on one link, in integer microseconds of simulated time.

    Created in a `StreamGroup`, the timers are the group's (shared with every other vehicle of the
    link that has the same ones) until the first set_interval, which gives this vehicle its own copy."""

    def __init__(self, group: StreamGroup | None = None, index: int = -1,
                 paced_by: StreamGroup | None = None, rates: dict[int, float] | None = None) -> None:
        self._group, self._index = group, index
        self._paced_by = paced_by or group  # whose `pace` (radio_pace.py) stretches the intervals
        if group is None:
            self.defaults = DEFAULT_RATES_HZ if rates is None else rates  # what rate 0 restores
            self.interval_us: dict[int, int] = {m: int(round(1e6 / hz)) for m, hz in self.defaults.items()}
            self._next_us: dict[int, int] = {m: 0 for m in self.interval_us}
            self._earliest_us = 0  # no timer is due before this
            self._cohorts = None

    def __getattr__(self, name: str):  # interval_us etc. of the group, while following it
        group = self.__dict__.get("_group")
        if group is None or name.startswith("__"):
            raise AttributeError(name)
        return getattr(group.timers, name)

    @property
    def shared(self) -> bool:
        """True while the timers are the group's."""
        return self._group is not None

    def _detach(self) -> None:
        group, timers = self._group, self._group.timers
        timers._sync()
        self.defaults = timers.defaults
        self.interval_us = dict(timers.interval_us)
        self._next_us = dict(timers._next_us)
        self._earliest_us = timers._earliest_us
        self._cohorts = None
        self._group = None
        group.leave(self._index)

    def set_interval(self, msg_id: int, interval_us: float, now_us: int) -> None:
        """MAV_CMD_SET_MESSAGE_INTERVAL semantics: 0 = default rate, −1 = off, else µs."""
        if self._group is not None:
            self._detach()
        self._drop_cohorts()
        if self._paced_by is not None:
            self._paced_by.changed()
        if interval_us == -1:
            self.interval_us.pop(msg_id, None)
            self._next_us.pop(msg_id, None)
            return
        if interval_us == 0:
            if msg_id not in self.defaults:
                self.set_interval(msg_id, -1, now_us)
                return
            interval_us = 1e6 / self.defaults[msg_id]
        self.interval_us[msg_id] = max(1, int(round(interval_us)))
        self._next_us[msg_id] = now_us
        self._earliest_us = min(self._earliest_us, now_us)

    def due(self, now_us: int) -> list[int] | tuple[int, ...]:
        """Message ids due at now_us, in the order the timers were set; each timer advances by its
        interval (no drift, no bursts)."""
        if self._group is not None:
            return self._group.due(now_us)
        if now_us < self._earliest_us:
            return []
        # The timers in cohorts of equal interval and next time, which stay together, in a heap by
        # next time: a tick visits only the cohorts that fire (the default 15 timers make 6).
        heap = self._cohorts
        if heap is None:
            heap = self._cohorts = self._make_cohorts()
        if not heap:
            self._earliest_us = now_us + 1
            return []
        c = heap[0]
        out = None
        several = False
        while c[0] <= now_us:
            step = c[2]
            nxt = c[0] + step
            c[0] = nxt if nxt > now_us else now_us + step
            several = out is not None
            out = c[3] if out is None else out + c[3]
            heapq.heapreplace(heap, c)  # c is the smallest: it sinks to its place
            c = heap[0]
        self._earliest_us = c[0]
        if out is None:
            return []
        if several:
            out.sort(key=c[4].__getitem__)
            return out
        return list(out)

    def _make_cohorts(self) -> list[list]:
        """A heap of [next time, order, interval, message ids in timer order, every id's rank], one
        per cohort (order: a unique number, so that no comparison goes past it)."""
        rank = {m: k for k, m in enumerate(self._next_us)}
        by_key: dict[tuple[int, int], list] = {}
        pace = self._paced_by.pace if self._paced_by is not None else None
        for m, nxt in self._next_us.items():
            key = (nxt, self.interval_us[m] if pace is None else pace.interval_us(m, self.interval_us[m]))
            found = by_key.get(key)
            if found is None:
                by_key[key] = [nxt, len(by_key), key[1], [m], rank]
            else:
                found[3].append(m)
        heap = list(by_key.values())
        heapq.heapify(heap)
        return heap

    def _sync(self) -> None:
        """The cohorts' next times written back to the timers' (due keeps them in the cohorts)."""
        for c in self._cohorts or ():
            for m in c[3]:
                self._next_us[m] = c[0]

    def _drop_cohorts(self) -> None:
        """Cohorts made afresh at the next due (after a change of intervals or pace)."""
        self._sync()
        self._cohorts = None


class StreamGroup:
    """The default stream timers of n vehicles on one link, run once for all of them.

    Every vehicle starts with the same timers, asked at the same ticks, so they stay equal until a
    vehicle's rates are changed: until then one set of timers answers for the group (`due` advances
    it once per time asked), and the telemetry of all followers can be packed as one batch."""

    def __init__(self, n: int, pace=None, rates: dict[int, float] | None = None) -> None:
        self.pace = pace  # the link's flow control on its radio's reports (radio_pace.py), or None
        self.timers = Streams(paced_by=self, rates=rates)
        self.streams = [Streams(self, i) for i in range(n)]
        self.following = np.ones(n, dtype=bool)
        self.version = 0  # changes whenever a vehicle leaves
        self.on_change = None  # f() when a timer may fire sooner than next_us said (a rate changed)
        self._at = None
        self._due: tuple[int, ...] = ()

    def due(self, now_us: int) -> tuple[int, ...]:
        if now_us != self._at:
            self._at, self._due = now_us, tuple(self.timers.due(now_us))
        return self._due

    def next_us(self, own: list[int]) -> int:
        """No timer fires before this (µs) until one changes (on_change): the shared timers', and
        those of the vehicles in `own` (indices of the vehicles with timers of their own)."""
        earliest = self.timers._earliest_us
        for i in own:
            earliest = min(earliest, self.streams[i]._earliest_us)
        return earliest

    def changed(self) -> None:
        if self.on_change is not None:
            self.on_change()

    def repaced(self) -> None:
        """The pace changed: every timer takes its stretched interval from its next firing on."""
        self.timers._drop_cohorts()
        for s in self.streams:
            if not s.shared:
                s._drop_cohorts()
        self.changed()

    def leave(self, i: int) -> None:
        self.following[i] = False
        self.version += 1
        self.changed()
