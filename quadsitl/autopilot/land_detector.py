"""What an autopilot infers about the ground from its own estimates: landed or flying, a hard
touchdown, and (ArduCopter) a crash. Plain logic on simulated time; the vehicle feeds it every tick.

The land detector follows PX4's multicopter one (land_detector/MulticopterLandDetector.cpp): the
vehicle counts as landed once, for a trigger time, its vertical speed is small, its horizontal speed
is small and its thrust is low: at most MPC_THR_MIN + 60 % of the way from there to hover thrust,
PX4's threshold with a hover-thrust estimate (the simulator knows hover thrust exactly). Any
condition failing means flying at once. ArduCopter's detector (land_detector.cpp) asks the same
with its own fixed numbers: descent slower than 1 m/s, throttle at its lower limit, for 1 s.

It does not read the physics' contact flag: a vehicle hovering just above the ground needs hover
thrust and is flying; one pressed into the ground by a target below it has low thrust and is landed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from quadsitl.core.attitude import quat_from_euler

PX4_THR_MIN = 0.12  # PX4 MPC_THR_MIN default: the lowest collective thrust in flight (of T_max)
LOW_THRUST_SHARE = 0.6  # PX4: share of the way from MPC_THR_MIN to hover thrust that counts as low
PX4_XY_VEL_MAX = 1.5  # m/s, PX4 LNDMC_XY_VEL_MAX default
ARDUCOPTER_Z_VEL_MAX = 1.0  # m/s, ArduCopter LAND_DETECTOR_VEL_Z_MAX
ARDUCOPTER_TRIGGER_S = 1.0  # s, ArduCopter LAND_DETECTOR_TRIGGER_SEC

# ArduCopter crash_check.cpp (4.5): leaning, far from the target attitude and hardly accelerating
# for 2 s means lying crashed: disarm.
CRASH_LEAN_MIN_DEG = 15.0
CRASH_ANGLE_ERROR_DEG = 30.0
CRASH_ACCEL_MAX = 3.0  # m/s², of the 1 Hz low-passed acceleration
CRASH_TRIGGER_S = 2.0
CRASH_ACCEL_CUTOFF_HZ = 1.0


def low_thrust_n(thrust_max_n: float, hover_n: float) -> float:
    """The thrust (N) at or below which the detector counts the thrust as low."""
    floor = PX4_THR_MIN * thrust_max_n
    return floor + (hover_n - floor) * LOW_THRUST_SHARE


@dataclass(frozen=True)
class Limits:
    z_vel_max: float  # m/s
    xy_vel_max: float  # m/s
    trigger_s: float


class LandDetector:
    """Landed or flying, from vertical and horizontal speed and thrust, with a trigger time."""

    def __init__(self, landed: bool) -> None:
        self.landed = landed
        self.since: float | None = None  # when the landed conditions last began to hold (None: they do not)

    def update(self, t: float, quiet: bool, trigger_s: float) -> bool:
        """quiet: all landed conditions hold now. Returns whether `landed` changed."""
        was = self.landed
        if not quiet:
            self.since = None
            self.landed = False
        else:
            if self.since is None:
                self.since = t
            if t - self.since >= trigger_s - 1e-9:
                self.landed = True
        return self.landed != was

    def force(self, landed: bool) -> None:
        """Set the state outright (disarmed on the ground; a reset)."""
        self.landed = landed
        self.since = None


def quiet(limits: Limits, vz: float, vxy: float, thrust_n: float, low_thrust: float) -> bool:
    return abs(vz) <= limits.z_vel_max and vxy <= limits.xy_vel_max and thrust_n <= low_thrust


def attitude_error_deg(target: tuple[float, float, float], actual: tuple[float, float, float]) -> float:
    """The angle (deg) of the rotation from the actual attitude to the target one (Euler 3-2-1)."""
    a = quat_from_euler(*target)
    b = quat_from_euler(*actual)
    dot = abs(sum(x * y for x, y in zip(a, b)))
    return math.degrees(2.0 * math.acos(min(1.0, dot)))


def lean_deg(phi: float, theta: float) -> float:
    """The angle between the body's z axis and the vertical."""
    return math.degrees(math.acos(max(-1.0, min(1.0, math.cos(phi) * math.cos(theta)))))


class CrashCheck:
    """ArduCopter's crash check: armed, flying, not in ACRO, lean ≥ 15°, attitude error > 30° and
    low-passed acceleration < 3 m/s², all for 2 s."""

    def __init__(self) -> None:
        self._accel = (0.0, 0.0, 0.0)  # 1 Hz low-passed acceleration, NED (m/s²)
        self._v: tuple[float, float, float] | None = None
        self._since: float | None = None
        self.angle_error_deg = 0.0
        self.accel = 0.0

    def reset(self) -> None:
        self._accel = (0.0, 0.0, 0.0)
        self._v = None
        self._since = None

    def update(self, t: float, dt: float, v: tuple[float, float, float], lean: float,
               angle_error: float, applies: bool) -> bool:
        """Returns True on the tick the crash is declared."""
        if self._v is not None:
            alpha = dt / (dt + 1.0 / (2.0 * math.pi * CRASH_ACCEL_CUTOFF_HZ))
            self._accel = tuple(f + alpha * ((n - o) / dt - f)
                                for f, n, o in zip(self._accel, v, self._v))
        self._v = v
        self.accel = math.sqrt(sum(a * a for a in self._accel))
        self.angle_error_deg = angle_error
        if not (applies and lean >= CRASH_LEAN_MIN_DEG and angle_error > CRASH_ANGLE_ERROR_DEG
                and self.accel < CRASH_ACCEL_MAX):
            self._since = None
            return False
        if self._since is None:
            self._since = t
        return t - self._since >= CRASH_TRIGGER_S - 1e-9
