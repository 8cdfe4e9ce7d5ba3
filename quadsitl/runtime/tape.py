"""Replay tapes: every inbound datagram of a `quadsitl sim` session, to fly it again with no client.

`quadsitl sim --tape FILE` writes, one JSON object a line:

* a header: the tape format, quadsitl's version and build (a hash of its source files), the
  options of the run (`args`, as `quadsitl sim` parsed them: every seed is in them), and the start
  epoch;
* `{"rx": tick, "link": i, "addr": [host, port], "data": base64}` for every datagram received, with
  the tick count at its arrival (it was dispatched at simulated time tick·dt, before that tick);
* `{"announce": tick}` where the vehicles' first heartbeats went out;
* `{"open": tick, "home": i, "link": j, "addr": [host, port]}` where a client connected to link i's
  `tcpin` and was given link j, `{"close": tick, "link": j}` where it went;
* `{"tx": tick, "link": i, "data": base64}` for every message the simulator sent, per link, in order;
* `{"end": tick}` where the run stopped.

`quadsitl replay FILE` builds the same simulator from the header and makes the same calls on the
one runner at the same ticks — the datagrams at their ticks, one tick at a time — with no socket
and no wall clock, so it runs as fast as the CPU allows. With the same build every sent message
comes out byte for byte as recorded, in order (the epoch is the recorded one, so even SYSTEM_TIME
and the signing clock agree); otherwise it reports the first message that differs.
"""

from __future__ import annotations

import argparse
import base64
import hashlib
import json
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import quadsitl

FORMAT = "quadsitl-tape/1"


def build_id() -> str:
    """A hash of quadsitl's source files: two builds with one version may still fly differently."""
    root = Path(quadsitl.__file__).parent
    h = hashlib.sha256()
    for path in sorted(root.rglob("*.py")):
        h.update(path.relative_to(root).as_posix().encode() + b"\0" + path.read_bytes())
    return h.hexdigest()[:16]


def _b64(data: bytes) -> str:
    return base64.b64encode(bytes(data)).decode()


class TapeWriter:
    """Writes a tape while a server runs (runtime/server.py calls rx, announce, end; the links' taps tx)."""

    def __init__(self, path: str, args: argparse.Namespace, epoch: float) -> None:
        self._f = open(path, "w")
        options = {k: v for k, v in vars(args).items() if not k.startswith("_")}
        self._write({"format": FORMAT, "version": quadsitl.__version__, "build": build_id(),
                     "args": options, "epoch": epoch})
        self.ticks: Callable[[], int] = lambda: 0

    def _write(self, record: dict) -> None:
        self._f.write(json.dumps(record, separators=(",", ":")) + "\n")

    def attach(self, sim) -> None:
        """Record what every link of sim sends (chained after any tap already there, the .tlog's)."""
        self.ticks = lambda: sim.counters.ticks
        for li, link in enumerate(sim.links):
            self.attach_link(li, link)

    def attach_link(self, li: int, link) -> None:
        link.on_bytes = self._tap(li, link.on_bytes)

    def _tap(self, li: int, before):
        def record(buf: bytes, direction: str, t: float) -> None:
            if before is not None:
                before(buf, direction, t)
            if direction == "tx":
                self._write({"tx": self.ticks(), "link": li, "data": _b64(buf)})
        return record

    def rx(self, li: int, addr, data: bytes) -> None:
        self._write({"rx": self.ticks(), "link": li, "addr": list(addr), "data": _b64(data)})

    def opened(self, home: int, li: int, addr) -> None:
        """A tcpin's client connected and was given link li (Runner.open_link)."""
        self._write({"open": self.ticks(), "home": home, "link": li, "addr": list(addr)})

    def closed(self, li: int) -> None:
        self._write({"close": self.ticks(), "link": li})

    def announce(self) -> None:
        self._write({"announce": self.ticks()})

    def close(self) -> None:
        if not self._f.closed:
            self._write({"end": self.ticks()})
            self._f.close()


class TapeError(ValueError):
    """A tape that cannot be replayed; the message says why."""


@dataclass
class Replay:
    header: dict
    sim: object
    ticks: int = 0
    compared: int = 0  # sent messages compared with the tape
    difference: str | None = None  # the first one that differs, described
    notes: list[str] = field(default_factory=list)

    @property
    def identical(self) -> bool:
        return self.difference is None


def read(path: str) -> tuple[dict, list[dict]]:
    try:
        with open(path) as f:
            lines = [json.loads(line) for line in f if line.strip()]
    except (OSError, json.JSONDecodeError) as exc:
        raise TapeError(f"{path}: not a readable tape ({exc})") from None
    if not lines or lines[0].get("format") != FORMAT:
        raise TapeError(f"{path}: not a quadsitl tape (no {FORMAT} header)")
    return lines[0], lines[1:]


def _describe(sim, li: int, frame: bytes) -> str:
    msgs = sim.links[li].dialect.MAVLink(None).parse_buffer(bytes(frame)) or []
    return str(msgs[0]) if msgs else frame.hex()


