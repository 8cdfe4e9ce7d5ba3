"""The whole simulator without I/O: a Fleet, its autopilots, and the MAVLink links they talk on.

`Simulator.receive(link, datagram, addr)` handles what arrived at the current simulated time;
`Simulator.step()` runs one fixed tick (mode logic, one kernel call for all vehicles, telemetry due);
each `Link.datagrams_to_send()` gives the bytes to put on its socket. Time is the tick counter, so a
wall-clock pacer (server.py), a virtual-clock runner or a test drive it the same way, and sinks with
`on_tick(t, fleet)` / `on_event(t, text)` (every STATUSTEXT and mode change, as "[sysid] text")
observe it without driving it.
"""

from __future__ import annotations

import math
import struct
import unicodedata
from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from quadsitl.core import record as rec
from quadsitl.core.fleet import Fleet
from quadsitl.core.params import Config, paper
from quadsitl.mavlink import dialects
from quadsitl.mavlink.protocol import Link, Received
from quadsitl.mavlink.signing import now_timestamp
from quadsitl.autopilot import calibration, commands, params_protocol, radio_pace, services
from quadsitl.autopilot.failsafe import NEVER
from quadsitl.autopilot.geofence import Geofence
from quadsitl.autopilot.health import Health
from quadsitl.autopilot.mission_exec import MissionExecutor
from quadsitl.autopilot.mission_protocol import Item, MissionProtocol
from quadsitl.autopilot.modes import PERSONALITIES, Activity
from quadsitl.autopilot.param_files import ParamStorage
from quadsitl.autopilot.params_protocol import ParamTable
from quadsitl.autopilot.rally import Rally
from quadsitl.autopilot.messages import Table
from quadsitl.autopilot.telemetry import Home, StreamGroup, Telemetry, default_rates
from quadsitl.autopilot.telemetry_batch import Streamer
from quadsitl.autopilot.vehicle import Vehicle

M = mavlink
COMPID = M.MAV_COMP_ID_AUTOPILOT1
VEHICLE_SPACING_M = 2.0  # with --count N, vehicle i starts i·2 m east of the first
MANY_VEHICLES = 16  # from this many on, a tick looks at the resting vehicles all at once (_update_many)
_ORBIT, _MISSION = Activity.ORBIT, Activity.MISSION  # (module names: an Enum class's member costs ≈ 0.1 µs)
# STATUSTEXT is ASCII on the wire: ground stations (MAVProxy among them) garble anything else.
_ASCII = str.maketrans({"≥": ">=", "≤": "<=", "·": "*", "°": " deg", "²": "^2", "³": "^3", "±": "+/-",
                        "−": "-", "→": "->", "×": "x", "…": "...", "–": "-", "—": "-"})


def ascii_text(text: str) -> str:
    """text in plain ASCII: the units and relations the simulator writes spelled out (≥ → >=,
    · → *, ° → " deg", ² → ^2, …), accents dropped (é → e), anything else '?'."""
    text = unicodedata.normalize("NFKD", text.translate(_ASCII))
    return "".join(ch for ch in text if not unicodedata.combining(ch)).encode("ascii", "replace").decode()


def warm_up() -> None:
    """Compile (or load from the on-disk cache) everything compiled a tick runs — the physics and the
    telemetry paths — before a clock starts."""
    from quadsitl.core import kernel
    from quadsitl.autopilot import telemetry_batch

    kernel.warm_up()
    telemetry_batch.warm_up()


@dataclass(frozen=True)
class SimOptions:
    personality: str = "px4"
    config: Config = field(default_factory=paper)
    count: int = 1
    rate_hz: float = 100.0
    start_altitude_m: float = 0.0
    home: Home = field(default_factory=Home)
    sysid: int = 1  # of the first vehicle; vehicle i is sysid + i
    epoch_s: float = 0.0  # Unix time of simulated t = 0 (SYSTEM_TIME, .tlog stamps)
    integrator: str = "euler"
    messages: Table | None = None  # the definitions of the record's messages (None: telemetry.MESSAGES)
    storage: ParamStorage | None = None  # one vehicle's parameter storage (--eeprom); None: in memory


