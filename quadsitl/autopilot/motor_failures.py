"""Motor failures injected over MAVLink: MAV_CMD_INJECT_FAILURE for FAILURE_UNIT_SYSTEM_MOTOR, as
PX4 takes it (gated by SYS_FAILURE_EN; failure types OK, OFF and STUCK; instance 0 every motor, else
motor 1..4 in the simulator's numbering: 1 front, 2 left, 3 back, 4 right).

A handler has the shape handler(vehicle, failure_type, instance) → MAV_RESULT. What it sets is state
of the actuator stage (Fleet.fail_motor, record.AUX's MOTOR_FAIL): the mixer still allocates as
if every motor worked, and what the vehicle does is what the physics gives. ArduPilot SITL's
SIM_ENGINE_FAIL / SIM_ENGINE_MUL are parameters the same stage reads."""

from __future__ import annotations

import math

from pymavlink.dialects.v20 import ardupilotmega as M

from quadsitl.core import record as rec

KINDS = {M.FAILURE_TYPE_OK: rec.MOTOR_OK, M.FAILURE_TYPE_OFF: rec.MOTOR_OFF,
         M.FAILURE_TYPE_STUCK: rec.MOTOR_STUCK}
_NAMES = {M.FAILURE_TYPE_OK: "ok", M.FAILURE_TYPE_OFF: "off", M.FAILURE_TYPE_STUCK: "stuck"}


def inject_motor(vehicle, failure_type: int, instance: int) -> int:
    """FAILURE_UNIT_SYSTEM_MOTOR: set the motor(s) to the failure type."""
    if failure_type not in KINDS:
        vehicle.emit(M.MAV_SEVERITY_WARNING, f"Failure injection: motor failure type {failure_type} "
                     "not supported")
        return M.MAV_RESULT_UNSUPPORTED
    if not 0 <= instance <= 4:
        vehicle.emit(M.MAV_SEVERITY_WARNING, f"Failure injection: no motor {instance}")
        return M.MAV_RESULT_DENIED
    motors = range(4) if instance == 0 else (instance - 1,)
    for m in motors:
        vehicle.fleet.fail_motor(vehicle.i, m, KINDS[failure_type])
    which = "all motors" if instance == 0 else f"motor {instance}"
    vehicle.emit(M.MAV_SEVERITY_WARNING, f"Failure injected: {which} {_NAMES[failure_type]}")
    return M.MAV_RESULT_ACCEPTED


MOTOR_FAILURE_UNITS = {M.FAILURE_UNIT_SYSTEM_MOTOR: inject_motor}
"""The failure units this module handles (unit → handler)."""
