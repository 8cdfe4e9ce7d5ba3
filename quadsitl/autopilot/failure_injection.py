"""Failure injection: MAV_CMD_INJECT_FAILURE (gated by SYS_FAILURE_EN, as PX4), and failures
scheduled from the command line (`--inject gps:off@20s`).

`FAILURE_UNITS` maps a MAVLink FAILURE_UNIT to its handler(vehicle, failure_type, instance) →
MAV_RESULT: a new unit (the motors, the battery) is one entry. A sensor's failure is a parameter,
SIM_FAIL_GYRO … SIM_FAIL_GPS (MAVLink's FAILURE_TYPE; ardupilot also SIM_GPS_DISABLE and
SIM_BARO_DISABLE, as ArduPilot SITL), which model/sensors.py reads every tick: the handlers set it,
FAILURE_TYPE_OK clears it, and a scenario's timeline or a mission's set_param sets it as any other.

Which failure types each sensor models (model/sensors.py): gyro, accelerometer, magnetometer and
barometer: off, stuck, garbage, wrong, slow, delayed (each reading record.IMU_DELAY ticks late),
intermittent; GNSS: off, stuck (the fix frozen), garbage (wild positions and
velocities), wrong (50 m north), slow, delayed (4 × the latency), intermittent. Anything else is
MAV_RESULT_UNSUPPORTED.

Command-line grammar (docs/estimation.md): `UNIT[N]:TYPE@TIME` with UNIT one of gyro, accel, mag,
baro, gps, motor (N: the instance, e.g. motor2 — motors are 1 front, 2 left, 3 back, 4 right; none or
0: every one); TYPE one of ok, off, stuck, garbage, wrong, slow, delayed, intermittent; TIME in
simulated seconds, with an optional `s`; several separated by commas or by repeating --inject.
"""

from __future__ import annotations

import math
import re
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

from pymavlink.dialects.v20 import ardupilotmega as M

from quadsitl.core import record as rec
from quadsitl.autopilot.motor_failures import MOTOR_FAILURE_UNITS
from quadsitl.model import sensors

if TYPE_CHECKING:
    from quadsitl.autopilot.vehicle import Vehicle

TYPES = {"ok": M.FAILURE_TYPE_OK, "off": M.FAILURE_TYPE_OFF, "stuck": M.FAILURE_TYPE_STUCK,
         "garbage": M.FAILURE_TYPE_GARBAGE, "wrong": M.FAILURE_TYPE_WRONG, "slow": M.FAILURE_TYPE_SLOW,
         "delayed": M.FAILURE_TYPE_DELAYED, "intermittent": M.FAILURE_TYPE_INTERMITTENT}
assert TYPES["off"] == sensors.OFF and TYPES["intermittent"] == sensors.INTERMITTENT
_ALL = frozenset(TYPES.values())
_TYPE_NAMES = {v: k for k, v in TYPES.items()}


def _sensor(param: str, name: str, supported: frozenset[int]) -> Callable[[Vehicle, int, int], int]:
    def handler(v: Vehicle, failure_type: int, instance: int) -> int:
        if failure_type not in supported or instance not in (0, 1):
            return M.MAV_RESULT_UNSUPPORTED
        if not (v.fleet.aux.shape[1] and v.row[rec.K_SENSORS]):
            v.emit(M.MAV_SEVERITY_WARNING, f"Failure injection: no simulated {name} (SIM_SENSORS 0)")
            return M.MAV_RESULT_DENIED
        v.fleet.set_param(v.i, param, failure_type)
        v.emit(M.MAV_SEVERITY_WARNING if failure_type else M.MAV_SEVERITY_INFO,
               f"Failure injection: {name} {_TYPE_NAMES[failure_type]}")
        return M.MAV_RESULT_ACCEPTED

    return handler


