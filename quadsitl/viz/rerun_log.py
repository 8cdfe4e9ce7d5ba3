"""rerun recordings of a run: offline (`write_recording`) and live from the simulator (`RerunSink`).

Both go through `_Logger`, which takes blocks of viz rows (layout.py) and sends each entity's block
as columns on the "sim_time" timeline. The live sink copies one Fleet row per logged tick into a
buffer and sends it every `block` logged ticks, so a tick costs a row copy, not twenty log calls.

The sink never raises into the simulator: a viewer that cannot be reached, or any error while
logging, is reported once on stderr and the sink goes quiet (`ok` False, `error` says why) — or,
with `fallback_save`, keeps recording to that file instead.
"""

from __future__ import annotations

import os
import shutil
import socket
import sys
from pathlib import Path
from typing import TextIO
from urllib.parse import urlparse

import numpy as np
import rerun as rr

from quadsitl.core import record as rec
from quadsitl.core.params import Plant
from quadsitl.scenario.result import RunResult
from quadsitl.viz import layout as L
from quadsitl.viz import plan as plan_mod
from quadsitl.viz.geometry import euler_to_quat, wxyz_to_xyzw

APP_ID = "quadsitl"
DEFAULT_URL = "rerun+http://127.0.0.1:9876/proxy"
DEFAULT_PORT = 9876


def new_stream(app_id: str = APP_ID, recording_id: str | None = None) -> rr.RecordingStream:
    stream = rr.RecordingStream(app_id, recording_id=recording_id)
    # Simulated time is the only clock that means anything in these recordings.
    stream.set_log_time_enabled(False)
    stream.set_log_tick_enabled(False)
    return stream


class _Trail:
    """The path flown so far, thinned by halves past max_points so a long run stays bounded."""

    def __init__(self, max_points: int = 2000) -> None:
        self.max_points = max_points
        self.points = np.empty((0, 3))

    def extend(self, pos: np.ndarray) -> None:
        self.points = np.vstack([self.points, pos])
        if len(self.points) > self.max_points:
            last = self.points[-1:]
            self.points = np.vstack([self.points[:-1:2], last])


