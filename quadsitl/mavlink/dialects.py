"""The MAVLink dialect each personality speaks: the message set its links parse and encode.

* px4: pymavlink's `development` dialect, `common` plus the messages still in development, the one
  PX4's SITL board builds with (CONFIG_MAVLINK_DIALECT="development"); AVAILABLE_MODES and
  CURRENT_MODE are among its own.
* ardupilot: `ardupilotmega`, ArduPilot's dialect (`common` plus EKF_STATUS_REPORT, WIND, AHRS2,
  the ACCELCAL_VEHICLE_POS command, ...).

A message id the vehicle's dialect does not define arrives as pymavlink's unknown message: counted
(UNKNOWN_ID) and dropped, never acted on, as either autopilot would. The exception are the few
`common` messages pymavlink (2.4.50) does not define at all (`UNPARSED_COMMON`): known by their id,
they are named and handled like any other message (PLAY_TUNE_V2, which MAVSDK's tune plugin sends,
is consumed), not counted as unknown. Every message the simulator sends
exists in `common`, so in both dialects, with the same bytes (pymavlink generates the shared messages
with the same CRC extras in every dialect).
"""

from __future__ import annotations

from types import ModuleType

from pymavlink.dialects.v20 import ardupilotmega, development

DIALECTS: dict[str, ModuleType] = {"px4": development, "ardupilot": ardupilotmega}
DEFAULT = ardupilotmega  # a Link used on its own, before a Simulator gives it its personality's
UNPARSED_COMMON: dict[int, str] = {400: "PLAY_TUNE_V2", 401: "SUPPORTED_TUNES"}


def name(msg) -> str | None:
    """A received message's name: its type; for one no dialect of pymavlink defines, the name in
    UNPARSED_COMMON; None for an id the link's dialect does not know."""
    if msg.get_msgId() >= 0:
        return msg.get_type()
    kind = msg.get_type()  # "UNKNOWN_<id>"
    return UNPARSED_COMMON.get(int(kind.rsplit("_", 1)[1])) if kind.startswith("UNKNOWN_") else None


def of(personality: str) -> ModuleType:
    """The pymavlink dialect module of a personality ("px4" or "ardupilot")."""
    return DIALECTS[personality]


__all__ = ["DEFAULT", "DIALECTS", "UNPARSED_COMMON", "name", "of"]
