"""Circling a point: PX4's Orbit (MAV_CMD_DO_ORBIT) and ArduCopter's CIRCLE mode (docs/sitl.md,
"Orbit and CIRCLE").

Both follow a point going round the circle from the point nearest the vehicle, at the orbit's
altitude, with the heading of the yaw behaviour; a vehicle off the circle flies to it first.

px4: DO_ORBIT param1 radius (m; negative: counter-clockwise; NaN: as it was, 1 m at first), param2
tangential speed (NaN: as it was, 1 m/s at first), param3 yaw behaviour (ORBIT_YAW_BEHAVIOUR; NaN
or out of range: MC_ORBIT_YAW_MOD), params 5-7 the centre (NaN: where the vehicle is). Radius within
[1, MC_ORBIT_RAD_MAX], speed within MPC_XY_VEL_MAX and below sqrt(a·r) with PX4's 3 m/s² (MPC_ACC_HOR's
default). ORBIT_EXECUTION_STATUS at 2 Hz while orbiting.
ardupilot: CIRCLE's centre is CIRCLE_RADIUS ahead of the vehicle on entering, it turns at
CIRCLE_RATE (deg/s, positive clockwise) limited so the speed stays within WPNAV_SPEED and the
centripetal acceleration within 2.5 m/s² (WPNAV_ACCEL's default), nose to the centre.
"""

from __future__ import annotations

import math

from pymavlink.dialects.v20 import ardupilotmega as M

from quadsitl.core import record as rec

RADIUS_MIN_M = 1.0  # FlightTaskOrbit's _radius_min
PX4_ACCEL_M_S2 = 3.0  # MPC_ACC_HOR's default: the orbit's centripetal limit
ARDU_ACCEL_M_S2 = 2.5  # WPNAV_ACCEL's default
RADIAL_GAIN = 1.0  # 1/s: radial speed towards the circle per metre off it
STATUS_PERIOD_S = 0.5
HOLD_FRONT_TO_CENTER, HOLD_INITIAL_HEADING, UNCONTROLLED, HOLD_FRONT_TANGENT, RC_CONTROLLED, UNCHANGED = range(6)


def circle_rate(rate: float, radius: float, speed: float) -> float:
    """ArduCopter's AC_Circle angular rate (rad/s, signed): rate, no faster than speed (WPNAV_SPEED)
    and ARDU_ACCEL_M_S2 of centripetal acceleration allow on this radius."""
    if radius <= 0.0:
        return rate
    return math.copysign(min(abs(rate), speed / radius, math.sqrt(ARDU_ACCEL_M_S2 / radius)), rate)


def follow_circle(w, centre, radius: float, angle: float, speed: float, xy_vel_p: float):
    """The horizontal target of a point at angle (rad from north) on the circle, going round at
    speed (positive clockwise): its position, its velocity fed forward and the centripetal
    acceleration too, as the speed towards the centre that the outer loop's velocity P-loop (gain
    xy_vel_p) needs for it; without that the vehicle lags outwards and flies the circle wide.
    Returns the unit radial (un, ue) and clockwise tangent (tn, te)."""
    un, ue = math.cos(angle), math.sin(angle)
    tn, te = -ue, un  # clockwise tangent (north → east)
    inward = speed * speed / radius / max(xy_vel_p, 1e-6)
    w[rec.C_X], w[rec.C_Y] = centre[0] + radius * un, centre[1] + radius * ue
    w[rec.C_VX] = speed * tn - inward * un
    w[rec.C_VY] = speed * te - inward * ue
    return un, ue, tn, te


