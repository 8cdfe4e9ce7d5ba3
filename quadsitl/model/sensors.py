"""The simulated sensors (SIM_SENSORS 1): IMU, barometer, GNSS receiver, magnetometer, read from the
true state after each step (docs/estimation.md has the models and their datasheet defaults).

- IMU, every tick: the step's delta angle (the rotation q0⁻¹ ⊗ q1 the body turned through) and
  delta velocity (the specific force that moved the velocity, in the body frame at the step's
  start, as the body's explicit-Euler step applies it), as rates; each axis reads
  (1 + scale)·truth + bias + white noise of the noise density / √dt, the bias a random walk
  from a turn-on value.
- Barometer, every SIM_BARO_RATE period: altitude above home + a random-walk drift + white noise.
- Magnetometer, every SIM_MAG_RATE period: the home field (strength, declination, inclination) in
  the body frame + white noise.
- GNSS, every SIM_GPS_RATE period: position and velocity + white noise, arriving SIM_GPS_DELAY later
  (a queue of the fixes in flight); fix type 3 and SIM_GPS_NSATS satellites while it works.

Each sensor draws from its own stream of core/streams.py keyed by (SIM_SEED, the vehicle's number,
the sensor), draw number a multiple of the tick: a vehicle's readings depend on nothing else.
An injected failure (autopilot/failure_injection.py) is a FAIL_* column holding MAVLink's FAILURE_TYPE:
off (no samples), stuck (the last reading repeats; GNSS: every fix repeats the last one before the
failure, position and velocity frozen, as PX4's simulated GPS does), garbage (uniform noise of the
value's size plus 10 in its unit; GNSS plus 100 m and 10 m/s), wrong (readings off by a constant;
GNSS 50 m north), slow (a fifth of the samples), delayed (GNSS: four times the latency; gyro,
accelerometer, barometer and magnetometer: each reading the undelayed one of IMU_DELAY ticks before),
intermittent (half the samples lost at random).
"""

from __future__ import annotations

import math

from numba import njit

from quadsitl.core import quaternion as qt
from quadsitl.core import streams
from quadsitl.core.record import (
    FAIL_ACCEL, FAIL_BARO, FAIL_GPS, FAIL_GYRO, FAIL_MAG, GPS_SLOTS, K_ACC_B0, K_ACC_ND, K_ACC_RW,
    K_ACC_SCALE, K_BARO_DRIFT, K_BARO_NOISE, K_BARO_STEPS, K_G, K_GPS_H, K_GPS_LAG, K_GPS_SATS,
    K_GPS_STEPS, K_GPS_V, K_GPS_VEL, K_GYR_B0, K_GYR_ND, K_GYR_RW, K_GYR_SCALE, K_MAG_DEC, K_MAG_INC,
    K_MAG_NOISE, K_MAG_STEPS, K_MAG_STR, K_SEED, IMU_DELAY, SN_ACC_X, SN_BA_X, SN_BARO, SN_BARO_DRIFT,
    SN_BARO_NEW, SN_BD_0, SN_BD_LAST, SN_BG_X, SN_F_X, SN_GPS_FIX, SN_GPS_GOT, SN_GPS_NEW, SN_GPS_SATS, SN_GPS_SENT, SN_GPS_X,
    SN_GQ_0_DUE, SN_GYR_X, SN_ID_0, SN_MAG_NEW, SN_MAG_X, SN_MD_0, SN_MD_LAST_X, SN_TICK, VEHICLE, VX, VY, VZ, X, Z,
)

IMU, BARO, MAG, GPS, TURN_ON = (streams.stage_id(f"sensors.{s}")
                                for s in ("imu", "baro", "mag", "gps", "turn_on"))
_GQ = 7  # floats per queued fix: the tick it arrives, position, velocity

# Failure types, MAVLink's FAILURE_TYPE numbers (autopilot/failure_injection.py sets them).
OK, OFF, STUCK, GARBAGE, WRONG, SLOW, DELAYED, INTERMITTENT = 0, 1, 2, 3, 4, 5, 6, 7


@njit(cache=True)
def keys(w, aux):
    """The vehicle's stream keys: IMU, barometer, magnetometer, GNSS."""
    seed, vehicle = int(aux[K_SEED]), int(aux[VEHICLE])
    return (streams.key(seed, vehicle, IMU), streams.key(seed, vehicle, BARO),
            streams.key(seed, vehicle, MAG), streams.key(seed, vehicle, GPS))


