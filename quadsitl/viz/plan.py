"""The map of a flight: the track, home, the mission's waypoints and the fence, in metres over home.

No map tiles (the machines this runs on often reach no tile server): a plan view, north up, with a
grid and a scale bar. The same `Plan` is drawn in the rerun view (`log_plan`, `log_track`: the
`plan/...` entities of layout.py) and as a PNG (`write_map`).

Mission and fence items are MISSION_ITEM_INT contents (`quadsitl.autopilot.mission_protocol.Item`), from
the mission a live vehicle holds or from a .tlog. Waypoints are the positional items in a global
frame; fence items are the MAV_CMD_NAV_FENCE_* commands of the fence list: polygons (consecutive
vertices, param1 the vertex count), circles (param1 the radius) and the return point.
"""

from __future__ import annotations

import math
import os
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

# MAV_CMD values (common.xml); a plain table keeps pymavlink out of the recording path.
NAV_LAST = 95  # MAV_CMD_NAV_LAST: commands below it are navigation commands
FENCE_RETURN_POINT = 5000
FENCE_POLYGON_INCLUSION = 5001
FENCE_POLYGON_EXCLUSION = 5002
FENCE_CIRCLE_INCLUSION = 5003
FENCE_CIRCLE_EXCLUSION = 5004
_GLOBAL_FRAMES = (0, 3, 5, 6, 10, 11)  # MAV_FRAME_GLOBAL[_INT], [_RELATIVE_ALT][_INT], TERRAIN_ALT[_INT]


def north_east(home_lat: float, home_lon: float, lat: float, lon: float) -> tuple[float, float]:
    """Metres north and east of home (flat earth, as the simulator's GLOBAL_POSITION_INT)."""
    from quadsitl.autopilot.telemetry import Home

    north, east, _down = Home(home_lat, home_lon, 0.0).ned(lat, lon, 0.0)
    return north, east


@dataclass
class Shape:
    """One fence element: a polygon (points) or a circle (centre, radius), inclusion or exclusion."""

    kind: str  # "polygon" or "circle"
    inclusion: bool
    points: np.ndarray  # (n, 2) north, east (m); the centre for a circle
    radius_m: float = 0.0


@dataclass
class Plan:
    """What the map draws besides the track, in metres over home (north, east)."""

    waypoints: np.ndarray = field(default_factory=lambda: np.empty((0, 2)))
    labels: list[str] = field(default_factory=list)  # the item sequence numbers
    fence: list[Shape] = field(default_factory=list)
    return_point: np.ndarray | None = None

    def same_as(self, other: Plan | None) -> bool:
        return other is not None and _key(self) == _key(other)


def _key(plan: Plan) -> tuple:
    return (plan.waypoints.round(3).tobytes(), tuple(plan.labels),
            tuple((s.kind, s.inclusion, s.points.round(3).tobytes(), s.radius_m) for s in plan.fence),
            None if plan.return_point is None else plan.return_point.round(3).tobytes())


def _is_waypoint(item) -> bool:
    return (item.frame in _GLOBAL_FRAMES and item.command < NAV_LAST and (item.x or item.y))


def plan_from_items(mission: Iterable, fence: Iterable, home_lat: float, home_lon: float,
                    skip_home_item: bool = False) -> Plan:
    """A Plan from mission and fence items (`Item`s: x, y in degrees·1e7), relative to home.
    skip_home_item: item 0 of an ArduPilot mission is home itself, not a waypoint."""
    def ne(item) -> tuple[float, float]:
        return north_east(home_lat, home_lon, item.x * 1e-7, item.y * 1e-7)

    wps = [item for item in mission if _is_waypoint(item) and not (skip_home_item and item.seq == 0)]
    plan = Plan(waypoints=np.array([ne(i) for i in wps], dtype=float).reshape(-1, 2),
                labels=[str(i.seq) for i in wps])
    vertices: list[tuple[float, float]] = []
    for item in fence:
        if item.command in (FENCE_POLYGON_INCLUSION, FENCE_POLYGON_EXCLUSION):
            vertices.append(ne(item))
            if len(vertices) >= max(3, int(item.param1)):
                plan.fence.append(Shape("polygon", item.command == FENCE_POLYGON_INCLUSION,
                                        np.array(vertices)))
                vertices = []
        elif item.command in (FENCE_CIRCLE_INCLUSION, FENCE_CIRCLE_EXCLUSION):
            plan.fence.append(Shape("circle", item.command == FENCE_CIRCLE_INCLUSION,
                                    np.array([ne(item)]), float(item.param1)))
        elif item.command == FENCE_RETURN_POINT:
            plan.return_point = np.array(ne(item))
    return plan


