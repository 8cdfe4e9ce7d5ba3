"""The MAVLink parameter protocol over the names the vehicle's personality lists, live.

The names are quadsitl.core.params.NAMES[personality] in declaration order (that is the index):
PX4's names and the simulator's own for px4, ArduCopter's and the simulator's own for ardupilot,
each in its autopilot's unit and converted to and from the simulator's on every read and write
(WPNAV_SPEED 1000 cm/s is MPC_XY_CRUISE's 10 m/s). Integer parameters travel as
MAV_PARAM_TYPE_INT32, copied bytewise into the float for PX4 and cast for ArduPilot, which is how
each autopilot's clients decode them. Every change is written to the vehicle's parameter storage
(param_files.ParamStorage), as both autopilots save a parameter when it is set.
"""

from __future__ import annotations

import math
import struct
from typing import TYPE_CHECKING

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from quadsitl.core.params import NAMES, Config, ConfigError
from quadsitl.autopilot.vehicle import Vehicle

if TYPE_CHECKING:
    from quadsitl.autopilot.param_files import ParamStorage

INT32 = mavlink.MAV_PARAM_TYPE_INT32
REAL32 = mavlink.MAV_PARAM_TYPE_REAL32
_INT_TYPES = {mavlink.MAV_PARAM_TYPE_UINT8, mavlink.MAV_PARAM_TYPE_INT8, mavlink.MAV_PARAM_TYPE_UINT16,
              mavlink.MAV_PARAM_TYPE_INT16, mavlink.MAV_PARAM_TYPE_UINT32, INT32}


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
    """The parameters of one vehicle as the protocol sees them, and where they are stored."""

    def __init__(self, vehicle: Vehicle, storage: ParamStorage | None = None,
                 defaults: Config | None = None) -> None:
        self.v = vehicle
        self.by_name = NAMES[vehicle.p.name]
        self.names = list(self.by_name)
        self.index = {n: i for i, n in enumerate(self.names)}
        self.storage = storage
        self.defaults = defaults if defaults is not None else vehicle.config

    def __len__(self) -> int:
        return len(self.names)

    def is_int(self, name: str) -> bool:
        return self.by_name[name].kind is int

    def get(self, name: str) -> float:
        return self.by_name[name].get(self.v.config)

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

    def _valid(self, name: str, value: float) -> bool:
        try:
            self.by_name[name].check(value)
        except (ConfigError, OverflowError):
            return False
        return True

    def set(self, param_id, wire: float, ptype: int, t: float) -> tuple[str | None, str | None]:
        """Apply a PARAM_SET. Returns (name or None if unknown, error text or None)."""
        name = _name(param_id)
        if name not in self.index:
            return None, f"unknown parameter {name}"
        n = self.by_name[name]
        try:
            self.v.fleet.set_param(self.v.i, n.spec.name, n.check(self.decode_set(name, wire, ptype)))
        except (ConfigError, OverflowError) as exc:
            return name, str(exc)
        self.v.params_changed(t)
        self.save()
        return name, None

    # --- storage (MAV_CMD_PREFLIGHT_STORAGE, --eeprom) ---------------------------------------
    def save(self) -> bool:
        """Store the values in force; False, with a STATUSTEXT, if the storage cannot be written."""
        if self.storage is None:
            return True
        try:
            self.storage.save(self.v.config, self.defaults)
        except OSError as exc:
            self.v.emit(mavlink.MAV_SEVERITY_ERROR, f"Parameters not saved: {exc.strerror or exc}")
            return False
        return True

    def apply(self, config: Config, t: float) -> list[str]:
        """Put config in force; the names whose values changed."""
        before = {name: self.get(name) for name in self.names}
        self.v.fleet.set_config(self.v.i, config)
        self.v.params_changed(t)
        return [name for name in self.names if self.get(name) != before[name]]

    def load(self, t: float) -> list[str]:
        """The stored values (over the defaults) in force again, the storage file read anew
        (ConfigError, nothing changed, if it has gone bad)."""
        if self.storage is None:
            return self.apply(self.defaults, t)
        self.storage.reload()
        return self.apply(self.storage.apply(self.defaults), t)

    def reset(self, t: float) -> list[str]:
        """Every parameter back to its default, and stored so."""
        changed = self.apply(self.defaults, t)
        self.save()
        return changed
