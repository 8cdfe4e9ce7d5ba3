"""The recording's shape: entity paths, static content (frames, airframe, series styles) and blueprint.

Offline runs, the live sink and replayed .tlog files all log into this one tree, so the same blueprint
opens any of them:

    world                          ViewCoordinates FRD on NED (x north, y east, z down), static
    world/trail                    LineStrips3D, the path flown so far
    world/vehicle                  Transform3D: position (translation only)
    world/vehicle/body             Transform3D: attitude (quaternion, body FRD → NED)
    world/vehicle/body/arms        LineStrips3D, the four arms, static
    world/vehicle/body/rotors      Cylinders3D, colour by spin (static), radius ∝ rotor speed
    world/vehicle/body/axes        Arrows3D, body x (red), y (green), z (blue, down), static
    world/vehicle/ghost            Transform3D: the commanded attitude
    world/vehicle/ghost/arms       LineStrips3D, translucent grey, static
    plots/<roll|pitch|yaw>/actual|command      Scalars, deg
    plots/<x|y>/actual[|command]                Scalars, m
    plots/zdot/actual|command                   Scalars, m/s (NED: + is descent)
    plots/<vx|vy>/actual                        Scalars, m/s (north, east)
    plots/rotor_speeds             Scalars ×4, rad/s
    plots/thrust                   Scalars, N;      plots/moments  Scalars ×3 (M1, M2, M3), N·m
    plots/pid/<roll|pitch|yaw|zvel>  Scalars ×3 (P, I, D), N·m (N for zvel)
    plots/setpoint/thrust          Scalars, normalised 0..1 (replayed setpoints only)
    plots/wind                     Scalars ×3, the true wind N, E, D (m/s; the simulator's sink only)
    plots/<roll|pitch|yaw|x|y|zdot|vx|vy>/estimate          Scalars, the filter's estimate (with sensors)
    plots/<roll|pitch|yaw|x|y|zdot|vx|vy>/estimate_1sigma   Scalars ×2, estimate − σ, + σ (σ = √P)
    plots/<gyro_bias|accel_bias>/actual         Scalars ×3, the true sensor biases x, y, z (body;
                                               deg/s, m/s²; with sensors)
    plots/<gyro_bias|accel_bias>/estimate       Scalars ×3, the filter's bias estimates
    plots/<gyro_bias|accel_bias>/estimate_1sigma  Scalars ×6, x − σ, x + σ, y − σ, y + σ, z − σ, z + σ
    map/vehicle                    GeoPoints (replayed GLOBAL_POSITION_INT only)
    plan/...                       the map in metres over home (plan.py): grid, scale, home,
                                   mission, waypoints, fence, track, vehicle (2D, x east, y south)
    events                         TextLog

A fleet of up to MAX_DRAWN vehicles is drawn in full, each vehicle's entities tagged with "v<sysid>"
(`tagged`: world/v2/vehicle, plots/roll/v2/actual, plan/track/v2) and in its own colour; a larger
fleet adds FLEET and FLEET_TRAILS (every vehicle a labelled point with its trail) and draws only the
first vehicle in full.

Rows handed to the loggers are "viz rows" of VIZ_WIDTH floats: state (12), commands (4: φc θc ψc
in rad, żc m/s), inputs (4: T N, M1 M2 M3 N·m), rotor speeds (4, rad/s), PID terms (12) — the
column order of RunResult's arrays side by side.
"""

from __future__ import annotations

import math

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from quadsitl.core import record as rec
from quadsitl.viz.geometry import rotor_colors, rotor_labels, rotor_positions

TIMELINE = "sim_time"

WORLD = "world"
TRAIL = "world/trail"
VEHICLE = "world/vehicle"
BODY = "world/vehicle/body"
ARMS = "world/vehicle/body/arms"
ROTORS = "world/vehicle/body/rotors"
AXES = "world/vehicle/body/axes"
GHOST = "world/vehicle/ghost"
GHOST_ARMS = "world/vehicle/ghost/arms"
EVENTS = "events"
MAP = "map/vehicle"
THRUST_SETPOINT = "plots/setpoint/thrust"
FLEET = "world/fleet"
FLEET_TRAILS = "world/fleet_trails"
PLAN = "plan"
PLAN_GRID = "plan/grid"
PLAN_SCALE = "plan/scale"
PLAN_NORTH = "plan/north"
PLAN_HOME = "plan/home"
PLAN_MISSION = "plan/mission"
PLAN_WAYPOINTS = "plan/waypoints"
PLAN_FENCE = "plan/fence"
PLAN_RETURN = "plan/fence_return"
PLAN_TRACK = "plan/track"
PLAN_VEHICLE = "plan/vehicle"
PLAN_FLEET = "plan/fleet"

