"""Pre-arm checks driven by the sensors and the filter (SIM_SENSORS 1), in each autopilot's words,
and the SYS_STATUS health bits that reflect them.

PX4 1.15 (commander HealthAndArmingChecks: sensor checks, estimatorCheck.cpp) says "Preflight
Fail: ..."; ArduCopter 4.5 (AP_Arming, AP_Arming_Copter) says "PreArm: ...". The first failing
check is reported, as both do. A vehicle without sensors (the paper's) passes them all.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from pymavlink.dialects.v20 import ardupilotmega as M

from quadsitl.core import record as rec
from quadsitl.model import sensors

if TYPE_CHECKING:
    from quadsitl.autopilot.vehicle import Vehicle

# Per unit: its failure column, its SYS_STATUS bit, and its failure's text in each personality. PX4
# (checks/gyroCheck.cpp, accelerometerCheck.cpp, magnetometerCheck.cpp, baroCheck.cpp) says "No valid
# data from ..." of a sensor that was there and stopped sending valid data ("... Sensor 0 missing" is
# for one never seen, which a simulated vehicle does not have); estimatorCheck.cpp "GPS fix too low".
# ArduCopter (AP_Arming.cpp ins_checks, compass_checks, gps_checks; barometer_checks prefixes
# AP_Baro::arming_checks' "not healthy" with "Baro: ").
UNITS = (
    ("gyro", rec.FAIL_GYRO, M.MAV_SYS_STATUS_SENSOR_3D_GYRO, "No valid data from Gyro 0", "Gyros not healthy"),
    ("accel", rec.FAIL_ACCEL, M.MAV_SYS_STATUS_SENSOR_3D_ACCEL, "No valid data from Accel 0",
     "Accels not healthy"),
    ("mag", rec.FAIL_MAG, M.MAV_SYS_STATUS_SENSOR_3D_MAG, "No valid data from Compass 0", "Compass not healthy"),
    ("baro", rec.FAIL_BARO, M.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE, "No valid data from Baro 0",
     "Baro: not healthy"),
    ("gps", rec.FAIL_GPS, M.MAV_SYS_STATUS_SENSOR_GPS, "GPS fix too low", "GPS 1: Bad fix"),
)
# The filter's innovation test ratios (> 1: the gate refuses the sensor) and their texts.
RATIOS = (
    (rec.EK_TR_MAG, "heading estimate invalid", "EKF attitude is bad"),
    (rec.EK_TR_VEL, "horizontal velocity unstable", "Need Position Estimate"),
    (rec.EK_TR_POS, "horizontal position unstable", "Need Position Estimate"),
    (rec.EK_TR_HGT, "height estimate not stable", "Need Position Estimate"),
)
_BROKEN = (sensors.OFF, sensors.STUCK, sensors.GARBAGE)  # what the driver notices (no new data, or nonsense)


def _sensed(v: Vehicle) -> bool:
    return bool(v.fleet.aux.shape[1] and v.row[rec.K_SENSORS])


def failed_units(v: Vehicle) -> list[tuple]:
    """The units whose failure the autopilot notices (off, stuck, garbage); the GNSS without a 3D
    fix."""
    if not _sensed(v):
        return []
    a = v.fleet.aux[v.i]
    out = []
    for unit in UNITS:
        broken = a[rec.SN_GPS_FIX] < 3 if unit[0] == "gps" else a[unit[1]] in _BROKEN
        if broken:
            out.append(unit)
    return out


def failure(v: Vehicle) -> str | None:
    """The first failing pre-arm check, as the personality's STATUSTEXT; None if all pass."""
    if not _sensed(v):
        return None
    px4 = v.p.name == "px4"
    prefix = "Preflight Fail: " if px4 else "PreArm: "
    for unit in failed_units(v):
        return prefix + (unit[3] if px4 else unit[4])
    a = v.fleet.aux[v.i]
    for col, px4_text, ardupilot_text in RATIOS:
        if a[col] > 1.0:
            return prefix + (px4_text if px4 else ardupilot_text)
    return None


def health(v: Vehicle, present: int, healthy: int) -> int:
    """SYS_STATUS onboard_control_sensors_health: the failed units' bits cleared, the AHRS bit
    cleared while a test ratio refuses its sensor, the pre-arm bit cleared while a check fails."""
    if not _sensed(v):
        return healthy
    for unit in failed_units(v):
        healthy &= ~unit[2]
    a = v.fleet.aux[v.i]
    if any(a[col] > 1.0 for col, _, _ in RATIOS):
        healthy &= ~M.MAV_SYS_STATUS_AHRS
    if failure(v) is not None:
        healthy &= ~M.MAV_SYS_STATUS_PREARM_CHECK
    return healthy
