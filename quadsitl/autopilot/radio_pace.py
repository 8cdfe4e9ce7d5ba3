"""Telemetry slowed down on a link whose radio says its buffer is filling, as each autopilot does.

A telemetry radio (SiK) reports the free share of its transmit buffer in RADIO_STATUS `txbuf`
(percent), once a second, to the autopilot it is wired to. Both autopilots use it as software flow
control of their streams on that link; each personality here does what its autopilot does:

- ardupilot (`GCS_MAVLINK::handle_radio_status`, libraries/GCS_MAVLink/GCS_Common.cpp): a slowdown
  `stream_slowdown_ms`, added to every streamed message's interval (`get_reschedule_interval_ms`,
  at most 60 s), grows by 60 ms a report while txbuf < 20, by 20 ms while txbuf < 50 (while below
  2000 ms), and shrinks by 40 ms while txbuf > 95 (while above 200 ms), by 20 ms (to 0) while
  txbuf > 90.
- px4 (`Mavlink::update_radio_status`, src/modules/mavlink/mavlink_main.cpp; the thresholds
  RADIO_BUFFER_CRITICAL_LOW_PERCENTAGE 25, RADIO_BUFFER_LOW_PERCENTAGE 35,
  RADIO_BUFFER_HALF_PERCENTAGE 50 of mavlink_main.h): a multiplier (1% to 100%) shrinks by 20% a
  report while txbuf < 25, by 2.5% while txbuf < 35, and grows by 2.5% while txbuf > 50; every
  stream but the heartbeat runs at its rate times the multiplier, never below 5%
  (`update_rate_mult`).

The heartbeat is never slowed (ArduPilot sends it outside the stream buckets, PX4's heartbeat stream
keeps a constant rate).
"""

from __future__ import annotations

from pymavlink.dialects.v20 import common as C

HEARTBEAT = C.MAVLINK_MSG_ID_HEARTBEAT


class ArduPilotSlowdown:
    """ArduCopter's stream_slowdown_ms (see the module's docstring)."""

    MAX_INTERVAL_US = 60_000_000

    def __init__(self) -> None:
        self.slowdown_ms = 0

    def heard(self, txbuf: int) -> bool:
        """One RADIO_STATUS; True if the streams' pace changed."""
        before = self.slowdown_ms
        if txbuf < 20 and self.slowdown_ms < 2000:
            self.slowdown_ms += 60
        elif txbuf < 50 and self.slowdown_ms < 2000:
            self.slowdown_ms += 20
        elif txbuf > 95 and self.slowdown_ms > 200:
            self.slowdown_ms -= 40
        elif txbuf > 90 and self.slowdown_ms != 0:
            self.slowdown_ms = self.slowdown_ms - 20 if self.slowdown_ms > 20 else 0
        return self.slowdown_ms != before

    def interval_us(self, msg_id: int, interval_us: int) -> int:
        if msg_id == HEARTBEAT or not self.slowdown_ms:
            return interval_us
        return min(interval_us + self.slowdown_ms * 1000, self.MAX_INTERVAL_US)

    def describe(self) -> str:
        return f"stream slowdown {self.slowdown_ms} ms"


class Px4RateMult:
    """PX4's radio-status rate multiplier (see the module's docstring)."""

    def __init__(self) -> None:
        self.radio_mult = 1.0

    @property
    def rate_mult(self) -> float:
        return min(max(self.radio_mult, 0.05), 1.0)

    def heard(self, txbuf: int) -> bool:
        before = self.rate_mult
        if txbuf < 25:
            self.radio_mult *= 0.80
        elif txbuf < 35:
            self.radio_mult *= 0.975
        elif txbuf > 50:
            self.radio_mult *= 1.025
        self.radio_mult = min(max(self.radio_mult, 0.01), 1.0)
        return self.rate_mult != before

    def interval_us(self, msg_id: int, interval_us: int) -> int:
        mult = self.rate_mult
        if msg_id == HEARTBEAT or mult == 1.0:
            return interval_us
        return round(interval_us / mult)

    def describe(self) -> str:
        return f"stream rates x{self.rate_mult:.2f}"


def for_personality(name: str):
    return ArduPilotSlowdown() if name == "ardupilot" else Px4RateMult()