MAX_DRAWN = 4
"""Vehicles drawn in full (airframe, trail, every plot), each in its own colour; beyond: a fleet view."""
VEHICLE_COLORS = [(30, 90, 200), (220, 60, 60), (40, 160, 60), (150, 60, 200)]
TRAIL_COLOR = (230, 120, 30)  # a single vehicle's trail and track
WIND = "plots/wind"  # the true wind (NED, m/s), from the simulator's live sink

# viz row layout
V_STATE, V_CMD, V_U, V_W, V_PID = 0, 12, 16, 20, 24
VIZ_WIDTH = 36

FLEET_COLS = np.r_[
    0:12,
    [rec.C_PHI, rec.C_THETA, rec.C_PSI, rec.C_ZDOT],
    rec.U_T : rec.U_T + 4,
    rec.W_1 : rec.W_1 + 4,
    rec.PID_ROLL : rec.PID_ZVEL + 3,
].astype(np.int64)
"""Fleet record columns, in viz row order: `fleet.ws[i, FLEET_COLS]` is one viz row."""

_DEG = 180.0 / math.pi
_ACTUAL = (30, 90, 200)
_COMMAND = (150, 150, 150)
_PID = [(220, 60, 60), (60, 170, 60), (60, 90, 220)]
_ROTOR = [(40, 120, 255), (255, 140, 0), (20, 60, 160), (200, 90, 0)]

# (entity, viz row columns, scale to display units, series names, colours)
SERIES: tuple[tuple[str, list[int], float, list[str], list[tuple[int, int, int]]], ...] = (
    ("plots/roll/actual", [6], _DEG, ["roll φ (deg)"], [_ACTUAL]),
    ("plots/roll/command", [12], _DEG, ["roll command (deg)"], [_COMMAND]),
    ("plots/pitch/actual", [7], _DEG, ["pitch θ (deg)"], [_ACTUAL]),
    ("plots/pitch/command", [13], _DEG, ["pitch command (deg)"], [_COMMAND]),
    ("plots/yaw/actual", [8], _DEG, ["yaw ψ (deg)"], [_ACTUAL]),
    ("plots/yaw/command", [14], _DEG, ["yaw command (deg)"], [_COMMAND]),
    ("plots/x/actual", [0], 1.0, ["X north (m)"], [_ACTUAL]),
    ("plots/y/actual", [1], 1.0, ["Y east (m)"], [_ACTUAL]),
    ("plots/zdot/actual", [5], 1.0, ["ż (m/s, + down)"], [_ACTUAL]),
    ("plots/zdot/command", [15], 1.0, ["ż command (m/s)"], [_COMMAND]),
    ("plots/vx/actual", [3], 1.0, ["vx north (m/s)"], [_ACTUAL]),
    ("plots/vy/actual", [4], 1.0, ["vy east (m/s)"], [_ACTUAL]),
    ("plots/rotor_speeds", [20, 21, 22, 23], 1.0,
     [f"Ω{n} {lbl} (rad/s)" for n, lbl in zip(range(1, 5), rotor_labels())], _ROTOR),
    ("plots/thrust", [16], 1.0, ["T (N)"], [_ACTUAL]),
    ("plots/moments", [17, 18, 19], 1.0, ["M1 roll (N·m)", "M2 pitch (N·m)", "M3 yaw (N·m)"], _PID),
    ("plots/pid/roll", [24, 25, 26], 1.0, ["P", "I", "D"], _PID),
    ("plots/pid/pitch", [27, 28, 29], 1.0, ["P", "I", "D"], _PID),
    ("plots/pid/yaw", [30, 31, 32], 1.0, ["P", "I", "D"], _PID),
    ("plots/pid/zvel", [33, 34, 35], 1.0, ["P (N)", "I (N)", "D (N)"], _PID),
)

