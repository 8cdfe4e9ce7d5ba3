"""The mission protocol's plan ids (MAVLink's opaque_id, MISSION_CURRENT's mission_id, fence_id,
rally_points_id), extension fields pymavlink 2.4.50's dialects predate.

The messages below are pymavlink's with those fields appended to the payload (extension fields
follow the base fields on the wire, and the CRC extra does not cover them), so every client with a
current dialect reads them and an older one ignores them. `ids_of` reads them back from a received
message's bytes, which is how a pymavlink script (and the tests) can see them.
"""

from __future__ import annotations

import struct

from pymavlink.dialects.v20 import ardupilotmega as mavlink

_U32 = struct.Struct("<I")
_THREE_U32 = struct.Struct("<III")


class _Extended:
    """A pymavlink message with extension fields pymavlink does not know, packed after its own."""

    extension = struct.Struct("")
    extension_fields: tuple[str, ...] = ()

    def pack(self, mav, force_mavlink1: bool = False) -> bytes:
        base = self.unpacker.pack(*(getattr(self, n) for n in self.ordered_fieldnames))
        ext = self.extension.pack(*(getattr(self, n) for n in self.extension_fields))
        return self._pack(mav, self.crc_extra, base + ext, force_mavlink1=force_mavlink1)


class MissionAck(_Extended, mavlink.MAVLink_mission_ack_message):
    extension, extension_fields = _U32, ("opaque_id",)

    def __init__(self, target_system, target_component, type, mission_type, opaque_id=0):
        super().__init__(target_system, target_component, type, mission_type)
        self.opaque_id = opaque_id


class MissionCount(_Extended, mavlink.MAVLink_mission_count_message):
    extension, extension_fields = _U32, ("opaque_id",)

    def __init__(self, target_system, target_component, count, mission_type, opaque_id=0):
        super().__init__(target_system, target_component, count, mission_type)
        self.opaque_id = opaque_id


class MissionCurrent(_Extended, mavlink.MAVLink_mission_current_message):
    extension, extension_fields = _THREE_U32, ("mission_id", "fence_id", "rally_points_id")

    def __init__(self, seq, total, mission_state, mission_mode, mission_id=0, fence_id=0, rally_points_id=0):
        super().__init__(seq, total, mission_state, mission_mode)
        self.mission_id, self.fence_id, self.rally_points_id = mission_id, fence_id, rally_points_id


_BASE_SIZE = {cls.id: cls.unpacker.size for cls in (MissionAck, MissionCount, MissionCurrent)}


def ids_of(msg) -> tuple[int, ...]:
    """The plan ids in a received MISSION_ACK or MISSION_COUNT (opaque_id,) or MISSION_CURRENT
    (mission_id, fence_id, rally_points_id), read from its bytes (MAVLink 2 trims trailing zeros:
    missing bytes are 0)."""
    buf = bytes(msg.get_msgbuf())
    payload = buf[10:10 + buf[1]]
    ext = MissionCurrent.extension if msg.get_msgId() == MissionCurrent.id else _U32
    tail = payload[_BASE_SIZE[msg.get_msgId()]:].ljust(ext.size, b"\x00")[:ext.size]
    return ext.unpack(tail)


__all__ = ["MissionAck", "MissionCount", "MissionCurrent", "ids_of"]