def replay(path: str, until_s: float | None = None, build_sim=None, sinks=None) -> Replay:
    """Fly the tape again (to until_s simulated seconds, or its end) and compare what is sent.
    sinks(sim): observers to add to the simulator (a rerun recording of the replay)."""
    from quadsitl.autopilot.runner import Runner

    header, records = read(path)
    endpoints, sim = (build_sim or simulator_from_header)(header)
    expected = [(r["tx"], r["link"], base64.b64decode(r["data"])) for r in records if "tx" in r]
    result = Replay(header, sim)
    if sinks is not None:
        sim.sinks.extend(sinks(sim))
    if header.get("build") != build_id():
        result.notes.append(f"recorded by quadsitl {header.get('version')} build {header.get('build')}, "
                            f"replayed by {quadsitl.__version__} build {build_id()}")

    def compare(li: int):
        def record(buf: bytes, direction: str, t: float) -> None:
            if direction != "tx" or result.difference is not None:
                return
            k = result.compared
            result.compared += 1
            here = (sim.counters.ticks, li, bytes(buf))
            if k >= len(expected):
                result.difference = (f"message {k} (tick {here[0]}, link {li}): sent, but the tape ends: "
                                     f"{_describe(sim, li, buf)}")
            elif expected[k] != here:
                tick, link, frame = expected[k]
                result.difference = (f"message {k}: recorded at tick {tick} on link {link}: "
                                     f"{_describe(sim, link, frame)}; replayed at tick {here[0]} on link "
                                     f"{li}: {_describe(sim, li, buf)}")
        return record

    for li, link in enumerate(sim.links):
        link.on_bytes = compare(li)
    runner = Runner(sim, [_Sink() for _ in sim.links])
    runner.link_hooks.append(lambda li: setattr(sim.links[li], "on_bytes", compare(li)))
    for li, ep in enumerate(endpoints):
        if ep.impairment is not None:
            runner.impair(li, ep.impairment)
    end = next((r["end"] for r in records if "end" in r), None)
    if until_s is not None:
        end = min(end if end is not None else 1 << 62, round(until_s / sim.dt))
    for r in records:
        due = next((r[k] for k in ("rx", "announce", "open", "close") if k in r), None)
        if due is None:
            continue
        if end is not None and due > end:
            break
        while sim.counters.ticks < due:
            runner.step()
        if "announce" in r:
            runner.announce()
        elif "open" in r:  # a tcpin's client: the same link as live, as links are handed out alike
            runner.open_link(r["home"], tuple(r["addr"]))
        elif "close" in r:
            runner.close_link(r["link"])
        else:
            runner.receive(r["link"], base64.b64decode(r["data"]), tuple(r["addr"]))
    while end is not None and sim.counters.ticks < end:
        runner.step()
    result.ticks = sim.counters.ticks
    if result.difference is None and until_s is None and result.compared < len(expected):
        tick, link, frame = expected[result.compared]
        result.difference = (f"message {result.compared} (tick {tick}, link {link}): recorded, not sent "
                             f"in the replay: {_describe(sim, link, frame)}")
    return result


class _Sink:
    """Where the replay's datagrams go: nowhere (the links' taps compare them). Packed as the UDP
    socket packs them, so an impaired link draws for the same datagrams as it did live."""

    coalesce = True

    def send(self, datagram: bytes, addr) -> None:
        pass


def simulator_from_header(header: dict):
    """(endpoints, Simulator) as the recorded `quadsitl sim` options built them, at the recorded epoch."""
    from quadsitl.runtime import cli

    parser = argparse.ArgumentParser(prog="quadsitl sim")
    cli.add_arguments(parser)
    args = parser.parse_args([])
    for k, v in header["args"].items():
        setattr(args, k, v)
    if args.eeprom:
        raise TapeError("a tape of a run with --eeprom cannot be replayed (its parameters were in the file)")
    return cli.simulator_from_args(args, header["epoch"])


def vehicle_state(sim) -> dict:
    """What --until writes: each vehicle's mode, arming and true 12-state at the stop."""
    names = ("x", "y", "z", "vx", "vy", "vz", "phi", "theta", "psi", "p", "q", "r")
    return {"t": sim.t, "ticks": sim.counters.ticks, "vehicles": [
        {"sysid": v.sysid, "mode": v.mode.name, "armed": bool(v.armed),
         "state": dict(zip(names, map(float, sim.fleet.state[i])))} for i, v in enumerate(sim.vehicles)]}


# --- `quadsitl replay` --------------------------------------------------------------------------
def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("tape", metavar="FILE", help="a tape written by `quadsitl sim --tape FILE`")
    p.add_argument("--until", type=float, metavar="T",
                   help="stop at T seconds of simulated time and write the vehicles' state")
    p.add_argument("--state", metavar="FILE", help="with --until: write the state there (default stdout)")
    from quadsitl.viz.rerun_log import add_rerun_option

    add_rerun_option(p)


def run(args) -> int:
    import sys

    made: list = []

    def rerun(sim) -> list:  # --rerun: the replayed flight as a rerun recording
        from quadsitl.runtime.cli import _fleet_view
        from quadsitl.viz.rerun_log import sink_from_option

        sink = sink_from_option(args.rerun, **_fleet_view(sim))
        made.extend([sink] if sink is not None else [])
        return made

    try:
        result = replay(args.tape, args.until, sinks=rerun if args.rerun else None)
    except (TapeError, ValueError) as exc:
        print(f"quadsitl replay: {exc}", file=sys.stderr)
        return 2
    finally:
        for sink in made:
            sink.close()
    for note in result.notes:
        print(f"quadsitl replay: {note}", file=sys.stderr)
    print(f"quadsitl replay: {result.ticks} ticks (t = {result.sim.t:.2f} s), {result.compared} sent "
          f"messages compared: " + ("identical" if result.identical else "they differ"), file=sys.stderr)
    if result.difference:
        print(f"quadsitl replay: first difference: {result.difference}", file=sys.stderr)
    if args.until is not None:
        text = json.dumps(vehicle_state(result.sim), indent=1)
        if args.state:
            Path(args.state).write_text(text + "\n")
        else:
            print(text)
    return 0 if result.identical else 1