_ESTIMATE = (230, 120, 30)
# The filter's estimate beside the truth (runs with simulated sensors): entity, state column, scale.
ESTIMATE_SERIES = (
    ("plots/roll/estimate", 6, _DEG, "roll φ, estimate (deg)"),
    ("plots/pitch/estimate", 7, _DEG, "pitch θ, estimate (deg)"),
    ("plots/yaw/estimate", 8, _DEG, "yaw ψ, estimate (deg)"),
    ("plots/x/estimate", 0, 1.0, "X north, estimate (m)"),
    ("plots/y/estimate", 1, 1.0, "Y east, estimate (m)"),
    ("plots/zdot/estimate", 5, 1.0, "ż, estimate (m/s)"),
    ("plots/vx/estimate", 3, 1.0, "vx north, estimate (m/s)"),
    ("plots/vy/estimate", 4, 1.0, "vy east, estimate (m/s)"),
)

# The estimate's 1σ band, beside each estimate series (entity + "_1sigma": the estimate − σ and + σ,
# two lines): the error state whose √P is σ, in ESTIMATE_SERIES order (estimation/ekf.py: δθ 0-2 in
# body axes, read as roll, pitch, yaw, which they are near level; δv 3-5; δp 6-8).
SIGMA_STATES = (0, 1, 2, 6, 7, 5, 3, 4)
_SIGMA = (240, 180, 120)

# A row of the filter as the recordings take it (estimate_rows): the estimate of the twelve states,
# the error states' σ, the filter's gyro and accelerometer biases, then the sensors' true ones.
E_SIGMA = 12
E_BIAS = E_SIGMA + rec.EKF_N
E_BIAS_TRUE = E_BIAS + 6
ESTIMATE_WIDTH = E_BIAS_TRUE + 6
_XYZ_COLORS = [(220, 60, 60), (60, 170, 60), (60, 90, 220)]
_XYZ_BANDS = [(240, 160, 160), (160, 220, 160), (160, 180, 240)]

# The sensor biases, truth beside the filter's estimate and its 1σ band (with sensors): panel,
# first column of the estimate and of the truth in an estimate row, the error states whose √P is σ
# (estimation/ekf.py: δbg 9-11, δba 12-14), scale to display units, unit.
BIAS_SERIES = (
    ("plots/gyro_bias", E_BIAS, E_BIAS_TRUE, (9, 10, 11), _DEG, "deg/s"),
    ("plots/accel_bias", E_BIAS + 3, E_BIAS_TRUE + 3, (12, 13, 14), 1.0, "m/s²"),
)


def sigma_entity(estimate_entity: str) -> str:
    return estimate_entity + "_1sigma"


def estimate_rows(fleet, i: int) -> np.ndarray:
    """Vehicle i's filter now, as the recordings take it (ESTIMATE_WIDTH values): the estimate of
    the twelve states, the error states' σ (√ of P's diagonal), the filter's biases (gyro, then
    accelerometer), the sensors' true biases."""
    a = fleet.aux[i]
    return np.concatenate([a[rec.EO_X : rec.EO_X + 12], np.sqrt(np.maximum(a[list(rec.EK_P_DIAG)], 0.0)),
                           a[rec.EK_BGX : rec.EK_BAZ + 1], a[rec.SN_BG_X : rec.SN_BA_Z + 1]])


def _bias_styles():
    """The bias panels' series styles: truth, estimate and band per axis."""
    for panel, _e, _t, _k, _scale, unit in BIAS_SERIES:
        kind = panel.rpartition("/")[2].replace("_", " ")
        yield (f"{panel}/actual", [f"{kind} {a} ({unit})" for a in "xyz"], _XYZ_COLORS)
        yield (f"{panel}/estimate", [f"{kind} {a}, estimate ({unit})" for a in "xyz"], _XYZ_COLORS)
        yield (sigma_entity(f"{panel}/estimate"),
               [f"{kind} {a}, estimate {pm} 1σ" for a in "xyz" for pm in "−+"],
               [c for c in _XYZ_BANDS for _ in "−+"])