class _Logger:
    """One vehicle's entities. tag, color, name: its tag, colour and series prefix in a fleet
    (layout.tagged); offset_ne: where its home is, in metres north and east of the run's home."""

    def __init__(self, stream: rr.RecordingStream, arm_length_m: float, omega_max: float,
                 tag: str | None = None, color: tuple[int, int, int] | None = None, name: str = "",
                 offset_ne: tuple[float, float] = (0.0, 0.0), grid: bool = True) -> None:
        self.stream = stream
        self.arm_length_m = float(arm_length_m)
        self.omega_max = float(omega_max)
        self.trail = _Trail()
        self.tag = tag
        self.color = color
        self.label = name.strip(" []") or None
        self.offset = np.array([offset_ne[0], offset_ne[1], 0.0])
        self.grid = _Grid(stream) if grid else None
        self.plan: plan_mod.Plan | None = None
        L.log_static(stream, self.arm_length_m, tag, color, name)

    def path(self, entity: str) -> str:
        return L.tagged(entity, self.tag)

    def send_block(self, t: np.ndarray, rows: np.ndarray, wind: np.ndarray | None = None) -> None:
        """Send rows (n, VIZ_WIDTH) at times t (n,) in seconds, and the true wind (n, 3) if given."""
        n = len(t)
        if n == 0:
            return
        s = self.stream
        idx = [rr.TimeColumn(L.TIMELINE, duration=np.asarray(t, dtype=float))]
        if wind is not None:
            s.send_columns(self.path(L.WIND), idx, rr.Scalars.columns(scalars=wind))
        for entity, cols, scale, _names, _colors in L.SERIES:
            values = rows[:, cols] * scale if scale != 1.0 else rows[:, cols]
            s.send_columns(self.path(entity), idx, rr.Scalars.columns(scalars=values))
        s.send_columns(self.path(L.VEHICLE), idx,
                       rr.Transform3D.columns(translation=rows[:, 0:3] + self.offset))
        q = euler_to_quat(rows[:, 6], rows[:, 7], rows[:, 8])
        s.send_columns(self.path(L.BODY), idx, rr.Transform3D.columns(quaternion=wxyz_to_xyzw(q)))
        qc = euler_to_quat(rows[:, 12], rows[:, 13], rows[:, 14])
        s.send_columns(self.path(L.GHOST), idx, rr.Transform3D.columns(quaternion=wxyz_to_xyzw(qc)))
        radii = L.rotor_radii(rows[:, L.V_W : L.V_W + 4], self.arm_length_m, self.omega_max)
        s.send_columns(
            self.path(L.ROTORS), idx, rr.Cylinders3D.columns(radii=radii.ravel()).partition([4] * n)
        )
        self.trail.extend(rows[:, 0:3] + self.offset)
        s.set_time(L.TIMELINE, duration=float(t[-1]))
        color = self.color or L.TRAIL_COLOR
        s.log(self.path(L.TRAIL), rr.LineStrips3D([self.trail.points], colors=[color], radii=0.01))
        plan_mod.log_track(s, self.trail.points[:, :2], color, self.tag, self.label)
        if self.grid is not None:
            self.grid.cover(self.trail.points[-n:, :2])

    def send_estimate(self, t: np.ndarray, est: np.ndarray) -> None:
        """The filter's estimate beside the truth, with its 1σ band, and the sensor biases, true
        and estimated: rows (n, ESTIMATE_WIDTH) of layout.estimate_rows at times t (s)."""
        if len(t) == 0:
            return
        idx = [rr.TimeColumn(L.TIMELINE, duration=np.asarray(t, dtype=float))]
        for (entity, col, scale, _name), k in zip(L.ESTIMATE_SERIES, L.SIGMA_STATES):
            value, sigma = est[:, col] * scale, est[:, 12 + k] * scale
            self.stream.send_columns(self.path(entity), idx, rr.Scalars.columns(scalars=value))
            self.stream.send_columns(self.path(L.sigma_entity(entity)), idx,
                                     rr.Scalars.columns(scalars=np.column_stack([value - sigma, value + sigma])))
        for panel, e0, t0, ks, scale, _unit in L.BIAS_SERIES:
            value, sigma = est[:, e0 : e0 + 3] * scale, est[:, [12 + k for k in ks]] * scale
            band = np.stack([value - sigma, value + sigma], axis=2).reshape(len(t), 6)  # x−σ, x+σ, y−σ…
            self.stream.send_columns(self.path(f"{panel}/actual"), idx,
                                     rr.Scalars.columns(scalars=est[:, t0 : t0 + 3] * scale))
            self.stream.send_columns(self.path(f"{panel}/estimate"), idx, rr.Scalars.columns(scalars=value))
            self.stream.send_columns(self.path(L.sigma_entity(f"{panel}/estimate")), idx,
                                     rr.Scalars.columns(scalars=band))

    def set_plan(self, t: float, plan: plan_mod.Plan) -> None:
        """The mission and fence the vehicle holds, drawn from t on (only when they changed)."""
        if plan.same_as(self.plan):
            return
        self.plan = plan
        self.stream.set_time(L.TIMELINE, duration=float(t))
        plan_mod.log_plan(self.stream, plan, self.tag)
        if self.grid is not None:
            self.grid.cover(plan_mod.extent(np.empty((0, 2)), plan))

    def event(self, t: float, text: str, level: str = "INFO") -> None:
        self.stream.set_time(L.TIMELINE, duration=float(t))
        self.stream.log(L.EVENTS, rr.TextLog(text, level=level))


class _Grid:
    """The map's grid and scale, re-drawn larger whenever the flight or its plan leaves it."""

    def __init__(self, stream: rr.RecordingStream, half_span_m: float = 10.0) -> None:
        self.stream = stream
        self.half = half_span_m
        plan_mod.log_grid(stream, self.half)

    def cover(self, points) -> None:
        reach = float(np.max(np.abs(np.asarray(points, dtype=float)), initial=0.0))
        if np.isfinite(reach) and reach > self.half:
            while self.half < reach:
                self.half *= 2
            plan_mod.log_grid(self.stream, self.half)