class Orbit:
    """The circle one vehicle flies in its orbit activity."""

    def __init__(self, vehicle) -> None:
        self.v = vehicle
        self.centre = (0.0, 0.0)
        self.z = 0.0
        self.radius = RADIUS_MIN_M
        self.speed = 1.0  # signed: positive clockwise seen from above
        self.yaw_behaviour = HOLD_FRONT_TO_CENTER
        self._initial_psi = 0.0
        self._rate = 0.0  # rad/s, CIRCLE_RADIUS 0
        self._status_t = -math.inf
        self._commanded = False  # DO_ORBIT set the circle: entering the mode keeps it
        self._angle: float | None = None  # where on the circle the followed point is (rad from north)

    # --- starting ---------------------------------------------------------------------------
    def px4_command(self, radius: float, speed: float, yaw: float, centre) -> None:
        """DO_ORBIT's parameters (NaN: as they were), the centre a local NED point."""
        cfg = self.v.config
        direction = math.copysign(1.0, self.speed)
        if math.isfinite(radius) and radius != 0.0:
            direction = math.copysign(1.0, radius)
            self.radius = abs(radius)
        if math.isfinite(speed):
            self.speed = abs(speed)
        self.radius = min(max(self.radius, RADIUS_MIN_M), cfg.orbit.radius_max_m)
        limit = min(cfg.outer.xy_vel_max, math.sqrt(PX4_ACCEL_M_S2 * self.radius))
        self.speed = direction * min(abs(self.speed), limit)
        behaviour = int(yaw) if math.isfinite(yaw) else -1
        self.yaw_behaviour = behaviour if 0 <= behaviour <= UNCHANGED else cfg.orbit.yaw_mode
        self.centre = (centre[0], centre[1])
        self.z = centre[2]
        self._initial_psi = float(self.v.row[rec.PSI])
        self._commanded = True
        self._angle = None

    def enter(self) -> None:
        """The orbit activity begins: ArduCopter's CIRCLE places its circle; PX4's Orbit selected as
        a mode (not by DO_ORBIT) circles where the vehicle is, with the last radius and speed."""
        if self.v.p.name != "px4":
            self.circle_mode()
        elif not self._commanded:
            w = self.v.row
            self.px4_command(math.nan, math.nan, math.nan, (float(w[rec.X]), float(w[rec.Y]), float(w[rec.Z])))
        self._commanded = False

    def circle_mode(self) -> None:
        """ArduCopter CIRCLE: the centre CIRCLE_RADIUS ahead, at CIRCLE_RATE, nose in."""
        cfg = self.v.config
        w = self.v.row
        r = cfg.orbit.circle_radius_m
        psi = float(w[rec.PSI])
        self.centre = (float(w[rec.X]) + r * math.cos(psi), float(w[rec.Y]) + r * math.sin(psi))
        self.z = float(w[rec.Z])
        self.radius = r
        rate = circle_rate(math.radians(cfg.orbit.circle_rate_deg_s), r, cfg.outer.xy_cruise)
        self.speed = rate * r
        self.yaw_behaviour = HOLD_FRONT_TO_CENTER
        self._initial_psi = psi
        self._rate = rate
        self._angle = None

    # --- flying -----------------------------------------------------------------------------
    def step(self, t: float, dt: float) -> None:
        """Follow a point going round the circle at speed/radius: a position target on the circle
        with its velocity fed forward, and the centripetal acceleration too (as the speed towards
        the centre the outer loop's velocity P-loop needs for it), so the vehicle flies the radius
        and the angular rate without lag once it is on the circle."""
        w = self.v.row
        w[rec.C_Z], w[rec.C_VZ] = self.z, 0.0
        w[rec.C_P] = w[rec.C_Q] = w[rec.C_R] = 0.0
        if self.radius <= 0.0:  # ArduCopter's CIRCLE_RADIUS 0: turn on the spot
            w[rec.C_X], w[rec.C_Y] = self.centre
            w[rec.C_VX] = w[rec.C_VY] = 0.0
            w[rec.C_MODE] = rec.MODE_POS_Z | rec.MODE_POS_XY
            w[rec.C_PSI] = math.remainder(w[rec.C_PSI] + self._rate * dt, 2 * math.pi)
            return
        if self._angle is None:  # start from the point of the circle nearest the vehicle
            dn, de = float(w[rec.X]) - self.centre[0], float(w[rec.Y]) - self.centre[1]
            self._angle = math.atan2(de, dn) if math.hypot(dn, de) > 1e-6 else float(w[rec.PSI])
        else:
            self._angle = math.remainder(self._angle + self.speed / self.radius * dt, 2 * math.pi)
        un, ue, tn, te = follow_circle(w, self.centre, self.radius, self._angle, self.speed,
                                       self.v.config.outer.xy_vel_p)
        w[rec.C_MODE] = rec.MODE_POS_Z | rec.MODE_POS_XY | rec.MODE_VEL_XY
        w[rec.C_PSI] = self._heading(un, ue, tn, te)

    def _heading(self, un: float, ue: float, tn: float, te: float) -> float:
        b = self.yaw_behaviour
        if b == HOLD_FRONT_TO_CENTER:
            return math.atan2(-ue, -un)
        if b == HOLD_FRONT_TANGENT:
            s = math.copysign(1.0, self.speed)
            return math.atan2(s * te, s * tn)
        if b == HOLD_INITIAL_HEADING:
            return self._initial_psi
        return float(self.v.row[rec.C_PSI])  # uncontrolled, RC (no sticks), unchanged: as it is

    # --- telemetry ----------------------------------------------------------------------------
    def status_message(self, t: float, telemetry):
        """ORBIT_EXECUTION_STATUS when one is due (px4 orbiting), else None: the radius signed by
        the direction, the centre and the altitude (AMSL, MAV_FRAME_GLOBAL), as FlightTaskOrbit."""
        if self.v.p.name != "px4" or self.v.activity.value != "orbit" or t - self._status_t < STATUS_PERIOD_S - 1e-9:
            return None
        self._status_t = t
        g = telemetry.origin.offset(*self.centre)
        return M.MAVLink_orbit_execution_status_message(
            round(t * 1e6), math.copysign(self.radius, self.speed), M.MAV_FRAME_GLOBAL,
            round(g.lat_deg * 1e7), round(g.lon_deg * 1e7), telemetry.origin.alt_m - self.z)
