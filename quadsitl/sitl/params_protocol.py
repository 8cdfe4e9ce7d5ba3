"""The MAVLink parameter protocol over every entry of quadsitl.core.params.PARAMS, live.

Index order is PARAMS' declaration order, then the personality's extras (ArduPilot's GUID_OPTIONS,
whose bit 3 is another view of ATT_THR_MODE, as in ArduCopter). Integer parameters travel as
MAV_PARAM_TYPE_INT32, copied bytewise into the float for PX4 and cast for ArduPilot, which is how
each autopilot's clients decode them (MAVLINK_CLIENTS.md §4).
"""

from __future__ import annotations

import math
import struct

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from quadsitl.core.params import PARAMS, ConfigError
from quadsitl.sitl.vehicle import Vehicle

INT32 = mavlink.MAV_PARAM_TYPE_INT32
REAL32 = mavlink.MAV_PARAM_TYPE_REAL32
_INT_TYPES = {mavlink.MAV_PARAM_TYPE_UINT8, mavlink.MAV_PARAM_TYPE_INT8, mavlink.MAV_PARAM_TYPE_UINT16,
              mavlink.MAV_PARAM_TYPE_INT16, mavlink.MAV_PARAM_TYPE_UINT32, INT32}
GUID_OPTIONS = "GUID_OPTIONS"
GUID_COLLECTIVE_BIT = 8


def int_to_bytewise_float(value: int) -> float:
    return struct.unpack("<f", struct.pack("<i", int(value)))[0]


def bytewise_float_to_int(value: float) -> int:
    return struct.unpack("<i", struct.pack("<f", value))[0]


def shortest_decimal(value: float) -> float:
    """The shortest decimal with the same float32 as value: a GCS that sends 0.4 means 0.4, not
    the float32 0.4000000059604645 the wire can carry."""
    try:
        as32 = struct.pack("<f", value)
    except OverflowError:  # beyond float32: not from the wire
        return value
    if not math.isfinite(value):
        return value
    for digits in range(1, 10):
        candidate = float(f"{value:.{digits}g}")
        try:
            if struct.pack("<f", candidate) == as32:
                return candidate
        except OverflowError:  # near float32's largest value, rounding up can leave its range
            continue
    return value


def _name(param_id) -> str:
    if isinstance(param_id, bytes):
        param_id = param_id.decode("ascii", "replace")
    return param_id.split("\x00", 1)[0].strip().upper()


def unknown_name_reply(personality, param_id) -> str | None:
    """How the autopilot answers a PARAM_SET of a name it does not have: the STATUSTEXT, "" for a
    refusal without a word, None for no refusal at all. PX4 (mavlink_parameters.cpp) says "[pm]
    unknown param: NAME", except to _HASH_CHECK (QGroundControl's parameter-cache handshake, which it
    takes in silence); ArduCopter 4.5 (GCS_Param.cpp handle_param_set) returns without an answer."""
    name = _name(param_id)
    if personality.name != "px4":
        return ""
    return None if name == "_HASH_CHECK" else f"[pm] unknown param: {name}"


class ParamTable:
    """The parameters of one vehicle as the protocol sees them."""

    def __init__(self, vehicle: Vehicle) -> None:
        self.v = vehicle
        self.names = list(PARAMS)
        if not vehicle.p.params_bytewise:
            self.names.append(GUID_OPTIONS)
        self.index = {n: i for i, n in enumerate(self.names)}

    def __len__(self) -> int:
        return len(self.names)

    def is_int(self, name: str) -> bool:
        return name == GUID_OPTIONS or PARAMS[name].kind is int

    def get(self, name: str) -> float:
        if name == GUID_OPTIONS:
            return 0 if self.v.config.setpoints.thrust_mode == 1 else GUID_COLLECTIVE_BIT
        return self.v.config.get_param(name)

    def value_message(self, name: str):
        value = self.get(name)
        if self.is_int(name):
            wire = int_to_bytewise_float(value) if self.v.p.params_bytewise else float(value)
            ptype = INT32
        else:
            wire, ptype = float(value), REAL32
        return mavlink.MAVLink_param_value_message(name.encode(), wire, ptype, len(self), self.index[name])

    def lookup(self, param_id, param_index: int) -> str | None:
        """A PARAM_REQUEST_READ's parameter: by index when index ≥ 0, else by name."""
        if param_index >= 0:
            return self.names[param_index] if param_index < len(self.names) else None
        name = _name(param_id)
        return name if name in self.index else None

    def decode_set(self, name: str, wire: float, ptype: int) -> float:
        if ptype in _INT_TYPES and self.v.p.params_bytewise:
            value = bytewise_float_to_int(wire)
            # A script that C-casts (pymavlink's plain param_set_send(name, 1, INT32)) sends 1.0,
            # whose bytes read 1065353216: out of range for every integer parameter here, while
            # 1.0 itself is fine. Take the cast reading only then; bytewise stays the rule.
            if not self._valid(name, value) and math.isfinite(wire) and wire == int(wire) \
                    and self._valid(name, int(wire)):
                return int(wire)
            return value
        if self.is_int(name) and math.isfinite(wire) and wire == int(wire):
            return int(wire)
        return shortest_decimal(wire)

    @staticmethod
    def _valid(name: str, value: float) -> bool:
        try:
            PARAMS[name].check(value)
        except (ConfigError, OverflowError, KeyError):
            return False
        return True

    def set(self, param_id, wire: float, ptype: int, t: float) -> tuple[str | None, str | None]:
        """Apply a PARAM_SET. Returns (name or None if unknown, error text or None)."""
        name = _name(param_id)
        if name not in self.index:
            return None, f"unknown parameter {name}"
        value = self.decode_set(name, wire, ptype)
        if self.is_int(name) and not (isinstance(value, int) or math.isfinite(value)):
            return name, f"{name}: {value} is not a whole number"
        target, target_value = name, value
        if name == GUID_OPTIONS:
            if not isinstance(value, int) or value < 0:
                return name, f"{name}: expected a non-negative integer bitmask"
            target, target_value = "ATT_THR_MODE", 0 if value & GUID_COLLECTIVE_BIT else 1
        try:
            self.v.fleet.set_param(self.v.i, target, target_value)
        except ConfigError as exc:
            return name, str(exc)
        self.v.params_changed(t)
        return name, None