class _FleetView:
    """Every vehicle of a large fleet as a labelled point with its trail, in 3D and on the map."""

    def __init__(self, stream: rr.RecordingStream, sysids: list[int], offsets_ne: np.ndarray) -> None:
        self.stream = stream
        self.labels = [str(s) for s in sysids]
        self.offset = np.column_stack([offsets_ne, np.zeros(len(sysids))])
        self.colors = [L.VEHICLE_COLORS[k % len(L.VEHICLE_COLORS)] for k in range(len(sysids))]
        self.trails = [_Trail(500) for _ in sysids]

    def send(self, t: float, positions: np.ndarray) -> None:
        """positions: (n ticks, vehicles, 3) NED of each vehicle over its own home."""
        pos = positions + self.offset
        for k, trail in enumerate(self.trails):
            trail.extend(pos[:, k])
        s = self.stream
        s.set_time(L.TIMELINE, duration=float(t))
        s.log(L.FLEET, rr.Points3D(pos[-1], colors=self.colors, labels=self.labels, radii=0.15))
        s.log(L.FLEET_TRAILS, rr.LineStrips3D([tr.points for tr in self.trails], colors=self.colors,
                                              radii=0.01))
        s.log(L.PLAN_FLEET, rr.Points2D(plan_mod.to_view(pos[-1, :, :2]), colors=self.colors,
                                        labels=self.labels, radii=-4.0, draw_order=7.0))


def result_rows(result: RunResult) -> np.ndarray:
    """A RunResult's arrays side by side, in viz row order (n, VIZ_WIDTH)."""
    return np.hstack(
        [result.state, result.commands, result.inputs, result.rotor_speeds, result.pid]
    ).astype(float)


def _or_nan(a: np.ndarray | None, n: int, m: int) -> np.ndarray:
    return a if a is not None else np.full((n, m), np.nan)  # a result made without it


def estimate_rows(result: RunResult) -> np.ndarray:
    """A RunResult's filter, in layout.estimate_rows order (n, ESTIMATE_WIDTH)."""
    n = len(result.t)
    return np.hstack([result.estimate, _or_nan(result.estimate_sigma, n, rec.EKF_N),
                      _or_nan(result.bias_estimate, n, 6), _or_nan(result.bias_true, n, 6)])


def write_recording(
    result: RunResult,
    path: str | os.PathLike,
    *,
    events: list[tuple[float, str]] | None = None,
    arm_length_m: float | None = None,
    omega_max: float | None = None,
    block_s: float = 0.1,
) -> Path:
    """Write an offline run to an .rrd file with the default blueprint; returns the path.

    events: (t, text) pairs for the text log (a start line and a non-ok status are always added).
    arm_length_m / omega_max: for drawing the airframe (default: Table 2's l, and Ω_max).
    block_s: how often (simulated s) the trail is extended, as it would be live.
    """
    path = Path(path)
    log_result(result, "save", path, events=events, arm_length_m=arm_length_m,
               omega_max=omega_max, block_s=block_s)
    return path


def log_result(
    result: RunResult,
    mode: str,
    target: str | os.PathLike | int | None,
    *,
    events: list[tuple[float, str]] | None = None,
    arm_length_m: float | None = None,
    omega_max: float | None = None,
    block_s: float = 0.1,
) -> str:
    """Log a whole run to a file ("save"), a viewer this starts ("spawn") or a running viewer
    ("connect"); returns where it went. Raises with a clear message if no viewer can be reached."""
    plant = Plant()
    stream = new_stream()
    where = open_stream(stream, mode, target, L.blueprint())
    try:
        log = _Logger(stream, arm_length_m or plant.arm_length_m, omega_max or plant.omega_max_rad_s)
        t = np.asarray(result.t, dtype=float)
        rows = result_rows(result)
        log.event(float(t[0]) if len(t) else 0.0,
                  f"scenario {result.name}: {result.integrator}, dt = {result.dt} s, "
                  f"airframe {result.airframe}")
        step = max(1, round(block_s / result.dt)) if result.dt > 0 else len(t)
        for k in range(0, len(t), step):
            log.send_block(t[k : k + step], rows[k : k + step])
        if result.estimate is not None:  # the filter's estimate beside the truth
            log.send_estimate(t, estimate_rows(result))
        for te, text in events or ():
            log.event(te, text)
        if result.status != "ok" and len(t):
            log.event(float(t[-1]), result.status, level="ERROR")
        stream.flush()
    finally:
        stream.disconnect()
    return where


def _has_display() -> bool:
    if sys.platform.startswith("linux"):
        return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))
    return True


def _reachable(host: str, port: int, timeout_s: float = 1.0) -> bool:
    try:
        with socket.create_connection((host, port), timeout=timeout_s):
            return True
    except OSError:
        return False


