"""PX4's acceleration-based Position mode (MPC_POS_MODE 4, PX4 v1.15's default), as its
StickAccelerationXY flies it: the horizontal stick sets an acceleration, a drag proportional to
the velocity setpoint makes full stick settle at MPC_VEL_MANUAL, and centred sticks brake on a
boosted drag until the velocity setpoint is zero, where the position is locked.

Sans-I/O: step() takes the stick in the north-east frame and gives the velocity setpoint and the
position lock (None while moving) for the outer loop, as the direct mapping does.
"""

from __future__ import annotations

import math

FLT_EPSILON = 1.1920929e-07  # PX4 compares squared norms against it: "not moving"
BRAKE_BOOST_TAU_S = 0.8  # the brake boost's low-pass time constant (PX4 _brake_boost_filter)


def sqrt_linear(v: float) -> float:
    """PX4 math::sqrt_linear: √v below 1, v above, so the drag grows faster near standstill."""
    return math.sqrt(v) if 0.0 <= v < 1.0 else v


def slew(current: float, target: float, rate: float, dt: float) -> float:
    """PX4 SlewRate::update: move current towards target by at most rate·dt."""
    step = rate * dt
    return current + max(-step, min(step, target - current))


class StickAccelerationXY:
    """The horizontal setpoints of one vehicle in Position with MPC_POS_MODE 4."""

    def __init__(self) -> None:
        self.reset((0.0, 0.0))

    def reset(self, velocity: tuple[float, float]) -> None:
        """Start from this velocity setpoint (PX4's activate: the vehicle's velocity), no
        acceleration, no brake boost and no position lock."""
        self.vel = [float(velocity[0]), float(velocity[1])]
        self._slewed = [0.0, 0.0]  # the jerk-limited stick acceleration (PX4's slew-rate state)
        self._acc_prev = [0.0, 0.0]  # the last acceleration setpoint, drag included
        self._boost = 1.0
        self.lock: tuple[float, float] | None = None

    def step(self, stick: tuple[float, float], pos: tuple[float, float], m, tilt_max_rad: float,
             g: float, dt: float) -> tuple[list[float], tuple[float, float] | None]:
        """One tick. stick: north, east in the unit disc (deadzone and expo applied); m: the Manual
        parameters (MPC_ACC_HOR, MPC_VEL_MANUAL, MPC_JERK_MAX)."""
        acc_scale = 2.0 * m.acc_hor_m_s2  # PX4: "because of drag the average acceleration is half"
        acc = self._jerk_limited([acc_scale * stick[0], acc_scale * stick[1]], m.jerk_max_m_s3, dt)
        drag = self._drag(acc_scale / m.vel_manual_m_s, stick, m.vel_manual_m_s, dt)
        # The drag may not reverse the velocity (it would oscillate about zero by discretisation).
        if (acc[0] ** 2 + acc[1] ** 2 < FLT_EPSILON
                and self.vel[0] ** 2 + self.vel[1] ** 2 < (drag[0] ** 2 + drag[1] ** 2) * dt * dt):
            drag = [0.0, 0.0]
            self.vel = [0.0, 0.0]
        acc = [acc[0] - drag[0], acc[1] - drag[1]]
        acc = self._tilt_limited(acc, tilt_max_rad, g)
        self.vel = [self.vel[0] + acc[0] * dt, self.vel[1] + acc[1] * dt]
        self._acc_prev = acc
        self._lock_position(pos)
        return self.vel, self.lock

    def _jerk_limited(self, target: list[float], jerk_max: float, dt: float) -> list[float]:
        """Each axis slews at MPC_JERK_MAX times its share of the change's direction, so the two
        axes arrive together (PX4 applyJerkLimit)."""
        dx, dy = target[0] - self._acc_prev[0], target[1] - self._acc_prev[1]
        n = math.hypot(dx, dy)
        ux, uy = (abs(dx) / n, abs(dy) / n) if n > 0.0 else (0.0, 0.0)
        self._slewed = [slew(self._slewed[0], target[0], ux * jerk_max, dt),
                        slew(self._slewed[1], target[1], uy * jerk_max, dt)]
        return list(self._slewed)

    def _drag(self, coefficient: float, stick: tuple[float, float], vel_manual: float,
              dt: float) -> list[float]:
        """Drag on the velocity setpoint; with centred sticks its coefficient rises, low-passed,
        to max(2, √MPC_VEL_MANUAL) times, to brake (PX4 calculateDrag)."""
        target = max(2.0, math.sqrt(vel_manual)) if stick[0] ** 2 + stick[1] ** 2 < FLT_EPSILON else 1.0
        self._boost += dt / (BRAKE_BOOST_TAU_S + dt) * (target - self._boost)
        speed = math.hypot(self.vel[0], self.vel[1])
        if speed == 0.0:
            return [0.0, 0.0]
        k = coefficient * self._boost * sqrt_linear(speed) / speed
        return [k * self.vel[0], k * self.vel[1]]

    @staticmethod
    def _tilt_limited(acc: list[float], tilt_max_rad: float, g: float) -> list[float]:
        """No more acceleration than the tilt limit gives (PX4 applyTiltLimit)."""
        limit = math.tan(tilt_max_rad) * g
        a = math.hypot(acc[0], acc[1])
        return [acc[0] * limit / a, acc[1] * limit / a] if a > limit else acc

    def _lock_position(self, pos: tuple[float, float]) -> None:
        """Lock the position where the velocity setpoint reaches zero; free it when it moves."""
        moving = self.vel[0] ** 2 + self.vel[1] ** 2 > FLT_EPSILON
        if not moving and self.lock is None:
            self.lock = (float(pos[0]), float(pos[1]))
        elif moving:
            self.lock = None