FAILURE_UNITS: dict[int, Callable[[Vehicle, int, int], int]] = {
    M.FAILURE_UNIT_SENSOR_GYRO: _sensor("SIM_FAIL_GYRO", "gyro", _ALL),
    M.FAILURE_UNIT_SENSOR_ACCEL: _sensor("SIM_FAIL_ACCEL", "accel", _ALL),
    M.FAILURE_UNIT_SENSOR_MAG: _sensor("SIM_FAIL_MAG", "mag", _ALL),
    M.FAILURE_UNIT_SENSOR_BARO: _sensor("SIM_FAIL_BARO", "baro", _ALL),
    M.FAILURE_UNIT_SENSOR_GPS: _sensor("SIM_FAIL_GPS", "gps", _ALL),
    **MOTOR_FAILURE_UNITS,
}
UNIT_NAMES = {"gyro": M.FAILURE_UNIT_SENSOR_GYRO, "accel": M.FAILURE_UNIT_SENSOR_ACCEL,
              "mag": M.FAILURE_UNIT_SENSOR_MAG, "baro": M.FAILURE_UNIT_SENSOR_BARO,
              "gps": M.FAILURE_UNIT_SENSOR_GPS, "motor": M.FAILURE_UNIT_SYSTEM_MOTOR}


def inject(v: Vehicle, unit: int, failure_type: int, instance: int) -> int:
    handler = FAILURE_UNITS.get(unit)
    return M.MAV_RESULT_UNSUPPORTED if handler is None else handler(v, failure_type, instance)


def command(v: Vehicle, params: list[float]) -> int:
    """MAV_CMD_INJECT_FAILURE: param 1 the unit, 2 the type, 3 the instance (0: all). PX4 refuses it
    unless SYS_FAILURE_EN is 1 ("Failure injection disabled"); ArduCopter has no such command."""
    if v.p.name != "px4":
        return M.MAV_RESULT_UNSUPPORTED
    if not v.config.failures.injection:
        v.emit(M.MAV_SEVERITY_CRITICAL, "Failure injection disabled")
        return M.MAV_RESULT_DENIED
    if not all(math.isfinite(p) for p in params[:3]):
        return M.MAV_RESULT_DENIED
    return inject(v, int(params[0]), int(params[1]), int(params[2]))


@dataclass(frozen=True)
class Scheduled:
    t: float
    unit: int
    failure_type: int
    text: str
    instance: int = 0


_GRAMMAR = re.compile(r"^\s*([a-z]+)([0-9]*)\s*:\s*([a-z]+)\s*@\s*([0-9]*\.?[0-9]+)\s*s?\s*$")


def parse(text: str) -> list[Scheduled]:
    """`gps:off@20s,mag:stuck@30` → the scheduled failures; ValueError naming the bad part."""
    out = []
    for part in text.split(","):
        m = _GRAMMAR.match(part.lower())
        if not m:
            raise ValueError(f"{part.strip()!r}: expected UNIT:TYPE@TIME, e.g. gps:off@20s")
        unit, instance, kind, t = m.groups()
        if unit not in UNIT_NAMES:
            raise ValueError(f"{part.strip()!r}: unknown unit {unit!r} (one of: {', '.join(UNIT_NAMES)})")
        if kind not in TYPES:
            raise ValueError(f"{part.strip()!r}: unknown failure type {kind!r} (one of: {', '.join(TYPES)})")
        out.append(Scheduled(float(t), UNIT_NAMES[unit], TYPES[kind], part.strip(), int(instance or 0)))
    return sorted(out, key=lambda s: s.t)


class Schedule:
    """A simulator sink that injects the scheduled failures into every vehicle when their time
    comes (on the simulator's clock; SYS_FAILURE_EN gates MAVLink commands, not these)."""

    def __init__(self, sim, scheduled: list[Scheduled]) -> None:
        self.sim = sim
        self.pending = list(scheduled)

    def on_tick(self, t: float, fleet) -> None:
        while self.pending and self.pending[0].t <= t + 1e-9:
            s = self.pending.pop(0)
            for v in self.sim.vehicles:
                if inject(v, s.unit, s.failure_type, s.instance) != M.MAV_RESULT_ACCEPTED:
                    v.emit(M.MAV_SEVERITY_WARNING, f"Failure injection {s.text}: refused")
