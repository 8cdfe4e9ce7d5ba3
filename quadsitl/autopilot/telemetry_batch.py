"""The telemetry streams of a tick: which messages are due stays per link and per vehicle (`Streams`);
what goes on the wire is framed for many vehicles at once by the compiled framer that
`autopilot/messages.py` generates from the message definitions.

Per link and tick there is one framer call for the vehicles still on the link's shared timers
(`StreamGroup`) and one for each vehicle with rates of its own. A call's frames are computed once per
tick for every link whose sequence numbers for those vehicles are the same (the GCS and API links,
normally), and a link that signs signs those same frames (`Link.send_frames`). The messages the
compiled framer does not compute are packed in Python from their fields once per tick and vehicle,
and framed by it; a vehicle it hands back (a value it cannot vouch for) is framed from the scalar
encoders here, which raise or pack exactly as pymavlink does.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from quadsitl.mavlink.batchpack import Frames
from quadsitl.mavlink.fastpack import ERRORS, frame, layout, payload_of
from quadsitl.autopilot.messages import PAYLOAD_MAX

if TYPE_CHECKING:
    from quadsitl.autopilot.simulator import Counters, Onboard
    from quadsitl.autopilot.telemetry import StreamGroup
    from quadsitl.core.fleet import Fleet
    from quadsitl.mavlink.protocol import Link

M = mavlink
COMPID = M.MAV_COMP_ID_AUTOPILOT1
ATTITUDE = M.MAVLINK_MSG_ID_ATTITUDE


def payload(tel, msg_id: int, t: float) -> bytes:
    """The untrimmed payload of msg_id for this vehicle at t, as pymavlink packs it; raises what
    pymavlink raises for a value MAVLink cannot carry (ERRORS)."""
    fields = tel.fields.get(msg_id)
    if fields is not None:
        return layout(mavlink.mavlink_map[msg_id]).pack_fields(fields(t))
    return payload_of(tel.build(msg_id, t)).ljust(mavlink.mavlink_map[msg_id].unpacker.size, b"\0")


class _Due:
    """What the framer needs of one list of due messages: ids, crc_extras and which are packed in
    Python (one array: the fewer arrays a compiled call takes, the less it costs)."""

    __slots__ = ("n", "msgs", "python", "width", "reads_constants")

    def __init__(self, due: tuple[int, ...], enc, compiled: frozenset[int]) -> None:
        """compiled: the messages the framer computes (Telemetry.compiled)."""
        self.n = len(due)
        self.msgs = np.array([due, [mavlink.mavlink_map[m].crc_extra for m in due],
                              [m not in compiled for m in due]], dtype=np.int64)
        # (index in due, id, payload size) of each message packed in Python; the largest size
        self.python = [(j, m, mavlink.mavlink_map[m].unpacker.size) for j, m in enumerate(due)
                       if m not in compiled]
        self.width = max((size for _, _, size in self.python), default=0)
        self.reads_constants = not enc.reads_constants.isdisjoint(m for m in due if m in compiled)


class _Set:
    """Vehicles framed by one call on one link: their indices, their encoders there, and the
    framer's (4, n) array of indices, system ids, sequence numbers (in and out), hand-overs (out)."""

    __slots__ = ("key", "n", "rows", "encoders", "vehicles")

    def __init__(self, rows: list[int], encoders: list, sysids: list[int]) -> None:
        self.rows = rows
        self.key = tuple(rows)
        self.n = len(rows)
        self.encoders = encoders
        zeros = [0] * self.n
        self.vehicles = np.array([rows, sysids, zeros, zeros], dtype=np.int64).reshape(4, self.n)