@njit(cache=True)
def turn_on(w, aux):
    """Draw the vehicle's turn-on biases (at the start, and at Fleet.reset: a power cycle)."""
    k = streams.key(int(aux[K_SEED]), int(aux[VEHICLE]), TURN_ON)
    for j in range(3):
        aux[SN_BG_X + j] = aux[K_GYR_B0] * streams.normal(k, j)
        aux[SN_BA_X + j] = aux[K_ACC_B0] * streams.normal(k, 3 + j)
    aux[SN_BARO_DRIFT] = 0.0


@njit(cache=True, inline="always")
def _due(c, steps):
    return c % int(steps) == 0


_F = 1 << 40  # the failures' draws: numbers from here on in a unit's stream, apart from its noise


@njit(cache=True, inline="always")
def _dropped(kind, key, n, steps):
    """Whether a failed unit's sample n (of a unit sampled every `steps` ticks) is lost: off always,
    intermittent half of them at random, slow four in five (a fifth of the rate)."""
    return (kind == OFF or (kind == INTERMITTENT and streams.uniform(key, _F + n) < 0.5)
            or (kind == SLOW and (n // int(steps)) % 5 != 0))


@njit(cache=True, inline="always")
def _reading(kind, good, last, key, counter, size):
    """A unit's reading under its failure: stuck keeps the last, garbage is noise of the value's
    size plus `size` (in its unit), wrong is off by a constant (+10 % of the value and +1)."""
    if kind == STUCK:
        return last
    if kind == GARBAGE:
        return (size + abs(good)) * (2.0 * streams.uniform(key, _F + counter) - 1.0)
    if kind == WRONG:
        return 1.1 * good + 1.0
    return good


@njit(cache=True, inline="always")
def _delayed(aux, c, value, kind):
    """A delay ring's column c: hand back what it held (the reading of IMU_DELAY ticks before) if
    the unit is delayed, else value; value takes its place either way, so the ring is always full."""
    old = aux[c]
    aux[c] = value
    return old if kind == DELAYED else value


@njit(cache=True)
def sample(w, aux, dt, x0, q0, x1, q1, ks):
    """The readings of the step from (x0, q0) to (x1, q1): IMU always, the others when due. Also
    advances the tick count."""
    c = aux[SN_TICK] + 1.0
    aux[SN_TICK] = c
    ci = int(c)
    sqdt = math.sqrt(dt)
    k_imu, k_baro, k_mag, k_gps = ks
    # IMU: true rates and specific force over the step, in the body frame of its start.
    d = qt.log(qt.mul(qt.conj(q0), q1))
    m0 = qt.matrix(q0)
    f = qt.rotate_t(m0, (x1[VX] - x0[VX]) / dt, (x1[VY] - x0[VY]) / dt,
                    (x1[VZ] - x0[VZ]) / dt - w[K_G])
    g_nd, g_rw, g_sc = aux[K_GYR_ND] / sqdt, aux[K_GYR_RW] * sqdt, 1.0 + aux[K_GYR_SCALE]
    a_nd, a_rw, a_sc = aux[K_ACC_ND] / sqdt, aux[K_ACC_RW] * sqdt, 1.0 + aux[K_ACC_SCALE]
    fg, fa = aux[FAIL_GYRO], aux[FAIL_ACCEL]
    ring = SN_ID_0 + 6 * (ci % IMU_DELAY)
    for j in range(3):
        aux[SN_F_X + j] = f[j]
        n = 12 * ci + 4 * j
        aux[SN_BG_X + j] += g_rw * streams.normal(k_imu, n)
        aux[SN_BA_X + j] += a_rw * streams.normal(k_imu, n + 1)
        gyr = g_sc * d[j] / dt + aux[SN_BG_X + j] + g_nd * streams.normal(k_imu, n + 2)
        acc = a_sc * f[j] + aux[SN_BA_X + j] + a_nd * streams.normal(k_imu, n + 3)
        gyr = _delayed(aux, ring + j, gyr, fg)
        acc = _delayed(aux, ring + 3 + j, acc, fa)
        if not _dropped(fg, k_imu, ci, 1):
            aux[SN_GYR_X + j] = _reading(fg, gyr, aux[SN_GYR_X + j], k_imu, n, 10.0)
        if not _dropped(fa, k_imu, ci, 1):
            aux[SN_ACC_X + j] = _reading(fa, acc, aux[SN_ACC_X + j], k_imu, n + 1, 10.0)
    # Barometer. Its ring holds, per tick, the latest undelayed sample as of that tick.
    aux[SN_BARO_NEW] = 0.0
    slot = ci % IMU_DELAY
    kind = aux[FAIL_BARO]
    due = _due(ci, aux[K_BARO_STEPS])
    if due:
        aux[SN_BARO_DRIFT] += aux[K_BARO_DRIFT] * math.sqrt(dt * aux[K_BARO_STEPS]) * streams.normal(k_baro, 2 * ci)
        aux[SN_BD_LAST] = -x1[Z] + aux[SN_BARO_DRIFT] + aux[K_BARO_NOISE] * streams.normal(k_baro, 2 * ci + 1)
    alt = _delayed(aux, SN_BD_0 + slot, aux[SN_BD_LAST], kind)
    if due and not _dropped(kind, k_baro, ci, aux[K_BARO_STEPS]):
        aux[SN_BARO] = _reading(kind, alt, aux[SN_BARO], k_baro, ci, 10.0)
        aux[SN_BARO_NEW] = 1.0
    # Magnetometer: the home field, NED, in the body frame now; its ring as the barometer's.
    aux[SN_MAG_NEW] = 0.0
    kind = aux[FAIL_MAG]
    due = _due(ci, aux[K_MAG_STEPS])
    if due:
        b = field_body(aux, qt.matrix(q1))
        for j in range(3):
            aux[SN_MD_LAST_X + j] = b[j] + aux[K_MAG_NOISE] * streams.normal(k_mag, 3 * ci + j)
    taken = due and not _dropped(kind, k_mag, ci, aux[K_MAG_STEPS])
    for j in range(3):
        good = _delayed(aux, SN_MD_0 + 3 * slot + j, aux[SN_MD_LAST_X + j], kind)
        if taken:
            aux[SN_MAG_X + j] = _reading(kind, good, aux[SN_MAG_X + j], k_mag, 3 * ci + j, 10.0)
    if taken:
        aux[SN_MAG_NEW] = 1.0
    _gps(w, aux, ci, x1, k_gps)


@njit(cache=True, inline="always")
def field(strength, dec, inc):
    """A magnetic field in NED (gauss) from its strength, declination and inclination (rad)."""
    return (strength * math.cos(inc) * math.cos(dec), strength * math.cos(inc) * math.sin(dec),
            strength * math.sin(inc))


@njit(cache=True, inline="always")
def field_ned(aux):
    """The home magnetic field in NED (gauss): SIM_MAG_STR, SIM_MAG_DEC, SIM_MAG_INC."""
    return field(aux[K_MAG_STR], aux[K_MAG_DEC], aux[K_MAG_INC])


@njit(cache=True, inline="always")
def field_body(aux, m):
    """The home field in the body frame of the attitude matrix m."""
    n = field_ned(aux)
    return qt.rotate_t(m, n[0], n[1], n[2])


@njit(cache=True, inline="always")
def _gps(w, aux, ci, x1, k):
    """Queue a fix when one is due; deliver those whose latency has passed."""
    kind = aux[FAIL_GPS]
    if _due(ci, aux[K_GPS_STEPS]) and not _dropped(kind, k, ci, aux[K_GPS_STEPS]):
        lag = aux[K_GPS_LAG] * (4.0 if kind == DELAYED else 1.0)
        sent = int(aux[SN_GPS_SENT])
        s = SN_GQ_0_DUE + _GQ * (sent % GPS_SLOTS)
        # The fix queued before this one (its slot still holds it): what a stuck receiver repeats.
        last = SN_GQ_0_DUE + _GQ * ((sent - 1) % GPS_SLOTS) if sent else s
        aux[s] = ci + lag
        for j in range(3):
            noise = aux[K_GPS_H] if j < 2 else aux[K_GPS_V]
            pos = x1[X + j] + noise * streams.normal(k, 6 * ci + j)
            vel = x1[VX + j] + aux[K_GPS_VEL] * streams.normal(k, 6 * ci + 3 + j)
            if kind == STUCK or kind == GARBAGE:
                pos = _reading(kind, pos, aux[last + 1 + j], k, 6 * ci + j, 100.0)
                vel = _reading(kind, vel, aux[last + 4 + j], k, 6 * ci + 3 + j, 10.0)
            aux[s + 1 + j] = pos
            aux[s + 4 + j] = vel
        if kind == WRONG:  # a position off by 50 m north: the filter's gate should refuse it
            aux[s + 1] += 50.0
        aux[SN_GPS_SENT] += 1.0
    aux[SN_GPS_NEW] = 0.0
    while aux[SN_GPS_GOT] < aux[SN_GPS_SENT]:
        s = SN_GQ_0_DUE + _GQ * (int(aux[SN_GPS_GOT]) % GPS_SLOTS)
        if aux[s] > ci:
            break
        for j in range(6):
            aux[SN_GPS_X + j] = aux[s + 1 + j]
        aux[SN_GPS_GOT] += 1.0
        aux[SN_GPS_NEW] = 1.0
    working = kind != OFF
    aux[SN_GPS_FIX] = 3.0 if working else 0.0
    aux[SN_GPS_SATS] = aux[K_GPS_SATS] if working else 0.0
