"""The high-rate telemetry payloads of every vehicle at once, from whole columns of the Fleet.

Each function here is the vectorised twin of a `telemetry_batch.FAST` packer (and so of a
`Telemetry` builder): the same expressions in the same order, on float64 columns, written into a
structured array with pymavlink's layout (`batchpack.row_dtype`). What pymavlink would refuse is
marked in `bad` instead of raised, row by row, with the scalar path's rules:
- a finite float64 that float32 cannot hold (struct's OverflowError); NaN and ±inf pass as they are;
- an integer field from round(): NaN or ±inf (ValueError, OverflowError) or outside the field's
  range (struct.error); np.rint rounds half to even as round() does;
- math.cos / math.sin / math.remainder of ±inf (ValueError).
Trigonometry runs compiled (numba calls the same libm as Python's math module: bit for bit), not in
numpy, whose SIMD sin/cos may differ from libm in the last bit. The tests hold every function
byte-identical to the scalar packers on random and edge states.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
from numba import njit
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from quadsitl.core import record as rec
from quadsitl.mavlink.batchpack import row_dtype
from quadsitl.core.attitude import quat_from_euler, quat_from_euler_compiled
from quadsitl.mavlink.fastpack import ERRORS, layout
from quadsitl.sitl.telemetry import EARTH_RADIUS_M, FROM_FIELDS

M = mavlink
TWO_PI = 2 * math.pi
RAD_TO_DEG = 180.0 / math.pi  # math.degrees multiplies by this very constant


@njit(cache=True)
def _quaternions(phi, theta, psi):
    """core.attitude.quat_from_euler for each row."""
    n = phi.shape[0]
    out = np.empty((4, n))
    for i in range(n):
        out[0, i], out[1, i], out[2, i], out[3, i] = quat_from_euler_compiled(phi[i], theta[i], psi[i])
    return out


def _remainder(x: np.ndarray, y: float) -> np.ndarray:
    """math.remainder(x, y) for finite y > 0, as CPython computes it (exact; NaN stays NaN)."""
    absx = np.abs(x)
    with np.errstate(invalid="ignore"):  # ±inf: NaN here, refused by the caller
        m = np.fmod(absx, y)
        c = y - m
        half = m - 2.0 * np.fmod(0.5 * (absx - m), y)  # the half-way case: the even quotient
    r = np.where(m < c, m, np.where(m > c, -c, half))
    return np.where(np.isnan(x), x, np.copysign(1.0, x) * r)


class _Rows:
    """A payload array being filled argument by argument, and the rows pymavlink would refuse."""

    def __init__(self, cls, n: int) -> None:
        self.rows = np.zeros(n, row_dtype(cls))
        self.bad = np.zeros(n, dtype=bool)
        self._k = 0

    def _next(self) -> str:
        name = f"a{self._k}"
        self._k += 1
        return name

    def const(self, value) -> None:
        self.rows[self._next()] = value

    def f32(self, x: np.ndarray) -> None:
        with np.errstate(over="ignore"):
            y = x.astype(np.float32)
        self.bad |= np.isinf(y) & np.isfinite(x)
        self.rows[self._next()] = y

    def integer(self, x: np.ndarray) -> None:
        """int(round(x)) into an integer field (x: float64)."""
        name = self._next()
        info = np.iinfo(self.rows.dtype[name])
        r = np.rint(x)
        with np.errstate(invalid="ignore"):
            bad = ~np.isfinite(r) | (r < info.min) | (r > info.max)
        self.bad |= bad
        self.rows[name] = np.where(bad, 0.0, r)

    def done(self) -> tuple[np.ndarray, np.ndarray]:
        assert self._k == len(self.rows.dtype.names)
        return self.rows, ~self.bad


def _ms(t: float) -> int:
    return int(round(t * 1e3)) & 0xFFFFFFFF


def attitude(sim, t: float):
    ws = sim.fleet.ws
    out = _Rows(M.MAVLink_attitude_message, len(ws))
    out.const(_ms(t))
    out.f32(ws[:, rec.PHI])
    out.f32(ws[:, rec.THETA])
    psi = ws[:, rec.PSI]
    out.bad |= np.isinf(psi)
    out.f32(_remainder(psi, TWO_PI))
    for col in (rec.P, rec.Q, rec.R):
        out.f32(ws[:, col])
    return out.done()


def _quaternion_of(out: _Rows, phi, theta, psi) -> np.ndarray:
    out.bad |= np.isinf(phi) | np.isinf(theta) | np.isinf(psi)
    q = _quaternions(np.ascontiguousarray(phi), np.ascontiguousarray(theta), np.ascontiguousarray(psi))
    # With two NaN operands the result's sign bit is the first one's, and the compiler may swap the
    # operands of a product or sum: rows with a NaN angle take Python's own arithmetic.
    for i in np.flatnonzero(np.isnan(phi) | np.isnan(theta) | np.isnan(psi)).tolist():
        q[:, i] = quat_from_euler(float(phi[i]), float(theta[i]), float(psi[i]))
    return q


def _quaternion_and_rates(out: _Rows, ws, angles: tuple[int, int, int], rates: tuple[int, int, int]) -> None:
    for q in _quaternion_of(out, *(ws[:, col] for col in angles)):
        out.f32(q)
    for col in rates:
        out.f32(ws[:, col])


def attitude_quaternion(sim, t: float):
    ws = sim.fleet.ws
    out = _Rows(M.MAVLink_attitude_quaternion_message, len(ws))
    out.const(_ms(t))
    _quaternion_and_rates(out, ws, (rec.PHI, rec.THETA, rec.PSI), (rec.P, rec.Q, rec.R))
    for _ in range(4):
        out.const(0)
    return out.done()


def local_position_ned(sim, t: float):
    ws = sim.fleet.ws
    out = _Rows(M.MAVLink_local_position_ned_message, len(ws))
    out.const(_ms(t))
    for col in (rec.X, rec.Y, rec.Z, rec.VX, rec.VY, rec.VZ):
        out.f32(ws[:, col])
    return out.done()


def attitude_target(sim, t: float):
    ws = sim.fleet.ws
    out = _Rows(M.MAVLink_attitude_target_message, len(ws))
    out.const(_ms(t))
    _quaternion_and_rates(out, ws, (rec.C_PHI, rec.C_THETA, rec.C_PSI), (rec.C_P, rec.C_Q, rec.C_R))
    thrust_max = np.array([c.plant.thrust_max_n for c in sim.fleet.configs])
    out.f32(ws[:, rec.U_T] / thrust_max)
    out.const(0)
    return out.done()


def global_position_int(sim, t: float):
    ws = sim.fleet.ws
    origins = [tel.origin for tel in sim.telemetry]
    lat0 = np.array([o.lat_deg for o in origins])
    lon0 = np.array([o.lon_deg for o in origins])
    alt0 = np.array([o.alt_m for o in origins])
    east_scale = np.array([EARTH_RADIUS_M * math.cos(math.radians(o.lat_deg)) for o in origins])
    home_down = np.array([tel.v.home_ned[2] for tel in sim.telemetry])
    x, y, z = ws[:, rec.X], ws[:, rec.Y], ws[:, rec.Z]
    out = _Rows(M.MAVLink_global_position_int_message, len(ws))
    out.const(_ms(t))
    with np.errstate(all="ignore"):  # what overflows or is NaN is marked bad, as round() raises
        out.integer((lat0 + (x / EARTH_RADIUS_M) * RAD_TO_DEG) * 1e7)  # Home.offset
        out.integer((lon0 + (y / east_scale) * RAD_TO_DEG) * 1e7)
        out.integer((alt0 - z) * 1e3)
        out.integer((home_down - z) * 1e3)  # relative_alt: above home
        for col in (rec.VX, rec.VY, rec.VZ):
            out.integer(ws[:, col] * 100)
        heading = np.rint(ws[:, rec.PSI] * RAD_TO_DEG * 100)
        out.bad |= ~np.isfinite(heading)
        out.integer(np.mod(np.where(np.isfinite(heading), heading, 0.0), 36000))
    return out.done()


def servo_output_raw(sim, t: float):
    ws = sim.fleet.ws
    omega_max = np.array([c.plant.omega_max_rad_s for c in sim.fleet.configs])
    out = _Rows(M.MAVLink_servo_output_raw_message, len(ws))
    out.const(int(round(t * 1e6)) & 0xFFFFFFFF)
    with np.errstate(all="ignore"):
        for col in (rec.W_1, rec.W_2, rec.W_3, rec.W_4):
            out.integer(1000 + 1000 * np.minimum(np.maximum(ws[:, col] / omega_max, 0.0), 1.0))
    for _ in range(13):
        out.const(0)
    return out.done()


def _batch_from_fields(cls, fields: Callable) -> Callable:
    """The batch of a low-rate message: each vehicle's fields (Telemetry's `*_fields`, as its
    builder and scalar packer use them) packed in wire order, the rows read as one array. Per
    vehicle, but without a pymavlink object or a frame; a vehicle whose values MAVLink cannot carry
    is marked, as the scalar packer raises."""
    lay = layout(cls)
    size = lay.struct.size
    zero = bytes(size)

    def vector(sim, t: float):
        blobs, bad = [], []
        for tel in sim.telemetry:
            try:
                blobs.append(lay.pack_fields(fields(tel, t)))
            except ERRORS:
                bad.append(len(blobs))
                blobs.append(zero)
        rows = np.frombuffer(b"".join(blobs), dtype=row_dtype(cls))
        ok = np.ones(len(blobs), dtype=bool)
        ok[bad] = False
        return rows, ok

    return vector


# message id → (rows of all vehicles, which rows pymavlink would accept)
VECTOR: dict[int, Callable] = {
    M.MAVLINK_MSG_ID_ATTITUDE: attitude,
    M.MAVLINK_MSG_ID_ATTITUDE_QUATERNION: attitude_quaternion,
    M.MAVLINK_MSG_ID_LOCAL_POSITION_NED: local_position_ned,
    M.MAVLINK_MSG_ID_ATTITUDE_TARGET: attitude_target,
    M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: global_position_int,
    M.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW: servo_output_raw,
    **{cls.id: _batch_from_fields(cls, fields) for cls, fields, _ in FROM_FIELDS},
}

__all__ = ["VECTOR"]