def circle_points(centre: np.ndarray, radius_m: float, n: int = 64) -> np.ndarray:
    a = np.linspace(0.0, 2 * math.pi, n + 1)
    return np.column_stack([centre[0] + radius_m * np.cos(a), centre[1] + radius_m * np.sin(a)])


def outline(shape: Shape) -> np.ndarray:
    """The closed outline of a fence shape, (n, 2) north, east."""
    if shape.kind == "circle":
        return circle_points(shape.points[0], shape.radius_m)
    return np.vstack([shape.points, shape.points[:1]])


def nice_step(span_m: float) -> float:
    """A round grid step (1, 2 or 5 × 10^k m) giving about five lines over span_m."""
    raw = max(span_m, 1.0) / 5
    mag = 10 ** math.floor(math.log10(raw))
    return next(m * mag for m in (1, 2, 5, 10) if m * mag >= raw)


def extent(track: np.ndarray, plan: Plan) -> tuple[float, float, float, float]:
    """(north min, north max, east min, east max) of everything drawn, home included, padded."""
    parts = [np.zeros((1, 2)), track.reshape(-1, 2), plan.waypoints.reshape(-1, 2)]
    parts += [outline(s) for s in plan.fence]
    pts = np.vstack(parts)
    pts = pts[np.isfinite(pts).all(axis=1)]
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    pad = max(2.0, 0.08 * float((hi - lo).max()))
    return lo[0] - pad, hi[0] + pad, lo[1] - pad, hi[1] + pad


# --- the rerun view -------------------------------------------------------------------------
# A Spatial2DView has x right and y down: a point (north, east) is drawn at (east, −north).
# Negative radii are rerun's UI points: lines and markers keep their size at any zoom.

def to_view(ne: np.ndarray) -> np.ndarray:
    ne = np.asarray(ne, dtype=float).reshape(-1, 2)
    return np.column_stack([ne[:, 1], -ne[:, 0]])


FENCE_IN = (40, 170, 60)
FENCE_OUT = (220, 50, 50)
WAYPOINT = (150, 60, 200)
HOME = (20, 20, 20)


def log_grid(stream, half_span_m: float = 50.0) -> None:
    """Static: home, north arrow, a grid and a labelled scale bar, for a flight within half_span_m."""
    import rerun as rr

    from quadsitl.viz import layout as L

    step = nice_step(2 * half_span_m)
    n = math.ceil(half_span_m / step)
    ticks = np.arange(-n, n + 1) * step
    lines = [[[t, -n * step], [t, n * step]] for t in ticks]
    lines += [[[-n * step, t], [n * step, t]] for t in ticks]
    stream.log(L.PLAN_GRID, rr.LineStrips2D(lines, colors=[(200, 200, 200, 120)], radii=-0.5,
                                            draw_order=0.0), static=True)
    x0, y0 = -n * step + 0.1 * step, -n * step + 0.35 * step  # inside the top-left cell
    stream.log(L.PLAN_SCALE, rr.LineStrips2D([[[x0, y0], [x0 + step, y0]]], colors=[HOME],
                                             radii=-2.0, labels=[f"{step:g} m"],
                                             show_labels=True, draw_order=5.0), static=True)
    stream.log(L.PLAN_NORTH, rr.Arrows2D(origins=[[n * step, n * step]], vectors=[[0, -step]],
                                         colors=[HOME], labels=["N"], show_labels=True,
                                         radii=-1.5, draw_order=5.0), static=True)
    stream.log(L.PLAN_HOME, rr.Points2D([[0.0, 0.0]], colors=[HOME], radii=-5.0,
                                        labels=["home"], show_labels=True, draw_order=6.0),
               static=True)


def log_plan(stream, plan: Plan, tag: str | None = None) -> None:
    """The waypoints (joined in order) and the fence: at the stream's current time, so a new
    upload replaces the old one from then on."""
    import rerun as rr

    from quadsitl.viz import layout as L

    wp = to_view(plan.waypoints)
    stream.log(L.tagged(L.PLAN_MISSION, tag),
               rr.LineStrips2D([wp] if len(wp) > 1 else [], colors=[WAYPOINT], radii=-1.0,
                               draw_order=2.0))
    stream.log(L.tagged(L.PLAN_WAYPOINTS, tag),
               rr.Points2D(wp, colors=[WAYPOINT], radii=-4.0, labels=plan.labels,
                           show_labels=True, draw_order=3.0))
    strips = [to_view(outline(s)) for s in plan.fence]
    colors = [FENCE_IN if s.inclusion else FENCE_OUT for s in plan.fence]
    stream.log(L.tagged(L.PLAN_FENCE, tag),
               rr.LineStrips2D(strips, colors=colors or [FENCE_IN], radii=-1.5, draw_order=1.0))
    rp = [] if plan.return_point is None else to_view(plan.return_point)
    stream.log(L.tagged(L.PLAN_RETURN, tag),
               rr.Points2D(rp, colors=[FENCE_IN], radii=-4.0, labels=["fence return"] if len(rp) else [],
                           show_labels=True, draw_order=3.0))


