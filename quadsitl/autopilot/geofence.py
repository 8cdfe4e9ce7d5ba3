"""The geofence: the fence list uploaded with the mission protocol (polygons and circles, inclusion
and exclusion) and the circle and ceiling about home, checked every tick in flight, with each
autopilot's breach action and arming check (docs/sitl.md, "Geofence").

px4 (navigator geofence.cpp): the uploaded fence and GF_MAX_HOR_DIST / GF_MAX_VER_DIST (0: off)
apply whenever GF_ACTION is not 0; inside any inclusion zone (if there is one) and outside every
exclusion zone is inside. ardupilot (AC_Fence): nothing unless FENCE_ENABLE (or DO_FENCE_ENABLE);
FENCE_TYPE picks the ceiling (FENCE_ALT_MAX), the circle about home (FENCE_RADIUS) and the uploaded
zones, where the vehicle must be inside every inclusion zone and outside every exclusion zone.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from pymavlink.dialects.v20 import ardupilotmega as M

from quadsitl.core import record as rec
from quadsitl.autopilot.failsafe import HOLD, LAND, RETURN, SMART_RTL, BRAKE, TERMINATE
from quadsitl.autopilot.mission_protocol import FENCE

PX4_ACTIONS = {1: None, 2: HOLD, 3: RETURN, 4: TERMINATE, 5: LAND}  # GF_ACTION (1: warn only)
ARDU_ACTIONS = {0: None, 1: RETURN, 2: LAND, 3: SMART_RTL, 4: BRAKE, 5: SMART_RTL}  # FENCE_ACTION
ARDU_ALT, ARDU_CIRCLE, ARDU_POLYGON = 1, 2, 4  # FENCE_TYPE bits
_POLYGON = {M.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION: True, M.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION: False}
_CIRCLE = {M.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION: True, M.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION: False}
# FENCE_STATUS (ardupilot): in ArduCopter's EXTENDED_STATUS stream with SYS_STATUS, so at its rate.
STATUS_PERIOD_S = 1.0


@dataclass(frozen=True)
class Zone:
    inclusion: bool
    polygon: tuple[tuple[float, float], ...] = ()  # local (north, east) vertices, m
    centre: tuple[float, float] = (0.0, 0.0)
    radius: float = 0.0  # a circle when there is no polygon

    def contains(self, n: float, e: float) -> bool:
        if not self.polygon:
            return math.hypot(n - self.centre[0], e - self.centre[1]) <= self.radius
        inside = False  # even-odd ray casting along +east
        pts = self.polygon
        for (n1, e1), (n2, e2) in zip(pts, pts[1:] + pts[:1]):
            if (n1 > n) != (n2 > n) and e < e1 + (n - n1) * (e2 - e1) / (n2 - n1):
                inside = not inside
        return inside


def parse(items, to_ned) -> tuple[list[Zone], str | None]:
    """The zones of a fence list, and what makes it invalid (None: valid). A polygon is its
    vertices in order, param1 the vertex count (at least 3, the same on each); a circle's param1 is
    its radius (> 0). Return points are not zones."""
    zones: list[Zone] = []
    i = 0
    while i < len(items):
        item = items[i]
        n, e, _ = to_ned(M.MAV_FRAME_GLOBAL, item.lat_deg, item.lon_deg, 0.0)
        if item.command in _CIRCLE:
            if not item.param1 > 0:
                return zones, f"circle {item.seq} has radius {item.param1:g}"
            zones.append(Zone(_CIRCLE[item.command], centre=(n, e), radius=float(item.param1)))
            i += 1
        elif item.command in _POLYGON:
            count = int(item.param1)
            group = items[i:i + count]
            if count < 3 or len(group) < count or any(
                    g.command != item.command or int(g.param1) != count for g in group):
                return zones, f"polygon at item {item.seq} is not {max(count, 3)} vertices"
            vertices = tuple(to_ned(M.MAV_FRAME_GLOBAL, g.lat_deg, g.lon_deg, 0.0)[:2] for g in group)
            zones.append(Zone(_POLYGON[item.command], polygon=vertices))
            i += count
        else:  # a return point
            i += 1
    return zones, None


class Geofence:
    """The geofence of one vehicle over its fence list (protocol.lists[FENCE])."""

    def __init__(self, vehicle, protocol, to_ned) -> None:
        self.v = vehicle
        self.protocol = protocol
        self.to_ned = to_ned
        self.enabled_by_command: bool | None = None  # ardupilot DO_FENCE_ENABLE over FENCE_ENABLE
        self.breach: str | None = None  # what is breached now
        self.breach_count = 0  # breaches since boot (FENCE_STATUS)
        self.breach_t = 0.0  # when the last one began
        self.last_breach: str | None = None
        self._status_t = -math.inf
        self._parsed: tuple[object, list[Zone], str | None] = (None, [], None)
        self._enabled: tuple = (None, None, None, False)  # (config, fence list, command, enabled)

    @property
    def _px4(self) -> bool:
        return self.v.p.name == "px4"

    def zones(self) -> tuple[list[Zone], str | None]:
        """The uploaded zones and the fence's fault, parsed again only when the list changed."""
        items = self.protocol.lists[FENCE]
        if self._parsed[0] is not items:
            self._parsed = (items, *parse(items, self.to_ned))
            if self._parsed[2] is not None and self._px4:
                self.v.emit(M.MAV_SEVERITY_WARNING, f"Geofence: {self._parsed[2]}: ignored")
        return self._parsed[1], self._parsed[2]

    def enabled(self) -> bool:
        # Asked every tick: worked out again only when what it reads changed (a Config and an
        # uploaded list are replaced, never changed in place).
        cfg, items, by_command = self.v.config, self.protocol.lists[FENCE], self.enabled_by_command
        known = self._enabled
        if known[0] is cfg and known[1] is items and known[2] is by_command:
            return known[3]
        g = cfg.geofence
        if self._px4:
            zones, _ = self.zones()
            on = g.action != 0 and bool(zones or g.max_hor_m > 0 or g.max_ver_m > 0)
        else:
            on = by_command if by_command is not None else bool(g.enable)
        self._enabled = (cfg, items, by_command, on)
        return on

    def breached(self) -> str | None:
        """Which fence the vehicle is outside now, or None."""
        w = self.v.row
        return self.outside(float(w[rec.X]), float(w[rec.Y]), float(w[rec.Z]))

    def outside(self, n: float, e: float, z: float) -> str | None:
        """Which fence the local NED point (n, e, z) is outside, or None."""
        g = self.v.config.geofence
        home = self.v.home_ned
        types = ARDU_ALT | ARDU_CIRCLE | ARDU_POLYGON if self._px4 else g.types
        if types & ARDU_ALT and g.max_ver_m > 0 and home[2] - z > g.max_ver_m:
            return "altitude"
        if types & ARDU_CIRCLE and g.max_hor_m > 0 and math.hypot(n - home[0], e - home[1]) > g.max_hor_m:
            return "distance from home"
        zones, fault = self.zones()
        if types & ARDU_POLYGON and not (fault and not self._px4):
            if any(not z.inclusion and z.contains(n, e) for z in zones):
                return "exclusion zone"
            inclusions = [z.contains(n, e) for z in zones if z.inclusion]
            if inclusions and not (any(inclusions) if self._px4 else all(inclusions)):
                return "inclusion zone"
        return None

    # --- arming, telemetry ----------------------------------------------------------------
    def arming_refusal(self) -> str | None:
        """ArduCopter refuses arming with an invalid polygon fence or outside the fence; PX4
        outside the fence (it ignores an invalid one)."""
        if not self.enabled():
            return None
        _, fault = self.zones()
        if fault and not self._px4 and self.v.config.geofence.types & ARDU_POLYGON:
            return f"Fence: polygon boundary invalid ({fault})"
        where = self.breached()
        return None if where is None else f"vehicle outside geofence ({where})"

    def sys_status_bits(self) -> tuple[int, int, int]:
        """SYS_STATUS present, enabled, health bits of the geofence: present and enabled only
        when it is on; healthy unless breached (MAVProxy says "fence breach" when the bit is clear)."""
        bit = M.MAV_SYS_STATUS_GEOFENCE
        on = bit if self.enabled() else 0
        return on, on, 0 if self.breach and on else bit

    def status_message(self, t: float):
        """FENCE_STATUS when one is due, else None: ardupilot only, while the fence is enabled, as
        GCS_MAVLINK::send_fence_status (PX4 has no FENCE_STATUS stream). Breach type MAXALT for the
        ceiling, BOUNDARY for the others; mitigation NONE (no avoidance is simulated)."""
        if self._px4 or not self.enabled() or t - self._status_t < STATUS_PERIOD_S - 1e-9:
            return None
        self._status_t = t
        kind = M.FENCE_BREACH_NONE
        if self.last_breach is not None:
            kind = M.FENCE_BREACH_MAXALT if self.last_breach == "altitude" else M.FENCE_BREACH_BOUNDARY
        return M.MAVLink_fence_status_message(int(self.breach is not None), min(self.breach_count, 0xFFFF),
                                              kind, round(self.breach_t * 1e3) & 0xFFFFFFFF,
                                              M.FENCE_MITIGATE_NONE)

    # --- per tick -------------------------------------------------------------------------
    def update(self, t: float) -> None:
        v = self.v
        if not (v.armed and not v.landed and self.enabled()):
            self.breach = None
            return
        where = self.breached()
        if where is not None and self.breach is None:
            self.breach_count += 1
            self.breach_t, self.last_breach = t, where
            self._act(where, t)
        self.breach = where

    def _act(self, where: str, t: float) -> None:
        v = self.v
        g = v.config.geofence
        action = PX4_ACTIONS.get(g.action) if self._px4 else ARDU_ACTIONS.get(g.fence_action)

        def say(what: str) -> None:
            v.emit(M.MAV_SEVERITY_CRITICAL, f"Geofence breached ({where}): {what}")

        if action is None:
            say("warning only")
            return
        v.failsafe.act(action, "geofence", t, say=say)

    def do_fence_enable(self, p1: float) -> int:
        """MAV_CMD_DO_FENCE_ENABLE (ArduCopter; MAVProxy's `fence enable`): 1 on, 0 off (2, the
        floor only, is off here: there is no floor fence). PX4 does not take it."""
        if self._px4:
            return M.MAV_RESULT_UNSUPPORTED
        if not math.isfinite(p1) or int(p1) not in (0, 1, 2):
            return M.MAV_RESULT_DENIED
        self.enabled_by_command = int(p1) == 1
        return M.MAV_RESULT_ACCEPTED