def _viewer_executable() -> str | None:
    found = shutil.which("rerun")
    if found:
        return found
    # The rerun-sdk wheel installs the viewer next to the interpreter, which may not be on PATH.
    beside = Path(sys.executable).with_name("rerun")
    return str(beside) if beside.exists() else None


def open_stream(stream: rr.RecordingStream, mode: str, target, default_blueprint) -> str:
    """Attach stream to a file ("save", target a path), a viewer it starts ("spawn", target a port),
    a running viewer ("connect", target a URL) or a served web viewer ("web", target a
    `quadsitl.viz.web.WebViewer`). Raises with a clear message when no viewer can be reached,
    before anything is queued for it. Returns where the data goes."""
    if mode == "web":
        if not target.running():
            raise ConnectionError("the web viewer's server has stopped")
        stream.connect_grpc(target.grpc_url, default_blueprint=default_blueprint)
        return target.url
    if mode == "save":
        path = Path(target)
        path.parent.mkdir(parents=True, exist_ok=True)
        stream.save(path, default_blueprint=default_blueprint)
        return str(path)
    if mode == "connect":
        url = str(target) if target else DEFAULT_URL
        parsed = urlparse(url.replace("rerun+", "", 1))
        host, port = parsed.hostname or "127.0.0.1", parsed.port or DEFAULT_PORT
        if not _reachable(host, port):
            raise ConnectionError(f"no rerun viewer is listening at {url}")
        stream.connect_grpc(url, default_blueprint=default_blueprint)
        return url
    if mode != "spawn":
        raise ValueError(f"rerun: mode {mode!r} is not one of save, spawn, connect")
    port = int(target) if target else DEFAULT_PORT
    if not _reachable("127.0.0.1", port):
        if not _has_display():
            raise RuntimeError(
                "cannot spawn a rerun viewer: no display (DISPLAY/WAYLAND_DISPLAY unset); "
                "use save PATH, or connect to a viewer running elsewhere"
            )
        exe = _viewer_executable()
        if exe is None:
            raise RuntimeError("cannot spawn a rerun viewer: the `rerun` executable is not found")
        rr.spawn(port=port, connect=False, executable_path=exe)
        if not _reachable("127.0.0.1", port, timeout_s=2.0):
            raise ConnectionError(f"the spawned rerun viewer is not listening on port {port}")
    stream.connect_grpc(f"rerun+http://127.0.0.1:{port}/proxy", default_blueprint=default_blueprint)
    return f"viewer on port {port}"


