"""Rally points: where RTL goes (docs/sitl.md, "Rally points"). The rally list is uploaded with the
mission protocol (MAV_MISSION_TYPE_RALLY, NAV_RALLY_POINT items).

px4 (navigator rtl.cpp, RTL_TYPE): 0 and 3 the closest of home and the rally points, 1 the closest
rally point (home if there is none), 2 home (a mission landing is not a destination here).
ardupilot (AP_Rally::calc_best_rally_or_home_location): the closest rally point, or home when
RALLY_INCL_HOME is 1 and home is closer, or when the closest rally point is farther than
RALLY_LIMIT_KM (0: no limit) and home is closer than it.
"""

from __future__ import annotations

import math

from pymavlink.dialects.v20 import ardupilotmega as M

from quadsitl.core import record as rec
from quadsitl.autopilot.mission_protocol import RALLY


class Rally:
    """The rally points of one vehicle over its rally list (protocol.lists[RALLY])."""

    def __init__(self, vehicle, protocol, to_ned) -> None:
        self.v = vehicle
        self.protocol = protocol
        self.to_ned = to_ned

    def points(self) -> list[tuple[float, float]]:
        """The rally points' local (north, east), in list order."""
        return [self.to_ned(M.MAV_FRAME_GLOBAL, i.lat_deg, i.lon_deg, 0.0)[:2]
                for i in self.protocol.lists[RALLY] if i.command == M.MAV_CMD_NAV_RALLY_POINT]

    def rtl_destination(self) -> tuple[tuple[float, float], str]:
        """Where RTL goes from here: (north, east) and what it is ("home", "rally point N")."""
        w = self.v.row
        here = (float(w[rec.X]), float(w[rec.Y]))
        home = (self.v.home_ned[0], self.v.home_ned[1])
        points = self.points()
        if not points:
            return home, "home"
        k, nearest = min(enumerate(points), key=lambda kp: math.dist(here, kp[1]))
        to_rally, to_home = math.dist(here, nearest), math.dist(here, home)
        cfg = self.v.config.rally
        if self.v.p.name == "px4":
            use_home = cfg.rtl_type == 2 or (cfg.rtl_type in (0, 3) and to_home <= to_rally)
        else:
            too_far = cfg.limit_km > 0 and to_rally > cfg.limit_km * 1000.0 and to_home < to_rally
            use_home = too_far or (cfg.include_home == 1 and to_home <= to_rally)
        return (home, "home") if use_home else (nearest, f"rally point {k + 1}")
