"""Straight flights at the autopilot's auto-mode speeds: RTL's climb and return, PX4's
DO_REPOSITION, ArduCopter's GUIDED position targets.

A leg moves the outer loop's position target from the start to the goal along a straight line,
with its velocity as feed-forward, never faster than the auto speeds it is given each tick
(MPC_XY_CRUISE, MPC_Z_V_AUTO_UP/DN or WPNAV_SPEED, WPNAV_SPEED_UP/DN), speeding up and braking at
fixed accelerations so that it arrives at rest; the horizontal acceleration is fed forward too,
jerk-limited, through the velocity (a / MPC_XY_VEL_P). As PX4's trajectory generator does, the target
slows down while the vehicle lags behind it and waits when the lag reaches ERR_MAX_M, so a vehicle
slower to accelerate than the profile (the paper's attitude loop is sluggish) is not left behind.
Horizontal and vertical motion are profiled separately; the kernel's outer loop flies the target.
"""

from __future__ import annotations

import math

import numpy as np

from quadsitl.core import record as rec

# Ours, for the paper's sluggish attitude loop (PX4's MPC_ACC_HOR 3 m/s² and MPC_JERK_AUTO 4 m/s³
# would leave it metres behind and overshooting): a 100 m leg then peaks within 5 % of its speed
# and stops within 0.1 m, a 15 m one within 0.3 m (measured).
ACCEL_XY = 1.0  # m/s²
JERK_XY = 3.0  # m/s³: how fast the fed-forward acceleration may change
ACCEL_Z = 1.0  # m/s²: ArduCopter's WPNAV_ACCEL_Z default
ERR_MAX_M = 2.0  # PX4's MPC_XY_ERR_MAX default: the horizontal lag at which the target waits


class _Profile:
    """Distance s along a segment of `length`, at speed v: accelerate, cruise, brake to a stop at the end."""

    def __init__(self, length: float, v: float) -> None:
        self.length = length
        self.s = 0.0
        self.v = max(0.0, v)

    def step(self, vmax: float, accel: float, dt: float, stretch: float = 1.0) -> float:
        """Advance one tick (stretch < 1 slows the advance); the speed along the segment now."""
        remaining = self.length - self.s
        if remaining <= 0.0:
            self.v = 0.0
            return 0.0
        self.v = min(self.v + accel * dt, vmax, math.sqrt(2.0 * accel * remaining))
        self.s = min(self.length, self.s + self.v * stretch * dt)
        return self.v * stretch if self.s < self.length else 0.0

    @property
    def done(self) -> bool:
        return self.s >= self.length


def leg_to(w: np.ndarray, goal: tuple[float, float, float], previous: Leg | None = None) -> Leg:
    """A leg to goal from where the vehicle is being flown, so a new goal mid-leg does not jerk and
    a repeated one does not re-anchor at the vehicle: the previous leg's target, the position
    target it holds, or else the vehicle itself."""
    if previous is not None:
        return Leg(previous.target, previous.velocity, goal)
    mode = int(w[rec.C_MODE])
    if mode & rec.MODE_POS_XY and mode & rec.MODE_POS_Z:
        return Leg((w[rec.C_X], w[rec.C_Y], w[rec.C_Z]), (0.0, 0.0, 0.0), goal)
    return Leg((w[rec.X], w[rec.Y], w[rec.Z]), (w[rec.VX], w[rec.VY], w[rec.VZ]), goal)


class Leg:
    """A flight from start to goal (local NED, m), begun at velocity (m/s)."""

    def __init__(self, start: tuple[float, float, float], velocity: tuple[float, float, float],
                 goal: tuple[float, float, float]) -> None:
        self.start = tuple(float(c) for c in start)
        self.goal = goal
        dx, dy = goal[0] - self.start[0], goal[1] - self.start[1]
        dist = math.hypot(dx, dy)
        self.ux, self.uy = (dx / dist, dy / dist) if dist > 0.0 else (0.0, 0.0)
        dz = goal[2] - self.start[2]
        self.uz = math.copysign(1.0, dz)
        self.xy = _Profile(dist, self.ux * velocity[0] + self.uy * velocity[1])
        self.z = _Profile(abs(dz), self.uz * velocity[2])
        self.accel = 0.0  # the horizontal acceleration fed forward

    @property
    def done(self) -> bool:
        return self.xy.done and self.z.done

    @property
    def target(self) -> tuple[float, float, float]:
        """Where the moving target is now."""
        return (self.start[0] + self.ux * self.xy.s, self.start[1] + self.uy * self.xy.s,
                self.start[2] + self.uz * self.z.s)

    @property
    def velocity(self) -> tuple[float, float, float]:
        return self.ux * self.xy.v, self.uy * self.xy.v, self.uz * self.z.v

    def step(self, w: np.ndarray, dt: float, speed_xy: float, speed_up: float, speed_dn: float,
             vertical: bool = True) -> None:
        """Move the target one tick and command the velocity that follows it (vertical=False: the
        horizontal part only, for a landing). The velocity is the profile's, the position error
        through the outer loop's own gains (MPC_XY_P, MPC_Z_P) on top, bounded by the speeds as
        PX4 bounds its auto modes' velocity setpoint; an axis whose target has arrived is held by
        the kernel's position loop."""
        mode = 0 if vertical else int(w[rec.C_MODE]) & (rec.MODE_POS_Z | rec.MODE_VEL_Z)
        cx, cy, _ = self.target
        behind = self.ux * (cx - w[rec.X]) + self.uy * (cy - w[rec.Y])  # along the leg
        before = self.xy.v
        v = self.xy.step(speed_xy, ACCEL_XY, dt, max(0.0, 1.0 - max(0.0, behind) / ERR_MAX_M))
        if w[rec.O_XY_VEL_P] > 0.0:  # the outer loop has no acceleration input: feed it through the velocity
            self.accel += max(-JERK_XY * dt, min(JERK_XY * dt, (self.xy.v - before) / dt - self.accel))
            v += self.accel / w[rec.O_XY_VEL_P]
        w[rec.C_X], w[rec.C_Y], cz = self.target
        if self.xy.done:
            w[rec.C_VX] = w[rec.C_VY] = 0.0
            mode |= rec.MODE_POS_XY
        else:
            vx = self.ux * v + w[rec.O_XY_P] * (w[rec.C_X] - w[rec.X])
            vy = self.uy * v + w[rec.O_XY_P] * (w[rec.C_Y] - w[rec.Y])
            k = min(1.0, speed_xy / max(math.hypot(vx, vy), 1e-9))
            w[rec.C_VX], w[rec.C_VY] = vx * k, vy * k
            mode |= rec.MODE_VEL_XY
        if vertical:
            vz = self.uz * self.z.step(speed_dn if self.uz > 0 else speed_up, ACCEL_Z, dt)
            w[rec.C_Z] = cz
            if self.z.done:
                w[rec.C_VZ] = 0.0
                mode |= rec.MODE_POS_Z
            else:
                vz += w[rec.O_Z_P] * (cz - w[rec.Z])
                w[rec.C_VZ] = min(speed_dn, max(-speed_up, vz))
                mode |= rec.MODE_VEL_Z
        w[rec.C_MODE] = mode