class RerunSink:
    """Live rerun logging from the simulator loop.

    mode "save": target is the .rrd path (always works, headless).
    mode "spawn": start a viewer (target: port, default 9876) and stream to it.
    mode "connect": stream to a running viewer (target: URL, default DEFAULT_URL).
    mode "web": stream to a served web viewer (target: a `quadsitl.viz.web.WebViewer`).

    every: log every k-th tick only (throttle). block: logged ticks per send; each send costs about
    3 ms per vehicle drawn, whatever its size, so block trades viewer latency (block·every·dt)
    against CPU.
    fallback_save: where to record if the viewer cannot be reached (None: just stop logging).
    vehicle: the Fleet index logged when on_tick is not given one.
    vehicles, sysids, offsets_ne: a fleet — its Fleet indices, their system ids and where each
    vehicle's home is (m north, east of the first's). Up to layout.MAX_DRAWN are drawn in full,
    each in its own colour; a larger fleet gets the fleet view and the first vehicle in full.
    plan_source: `plan_source(i)` returns the `plan.Plan` (mission, fence) Fleet vehicle i holds,
    over the run's home; asked once a send, drawn when it changed.
    """

    def __init__(
        self,
        mode: str = "save",
        target=None,
        *,
        every: int = 1,
        block: int = 20,
        app_id: str = APP_ID,
        recording_id: str | None = None,
        fallback_save: str | os.PathLike | None = None,
        messages: TextIO | None = None,
        vehicle: int = 0,
        vehicles: list[int] | None = None,
        sysids: list[int] | None = None,
        offsets_ne=None,
        plan_source=None,
    ) -> None:
        if mode not in ("save", "spawn", "connect", "web"):
            raise ValueError(f"rerun sink mode: {mode!r} is not one of save, spawn, connect, web")
        if mode == "save" and target is None:
            raise ValueError("rerun sink mode save: needs a file path")
        if int(every) < 1 or int(block) < 1:
            raise ValueError("rerun sink: every and block must be at least 1")
        self.mode = mode
        self.vehicle = int(vehicle)
        self.vehicles = list(vehicles) if vehicles else [self.vehicle]
        self.sysids = list(sysids) if sysids else [1 + i for i in self.vehicles]
        self.offsets_ne = (np.zeros((len(self.vehicles), 2)) if offsets_ne is None
                           else np.asarray(offsets_ne, dtype=float).reshape(-1, 2))
        self.fleet_view = len(self.vehicles) > L.MAX_DRAWN
        self.drawn = self.vehicles[:1] if self.fleet_view else self.vehicles
        self.plan_source = plan_source
        self.every = int(every)
        self.block = int(block)
        self.ok = False
        self.error: str | None = None
        self.ticks_seen = 0
        self.ticks_logged = 0
        self._messages = messages if messages is not None else sys.stderr
        self._logs: list[_Logger] = []
        self._fleet: _FleetView | None = None
        self._buf_t = np.empty(self.block)
        self._buf = np.empty((self.block, len(self.drawn), L.VIZ_WIDTH))
        self._pos = np.empty((self.block, len(self.vehicles), 3)) if self.fleet_view else None
        self._wind = np.empty((self.block, len(self.drawn), 3))
        # The filter of each drawn vehicle (layout.estimate_rows), and whether it ran at that tick.
        self._est = np.empty((self.block, len(self.drawn), L.ESTIMATE_WIDTH))
        self._sensed = np.zeros((self.block, len(self.drawn)), dtype=bool)
        self._n = 0
        self._pending_events: list[tuple[float, str, str]] = []
        self.stream = new_stream(app_id, recording_id)
        try:
            self._open(mode, target)
            self.ok = True
        except Exception as exc:  # noqa: BLE001 - any failure must leave the simulator running
            self._fail(str(exc))
            if fallback_save is not None:
                try:
                    self.stream = new_stream(app_id, recording_id)
                    self._open("save", fallback_save)
                    self.ok, self.mode = True, "save"
                    self._say(f"recording to {fallback_save} instead")
                except Exception as exc2:  # noqa: BLE001
                    self._fail(f"fallback save failed: {exc2}")

    def _open(self, mode: str, target) -> None:
        one = len(self.drawn) == 1 and not self.fleet_view
        track = L.VEHICLE if one or self.fleet_view else L.tagged(L.VEHICLE, self._tag(0))
        self.where = open_stream(self.stream, mode, target, L.blueprint(track=track))

    def _tag(self, k: int) -> str | None:
        return None if len(self.drawn) == 1 else L.vehicle_tag(self.sysids[k], len(self.drawn))

    def _say(self, text: str) -> None:
        try:
            print(f"quadsitl: rerun: {text}", file=self._messages, flush=True)
        except Exception:  # noqa: BLE001
            pass

    def _fail(self, why: str) -> None:
        self.ok = False
        self.error = why
        self._say(f"{why}; the simulator continues without rerun logging")

    def _start(self, arm_omega: list[tuple[float, float]]) -> None:
        """The loggers, once the first tick tells the airframes; then the events kept till now."""
        n = len(self.drawn)
        for k, (arm, omega_max) in enumerate(arm_omega):
            name = "" if n == 1 else f"[{self.sysids[k]}] "
            self._logs.append(_Logger(self.stream, arm, omega_max, self._tag(k),
                                      L.vehicle_color(k, n), name, tuple(self.offsets_ne[k]),
                                      grid=k == 0))
        if self.fleet_view:
            self._fleet = _FleetView(self.stream, self.sysids, self.offsets_ne)
        for te, text, level in self._pending_events:
            self._logs[0].event(te, text, level)
        self._pending_events.clear()

    # --- the simulator's side ----------------------------------------------------------------
    def on_tick(self, t: float, fleet, i: int | None = None) -> None:
        """Called after each physics tick with the simulated time t (s) and the Fleet; logs vehicle
        i (default: the sink's vehicles)."""
        if not self.ok:
            return
        self.ticks_seen += 1
        if (self.ticks_seen - 1) % self.every:
            return
        try:
            drawn = self.drawn if i is None else [i]
            if not self._logs:
                self._start([(fleet.ws[j, rec.K_ARM], fleet.ws[j, rec.K_OMEGA_MAX]) for j in drawn])
            self._buf_t[self._n] = t
            for k, j in enumerate(drawn):
                self._buf[self._n, k] = fleet.ws[j, L.FLEET_COLS]
                self._wind[self._n, k] = fleet.ws[j, rec.WIND_N : rec.WIND_D + 1]
                sensed = bool(fleet.aux.shape[1] and fleet.ws[j, rec.K_SENSORS])
                self._sensed[self._n, k] = sensed
                if sensed:
                    self._est[self._n, k] = L.estimate_rows(fleet, j)
            if self._pos is not None:
                self._pos[self._n] = fleet.ws[self.vehicles, 0:3]
            self._n += 1
            self.ticks_logged += 1
            if self._n == self.block:
                self._send()
        except Exception as exc:  # noqa: BLE001
            self._fail(f"logging failed: {exc!r}")

    def on_event(self, t: float, text: str, level: str = "INFO") -> None:
        """A text-log line (arming, mode change, rejected setpoint, failsafe…) at simulated time t."""
        if not self.ok:
            return
        try:
            if not self._logs:
                self._pending_events.append((t, text, level))
            else:
                self._logs[0].event(t, text, level)
        except Exception as exc:  # noqa: BLE001
            self._fail(f"logging failed: {exc!r}")

    def _send(self) -> None:
        n = self._n
        if n and self._logs:
            t = self._buf_t[:n].copy()
            for k, log in enumerate(self._logs):
                log.send_block(t, self._buf[:n, k].copy(), self._wind[:n, k].copy())
                sensed = self._sensed[:n, k]
                if sensed.any():
                    log.send_estimate(t[sensed], self._est[:n, k][sensed])
                if self.plan_source is not None:
                    plan = self.plan_source(self.drawn[k])
                    if plan is not None:
                        log.set_plan(float(t[-1]), plan)
            if self._fleet is not None:
                self._fleet.send(float(t[-1]), self._pos[:n].copy())
        self._n = 0

    def flush(self) -> None:
        if not self.ok:
            return
        try:
            self._send()
            self.stream.flush(timeout_sec=2.0)
        except Exception as exc:  # noqa: BLE001
            self._fail(f"flush failed: {exc!r}")

    def close(self) -> None:
        """Send what is buffered and close the file or connection (safe to call twice)."""
        if self.ok and not self._logs and self._pending_events:
            try:  # events but no tick: draw the default airframe so the events are not lost
                plant = Plant()
                self._start([(plant.arm_length_m, plant.omega_max_rad_s)] * len(self.drawn))
            except Exception as exc:  # noqa: BLE001
                self._fail(f"logging failed: {exc!r}")
        if self.ok:
            self.flush()
        try:
            self.stream.disconnect()
        except Exception:  # noqa: BLE001
            pass
        self.ok = False

    def __enter__(self) -> RerunSink:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