def log_track(stream, track_ne: np.ndarray, color: Sequence[int], tag: str | None = None,
              label: str | None = None) -> None:
    """The track so far and the vehicle's place on it, at the stream's current time."""
    import rerun as rr

    from quadsitl.viz import layout as L

    pts = to_view(track_ne)
    stream.log(L.tagged(L.PLAN_TRACK, tag), rr.LineStrips2D([pts], colors=[color], radii=-1.5,
                                                           draw_order=4.0))
    stream.log(L.tagged(L.PLAN_VEHICLE, tag),
               rr.Points2D(pts[-1:], colors=[color], radii=-5.0, labels=[label] if label else None,
                           show_labels=bool(label), draw_order=7.0))


# --- the PNG ----------------------------------------------------------------------------------

MAP_SIZE_IN = (8.0, 8.0)
MAP_DPI = 100


def write_map(path: str | os.PathLike, tracks: Sequence[tuple[str, np.ndarray]], plan: Plan,
              title: str = "") -> Path:
    """The map as a PNG: each (label, (n, 2) north-east track), home, waypoints, fence, a grid in
    metres (equal axes) and a scale bar. Returns the path."""
    import matplotlib

    matplotlib.use("Agg")  # files only
    import matplotlib.pyplot as plt

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    all_track = np.vstack([t.reshape(-1, 2) for _, t in tracks]) if tracks else np.empty((0, 2))
    n0, n1, e0, e1 = _square(*extent(all_track, plan))
    fig, ax = plt.subplots(figsize=MAP_SIZE_IN, dpi=MAP_DPI)
    try:
        for shape in plan.fence:
            o = outline(shape)
            ax.plot(o[:, 1], o[:, 0], color=np.array(FENCE_IN if shape.inclusion else FENCE_OUT) / 255,
                    lw=2, label="fence (inclusion)" if shape.inclusion else "fence (exclusion)")
        if plan.return_point is not None:
            ax.plot(plan.return_point[1], plan.return_point[0], "s", color=np.array(FENCE_IN) / 255,
                    label="fence return point")
        if len(plan.waypoints):
            w = plan.waypoints
            ax.plot(w[:, 1], w[:, 0], "--o", color=np.array(WAYPOINT) / 255, lw=1, ms=7,
                    label="mission waypoints")
            for (n, e), text in zip(w, plan.labels):
                ax.annotate(text, (e, n), textcoords="offset points", xytext=(6, 6), fontsize=9)
        for label, track in tracks:
            track = track.reshape(-1, 2)
            if len(track):
                line, = ax.plot(track[:, 1], track[:, 0], lw=1.8, label=label)
                ax.plot(track[-1, 1], track[-1, 0], "o", color=line.get_color(), ms=6)
        ax.plot(0, 0, "k^", ms=10, label="home")
        ax.set_xlim(e0, e1)
        ax.set_ylim(n0, n1)
        ax.set_aspect("equal", adjustable="box")
        ax.set_xlabel("east of home (m)")
        ax.set_ylabel("north of home (m)")
        ax.grid(True, alpha=0.3)
        _scale_bar(ax, e0, e1, n0, n1)
        ax.legend(loc="best", fontsize=8, framealpha=0.9)
        ax.set_title(title or "flight over home (m), north up")
        fig.tight_layout()
        fig.savefig(path, dpi=MAP_DPI)
    finally:
        plt.close(fig)
    return path


def _square(n0: float, n1: float, e0: float, e1: float) -> tuple[float, float, float, float]:
    """The extent grown to a square about its centre, so equal axes fill the square figure."""
    half = max(n1 - n0, e1 - e0) / 2
    nc, ec = (n0 + n1) / 2, (e0 + e1) / 2
    return nc - half, nc + half, ec - half, ec + half


def _scale_bar(ax, e0: float, e1: float, n0: float, n1: float) -> None:
    step = nice_step(e1 - e0)
    x, y = e0 + 0.05 * (e1 - e0), n0 + 0.05 * (n1 - n0)
    ax.plot([x, x + step], [y, y], color="k", lw=4, solid_capstyle="butt")
    ax.annotate(f"{step:g} m", (x + step / 2, y), textcoords="offset points", xytext=(0, 6),
                ha="center", fontsize=9)
