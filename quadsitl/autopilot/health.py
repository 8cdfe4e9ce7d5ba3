"""What the simulator refused, per kind, and how it tells the clients.

Every kind of rejected input has a counter (`KINDS`; the name is also the NAMED_VALUE_INT name, at
most 10 characters). Once a second of simulated time:

* every vehicle sends one NAMED_VALUE_INT per kind whose count is non-zero (value: the total since
  start), to every peer of every link;
* if any count grew during that second, one STATUSTEXT (warning) lists the growth per kind, so a
  flood costs at most one text a second;
* SYS_STATUS (1 Hz stream) carries the sums: errors_comm = all rejected input, errors_count1 = bad
  frames (garbage, truncated, bad CRC), errors_count2 = refused setpoints, commands and parameter
  values, errors_count3 = signing rejections, errors_count4 = wrong target and unknown message ids;
  drop_rate_comm = the rejected share of the datagrams of the last second, in 0.01 %.

The counts are totals over all links and vehicles of the simulator; each vehicle sends the same.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from quadsitl.mavlink.protocol import Link

if TYPE_CHECKING:
    from quadsitl.autopilot.simulator import Counters, Onboard

M = mavlink
REPORT_PERIOD_S = 1.0
U16 = 0xFFFF


def _links(field: str) -> Callable[[Health], int]:
    return lambda h: sum(getattr(link.stats, field) for link in h.links)


def _signing(field: str) -> Callable[[Health], int]:
    return lambda h: sum(getattr(link.signing.stats, field) for link in h.links if link.signing is not None)


def _counter(field: str) -> Callable[[Health], int]:
    return lambda h: getattr(h.counters, field)


# name → (SYS_STATUS group 1..4, what it counts, how to read it from what Health watches)
KINDS: dict[str, tuple[int, str, Callable[[Health], int]]] = {
    "BAD_FRAME": (1, "bytes that are not a MAVLink frame, or end in a truncated one",
                  lambda h: sum(link.stats.rx_bad - link.stats.rx_bad_crc for link in h.links)),
    "BAD_CRC": (1, "frames with a wrong checksum", _links("rx_bad_crc")),
    "SP_REJECT": (2, "setpoints refused (non-finite, out of range, zero quaternion, thrust outside [0, 1])",
                  lambda h: sum(ob.vehicle.setpoints_rejected for ob in h.onboard)),
    "CMD_REJECT": (2, "commands answered other than ACCEPTED (nonsense parameters, unsupported, denied)",
                   _counter("commands_rejected")),
    "PARAM_REJ": (2, "PARAM_SET values refused (the value stays)", _counter("params_rejected")),
    "MIS_REJECT": (2, "mission-protocol messages answered with an error MISSION_ACK", _counter("mission_rejected")),
    "UNSIGNED": (3, "unsigned frames while signing is required", _signing("unsigned")),
    "BAD_SIG": (3, "frames whose signature does not match the key", _signing("bad_signature")),
    "REPLAYED": (3, "signed frames with an old timestamp (replays)", _signing("replayed")),
    "WRONG_TGT": (4, "messages addressed to another system or component", _counter("wrong_target")),
    "UNKNOWN_ID": (4, "message ids not in the dialect", _links("rx_unknown")),
    "MAVLINK1": (0, "MAVLink 1 frames (accepted unless signing is required; counted, not an error)",
                 _links("rx_mavlink1")),
    "HANDLER_ER": (2, "messages whose handling failed (reported, never fatal)", _counter("handler_errors")),
}


class Health:
    """Counts per kind, the 1 Hz NAMED_VALUE_INT report, the rate-limited STATUSTEXT, SYS_STATUS sums.

    It watches the links, the simulator's counters and its vehicles, and speaks through `event`
    (the simulator's STATUSTEXT to every peer)."""

    def __init__(self, links: Sequence[Link], counters: Counters, onboard: Sequence[Onboard], dt: float,
                 event: Callable[..., Any]) -> None:
        self.links, self.counters, self.onboard, self.dt = links, counters, onboard, dt
        self._event = event
        self._period_ticks = max(1, round(REPORT_PERIOD_S / dt))
        self._last = {name: 0 for name in KINDS}
        self._last_datagrams = 0
        self._last_rejected = 0
        self.drop_rate_cpct = 0  # of the last report period
        self.texts = 0
        self._fields: tuple[int, tuple[int, ...]] = (-1, ())  # (tick, SYS_STATUS sums) — one sum per tick

    def counts(self) -> dict[str, int]:
        return {name: read(self) for name, (_, _, read) in KINDS.items()}

    def rejected(self, counts: dict[str, int] | None = None) -> int:
        counts = self.counts() if counts is None else counts
        return sum(n for name, n in counts.items() if KINDS[name][0] > 0)

    def sys_status_fields(self) -> tuple[int, int, int, int, int, int]:
        """(drop_rate_comm, errors_comm, errors_count1..4), each saturated to uint16."""
        tick = self.counters.ticks
        if self._fields[0] == tick:  # every vehicle's SYS_STATUS of a tick reads the same sums
            return self._fields[1]
        counts = self.counts()
        groups = [0, 0, 0, 0, 0]
        for name, n in counts.items():
            groups[KINDS[name][0]] += n
        fields = (self.drop_rate_cpct, min(U16, sum(groups[1:])), *(min(U16, g) for g in groups[1:]))
        self._fields = (tick, fields)
        return fields

    def on_tick(self) -> None:
        ticks = self.counters.ticks
        if ticks % self._period_ticks:
            return
        counts = self.counts()
        datagrams = sum(link.stats.rx_datagrams for link in self.links)
        rejected = self.rejected(counts)
        d_datagrams, d_rejected = datagrams - self._last_datagrams, rejected - self._last_rejected
        self.drop_rate_cpct = min(10000, round(10000 * d_rejected / d_datagrams)) if d_datagrams > 0 else 0
        self._last_datagrams, self._last_rejected = datagrams, rejected
        grown = [f"{counts[k] - self._last[k]} {k}" for k in KINDS if counts[k] > self._last[k] and KINDS[k][0] > 0]
        self._last = counts
        t = ticks * self.dt
        t_ms = round(t * 1e3) & 0xFFFFFFFF
        for ob in self.onboard:
            for name, n in counts.items():
                if n:
                    msg = M.MAVLink_named_value_int_message(t_ms, name.encode(), min(n, 2**31 - 1))
                    for link in self.links:
                        link.send(msg, ob.vehicle.sysid, t, compid=M.MAV_COMP_ID_AUTOPILOT1)
        if grown:
            self.texts += 1
            self._event(M.MAV_SEVERITY_WARNING, "Input rejected in the last second: " + ", ".join(grown))

    def summary(self) -> str:
        """One line for the server's exit report: the non-zero counts."""
        counts = self.counts()
        parts = [f"{n} {name}" for name, n in counts.items() if n]
        return "rejected input: " + (", ".join(parts) if parts else "none")


__all__ = ["KINDS", "Health"]
