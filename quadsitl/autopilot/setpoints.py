"""External setpoints: SET_ATTITUDE_TARGET and SET_POSITION_TARGET_LOCAL_NED, checked and mapped
onto the kernel's command columns.

Decoding is strict: a setpoint with any used field NaN, infinite or out of range is rejected whole
(`SetpointRejected`, whose message says which field and why), so the vehicle keeps the last valid
one. Applying is a plain write into the vehicle's record row; the kernel does the rest at the next
tick (the attitude laws of paper section 3, the ż loop, or the outer position/velocity loop).
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass
from types import SimpleNamespace

import numpy as np

from quadsitl.core import record as rec
from quadsitl.core.attitude import euler_from_quat
from quadsitl.core.params import Config

# SET_ATTITUDE_TARGET type_mask bits (ATTITUDE_TARGET_TYPEMASK)
ROLL_RATE_IGNORE, PITCH_RATE_IGNORE, YAW_RATE_IGNORE = 1, 2, 4
THRUST_BODY_SET, THROTTLE_IGNORE, ATTITUDE_IGNORE = 32, 64, 128
# SET_POSITION_TARGET_*: POSITION_TARGET_TYPEMASK
PX_IGN, PY_IGN, PZ_IGN, VX_IGN, VY_IGN, VZ_IGN = 1, 2, 4, 8, 16, 32
ACC_IGN = 64 | 128 | 256  # AX, AY, AZ
FORCE_SET, YAW_IGN, YAW_RATE_IGN = 512, 1024, 2048
FRAME_LOCAL_NED, FRAME_LOCAL_OFFSET_NED, FRAME_BODY_NED, FRAME_BODY_OFFSET_NED = 1, 7, 8, 9

MAX_RATE = 20.0  # rad/s, any body axis
MAX_POSITION = 1.0e5  # m from home
MAX_SPEED = 50.0  # m/s
MAX_YAW_RATE = 10.0  # rad/s
QUAT_NORM_TOL = 0.1  # |q| must be within 1 ± this
_SAT_LEN = 39  # SET_ATTITUDE_TARGET payload bytes before the thrust_body extension


class SetpointRejected(ValueError):
    """The setpoint is unusable; the message names the field."""


def _finite(name: str, *values: float) -> None:
    for v in values:
        if not math.isfinite(v):
            raise SetpointRejected(f"{name} is not finite ({v})")


def _within(name: str, value: float, limit: float) -> None:
    _finite(name, value)
    if abs(value) > limit:
        raise SetpointRejected(f"{name} = {value:g} is beyond ±{limit:g}")


@dataclass(frozen=True)
class AttitudeSetpoint:
    attitude: tuple[float, float, float] | None  # phi, theta, psi (rad); None: attitude ignored
    rates: tuple[float, float, float]  # p, q, r (rad/s); an ignored axis is 0
    thrust: float | None  # normalised 0..1; None: throttle ignored


@dataclass(frozen=True)
class PositionSetpoint:
    pos_xy: tuple[float, float] | None  # NED (m), already resolved from the frame
    pos_z: float | None
    vel_xy: tuple[float, float] | None  # NED (m/s)
    vel_z: float | None
    yaw: float | None  # rad
    yaw_rate: float | None  # rad/s


def thrust_body(msg) -> tuple[float, float, float]:
    """SET_ATTITUDE_TARGET's MAVLink 2 extension field thrust_body, read from the frame itself
    (pymavlink's dialect predates the field). Trailing zeros are truncated on the wire."""
    buf = bytes(msg.get_msgbuf())
    if not buf or buf[0] != 0xFD:
        return (0.0, 0.0, 0.0)
    payload = buf[10 : 10 + buf[1]].ljust(_SAT_LEN + 12, b"\0")
    return struct.unpack_from("<3f", payload, _SAT_LEN)


def decode_attitude_target(msg, tilt_guard_rad: float) -> AttitudeSetpoint:
    mask = int(msg.type_mask)
    attitude = None
    if not mask & ATTITUDE_IGNORE:
        q = [float(v) for v in msg.q]
        _finite("q", *q)
        norm = math.sqrt(sum(v * v for v in q))
        if abs(norm - 1.0) > QUAT_NORM_TOL:
            raise SetpointRejected(f"q is not a unit quaternion (|q| = {norm:.3g})")
        attitude = euler_from_quat(*(v / norm for v in q))
        if abs(attitude[1]) >= tilt_guard_rad:
            raise SetpointRejected(f"pitch {math.degrees(attitude[1]):.1f}° is at the Euler singularity guard")
    rates = []
    for bit, name, v in ((ROLL_RATE_IGNORE, "body_roll_rate", msg.body_roll_rate),
                         (PITCH_RATE_IGNORE, "body_pitch_rate", msg.body_pitch_rate),
                         (YAW_RATE_IGNORE, "body_yaw_rate", msg.body_yaw_rate)):
        if mask & bit:
            rates.append(0.0)
        else:
            _within(name, float(v), MAX_RATE)
            rates.append(float(v))
    thrust = None
    if not mask & THROTTLE_IGNORE:
        if mask & THRUST_BODY_SET:
            tb = list(thrust_body(msg))
            _finite("thrust_body", *tb)
            thrust = -tb[2]  # FRD: up is −z
            name = "thrust_body[2]"
        else:
            thrust = float(msg.thrust)
            name = "thrust"
        _finite(name, thrust)
        if not 0.0 <= thrust <= 1.0:
            raise SetpointRejected(f"{name} = {thrust:g} is outside [0, 1]")
    return AttitudeSetpoint(attitude, (rates[0], rates[1], rates[2]), thrust)


def decode_position_target(msg, here: np.ndarray) -> PositionSetpoint:
    """here: the vehicle's state row (for offset and body frames)."""
    mask = int(msg.type_mask)
    frame = int(msg.coordinate_frame)
    if frame not in (FRAME_LOCAL_NED, FRAME_LOCAL_OFFSET_NED, FRAME_BODY_NED, FRAME_BODY_OFFSET_NED):
        raise SetpointRejected(f"coordinate_frame {frame} is not supported (1, 7, 8 or 9)")
    if mask & FORCE_SET and mask & ACC_IGN != ACC_IGN:
        # With every acceleration ignored the bit selects nothing (MAVProxy's `velocity` sets it):
        # ArduCopter refuses force only when accelerations are used, and PX4 never tests it.
        raise SetpointRejected("force setpoints are not supported")
    psi = float(here[rec.PSI])
    c, s = math.cos(psi), math.sin(psi)

    def pair(ign_x: int, ign_y: int, a: float, b: float, what: str, limit: float):
        used_x, used_y = not mask & ign_x, not mask & ign_y
        if used_x != used_y:
            raise SetpointRejected(f"{what}: x and y must be given together")
        if not used_x:
            return None
        _within(f"{what} x", float(a), limit)
        _within(f"{what} y", float(b), limit)
        if frame in (FRAME_BODY_NED, FRAME_BODY_OFFSET_NED):  # forward/right → north/east
            return (c * a - s * b, s * a + c * b)
        return (float(a), float(b))

    pos_xy = pair(PX_IGN, PY_IGN, msg.x, msg.y, "position", MAX_POSITION)
    vel_xy = pair(VX_IGN, VY_IGN, msg.vx, msg.vy, "velocity", MAX_SPEED)
    pos_z = None if mask & PZ_IGN else float(msg.z)
    vel_z = None if mask & VZ_IGN else float(msg.vz)
    if pos_z is not None:
        _within("position z", pos_z, MAX_POSITION)
    if vel_z is not None:
        _within("velocity z", vel_z, MAX_SPEED)
    if frame != FRAME_LOCAL_NED:
        if pos_xy is not None:
            pos_xy = (pos_xy[0] + float(here[rec.X]), pos_xy[1] + float(here[rec.Y]))
        if pos_z is not None:
            pos_z += float(here[rec.Z])
    yaw = None if mask & YAW_IGN else float(msg.yaw)
    if yaw is not None:
        _within("yaw", yaw, 4 * math.pi)
    yaw_rate = None if mask & YAW_RATE_IGN else float(msg.yaw_rate)
    if yaw_rate is not None:
        _within("yaw_rate", yaw_rate, MAX_YAW_RATE)
    return PositionSetpoint(pos_xy, pos_z, vel_xy, vel_z, yaw, yaw_rate)


FRAME_GLOBAL_INT, FRAME_GLOBAL_RELATIVE_ALT_INT, FRAME_GLOBAL_TERRAIN_ALT_INT = 5, 6, 11


def decode_global_position_target(msg, here: np.ndarray, to_ned) -> PositionSetpoint:
    """SET_POSITION_TARGET_GLOBAL_INT: lat/lon (degE7) and altitude in the message's frame (AMSL for
    5, above home for 6, above the flat ground for 11) become a LOCAL_NED target;
    to_ned(frame, lat, lon, alt) is Telemetry.to_ned."""
    frame = int(msg.coordinate_frame)
    if frame not in (FRAME_GLOBAL_INT, FRAME_GLOBAL_RELATIVE_ALT_INT, FRAME_GLOBAL_TERRAIN_ALT_INT):
        raise SetpointRejected(f"coordinate_frame {frame} is not supported (5, 6 or 11)")
    mask = int(msg.type_mask)
    lat, lon, alt = msg.lat_int * 1e-7, msg.lon_int * 1e-7, float(msg.alt)
    if not mask & (PX_IGN | PY_IGN) and not (abs(lat) <= 90 and abs(lon) <= 180):
        raise SetpointRejected(f"lat/lon {lat:g}, {lon:g} out of range")
    if not mask & PZ_IGN:
        _finite("alt", alt)
    north, east, down = to_ned(frame, lat, lon, alt)
    local = SimpleNamespace(coordinate_frame=FRAME_LOCAL_NED, type_mask=mask, x=north, y=east, z=down,
                            vx=msg.vx, vy=msg.vy, vz=msg.vz, yaw=msg.yaw, yaw_rate=msg.yaw_rate)
    return decode_position_target(local, here)


def climb_rate_from_thrust(thrust: float, config: Config) -> float:
    """ATT_THR_MODE 1: 0.5 holds; 0 descends at ZVEL_MAX_DN, 1 climbs at ZVEL_MAX_UP (NED ż)."""
    s = config.setpoints
    if thrust < 0.5:
        return (0.5 - thrust) / 0.5 * s.zvel_max_dn
    return -(thrust - 0.5) / 0.5 * s.zvel_max_up


_OUTER = rec.MODE_POS_XY | rec.MODE_VEL_XY | rec.MODE_POS_Z | rec.MODE_VEL_Z


def apply_attitude(w: np.ndarray, sp: AttitudeSetpoint, config: Config) -> None:
    """Write an attitude setpoint into record row w."""
    mode = int(w[rec.C_MODE])
    new = mode & rec.MODE_COLLECTIVE
    if sp.thrust is None:
        if mode & (rec.MODE_POS_Z | rec.MODE_VEL_Z):
            w[rec.C_ZDOT] = 0.0  # coming from the outer loop: hold the altitude rate at zero
    elif config.setpoints.thrust_mode == 0:
        new = rec.MODE_COLLECTIVE
        w[rec.C_THRUST] = sp.thrust * config.plant.thrust_max_n
    else:
        new = 0
        w[rec.C_ZDOT] = climb_rate_from_thrust(sp.thrust, config)
    w[rec.C_P], w[rec.C_Q], w[rec.C_R] = sp.rates
    if sp.attitude is not None:
        w[rec.C_PHI], w[rec.C_THETA], w[rec.C_PSI] = sp.attitude
    elif any(sp.rates):
        new |= rec.MODE_RATES  # the kernel integrates the attitude reference from the rates
    w[rec.C_MODE] = new


def apply_position(w: np.ndarray, sp: PositionSetpoint) -> None:
    """Write a position/velocity setpoint into record row w, for the kernel's outer loop. An axis
    with neither position nor velocity holds where it is (or where it was already being held)."""
    mode = int(w[rec.C_MODE])
    new = 0
    if sp.pos_xy is not None:
        w[rec.C_X], w[rec.C_Y] = sp.pos_xy
        new |= rec.MODE_POS_XY
    if sp.vel_xy is not None:
        w[rec.C_VX], w[rec.C_VY] = sp.vel_xy
        new |= rec.MODE_VEL_XY
    if sp.pos_xy is None and sp.vel_xy is None:
        if not (mode & rec.MODE_POS_XY and not mode & rec.MODE_VEL_XY):
            w[rec.C_X], w[rec.C_Y] = w[rec.X], w[rec.Y]
        w[rec.C_VX] = w[rec.C_VY] = 0.0
        new |= rec.MODE_POS_XY
    if sp.pos_z is not None:
        w[rec.C_Z] = sp.pos_z
        new |= rec.MODE_POS_Z
    if sp.vel_z is not None:
        w[rec.C_VZ] = sp.vel_z
        new |= rec.MODE_VEL_Z
    if sp.pos_z is None and sp.vel_z is None:
        if not (mode & rec.MODE_POS_Z and not mode & rec.MODE_VEL_Z):
            w[rec.C_Z] = w[rec.Z]
        w[rec.C_VZ] = 0.0
        new |= rec.MODE_POS_Z
    if sp.yaw is not None:
        w[rec.C_PSI] = math.remainder(sp.yaw, 2 * math.pi)
    w[rec.C_P] = w[rec.C_Q] = w[rec.C_R] = 0.0
    w[rec.C_MODE] = new


def expires(sp: AttitudeSetpoint | PositionSetpoint) -> bool:
    """Whether ArduCopter's GUIDED lets sp time out (GUID_TIMEOUT): attitude, velocity and yaw-rate
    targets do; a position-only target is held until replaced."""
    if isinstance(sp, AttitudeSetpoint):
        return True
    return sp.vel_xy is not None or sp.vel_z is not None or bool(sp.yaw_rate)


def stopped(sp: PositionSetpoint) -> PositionSetpoint:
    """sp after ArduCopter's GUIDED timeout: its velocities become zero and its yaw rate goes, so
    the vehicle brakes and stays where it stops (mode_guided.cpp zeroes the velocity target); its
    positions are kept."""
    return PositionSetpoint(sp.pos_xy, sp.pos_z, None if sp.vel_xy is None else (0.0, 0.0),
                            None if sp.vel_z is None else 0.0, sp.yaw, None)


def level_holding_altitude(w: np.ndarray) -> None:
    """ArduCopter's GUIDED attitude timeout: level at the current heading reference, no body rates,
    and climb rate zero, i.e. hold the altitude it has now (on the climb-rate loop, not thrust)."""
    w[rec.C_PHI] = w[rec.C_THETA] = 0.0
    w[rec.C_P] = w[rec.C_Q] = w[rec.C_R] = 0.0
    w[rec.C_Z] = w[rec.Z]
    w[rec.C_VZ] = 0.0
    w[rec.C_MODE] = rec.MODE_POS_Z


def hold_here(w: np.ndarray, x: float | None = None, y: float | None = None,
              z: float | None = None, psi: float | None = None) -> None:
    """Position hold at (x, y, z, psi), each defaulting to where the vehicle is."""
    w[rec.C_X] = w[rec.X] if x is None else x
    w[rec.C_Y] = w[rec.Y] if y is None else y
    w[rec.C_Z] = w[rec.Z] if z is None else z
    w[rec.C_PSI] = w[rec.PSI] if psi is None else psi
    w[rec.C_VX] = w[rec.C_VY] = w[rec.C_VZ] = 0.0
    w[rec.C_P] = w[rec.C_Q] = w[rec.C_R] = 0.0
    w[rec.C_MODE] = rec.MODE_POS_XY | rec.MODE_POS_Z


def ground_idle(w: np.ndarray) -> None:
    """On the ground: level, heading held, zero collective thrust (the ż integral stays reset)."""
    hold_here(w)
    w[rec.C_PHI] = w[rec.C_THETA] = 0.0
    w[rec.C_THRUST] = 0.0
    w[rec.C_MODE] = rec.MODE_COLLECTIVE