@dataclass
class Counters:
    ticks: int = 0
    dropped: Counter = field(default_factory=Counter)  # by name: asking for what is not implemented
    unhandled: Counter = field(default_factory=Counter)  # by name: types in no list (services.ignored)
    handler_errors: int = 0  # messages whose handling raised (reported, never fatal)
    telemetry_errors: int = 0  # messages that could not be encoded (e.g. a value beyond float32)
    wrong_target: int = 0  # messages addressed to a system or component that is not ours
    commands_rejected: int = 0  # COMMAND_ACKs other than ACCEPTED / IN_PROGRESS
    params_rejected: int = 0  # PARAM_SETs refused
    mission_rejected: int = 0  # mission-protocol messages answered with an error


@dataclass(eq=False)
class Onboard:
    """Everything the simulator holds for one vehicle. A reboot renews what it restarts (the
    autopilot, its telemetry, parameter table and calibration) and keeps what outlives it: the
    parameter storage and the mission, fence and rally lists, as both autopilots keep them."""

    storage: ParamStorage
    mission_list: MissionProtocol
    vehicle: Vehicle = None  # type: ignore[assignment]  (set by Simulator._start_vehicle)
    telemetry: Telemetry = None  # type: ignore[assignment]
    params: ParamTable = None  # type: ignore[assignment]
    calibration: Any = None
    mission_peer: tuple[int, Any] | None = None  # (link, address) of the last mission client
    reported: tuple = ()  # (mode, armed) as last announced in a heartbeat
    status: int = rec.STATUS_OK  # the physics' status as last announced


