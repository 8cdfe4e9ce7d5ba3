"""What a vehicle's sensors read now and what its filter reports, for the raw-sensor and estimator
telemetry (autopilot/telemetry.py): the simulated sensors' last readings and the EKF's state with
SIM_SENSORS 1; perfect readings of the true state without them (the paper's vehicle)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from quadsitl.core import quaternion as qt
from quadsitl.core import record as rec
from quadsitl.core.attitude import quat_from_euler
from quadsitl.model import sensors

GNSS_TIMEOUT_S = 5.0  # PX4's EKF2_NOAID_TOUT default: no GNSS fused this long, no absolute position
ISA_P0_HPA = 1013.25  # the standard atmosphere at sea level
ISA_T0_C = 15.0
ISA_LAPSE_K_M = 0.0065


@dataclass(frozen=True)
class Readings:
    gyro: tuple[float, float, float]  # rad/s, body
    accel: tuple[float, float, float]  # m/s², body (specific force)
    mag: tuple[float, float, float]  # gauss, body
    baro_alt_m: float  # above home
    gps: tuple[float, ...]  # the last fix: north, east, down (m), vn, ve, vd (m/s)
    fix_type: int
    satellites: int


def _matrix(phi: float, theta: float, psi: float) -> np.ndarray:
    return np.array(qt.matrix(quat_from_euler(phi, theta, psi))).reshape(3, 3)


def home_field(s) -> np.ndarray:
    """The home magnetic field in NED (gauss) of a Sensors group."""
    return np.array(sensors.field(s.mag_strength, math.radians(s.mag_decl_deg), math.radians(s.mag_incl_deg)))


def true_specific_force(fleet, i: int) -> tuple[float, float, float]:
    """The specific force on vehicle i's body (m/s², body frame): the sensors' record of the last
    step, or, without sensors, the thrust along −z (gravity's reaction when it rests)."""
    if fleet.aux.shape[1] and fleet.ws[i, rec.K_SENSORS]:
        a = fleet.aux[i]
        return float(a[rec.SN_F_X]), float(a[rec.SN_F_Y]), float(a[rec.SN_F_Z])
    w = fleet.ws[i]
    if w[rec.S_LANDED]:
        m = _matrix(w[rec.PHI], w[rec.THETA], w[rec.PSI])
        return tuple(float(v) for v in m.T @ np.array([0.0, 0.0, -w[rec.K_G]]))
    return 0.0, 0.0, float(-w[rec.U_T] / w[rec.K_MASS])


def readings(fleet, i: int) -> Readings:
    """Vehicle i's sensor readings now."""
    w = fleet.ws[i]
    if fleet.aux.shape[1] and w[rec.K_SENSORS]:
        a = fleet.aux[i]
        three = lambda c: (float(a[c]), float(a[c + 1]), float(a[c + 2]))  # noqa: E731
        return Readings(three(rec.SN_GYR_X), three(rec.SN_ACC_X), three(rec.SN_MAG_X),
                        float(a[rec.SN_BARO]), tuple(float(v) for v in a[rec.SN_GPS_X : rec.SN_GPS_X + 6]),
                        int(a[rec.SN_GPS_FIX]), int(a[rec.SN_GPS_SATS]))
    m = _matrix(w[rec.PHI], w[rec.THETA], w[rec.PSI])
    config = fleet.configs[i]
    mag = tuple(float(v) for v in m.T @ home_field(config.sensors))
    return Readings((float(w[rec.P]), float(w[rec.Q]), float(w[rec.R])), true_specific_force(fleet, i),
                    mag, float(-w[rec.Z]), tuple(float(v) for v in w[:6]), 3, config.sensors.gps_sats)


def pressure_hpa(altitude_amsl_m: float) -> float:
    """The standard atmosphere's static pressure at an altitude (troposphere)."""
    return ISA_P0_HPA * (1.0 - ISA_LAPSE_K_M * altitude_amsl_m / (ISA_T0_C + 273.15)) ** 5.25588


def temperature_c(altitude_amsl_m: float) -> float:
    return ISA_T0_C - ISA_LAPSE_K_M * altitude_amsl_m


@dataclass(frozen=True)
class FilterStatus:
    """The filter's innovation test ratios (innovation² / (gate² · its variance); > 1: rejected) and
    its position accuracy (1σ, m)."""

    vel_ratio: float
    pos_ratio: float
    hgt_ratio: float
    mag_ratio: float
    pos_horiz_accuracy: float
    pos_vert_accuracy: float
    running: bool


def filter_status(fleet, i: int) -> FilterStatus:
    if not (fleet.aux.shape[1] and fleet.ws[i, rec.K_SENSORS]):
        return FilterStatus(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, False)
    a = fleet.aux[i]
    p = a[rec.EK_P0 : rec.EK_P0 + rec.EKF_N ** 2].reshape(rec.EKF_N, rec.EKF_N)
    return FilterStatus(float(a[rec.EK_TR_VEL]), float(a[rec.EK_TR_POS]), float(a[rec.EK_TR_HGT]),
                        float(a[rec.EK_TR_MAG]), float(math.sqrt(max(0.0, p[6, 6] + p[7, 7]))),
                        float(math.sqrt(max(0.0, p[8, 8]))), True)


def gnss_lost(fleet, i: int) -> bool:
    """Whether vehicle i's filter has fused no GNSS fix for GNSS_TIMEOUT_S: its horizontal position
    is dead reckoning, no longer known (PX4: the global position becomes invalid)."""
    if not (fleet.aux.shape[1] and fleet.ws[i, rec.K_SENSORS]):
        return False
    a = fleet.aux[i]
    return (a[rec.SN_TICK] - a[rec.EK_GPS_TICK]) * fleet.dt > GNSS_TIMEOUT_S


@dataclass(frozen=True)
class Estimate:
    """The filter's estimate of now (NED position, velocity and acceleration) and the covariance
    LOCAL_POSITION_NED_COV carries: the upper-right triangle, row by row, of the 9 × 9 covariance of
    x, y, z, vx, vy, vz, ax, ay, az (45 values)."""

    position: tuple[float, float, float]
    velocity: tuple[float, float, float]
    acceleration: tuple[float, float, float]
    covariance: tuple[float, ...]


# The error state's index of each of the message's nine states (estimation/ekf.py: δθ 0-2, δv 3-5,
# δp 6-8, δbg 9-11, δba 12-14); the accelerations are no state of the filter (None).
_COV_STATES = (6, 7, 8, 3, 4, 5, None, None, None)


def estimate_with_covariance(fleet, i: int) -> Estimate | None:
    """Vehicle i's filter estimate with its covariance; None without a filter. The covariance is
    the filter's P of its delayed horizon (the estimate of now is that state carried forward
    through the IMU samples since, which adds little uncertainty over EKF2_GPS_DELAY). The
    acceleration is the newest accelerometer sample less the bias estimate, rotated to NED, plus
    gravity; its variance the filter's accelerometer noise (EKF2_ACC_NOISE²) plus the bias's, and
    no correlation with the other states (the filter keeps none)."""
    if not (fleet.aux.shape[1] and fleet.ws[i, rec.K_SENSORS]):
        return None
    a = fleet.aux[i]
    n = rec.EKF_N
    p = a[rec.EK_P0 : rec.EK_P0 + n * n].reshape(n, n)
    m = np.array(qt.matrix(tuple(float(v) for v in a[rec.EO_QW : rec.EO_QW + 4]))).reshape(3, 3)
    f = a[rec.SN_ACC_X : rec.SN_ACC_X + 3] - a[rec.EK_BAX : rec.EK_BAX + 3]
    acc = m @ f + np.array([0.0, 0.0, fleet.ws[i, rec.K_G]])
    cov = []
    for r, sr in enumerate(_COV_STATES):
        for c in range(r, 9):
            sc = _COV_STATES[c]
            if sr is not None and sc is not None:
                cov.append(float(p[sr, sc]))
            elif r == c:
                cov.append(float(a[rec.F_ACC_NOISE] ** 2 + p[r + 6, r + 6]))  # δba of that axis
            else:
                cov.append(0.0)
    three = lambda c: (float(a[c]), float(a[c + 1]), float(a[c + 2]))  # noqa: E731
    return Estimate(three(rec.EO_X), three(rec.EO_VX), (float(acc[0]), float(acc[1]), float(acc[2])), tuple(cov))
