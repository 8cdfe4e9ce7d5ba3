"""`quadsitl sim`: the MAVLink SITL server's command line."""

from __future__ import annotations

import argparse
import math
import sys
import threading
import time

from quadsitl.core.params import ConfigError, airframe
from quadsitl.mavlink.endpoints import EndpointError, endpoints_from_args
from quadsitl.mavlink.protocol import Link
from quadsitl.mavlink.signing import Signing, SigningKeyError, load_key
from quadsitl.runtime.udp import PortInUse

EPILOG = """\
connect:
  QGroundControl  opens UDP 14550 by default: just start it
  MAVProxy        mavproxy.py --master=udpin:127.0.0.1:14550
  MAVSDK          add_any_connection("udpin://0.0.0.0:14540")  (mavsdk_server: udpin://0.0.0.0:14540)
  pymavlink       mavutil.mavlink_connection("udpin:127.0.0.1:14540")
With --instance N every port is + N and the system id is 1 + N.
"""


def _speed(text: str) -> float:
    if text.lower() in ("max", "inf"):
        return math.inf
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number or 'max', got {text!r}") from None
    if not (value > 0 and math.isfinite(value)):
        raise argparse.ArgumentTypeError("must be > 0")
    return value


def _bounded(kind: type, low: float, strict: bool = False):
    """An argparse type: a finite number of this kind, ≥ low (> low when strict); each error names
    the value it refuses."""
    def parse(text: str):
        try:
            value = kind(text)
        except ValueError:
            what = "a whole number" if kind is int else "a number"
            raise argparse.ArgumentTypeError(f"expected {what}, got {text!r}") from None
        if not (math.isfinite(value) and (value > low if strict else value >= low)):
            raise argparse.ArgumentTypeError(f"must be {'>' if strict else '≥'} {low:g}, got {text}")
        return value
    return parse


_positive = _bounded(float, 0, strict=True)


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.formatter_class = argparse.RawDescriptionHelpFormatter
    p.epilog = EPILOG
    p.add_argument("--personality", choices=("px4", "ardupilot"), default="px4",
                   help="autopilot the vehicle poses as: heartbeat, mode numbers, parameter encoding, "
                        "offboard rules (default px4)")
    p.add_argument("--airframe", default="paper",
                   help="'paper' (Table 2 plant, ideal actuators; default), 'realistic', or a TOML file")
    p.add_argument("--params", metavar="FILE",
                   help="load parameters in the personality's names: a QGroundControl .params or a "
                        "MAVProxy .parm file (any error: nothing is loaded and the simulator does not start)")
    p.add_argument("--save-params", metavar="FILE",
                   help="write every parameter at start and again when the simulator stops "
                        "(QGroundControl's format for a .params name, MAVProxy's .parm otherwise)")
    p.add_argument("--eeprom", metavar="FILE",
                   help="keep parameters set over MAVLink in FILE across restarts, as ArduPilot SITL's "
                        "eeprom.bin: read at start if it exists, rewritten on every change (one vehicle)")
    p.add_argument("--rate", type=_positive, default=100.0, metavar="HZ",
                   help="physics and control rate in Hz of simulated time (default 100, the paper's)")
    p.add_argument("--speed", type=_speed, default=1.0, metavar="X|max",
                   help="simulated seconds per wall second (default 1); 'max' runs as fast as the CPU allows")
    p.add_argument("--count", type=_bounded(int, 1), default=1, metavar="N",
                   help="number of vehicles, system ids 1..N on the same links, 2 m apart east (default 1)")
    p.add_argument("--instance", type=_bounded(int, 0), default=0, metavar="N",
                   help="add N to every default port and to the system id, as PX4 SITL does (default 0)")
    p.add_argument("--mavlink", action="append", metavar="URL",
                   help="udpout:HOST:PORT (send there), udpin:HOST:PORT (listen), tcpin:HOST:PORT (TCP server) or "
                        "tcp:HOST:PORT (TCP client), optionally ?loss=5%%&delay=80ms... "
                        "(a bad link on purpose, docs/sitl.md); repeatable; replaces "
                        "the default GCS 18570→14550 and API 14580→14540 links")
    p.add_argument("--start-altitude", type=_bounded(float, 0), default=0.0, metavar="M",
                   help="start armed, hovering at M metres in Hold (default 0: landed, disarmed); "
                        "the paper's initial condition is 5")
    p.add_argument("--home", nargs=3, type=float, metavar=("LAT", "LON", "ALT"),
                   default=(47.397742, 8.545594, 488.0),
                   help="home position: latitude, longitude (deg) and altitude AMSL (m) "
                        "(default PX4 SITL's 47.397742 8.545594 488)")
    p.add_argument("--tlog", metavar="PATH",
                   help="record every MAVLink message, both directions, as a .tlog (a message sent on "
                        "several links is recorded once)")
    p.add_argument("--tape", metavar="FILE",
                   help="record every datagram received, with its link and tick, and everything sent, "
                        "to replay the session with `quadsitl replay FILE`")
    p.add_argument("--duration", type=_positive, metavar="S",
                   help="stop after S seconds of simulated time (default: run until Ctrl-C / SIGTERM)")
    p.add_argument("--integrator", choices=("euler", "rk4"), default="euler",
                   help="rigid-body integrator (default euler, the paper's)")
    p.add_argument("--signing-key", metavar="FILE",
                   help="MAVLink 2 signing: sign everything sent with this key (a file of 32 raw bytes, "
                        "64 hex digits, or a passphrase, hashed with SHA-256 as the spec says)")
    p.add_argument("--require-signing", action="store_true",
                   help="with --signing-key: drop (and count) unsigned, wrongly signed and replayed "
                        "messages; RADIO_STATUS alone is accepted unsigned")
    p.add_argument("--lockstep", action="store_true",
                   help="hold each tick until a lockstep client (quadsitl mission) has acted on the "
                        "telemetry already sent: closed-loop results then do not depend on --speed")
    p.add_argument("--inject", action="append", metavar="UNIT:TYPE@T",
                   help="inject a sensor failure at simulated time T s into every vehicle, e.g. "
                        "gps:off@20s (units gyro, accel, mag, baro, gps; types ok, off, stuck, garbage, "
                        "wrong, slow, delayed, intermittent; comma-separated or repeated; needs "
                        "simulated sensors, SIM_SENSORS 1 / --airframe realistic)")
    p.add_argument("--quiet", action="store_true",
                   help="no start-up banner and no flight-event lines (reports and errors still go to stderr)")
    from quadsitl.viz.rerun_log import add_rerun_option
    from quadsitl.viz.web import add_web_options

    add_rerun_option(p)
    add_web_options(p)


