"""Ground-station mission files as the items a ground station uploads: QGroundControl's .plan (JSON)
and the QGC WPL 110 text format (MAVProxy `wp save`, Mission Planner, QGC's export).

The items are turned into an upload as QGroundControl does it: for PX4 the .plan's items as they
are and a WPL file without its item 0 (home); for ArduPilot a .plan's planned home is prepended as
item 0 and a WPL file goes as it is. A .plan's DO_JUMP names its target by `doJumpId`; the upload
gives the target's index.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, replace
from pathlib import Path

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from quadsitl.core.params import ConfigError

M = mavlink


@dataclass(frozen=True)
class PlanItem:
    frame: int
    command: int
    params: tuple[float, float, float, float]
    lat: float  # degrees (or param 5 as it is, for items that carry no position)
    lon: float
    alt: float
    autocontinue: int = 1
    jump_id: int | None = None  # a .plan's doJumpId


@dataclass(frozen=True)
class Plan:
    path: str
    items: tuple[PlanItem, ...]
    home: tuple[float, float, float] | None  # a .plan's plannedHomePosition (lat, lon, alt AMSL)
    has_home_item: bool  # a WPL file's item 0 is home


def _num(x, where: str) -> float:
    if x is None:
        return math.nan
    if isinstance(x, bool) or not isinstance(x, (int, float)):
        raise ConfigError(f"{where}: expected a number, got {x!r}")
    return float(x)


def _qgc(path: str, text: str) -> Plan:
    try:
        doc = json.loads(text)
    except json.JSONDecodeError as exc:
        raise ConfigError(f"{path}: not valid JSON ({exc.msg}, line {exc.lineno})") from None
    mission = doc.get("mission") if isinstance(doc, dict) else None
    if not isinstance(mission, dict) or not isinstance(mission.get("items"), list):
        raise ConfigError(f"{path}: no mission.items (not a QGroundControl .plan?)")
    items = [_simple_item(it, f"{path}: mission.items[{i}]") for i, it in enumerate(mission["items"])]
    home = mission.get("plannedHomePosition")
    planned = None
    if isinstance(home, list) and len(home) == 3:
        planned = tuple(_num(x, f"{path}: plannedHomePosition") for x in home)
    return Plan(path, tuple(items), planned, False)


def _simple_item(it, where: str) -> PlanItem:
    """One entry of a .plan's mission.items: a SimpleItem (a survey or structure scan is a ComplexItem)."""
    kind = it.get("type") if isinstance(it, dict) else it
    if kind != "SimpleItem":
        raise ConfigError(f"{where}: only SimpleItem is supported (got {kind!r}; a survey or structure "
                          "scan is a ComplexItem)")
    params = it.get("params")
    if not isinstance(params, list) or len(params) != 7:
        raise ConfigError(f"{where}.params: expected 7 numbers")
    p = [_num(x, f"{where}.params[{k}]") for k, x in enumerate(params)]
    frame, command = int(_num(it.get("frame"), f"{where}.frame")), int(_num(it.get("command"), f"{where}.command"))
    return PlanItem(frame, command, (p[0], p[1], p[2], p[3]), p[4], p[5], p[6],
                    int(bool(it.get("autoContinue", True))), it.get("doJumpId"))


def _wpl(path: str, text: str) -> Plan:
    lines = text.splitlines()
    items = []
    for n, line in enumerate(lines[1:], start=2):
        if not line.strip():
            continue
        f = line.split()
        if len(f) != 12:
            raise ConfigError(f"{path}:{n}: expected 12 fields (index current frame command p1 p2 p3 p4 "
                              f"lat lon alt autocontinue), got {len(f)}")
        try:
            v = [float(x) for x in f]
        except ValueError:
            raise ConfigError(f"{path}:{n}: not a number in {line.strip()!r}") from None
        if int(v[0]) != len(items):
            raise ConfigError(f"{path}:{n}: item {int(v[0])} out of order (expected {len(items)})")
        items.append(PlanItem(int(v[2]), int(v[3]), (v[4], v[5], v[6], v[7]), v[8], v[9], v[10],
                              int(v[11])))
    if not items:
        raise ConfigError(f"{path}: no items")
    return Plan(path, tuple(items), None, True)


def load_plan(path: str | Path) -> Plan:
    """A .plan (JSON) or a QGC WPL 110 file; a ConfigError names the file and what is wrong."""
    try:
        text = Path(path).read_text()
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read ({exc.strerror})") from None
    if text.lstrip().startswith("{"):
        return _qgc(str(path), text)
    if text.startswith("QGC WPL 110"):
        return _wpl(str(path), text)
    raise ConfigError(f"{path}: neither a QGroundControl .plan (JSON) nor a 'QGC WPL 110' file")


def upload_items(plan: Plan, ardupilot: bool) -> list[PlanItem]:
    """The items a ground station uploads for this plan to PX4 (ardupilot False) or ArduPilot."""
    items = list(plan.items)
    if plan.has_home_item and not ardupilot:
        items = items[1:]
    if not plan.has_home_item and ardupilot:
        lat, lon, alt = plan.home or (0.0, 0.0, 0.0)
        home = PlanItem(M.MAV_FRAME_GLOBAL, M.MAV_CMD_NAV_WAYPOINT, (0.0, 0.0, 0.0, 0.0), lat, lon, alt)
        items = [home] + items
    index = {it.jump_id: k for k, it in enumerate(items) if it.jump_id is not None}
    out = []
    for it in items:
        if it.command == M.MAV_CMD_DO_JUMP and it.jump_id is not None and int(it.params[0]) in index:
            it = replace(it, params=(float(index[int(it.params[0])]),) + it.params[1:])
        out.append(it)
    return out


def positional(item: PlanItem) -> bool:
    """Whether lat/lon are a position (sent as degrees · 1e7), as ArduPilot's AP_Mission reads them."""
    return item.frame != M.MAV_FRAME_MISSION and math.isfinite(item.lat) and math.isfinite(item.lon)


__all__ = ["Plan", "PlanItem", "load_plan", "upload_items", "positional"]