class Simulator:
    def __init__(self, opts: SimOptions, links: list[Link]) -> None:
        if opts.personality not in PERSONALITIES:
            raise ValueError(f"unknown personality {opts.personality!r}")
        if not (opts.count >= 1 and opts.sysid + opts.count - 1 <= 254):
            raise ValueError(f"system ids {opts.sysid}..{opts.sysid + opts.count - 1} must stay within 1..254 "
                             "(--instance N gives system id 1 + N; --count adds one per vehicle)")
        self.opts = opts
        self.personality = PERSONALITIES[opts.personality]
        # Vehicle.on_change counts here: a look at one number instead of every vehicle's mode.
        self._vehicle_changes = 0
        self._changes_seen = (-1, -1)  # (by _announce_changes, by _news_from)
        self._newsworthy: list[Onboard] = []  # vehicles in a mission or orbiting (_news_from)
        self._news_everyone = True  # the next look for news goes through every vehicle
        self._mission_clients: list[Onboard] = []  # those that ever had a mission client
        # The vehicles' rests (Vehicle.update): (until, low thrust) per vehicle, so that a tick of
        # many vehicles skips the resting ones at a glance (step); their vertical speed at the last
        # tick, and which of them rested then.
        self._rest_board = np.tile([-math.inf, math.inf], (opts.count, 1))
        self._rested = np.zeros(opts.count, dtype=bool)
        self._rested_vz = np.zeros(opts.count)
        self._configs_seen = -1
        self.links = links
        for link in links:  # each personality speaks its autopilot's dialect (mavlink/dialects.py)
            link.use_dialect(dialects.of(opts.personality))
            if link.signing is not None:  # the signing clock starts at the run's epoch, not the wall's
                link.signing.timestamp = max(link.signing.timestamp, now_timestamp(opts.epoch_s))
        self.dt = 1.0 / opts.rate_hz
        self._dt_us = round(1e6 / opts.rate_hz)
        self._ticks_per_s = max(1, round(opts.rate_hz))
        if opts.storage is not None and opts.count != 1:
            raise ValueError("a parameter storage file holds one vehicle's parameters: use it with one vehicle")
        self.defaults = opts.config.for_personality(self.personality.name)
        self.fleet = Fleet(self.defaults, n=opts.count, dt=self.dt, integrator=opts.integrator)
        self.sinks: list[Any] = []
        self.command_hooks: dict[int, Any] = {}  # command id → f(link, msg) → MAV_RESULT (a driver's own)
        self.param_hooks: list[Any] = []  # f(vehicle, parameter) after a PARAM_SET took (a driver's own)
        self.counters = Counters()
        self.client_time_s = -1.0  # latest simulated time a lockstep client has acknowledged
        self.events: list[tuple[float, int, str]] = []
        self._text_id = 0
        self.onboard: list[Onboard] = []  # per vehicle, everything the simulator holds for it
        self.health = Health(links, self.counters, self.onboard, self.dt, self.event)
        for i in range(opts.count):
            sysid = opts.sysid + i
            self.onboard.append(Onboard(
                opts.storage or ParamStorage(self.personality.name, sysid=sysid),
                MissionProtocol(opts.personality, sysid, self._home_item(i),
                                lambda mtype, i=i: self.onboard[i].vehicle.mission.mission_changed(mtype))))
            self._start_vehicle(i)
        self.stream_groups = [self._stream_group() for _ in links]
        self.streams = [g.streams for g in self.stream_groups]  # [link][vehicle]
        self._streamer = Streamer(links, self.stream_groups, self.onboard, self.fleet, self.counters)
        self._handlers = {
            "COMMAND_LONG": self._on_command, "COMMAND_INT": self._on_command,
            "SET_MODE": self._on_set_mode,
            "SET_ATTITUDE_TARGET": lambda li, rx, v: v.on_attitude_target(rx.msg, self.t),
            "SET_POSITION_TARGET_LOCAL_NED": lambda li, rx, v: v.on_position_target(rx.msg, self.t),
            "SET_POSITION_TARGET_GLOBAL_INT": lambda li, rx, v: v.on_global_position_target(
                rx.msg, self.t, self.onboard[v.i].telemetry.to_ned),
            "PARAM_REQUEST_LIST": self._on_param_list, "PARAM_REQUEST_READ": self._on_param_read,
            "PARAM_SET": self._on_param_set,
            "FILE_TRANSFER_PROTOCOL": lambda li, rx, v: self._reply(li, rx, v, services.ftp_reply(rx.msg)),
            **{kind: self._on_mission for kind in (
                "MISSION_REQUEST_LIST", "MISSION_CLEAR_ALL", "MISSION_COUNT", "MISSION_REQUEST",
                "MISSION_REQUEST_INT", "MISSION_ACK", "MISSION_WRITE_PARTIAL_LIST")},
            "MISSION_ITEM": self._on_mission_item, "MISSION_ITEM_INT": self._on_mission_item,
            "MISSION_SET_CURRENT": self._on_mission_set_current,
            "SETUP_SIGNING": self._on_setup_signing,
            "MANUAL_CONTROL": self._on_manual_control,
            "RC_CHANNELS_OVERRIDE": lambda li, rx, v: v.manual.on_rc_override(rx.msg, self.t),
            "LOG_REQUEST_LIST": lambda li, rx, v: self._reply(li, rx, v, services.log_entry_reply(rx.msg)),
        }
        if self.personality.name == "ardupilot":  # ArduCopter's accel calibration reads a GCS's ACKs
            self._handlers["COMMAND_ACK"] = lambda li, rx, v: self.onboard[v.i].calibration.on_command_ack(
                rx.msg, self.t)
        self._seen = None  # the status…armed columns when last compared
        self._flags = (None, None)  # (the fleet's record, its status…armed columns)
        self._consumed, self._not_implemented = services.ignored(opts.personality)

    def _stream_group(self) -> StreamGroup:
        """A link's stream timers at their defaults, paced as the personality paces a link."""
        return StreamGroup(len(self.onboard), radio_pace.for_personality(self.personality.name),
                           default_rates(self.personality.name))

    # --- links that come and go (a tcpin's clients, runner.open_link) ------------------------
    def add_link(self, link: Link) -> int:
        """One more link, with default streams; its index."""
        link.use_dialect(dialects.of(self.opts.personality))
        if link.signing is not None:
            link.signing.timestamp = max(link.signing.timestamp, now_timestamp(self.opts.epoch_s))
        self.links.append(link)
        self.stream_groups.append(self._stream_group())
        self.streams.append(self.stream_groups[-1].streams)
        return len(self.links) - 1

    def restart_link(self, li: int) -> None:
        """Link li as new for its next client: its protocol state (Link.restart), default stream
        rates and pace, and no mission transfer going to it."""
        self.links[li].restart()
        self.stream_groups[li] = self._stream_group()
        self.streams[li] = self.stream_groups[li].streams
        self._streamer.forget(li)
        for ob in self.onboard:
            if ob.mission_peer is not None and ob.mission_peer[0] == li:
                ob.mission_peer = None

    def _start_vehicle(self, i: int) -> None:
        """Vehicle i in its start condition (landed and disarmed, or hovering at --start-altitude),
        with its defaults and the parameters stored over them."""
        opts, ob = self.opts, self.onboard[i]
        self.fleet.set_config(i, ob.storage.apply(self.defaults))
        self.fleet.reset(i, [0, 0, -opts.start_altitude_m] + [0] * 9, armed=opts.start_altitude_m > 0)
        v = ob.vehicle = Vehicle(self.fleet, i, opts.sysid + i, self.personality, self._emitter(i))
        v.on_change = self._vehicle_changed
        v.attach_rest_board(self._rest_board, i)
        self._vehicle_changed()
        v.tell_air()  # a wind its parameters set that cannot move it: say so
        tel = ob.telemetry = Telemetry(v, opts.home.offset(0.0, VEHICLE_SPACING_M * i), opts.epoch_s,
                                       opts.messages)
        tel.errors = self.health.sys_status_fields
        ob.params = ParamTable(v, ob.storage, self.defaults)
        ob.calibration = calibration.for_personality(
            self.personality.name, lambda sev, text, console: self.event(sev, text, i, console),
            lambda li, msg: self._send_safely(self.links[li], lambda: msg, v.sysid))
        v.mission = MissionExecutor(v, ob.mission_list, tel.to_ned)
        v.geofence = Geofence(v, ob.mission_list, tel.to_ned)
        v.rally = Rally(v, ob.mission_list, tel.to_ned)
        if not ob.reported:  # at start; after a reboot, what changed from the announced is announced
            ob.reported = (v.mode, v.armed)

    def reboot(self, i: int) -> None:
        """MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN: back to the start condition, with the stored
        parameters (every change over MAVLink is stored at once, so they are kept, as in both
        autopilots); simulated time goes on."""
        self._start_vehicle(i)
        self.event(M.MAV_SEVERITY_NOTICE, "Rebooted: back to the start condition", i)

    # --- per-vehicle views (read-only; the one copy is `onboard`) -----------------------------
    @property
    def vehicles(self) -> list[Vehicle]:
        return [ob.vehicle for ob in self.onboard]

    @property
    def telemetry(self) -> list[Telemetry]:
        return [ob.telemetry for ob in self.onboard]

    @property
    def params(self) -> list[ParamTable]:
        return [ob.params for ob in self.onboard]

    @property
    def attitude_sent_t(self) -> float:
        """Time of the latest ATTITUDE sent (what a lockstep client waits on)."""
        return self._streamer.attitude_sent_t

    # --- time ------------------------------------------------------------------------------
    @property
    def t(self) -> float:
        """Simulated seconds since start (exact multiples of dt)."""
        return self.counters.ticks * self.dt

    @property
    def now_us(self) -> int:
        return self.counters.ticks * self._dt_us

    # --- events ----------------------------------------------------------------------------
    def _emitter(self, i: int):
        def emit(severity: int, text: str) -> None:
            self.event(severity, text, i)
        return emit

    def event(self, severity: int, text: str, vehicle: int = 0, console: bool = True) -> None:
        """STATUSTEXT to every peer of every link, and (unless console is False: a calibration's
        progress lines) to the sinks' on_event."""
        t = self.t
        sysid = self.opts.sysid + vehicle
        self.events.append((t, sysid, text))
        del self.events[:-200]
        for msg in self._statustext(severity, text):
            for link in self.links:
                link.send(msg, sysid, t, compid=COMPID)
        if console:
            self._tell_sinks(sysid, text)

    def _tell_sinks(self, sysid: int, text: str) -> None:
        """An event line, "[sysid] text", for the sinks' on_event (a console, a rerun log)."""
        for s in self.sinks:
            if hasattr(s, "on_event"):
                s.on_event(self.t, f"[{sysid}] {text}")

    def _statustext(self, severity: int, text: str) -> list:
        """STATUSTEXT, in 50-byte chunks sharing an id when longer (MAVLink 2 chunking; a chunk
        shorter than 50 bytes ends the text, so a text of exactly 50·k bytes gets an empty tail).
        The one place a STATUSTEXT is made, so nothing but ASCII reaches the wire."""
        data = ascii_text(text).encode("ascii")
        if len(data) <= 50:
            return [M.MAVLink_statustext_message(severity, data)]
        self._text_id = self._text_id % 65535 + 1
        chunks = [data[i : i + 50] for i in range(0, len(data), 50)]
        if len(chunks[-1]) == 50:
            chunks.append(b"")
        return [M.MAVLink_statustext_message(severity, c, self._text_id, k) for k, c in enumerate(chunks)]

    # --- the tick --------------------------------------------------------------------------
    def step(self) -> None:
        """One tick: mode logic at t, one kernel call for every vehicle, then telemetry at t + dt."""
        counters, dt = self.counters, self.dt
        t = counters.ticks * dt
        onboard = self.onboard
        if len(onboard) < MANY_VEHICLES:
            for ob in onboard:
                ob.vehicle.update(t, dt)
                ob.calibration.update(t)
        else:
            self._update_many(t, dt)
        self._mission_tick(t)
        self.fleet.step(1)
        ticks = counters.ticks = counters.ticks + 1
        self._announce_changes()
        self._streamer.stream(ticks * dt, ticks * self._dt_us)  # (self.t and self.now_us)
        self.health.on_tick()
        for s in self.sinks:
            if hasattr(s, "on_tick"):
                s.on_tick(self.t, self.fleet)

    def _send_safely(self, link: Link, build, sysid: int, to=None) -> None:
        """Build and queue one message; a value MAVLink cannot carry (a diverged state beyond
        float32) costs that message, counted, never the simulator."""
        try:
            link.send(build(), sysid, self.t, to=to, compid=COMPID)
        except (OverflowError, struct.error, ValueError):
            self.counters.telemetry_errors += 1

    def _announce_changes(self) -> None:
        """An extra HEARTBEAT as soon as a vehicle's mode or arming changes (clients read both only
        from heartbeats); the 1 Hz stream carries on unchanged."""
        # Most ticks nothing changed: one look at the status, landed and armed columns and the modes.
        ws = self.fleet.ws
        if self._flags[0] is not ws:  # a view of the columns, made again only for a new record
            self._flags = (ws, ws[:, rec.S_STATUS : rec.S_ARMED + 1])
        seen = self._flags[1].tobytes()
        if seen == self._seen and self._changes_seen[0] == self._vehicle_changes:
            return
        self._seen, self._changes_seen = seen, (self._vehicle_changes, self._changes_seen[1])
        for i, ob in enumerate(self.onboard):
            v = ob.vehicle
            status = self.fleet.status(i)
            if status != ob.status:
                ob.status = status
                self.event(M.MAV_SEVERITY_CRITICAL, "Vehicle " + rec.STATUS_TEXT[status], i)
            now = (v.mode, v.armed)
            if now != ob.reported:
                if v.mode != ob.reported[0]:  # no STATUSTEXT: clients read modes from heartbeats
                    self._tell_sinks(v.sysid, f"Mode: {v.mode.name}")
                ob.reported = now
                for link in self.links:
                    self._send_safely(link, lambda: ob.telemetry.heartbeat(self.t), v.sysid)

    def _update_many(self, t: float, dt: float) -> None:
        """Every vehicle's mode logic, the resting ones skipped at a glance: what Vehicle.update
        checks to rest, its rest's deadline and the physics (armed, in the air, thrust above the
        low level), looked at for all vehicles at once; the rest of what it checks (mode, activity,
        leg, configuration) wakes a vehicle when it changes (Vehicle.wake, Fleet.config_changes)."""
        fleet, board, onboard = self.fleet, self._rest_board, self.onboard
        if fleet.config_changes != self._configs_seen:
            self._configs_seen = fleet.config_changes
            board[:, 0] = -math.inf
        ws = fleet.ws
        resting = (board[:, 0] > t) & (ws[:, rec.U_T] > board[:, 1]) & (ws[:, rec.S_LANDED] == 0.0) \
            & (ws[:, rec.S_ARMED] != 0.0)
        rested, vz = self._rested, self._rested_vz
        for i in np.flatnonzero(~resting).tolist():
            v = onboard[i].vehicle
            if rested[i]:
                v.rested(vz[i])
            v.update(t, dt)
        self._rested = resting
        np.copyto(vz, ws[:, rec.VZ])
        for ob in onboard:
            ob.calibration.update(t)

    def _vehicle_changed(self) -> None:
        self._vehicle_changes += 1

    def wake(self) -> None:
        """A driver changed something between ticks (an event of its own): every vehicle's next
        tick runs whole (Vehicle.wake), and every vehicle is looked at for news."""
        self._news_everyone = True
        for ob in self.onboard:
            ob.vehicle.wake()

    def announce(self) -> None:
        """A heartbeat from every vehicle at once (start-up: the vehicle speaks first)."""
        for link in self.links:
            for ob in self.onboard:
                link.send(ob.telemetry.heartbeat(self.t), ob.vehicle.sysid, self.t, compid=COMPID)

    # --- receiving -------------------------------------------------------------------------
    def receive(self, link_index: int, datagram: bytes, addr) -> None:
        link = self.links[link_index]
        for rx in link.receive(datagram, addr, self.t):
            self.dispatch(link_index, rx)

    def _targets(self, msg) -> list[Vehicle]:
        ts = getattr(msg, "target_system", 0)
        tc = getattr(msg, "target_component", 0)
        if tc not in (0, COMPID):
            return []
        return [ob.vehicle for ob in self.onboard if ts in (0, ob.vehicle.sysid)]

    def dispatch(self, li: int, rx: Received) -> None:
        msg = rx.msg
        kind = dialects.name(msg)
        if kind is None:  # an id outside the dialect: counted by the link (rx_unknown), not acted on
            return
        for ob in self.onboard:  # what keeps the GCS link alive (failsafe.py)
            failsafe = ob.vehicle.failsafe
            never = failsafe.gcs_t == NEVER
            failsafe.heard(msg, self.t)
            if never and failsafe.gcs_t != NEVER:
                ob.vehicle.wake()  # its link failsafe has a deadline now (a later one only delays a rest)
        if kind == "PING":
            self._reply_any(li, rx, services.ping_reply(msg))
            return
        if kind == "RADIO_STATUS":  # the link's radio, not any one vehicle: no target
            self.radio_status(li, msg.txbuf)
            return
        if kind == "TIMESYNC":
            if msg.tc1 == 0:
                # A request whose ts1 is *our* clock means "acted on everything up to ts1": what a
                # lockstep client (the mission runner) sends; see Server(lockstep=True).
                self.client_time_s = max(self.client_time_s, msg.ts1 / 1e9)
            self._reply_any(li, rx, services.timesync_reply(msg, self.now_us * 1000))
            return
        handler = self._handlers.get(kind)
        if handler is None:
            if kind in self._not_implemented:
                self.counters.dropped[kind] += 1
            elif kind not in self._consumed:
                self.counters.unhandled[kind] += 1
            return
        targets = self._targets(msg)
        if not targets:
            self.counters.wrong_target += 1
        for v in targets:
            v.wake()  # whatever the message does, the vehicle's next tick runs whole
            try:
                handler(li, rx, v)
            except Exception as exc:  # a peer's message must never stop the simulator
                self.counters.handler_errors += 1
                self.event(M.MAV_SEVERITY_ERROR, f"{kind} not handled: {type(exc).__name__}", v.i)
        if kind.startswith(("MISSION", "COMMAND", "SET_MODE")):  # what can change a mission's state
            self._send_mission_news()
        self._announce_changes()

    def radio_status(self, li: int, txbuf: int) -> None:
        """A RADIO_STATUS from link li's radio (a client's, or the impaired link's own radio,
        autopilot/impair.py): the personality's flow control paces that link's streams
        (radio_pace.py)."""
        group = self.stream_groups[li]
        if group.pace.heard(txbuf):
            group.repaced()

    def _reply(self, li: int, rx: Received, v: Vehicle, msg) -> None:
        if msg is not None:
            self._send_safely(self.links[li], lambda: msg, v.sysid, to=rx.addr)

    def _reply_any(self, li: int, rx: Received, msg) -> None:
        if msg is not None:
            for v in self._targets(rx.msg) or [self.onboard[0].vehicle]:
                self._reply(li, rx, v, msg)

    # --- handlers --------------------------------------------------------------------------
    def _on_command(self, li: int, rx: Received, v: Vehicle) -> None:
        msg = rx.msg
        ctx = self._context(li, v, frame=msg.frame if msg.get_type() == "COMMAND_INT" else None)
        hook = self.command_hooks.get(msg.command)  # a driver's own command (autopilot/runner.py)
        result = hook(li, msg) if hook is not None else commands.execute(ctx, msg)
        if result not in (M.MAV_RESULT_ACCEPTED, M.MAV_RESULT_IN_PROGRESS):
            self.counters.commands_rejected += 1
        self._reply(li, rx, v, M.MAVLink_command_ack_message(
            msg.command, result, 0, 0, msg.get_srcSystem(), msg.get_srcComponent()))
        for follow in ctx.followups:
            self._reply(li, rx, v, follow)
        if ctx.reboot_requested:
            self.reboot(v.i)

    def _context(self, li: int, v: Vehicle, frame: int | None = None) -> commands.CommandContext:
        ob = self.onboard[v.i]
        return commands.CommandContext(v, ob.telemetry, self.streams[li][v.i], self.t, self.now_us,
                                       frame=frame, params=ob.params, calibration=ob.calibration, link=li)

    def _on_mission_item(self, li: int, rx: Received, v: Vehicle) -> None:
        """MISSION_ITEM(_INT): an item of an upload, or (ArduCopter, current = 2 or 3, whatever the
        protocol's state, as GCS_MAVLINK::handle_mission_item) a guided goto (commands.mission_item)."""
        if not (self.personality.name == "ardupilot" and rx.msg.current in (2, 3)):
            self._on_mission(li, rx, v)
            return
        result = commands.mission_item(self._context(li, v), rx.msg)
        if result != M.MAV_MISSION_ACCEPTED:
            self.counters.commands_rejected += 1
        self._reply(li, rx, v, services.mission_ack(rx.msg, result))

    def _on_mission(self, li: int, rx: Received, v: Vehicle) -> None:
        """The mission protocol (mission_protocol.py); its STATUSTEXTs go out as events."""
        ob = self.onboard[v.i]
        ob.mission_peer = (li, rx.addr)
        if ob not in self._mission_clients:
            self._mission_clients.append(ob)
        protocol = ob.mission_list
        before = protocol.rejected
        self._mission_replies(v, li, rx.addr, protocol.handle(rx.msg, self.t))
        self.counters.mission_rejected += protocol.rejected - before

    def _on_mission_set_current(self, li: int, rx: Received, v: Vehicle) -> None:
        """MISSION_SET_CURRENT (no ACK: the answer is a MISSION_CURRENT, which MAVSDK waits for)."""
        v.mission.set_current(rx.msg.seq)
        v.mission.outbox.append(v.mission.current_message())

    def _mission_replies(self, v: Vehicle, li: int, addr, replies) -> None:
        for r in replies:
            if r.text is not None:
                self.event(*r.text, v.i)
            else:
                self._send_safely(self.links[li], lambda m=r.msg: m, v.sysid, to=addr)

    def _mission_tick(self, t: float) -> None:
        """The mission protocols' re-requests and timeouts, to each vehicle's mission client, and
        MISSION_CURRENT once a second of simulated time (MavlinkMissionManager's 1 Hz)."""
        for ob in self._mission_clients:
            peer = ob.mission_peer
            if peer is not None:
                self._mission_replies(ob.vehicle, *peer, ob.mission_list.tick(t))
                self._news_everyone = True  # (a transfer that ends may change what the executor says)
        if self.counters.ticks % self._ticks_per_s == 0:
            for ob in self.onboard:
                ob.vehicle.mission.outbox.append(ob.vehicle.mission.current_message())
            self._news_everyone = True
        self._send_mission_news(self._news_from())

    def _news_from(self) -> list[Onboard]:
        """The vehicles that can have news this tick. A mission executor posts while its vehicle
        flies the mission (or when a message or an event acts on it: those look at every vehicle,
        as does the 1 Hz MISSION_CURRENT), an orbit reports while orbiting, ArduPilot's fence
        whenever it is enabled; a mission transfer may store a list: its vehicle is looked at."""
        changed = self._changes_seen[1] != self._vehicle_changes  # a mode or an activity changed
        if not (self._news_everyone or changed or self.personality.name == "ardupilot"):
            return self._newsworthy
        self._news_everyone = False  # (ardupilot: FENCE_STATUS may come from any vehicle)
        if changed:  # who flies what; a vehicle that just left a mission may have said so: all of them
            self._changes_seen = (self._changes_seen[0], self._vehicle_changes)
            self._newsworthy = [ob for ob in self.onboard if ob.vehicle.activity in (_MISSION, _ORBIT)]
        return self.onboard

    def _send_mission_news(self, onboard: Sequence[Onboard] | None = None) -> None:
        """MISSION_CURRENT and MISSION_ITEM_REACHED from the mission executors, ORBIT_EXECUTION_STATUS
        from an orbit and FENCE_STATUS from the geofence, to every link, from the vehicles given
        (all by default)."""
        fences = self.personality.name == "ardupilot"  # (PX4 has no FENCE_STATUS stream)
        for ob in self.onboard if onboard is None else onboard:
            v = ob.vehicle
            news = v.mission.outbox
            if news:
                v.mission.outbox = []
            if v.activity is _ORBIT:  # ORBIT_EXECUTION_STATUS while orbiting
                status = v.orbit.status_message(self.t, ob.telemetry)
                if status is not None:
                    news = [*news, status]
            if fences and v.geofence is not None:  # FENCE_STATUS while a fence is enabled
                fence = v.geofence.status_message(self.t)
                if fence is not None:
                    news = [*news, fence]
            for msg in news:
                for link in self.links:
                    self._send_safely(link, lambda m=msg: m, v.sysid)

    def _home_item(self, i: int):
        """ArduPilot's mission item 0: the current home (AMSL)."""
        def item() -> Item:
            h = self.onboard[i].telemetry.home
            return Item(0, M.MAV_FRAME_GLOBAL, M.MAV_CMD_NAV_WAYPOINT, 0, 1, 0.0, 0.0, 0.0, 0.0,
                        round(h.lat_deg * 1e7), round(h.lon_deg * 1e7), h.alt_m, M.MAV_MISSION_TYPE_MISSION)
        return item

    def _on_set_mode(self, li: int, rx: Received, v: Vehicle) -> None:
        msg = rx.msg
        mode = v.p.by_custom_mode(msg.custom_mode) if msg.base_mode & M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED else None
        if mode is None:
            self.event(M.MAV_SEVERITY_WARNING, f"SET_MODE: unknown mode {msg.custom_mode}", v.i)
            return
        v.set_mode(mode, self.t)

    def _on_param_list(self, li: int, rx: Received, v: Vehicle) -> None:
        table = self.onboard[v.i].params
        for name in table.names:
            self._reply(li, rx, v, table.value_message(name))

    def _on_param_read(self, li: int, rx: Received, v: Vehicle) -> None:
        table = self.onboard[v.i].params
        name = table.lookup(rx.msg.param_id, rx.msg.param_index)
        if name is not None:  # unknown names (e.g. QGC's _HASH_CHECK) get no answer, as PX4
            self._reply(li, rx, v, table.value_message(name))

    def _on_param_set(self, li: int, rx: Received, v: Vehicle) -> None:
        table = self.onboard[v.i].params
        msg = rx.msg
        name, error = table.set(msg.param_id, msg.param_value, msg.param_type, self.t)
        if name is None:  # a name the vehicle does not have: the autopilot's own answer
            reply = params_protocol.unknown_name_reply(v.p, msg.param_id)
            if reply is not None:
                self.counters.params_rejected += 1
                if reply:
                    self.event(M.MAV_SEVERITY_INFO, reply, v.i)
        elif error:
            self.counters.params_rejected += 1
            self.event(M.MAV_SEVERITY_WARNING, f"Param refused: {error}", v.i)
        else:
            for hook in self.param_hooks:
                hook(v, table.by_name[name].spec.name)
        if name is not None:  # echo the value now in force: the ack for every client
            pv = table.value_message(name)
            for link in self.links:  # PX4 broadcasts a changed value so every GCS stays in step
                link.send(pv, v.sysid, self.t, compid=COMPID)

    def _on_manual_control(self, li: int, rx: Received, v: Vehicle) -> None:
        """MANUAL_CONTROL names its vehicle in `target` (no target_system field)."""
        if rx.msg.target in (0, v.sysid):
            v.manual.on_manual_control(rx.msg, self.t)

    def _on_setup_signing(self, li: int, rx: Received, v: Vehicle) -> None:
        """Refused: the key comes only from --signing-key (a key sent over the link would travel
        in clear, and anyone could turn signing off with an all-zero key)."""
        self.event(M.MAV_SEVERITY_WARNING, "SETUP_SIGNING refused: the key is set with --signing-key", v.i)

    # --- introspection ---------------------------------------------------------------------
    def status_line(self) -> str:
        v = self.onboard[0].vehicle
        w = v.row
        return (f"t={self.t:8.2f} s  {v.mode.name:<12} {'ARMED' if v.armed else 'disarmed':<8} "
                f"z={w[rec.Z]:7.2f} m  roll={math.degrees(w[rec.PHI]):6.1f}° "
                f"pitch={math.degrees(w[rec.THETA]):6.1f}°")


__all__ = ["Simulator", "SimOptions", "Counters", "Onboard"]