def connect_hints(ep) -> list[str]:
    """How each client reaches one endpoint."""
    if ep.kind == "tcpin":
        host, port = ep.bind
        host = "127.0.0.1" if host == "0.0.0.0" else host
        return [f"MAVProxy:  mavproxy.py --master=tcp:{host}:{port}",
                f"MAVSDK:    add_any_connection(\"tcpout://{host}:{port}\")",
                f"pymavlink: mavutil.mavlink_connection(\"tcp:{host}:{port}\")"]
    if ep.kind == "tcp":
        host, port = ep.remote
        return [f"MAVProxy:  mavproxy.py --master=tcpin:{host}:{port}",
                f"pymavlink: mavutil.mavlink_connection(\"tcpin:{host}:{port}\")"]
    if ep.remote is not None:  # we send there: the clients listen
        host, port = ep.remote
        hints = [f"MAVProxy:  mavproxy.py --master=udpin:{host}:{port}",
                 f"MAVSDK:    add_any_connection(\"udpin://0.0.0.0:{port}\")",
                 f"pymavlink: mavutil.mavlink_connection(\"udpin:{host}:{port}\")"]
        if port == 14550:
            hints.insert(0, "QGroundControl: listens on UDP 14550 by default; just open it")
        return hints
    host, port = ep.bind
    host = "127.0.0.1" if host == "0.0.0.0" else host
    return [f"MAVProxy:  mavproxy.py --master=udpout:{host}:{port}",
            f"MAVSDK:    add_any_connection(\"udpout://{host}:{port}\")",
            f"pymavlink: mavutil.mavlink_connection(\"udpout:{host}:{port}\")"]


def banner(args, endpoints, sim, web=None) -> str:
    v = sim.vehicles[0]
    speed = "max" if math.isinf(args.speed) else f"{args.speed:g}×"
    ids = f"{v.sysid}" if len(sim.vehicles) == 1 else f"{v.sysid}..{sim.vehicles[-1].sysid}"
    lines = [
        f"quadsitl sim: {args.personality} personality, airframe {args.airframe}, {len(sim.vehicles)} "
        f"vehicle(s) (system id {ids}, component 1), {args.rate:g} Hz, speed {speed}",
        f"  start: {'hovering at %g m, armed' % args.start_altitude if args.start_altitude > 0 else 'landed, disarmed'}"
        f" in {v.mode.name}; home {args.home[0]:.6f}, {args.home[1]:.6f}, {args.home[2]:g} m",
    ]
    for ep in endpoints:
        lines.append("  " + ep.describe())
        lines += ["    " + hint for hint in connect_hints(ep)]
    if args.params:
        lines.append(f"  parameters from {args.params}")
    if args.eeprom:
        lines.append(f"  parameter storage {args.eeprom} ({len(sim.onboard[0].storage.saved)} stored)")
    if args.tlog:
        lines.append(f"  recording to {args.tlog}")
    if getattr(args, "tape", None):
        lines.append(f"  replay tape {args.tape} (quadsitl replay {args.tape})")
    if web is not None:
        lines.append(f"  web viewer: {web.url}")
    if getattr(args, "signing_key", None):
        lines.append("  MAVLink 2 signing: " + ("required on every link" if args.require_signing
                                                 else "sending signed, accepting unsigned"))
    lines.append("  Ctrl-C stops.")
    return "\n".join(lines)