# Styles of the series only replayed telemetry, or a run with the filter, has.
EXTRA_SERIES = (
    ("plots/x/command", ["X setpoint (m)"], [_COMMAND]),
    ("plots/y/command", ["Y setpoint (m)"], [_COMMAND]),
    (THRUST_SETPOINT, ["thrust setpoint (0..1)"], [_ACTUAL]),
    (WIND, ["wind north (m/s)", "wind east (m/s)", "wind down (m/s)"], _PID),
    *((entity, [name], [_ESTIMATE]) for entity, _col, _scale, name in ESTIMATE_SERIES),
    *((sigma_entity(entity), [name.replace(", estimate", ", estimate − 1σ"), name.replace(", estimate", ", estimate + 1σ")],
       [_SIGMA, _SIGMA]) for entity, _col, _scale, name in ESTIMATE_SERIES),
    *_bias_styles(),
)

PROP_RADIUS_AT_MAX = 0.45
"""Drawn rotor disc radius at Ω_max, as a fraction of the arm length (radius ∝ Ω)."""


def series_entity(channel: str, kind: str = "actual") -> str:
    return f"plots/{channel}/{kind}"


def tagged(path: str, tag: str | None) -> str:
    """One vehicle's copy of an entity path in a fleet (tag "v<sysid>"; None: the path itself).
    The tag goes where the view that shows the entity still gathers it: under `world/`, after a
    plot's panel (before actual/command), after a plan layer."""
    if tag is None:
        return path
    head, _, rest = path.partition("/")
    if head == WORLD:
        return f"{WORLD}/{tag}/{rest}"
    parent, _, last = path.rpartition("/")
    if head == "plots" and last in ("actual", "command"):
        return f"{parent}/{tag}/{last}"
    if head == "map":
        return f"map/{tag}"
    return f"{path}/{tag}"


def vehicle_tag(sysid: int, fleet_size: int) -> str | None:
    return None if fleet_size == 1 else f"v{sysid}"


def vehicle_color(k: int, fleet_size: int) -> tuple[int, int, int] | None:
    """The colour of the fleet's k-th vehicle; None for a lone vehicle (the usual blue and orange)."""
    return None if fleet_size == 1 else VEHICLE_COLORS[k % len(VEHICLE_COLORS)]


def log_static(stream: rr.RecordingStream, arm_length_m: float, tag: str | None = None,
               color: tuple[int, int, int] | None = None, name: str = "") -> None:
    """Frames, airframe drawing and series styles: everything that does not change over a run.
    tag, color, name: a fleet vehicle's entity tag, colour (arms, its responses) and series prefix."""
    l = float(arm_length_m)
    stream.log(WORLD, rr.ViewCoordinates.FRD, static=True)  # NED is FRD seen from the origin
    hubs = rotor_positions(l)
    arms = [[[0.0, 0.0, 0.0], list(h)] for h in hubs]
    stream.log(tagged(ARMS, tag), rr.LineStrips3D(arms, radii=0.012 * l / 0.265,
                                                  colors=[color or (60, 60, 60)]), static=True)
    stream.log(tagged(GHOST_ARMS, tag), rr.LineStrips3D(arms, radii=0.02 * l / 0.265,
                                                        colors=[(160, 160, 160, 90)]), static=True)
    # Rotor discs sit a little above the arms (−z is up in FRD); only their radii change in time.
    stream.log(
        tagged(ROTORS, tag),
        rr.Cylinders3D(
            centers=hubs + [0.0, 0.0, -0.02 * l / 0.265],
            lengths=[0.01 * l / 0.265] * len(hubs),
            radii=[PROP_RADIUS_AT_MAX * l * 0.7] * len(hubs),
            colors=rotor_colors(),
            labels=rotor_labels(),
            show_labels=False,
        ),
        static=True,
    )
    a = 0.6 * l
    stream.log(
        tagged(AXES, tag),
        rr.Arrows3D(
            vectors=[[a, 0, 0], [0, a, 0], [0, 0, a]],
            colors=[(230, 40, 40), (40, 200, 40), (40, 40, 230)],
            labels=["x fwd", "y right", "z down"],
            radii=0.006 * l / 0.265,
        ),
        static=True,
    )
    for entity, _cols, _scale, names, colors in SERIES:
        widths = [1.0] if entity.endswith("/command") else [2.0] * len(names)
        if color is not None and colors == [_ACTUAL]:
            colors = [color]
        stream.log(tagged(entity, tag), rr.SeriesLines(names=[name + n for n in names],
                                                       colors=colors, widths=widths), static=True)
    for entity, names, colors in EXTRA_SERIES:
        stream.log(tagged(entity, tag), rr.SeriesLines(names=[name + n for n in names],
                                                       colors=colors, widths=[1.0]), static=True)