RERUN_OPTION_HELP = ("log to rerun: `spawn [PORT]` (a new viewer), `connect [URL]` (a running viewer, "
                     f"default {DEFAULT_URL}) or `save PATH` (an .rrd file)")


def add_rerun_option(parser, flag: str = "--rerun") -> None:
    """The `--rerun spawn|connect URL|save PATH` option, the same for sim, scenario and mission."""
    parser.add_argument(flag, nargs="+", metavar="ARG", default=None, help=RERUN_OPTION_HELP)


def parse_rerun_option(values: list[str] | None) -> tuple[str, str | None] | None:
    """`--rerun` values → (mode, target), None when the option is absent; ValueError if malformed."""
    if not values:
        return None
    mode, rest = values[0], values[1:]
    if mode not in ("spawn", "connect", "save") or len(rest) > 1:
        raise ValueError(f"--rerun: expected spawn [PORT], connect [URL] or save PATH, got "
                         f"{' '.join(values)!r}")
    if mode == "save" and not rest:
        raise ValueError("--rerun save: needs a file path")
    if mode == "spawn" and rest and not rest[0].isdigit():
        raise ValueError(f"--rerun spawn: {rest[0]!r} is not a port number")
    return mode, (rest[0] if rest else None)


def sink_from_option(values: list[str] | None, **kwargs) -> RerunSink | None:
    """A RerunSink for a `--rerun` option (None when absent). Never raises for an unreachable
    viewer: the sink reports it and stays quiet (see RerunSink)."""
    parsed = parse_rerun_option(values)
    if parsed is None:
        return None
    return RerunSink(parsed[0], parsed[1], **kwargs)