class Streamer:
    """Sends the telemetry due at the current tick on every link (Simulator._stream): it reads the
    links' stream timers, the vehicles' telemetry and the fleet's reported rows, and counts in
    `counters.telemetry_errors` what it could not encode."""

    def __init__(self, links: Sequence[Link], groups: Sequence[StreamGroup], onboard: Sequence[Onboard],
                 fleet: Fleet, counters: Counters) -> None:
        self.links, self.groups, self.onboard, self.fleet, self.counters = links, groups, onboard, fleet, counters
        self.attitude_sent_t = -1.0  # time of the latest ATTITUDE sent (what a lockstep client waits on)
        self.enc = onboard[0].telemetry.encoders
        self._groups: dict[int, tuple[int, _Set, list[int]]] = {}  # link → (group version, followers, others)
        self._singles: dict[tuple[int, int], _Set] = {}
        self._due: dict[tuple[int, ...], _Due] = {}
        self._out = np.zeros(0, dtype=np.uint8)
        self._ends = np.zeros(0, dtype=np.int64)
        self._room = 0  # frames _out and _ends hold
        self._consts = np.zeros((len(onboard), self.enc.n_constants))
        # Nothing is due on any link before _quiet_us while the links, their peers and their
        # timers stay as they were (half the ticks at 100 Hz): those ticks cost one comparison.
        self._quiet_us = -1
        self._quiet_n = 0  # the links then
        self._peerless: list[Link] = []  # those that had no peer then

    def stream(self, t: float, now_us: int) -> None:
        """Everything due at simulated time t (now_us: the same in whole microseconds)."""
        if now_us < self._quiet_us and len(self.links) == self._quiet_n and (
                not self._peerless or not any(link.has_peers for link in self._peerless)):
            return
        tick = None
        quiet, peerless = math.inf, []
        for li, link in enumerate(self.links):
            group = self.groups[li]
            if not link.has_peers:
                peerless.append(link)
                continue
            due = group.due(now_us)  # the timers of every vehicle that has not changed its own
            found = self._groups.get(li)
            if found is None or found[0] != group.version:
                found = self._followers(li, link, group)
            if due and found[1].n:
                tick = tick or _Tick(self, t)
                self._send(link, found[1], due, tick)
            for vi in found[2]:
                own = group.streams[vi].due(now_us)
                if own:
                    tick = tick or _Tick(self, t)
                    self._send(link, self._single(li, link, vi), tuple(own), tick)
            nxt = group.next_us(found[2])
            if nxt < quiet:
                quiet = nxt
        self._quiet_us, self._quiet_n, self._peerless = quiet, len(self.links), peerless

    def _wake(self) -> None:
        """A timer changed: the next tick looks at every link."""
        self._quiet_us = -1

    def _send(self, link, vehicles: _Set, due: tuple[int, ...], tick: _Tick) -> None:
        encs = vehicles.encoders
        seqs = encs[0].seq if vehicles.n == 1 else bytes([e.seq for e in encs])
        key = (vehicles.key, due, seqs)
        run = tick.runs.get(key)
        if run is None:  # once per tick for every link whose sequence numbers are these
            run = tick.runs[key] = self._frame(vehicles, due, seqs, tick)
        frames, after, refused = run
        if vehicles.n == 1:
            encs[0].seq = after
        else:
            for e, s in zip(encs, after):
                e.seq = s
        link.send_run(frames, tick.t)
        if refused:
            self.counters.telemetry_errors += refused
        if ATTITUDE in due:
            self.attitude_sent_t = tick.t

    def _frame(self, vehicles: _Set, due: tuple[int, ...], seqs: int | bytes, tick: _Tick):
        """(the run of frames, the sequence number(s) after them, messages refused)."""
        d = self._due.get(due)
        if d is None:
            d = self._due[due] = _Due(due, self.enc, self.onboard[0].telemetry.compiled)
        arr = vehicles.vehicles
        if vehicles.n == 1:
            arr[2, 0] = seqs
        else:
            arr[2] = list(seqs)
        if vehicles.n * d.n > self._room:
            self._room = vehicles.n * d.n
            self._out = np.zeros(self._room * (12 + PAYLOAD_MAX), dtype=np.uint8)
            self._ends = np.zeros(self._room, dtype=np.int64)
        pre, pre_sizes, refusals = self._python_payloads(vehicles.rows, d, tick) if d.python else _NO_PYTHON
        nbytes, nframes, handed = self.enc.frames(
            tick.ws, tick.constants(self) if d.reads_constants else self._consts, tick.t, d.msgs, arr, COMPID,
            pre, pre_sizes, self._out, self._ends)
        if not (handed or refusals):  # most ticks
            return (Frames(self._out[:nbytes].tobytes(), self._ends[:nframes].tolist()),
                    int(arr[2, 0]) if vehicles.n == 1 else arr[2].tolist(), 0)
        # the refusals of the vehicles handed back are counted below
        refused = sum(r for r, h in zip(refusals, arr[3].tolist()) if not h) if handed else sum(refusals)
        buf, ends = self._out[:nbytes].tobytes(), self._ends[:nframes].tolist()
        if handed:  # a value the compiled framer cannot vouch for: the scalar encoders judge
            parts = [buf]
            for v in np.flatnonzero(arr[3]).tolist():
                vi, sysid, seq = (int(x) for x in arr[:3, v])
                for msg_id in due:
                    data = tick.payload(vi, msg_id)
                    if data is None:
                        refused += 1
                        continue
                    parts.append(frame(msg_id, data, seq, sysid, COMPID))
                    ends.append(ends[-1] + len(parts[-1]) if ends else len(parts[-1]))
                    seq = (seq + 1) & 0xFF
                arr[2, v] = seq
            buf = b"".join(parts)
        return Frames(buf, ends), int(arr[2, 0]) if vehicles.n == 1 else arr[2].tolist(), refused

    def _python_payloads(self, vis: list[int], d: _Due, tick: _Tick):
        """The payloads of the due messages the framer does not compute, for each vehicle (size −1:
        refused), as the (vehicles, due, bytes) matrix it reads, and each vehicle's refusals."""
        n, m, width = len(vis), d.n, d.width
        flat = bytearray(n * m * width)
        sizes = [0] * (n * m)
        refusals = [0] * n  # not empty: the caller counts them
        for v, vi in enumerate(vis):
            for j, msg_id, size in d.python:
                data = tick.payload(vi, msg_id)
                k = v * m + j
                if data is None:
                    sizes[k] = -1
                    refusals[v] += 1
                else:
                    flat[k * width : k * width + size] = data
                    sizes[k] = size
        return (np.frombuffer(flat, dtype=np.uint8).reshape(n, m, width),
                np.array(sizes, dtype=np.int64).reshape(n, m), refusals)

    def _followers(self, li: int, link, group) -> tuple[int, _Set, list[int]]:
        """(group version, the vehicles on the link's shared timers, the indices of the others),
        kept until a vehicle leaves the group."""
        group.on_change = self._wake
        members = np.flatnonzero(group.following).tolist()
        sysids = [self.onboard[i].vehicle.sysid for i in members]
        found = self._groups[li] = (group.version, _Set(members, link.encoders(sysids, COMPID), sysids),
                                    np.flatnonzero(~group.following).tolist())
        return found

    def forget(self, li: int) -> None:
        """Link li started afresh (Simulator.restart_link): its encoders and groups are new."""
        self._wake()
        self._groups.pop(li, None)
        for key in [k for k in self._singles if k[0] == li]:
            del self._singles[key]

    def _single(self, li: int, link, vi: int) -> _Set:
        key = (li, vi)
        found = self._singles.get(key)
        sysid = self.onboard[vi].vehicle.sysid
        if found is None or int(found.vehicles[1, 0]) != sysid:
            found = self._singles[key] = _Set([vi], link.encoders([sysid], COMPID), [sysid])
        return found