def rotor_radii(omega: np.ndarray, arm_length_m: float, omega_max: float) -> np.ndarray:
    """Disc radius ∝ rotor speed, PROP_RADIUS_AT_MAX·l at Ω_max (clamped so a stopped rotor shows)."""
    frac = np.clip(np.abs(np.asarray(omega, dtype=float)) / omega_max, 0.05, 1.5)
    return PROP_RADIUS_AT_MAX * arm_length_m * frac


def _ts(origin: str, name: str) -> rrb.TimeSeriesView:
    return rrb.TimeSeriesView(origin=origin, name=name)


def blueprint(*, with_map: bool = False, with_setpoints: bool = False,
              track: str = VEHICLE) -> rrb.Blueprint:
    """The default layout: 3D scene, the map in metres (and the GPS map of replays with GPS) and
    events on the left; Figure 1's six panels and a tab of velocity and biases (top), and tabs of rotor speeds, thrust, moments and
    PID terms (bottom) on the right. track: the entity the 3D eye follows."""
    figure1 = rrb.Grid(
        _ts("plots/roll", "roll φ (deg)"),
        _ts("plots/pitch", "pitch θ (deg)"),
        _ts("plots/yaw", "yaw ψ (deg)"),
        _ts("plots/x", "X north (m)"),
        _ts("plots/y", "Y east (m)"),
        _ts("plots/zdot", "ż (m/s, + down)"),
        grid_columns=3,
        name="Figure 1",
    )
    # The horizontal velocity and the sensor biases (truth, and with sensors the estimate and its band).
    estimation = rrb.Grid(
        _ts("plots/vx", "vx north (m/s)"),
        _ts("plots/vy", "vy east (m/s)"),
        _ts("plots/gyro_bias", "gyro bias (deg/s)"),
        _ts("plots/accel_bias", "accel bias (m/s²)"),
        grid_columns=2,
        name="velocity, biases",
    )
    tabs = [
        _ts("plots/rotor_speeds", "rotor speeds (rad/s)"),
        _ts("plots/thrust", "thrust T (N)"),
        _ts("plots/moments", "moments (N·m)"),
        _ts("plots/pid/roll", "PID roll (N·m)"),
        _ts("plots/pid/pitch", "PID pitch (N·m)"),
        _ts("plots/pid/yaw", "PID yaw (N·m)"),
        _ts("plots/pid/zvel", "PID ż (N)"),
        _ts(WIND, "true wind (m/s, NED)"),
    ]
    if with_setpoints:
        tabs.append(_ts("plots/setpoint", "thrust setpoint (0..1)"))
    left = [
        rrb.Spatial3DView(
            origin=WORLD,
            name="3D (NED, z down)",
            eye_controls=rrb.EyeControls3D(tracking_entity=track),
        ),
    ]
    maps = [rrb.Spatial2DView(origin=PLAN, name="map (m over home, north up)")]
    if with_map:
        maps.append(rrb.MapView(origin="map", name="GPS map"))
    left.append(rrb.Tabs(*maps) if len(maps) > 1 else maps[0])
    left.append(rrb.TextLogView(origin=EVENTS, name="events"))
    shares = [3, 2, 1]
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Vertical(*left, row_shares=shares),
            rrb.Vertical(rrb.Tabs(figure1, estimation), rrb.Tabs(*tabs), row_shares=[2, 1]),
            column_shares=[2, 3],
        ),
        rrb.BlueprintPanel(expanded=False),
        rrb.SelectionPanel(expanded=False),
        rrb.TimePanel(timeline=TIMELINE, expanded=True),
    )