COMPILING = ("quadsitl sim: compiling the physics and telemetry kernels (after an install or an "
             "update; numba caches them for the next start) …")


def compile_with_notice(work, say, after_s: float = 2.0) -> None:
    """Run work (the warm-up); if it is still running after after_s, say so and, once done, how
    long it took: a cold compile takes up to a minute, with nothing else on the screen."""
    noticed = threading.Event()

    def notice() -> None:
        noticed.set()
        say(COMPILING)

    timer = threading.Timer(after_s, notice)
    timer.daemon = True
    t0 = time.perf_counter()
    timer.start()
    try:
        work()
    finally:
        timer.cancel()
    if noticed.is_set():
        say(f"quadsitl sim: compiled in {time.perf_counter() - t0:.0f} s")


def run(args) -> int:
    from quadsitl.mavlink.tlog import TlogWriter
    from quadsitl.runtime.tape import TapeWriter
    from quadsitl.runtime.server import Console, Server, freeze_heap, serve, wall_epoch
    from quadsitl.autopilot.simulator import warm_up

    try:
        endpoints = endpoints_from_args(args.mavlink, args.instance)
    except EndpointError as exc:
        print(f"quadsitl sim: {exc}", file=sys.stderr)
        return 2
    epoch = wall_epoch()
    try:
        config, storage = _parameters(args)
    except OSError as exc:
        print(f"quadsitl sim: --eeprom {args.eeprom}: {exc.strerror or exc}", file=sys.stderr)
        return 2
    key = None
    if args.require_signing and not args.signing_key:
        print("quadsitl sim: --require-signing needs --signing-key FILE", file=sys.stderr)
        return 2
    if args.signing_key:
        try:
            key = load_key(args.signing_key)
        except SigningKeyError as exc:
            print(f"quadsitl sim: {exc}", file=sys.stderr)
            return 2
    from quadsitl.autopilot import failure_injection

    try:
        scheduled = [s for text in args.inject or () for s in failure_injection.parse(text)]
    except ValueError as exc:
        print(f"quadsitl sim: --inject {exc}", file=sys.stderr)
        return 2
    compile_with_notice(warm_up, lambda text: print(text, file=sys.stderr, flush=True))
    try:
        sim = _simulator(args, endpoints, epoch, config, storage, key)
    except ValueError as exc:
        print(f"quadsitl sim: {exc}", file=sys.stderr)
        return 2
    if scheduled:
        sim.sinks.append(failure_injection.Schedule(sim, scheduled))
    try:
        tlog = TlogWriter(args.tlog, epoch) if args.tlog else None
    except OSError as exc:
        print(f"quadsitl sim: --tlog {args.tlog}: {exc.strerror}", file=sys.stderr)
        return 2
    if args.tape and args.eeprom:
        print("quadsitl sim: --tape cannot record a run with --eeprom (a replay could not start from "
              "the same parameters)", file=sys.stderr)
        return 2
    try:
        tape = TapeWriter(args.tape, args, epoch) if args.tape else None
    except OSError as exc:
        print(f"quadsitl sim: --tape {args.tape}: {exc.strerror}", file=sys.stderr)
        return 2

    if not _save_params(args, sim):
        return 2

    if args.web is None and args.web_host != "127.0.0.1":
        print("quadsitl sim: --web-host needs --web", file=sys.stderr)
        return 2
    sinks = []
    if getattr(args, "rerun", None):
        from quadsitl.viz.rerun_log import sink_from_option

        try:
            sinks.append(sink_from_option(args.rerun, **_fleet_view(sim)))
        except ValueError as exc:
            print(f"quadsitl sim: {exc}", file=sys.stderr)
            return 2
    web = None
    if args.web is not None:
        from quadsitl.viz.rerun_log import RerunSink
        from quadsitl.viz.web import WebViewer, WebViewerError

        try:
            web = WebViewer(args.web, args.web_host)
        except WebViewerError as exc:
            print(f"quadsitl sim: {exc}", file=sys.stderr)
            return 1
        if web.warning():
            print(web.warning(), file=sys.stderr, flush=True)
        sinks.append(RerunSink("web", web, block=web_block(args.rate, args.speed),
                               **_fleet_view(sim)))
    sim.sinks.extend(sinks)
    if web is not None and args.quiet:  # the banner is off, the way to the viewer is not
        print(f"quadsitl sim: web viewer: {web.url}", flush=True)

    def say(text: str) -> None:  # stdout: the banner, then the flight events
        print(text, flush=True)

    server = Server(sim, endpoints, args.speed, tlog, lockstep=args.lockstep,
                    console=None if args.quiet else Console(say),
                    on_ready=None if args.quiet else lambda: say(banner(args, endpoints, sim, web)),
                    tape=tape)
    freeze_heap()
    try:
        serve(server, args.duration)
    except PortInUse as exc:
        print(f"quadsitl sim: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        pass
    finally:
        for sink in sinks:
            sink.close()
        if web is not None:
            web.close()
    print(server.summary(), file=sys.stderr, flush=True)
    return 0 if _save_params(args, sim) else 1


def _simulator(args, endpoints, epoch: float, config, storage, key):
    """The Simulator `quadsitl sim ARGS` flies (ValueError if the options cannot be flown together)."""
    from quadsitl.autopilot.simulator import SimOptions, Simulator
    from quadsitl.autopilot.telemetry import Home

    opts = SimOptions(
        personality=args.personality, config=config, count=args.count,
        rate_hz=args.rate, start_altitude_m=args.start_altitude, home=Home(*args.home),
        sysid=1 + args.instance, epoch_s=epoch, integrator=args.integrator, storage=storage,
    )
    return Simulator(opts, [Link(ep.name, ep.remote, signing=Signing(key, require=args.require_signing)
                                 if key else None) for ep in endpoints])


def simulator_from_args(args, epoch: float):
    """(endpoints, Simulator) as `quadsitl sim ARGS` builds them at this start epoch, without a
    parameter storage (a replay's: runtime/tape.py). Raises EndpointError, ConfigError,
    SigningKeyError or ValueError."""
    endpoints = endpoints_from_args(args.mavlink, args.instance)
    config, _ = _parameters(args)
    key = load_key(args.signing_key) if args.signing_key else None
    return endpoints, _simulator(args, endpoints, epoch, config, None, key)


def web_block(rate_hz: float, speed: float) -> int:
    """Ticks per send to a browser's viewer: about one send a wall-clock second. A browser ingests
    a few dozen sends (one per entity) a second, fewer without a GPU, and falls ever further behind
    when sent more; a second behind the simulator is the price."""
    return int(min(2000, max(20, round(rate_hz * min(speed, 1e6)))))


def _fleet_view(sim) -> dict:
    """What a rerun sink needs to draw the whole fleet: indices, system ids, where each vehicle's
    home is, and the mission and fence each holds (as the map's Plan, over the first home)."""
    from quadsitl.autopilot.mission_protocol import FENCE, MISSION
    from quadsitl.autopilot.simulator import VEHICLE_SPACING_M
    from quadsitl.viz.plan import plan_from_items

    home = sim.opts.home
    cache: dict[int, tuple] = {}  # vehicle → (mission list, fence list, their Plan)

    def plan_source(i: int):
        protocol = sim.onboard[i].mission_list
        lists = (protocol.lists[MISSION], protocol.lists[FENCE])
        seen = cache.get(i)  # a stored list is replaced whole on every change
        if seen is None or seen[0] is not lists[0] or seen[1] is not lists[1]:
            cache[i] = (*lists, plan_from_items(*lists, home.lat_deg, home.lon_deg,
                                                skip_home_item=protocol.rules.home_is_item_0))
        return cache[i][2]

    n = len(sim.vehicles)
    return dict(vehicles=list(range(n)), sysids=[v.sysid for v in sim.vehicles],
                offsets_ne=[(0.0, VEHICLE_SPACING_M * i) for i in range(n)], plan_source=plan_source)


def _parameters(args):
    """The airframe with --params over it, and the --eeprom storage (ConfigError for a bad file,
    OSError for one that cannot be created)."""
    from quadsitl.autopilot import param_files

    config = airframe(args.airframe)
    if args.params:
        config = param_files.apply(config, param_files.read(args.params, args.personality))
    if args.eeprom is None:
        return config, None
    if args.count != 1:
        raise ConfigError("--eeprom: holds one vehicle's parameters; use it with --count 1")
    return config, param_files.ParamStorage(args.personality, args.eeprom, sysid=1 + args.instance)


def _save_params(args, sim) -> bool:
    """--save-params: the first vehicle's parameters; False, said on stderr, if it cannot be written."""
    if not args.save_params:
        return True
    from quadsitl.autopilot import param_files

    v = sim.vehicles[0]
    try:
        param_files.save(args.save_params, v.config, args.personality, v.sysid)
    except OSError as exc:
        print(f"quadsitl sim: --save-params {args.save_params}: {exc.strerror or exc}", file=sys.stderr)
        return False
    return True