_NO_PYTHON = (np.zeros((1, 1, 1), dtype=np.uint8), np.full((1, 1), -1, dtype=np.int64), ())


class _Tick:
    """What one tick's telemetry computes once for every link: the reported rows, the vehicle
    constants, the payloads packed in Python (None where a value cannot be carried), the runs of
    frames."""

    __slots__ = ("streamer", "t", "ws", "payloads", "runs", "_constants")

    def __init__(self, streamer: Streamer, t: float) -> None:
        self.streamer, self.t = streamer, t
        self.ws = streamer.fleet.reported_ws()  # the rows as the autopilots report them
        self.payloads: dict[tuple[int, int], bytes | None] = {}
        self.runs: dict[tuple, tuple] = {}
        self._constants = None

    def constants(self, streamer: Streamer) -> np.ndarray:
        if self._constants is None:
            consts = streamer._consts
            onboard = streamer.onboard
            if consts.shape[0] != len(onboard):
                consts = streamer._consts = np.zeros((len(onboard), streamer.enc.n_constants))
            constants = streamer.enc.constants
            for i, ob in enumerate(onboard):  # row by row: cheaper than from one list of tuples
                consts[i] = constants(ob.telemetry)
            self._constants = consts
        return self._constants

    def payload(self, vi: int, msg_id: int) -> bytes | None:
        key = (vi, msg_id)
        found = self.payloads.get(key, _MISSING)
        if found is _MISSING:
            try:
                found = payload(self.streamer.onboard[vi].telemetry, msg_id, self.t)
            except ERRORS:
                found = None
            self.payloads[key] = found
        return found


_MISSING = object()


def warm_up() -> None:
    """Compile (or load from numba's cache) the default telemetry's framer, so that the first tick
    does not stall the clock (several seconds on a fresh install)."""
    from quadsitl.autopilot.messages import encoders
    from quadsitl.autopilot.telemetry import MESSAGES

    encoders(MESSAGES).warm_up()


__all__ = ["Streamer", "payload", "warm_up"]
