"""`quadsitl view FILE.tlog`: turn a MAVLink telemetry log into a rerun recording, saved or shown."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("tlog", type=Path, help="MAVLink telemetry log (.tlog: quadsitl, PX4, ArduPilot)")
    parser.add_argument("--out", type=Path, default=None,
                        help="write the recording here (default: FILE.rrd next to the log, "
                             "unless --spawn or --connect is given)")
    parser.add_argument("--spawn", action="store_true", help="open it in a new rerun viewer")
    parser.add_argument("--connect", metavar="URL", default=None,
                        help="send it to a running rerun viewer, e.g. rerun+http://127.0.0.1:9876/proxy")
    parser.add_argument("--sysid", type=int, default=None,
                        help="vehicle system id (default: the first autopilot heartbeat's)")
    parser.add_argument("--map", nargs="?", type=Path, const=True, default=None, metavar="PNG",
                        help="draw the map of the flight (track, home, waypoints, fence; metres over "
                             "home) as a PNG (default: FILE.map.png next to the log)")
    from quadsitl.viz.web import add_web_options

    add_web_options(parser)


def run(args: argparse.Namespace) -> int:
    from quadsitl.mavlink.tlog import not_a_tlog
    from quadsitl.viz.tlog import replay

    if not args.tlog.is_file():
        print(f"quadsitl view: {args.tlog}: no such file", file=sys.stderr)
        return 2
    why = not_a_tlog(args.tlog)
    if why is not None:
        print(f"quadsitl view: {args.tlog}: {why}", file=sys.stderr)
        return 2
    if args.web is None and args.web_host != "127.0.0.1":
        print("quadsitl view: --web-host needs --web", file=sys.stderr)
        return 2
    out = args.out
    if out is None and not (args.spawn or args.connect or args.web is not None or args.map):
        out = args.tlog.with_suffix(".rrd")
    web = None
    try:
        if args.web is not None:
            from quadsitl.viz.web import WebViewer

            web = WebViewer(args.web, args.web_host)
            if web.warning():
                print(web.warning(), file=sys.stderr, flush=True)
        tel, where = replay(args.tlog, out=out, spawn=args.spawn, connect=args.connect,
                            sysid=args.sysid, web=web)
        counts = ", ".join(f"{k} {v}" for k, v in sorted(tel.counts.items())) or "no known messages"
        span = tel.t_range
        span_text = f"{span[0]:.3f}–{span[1]:.3f} s" if span else "no timed telemetry"
        print(f"{args.tlog}: vehicle {tel.sysid}, {span_text}; {counts}")
        for w in where:
            print(f"recording: {w}" if w != getattr(web, "url", None) else f"web viewer: {w}")
        if args.map:
            print(f"map: {_write_map(args, tel)}")
        if web is not None:
            return _serve_until_stopped(web)
    except (OSError, RuntimeError, ValueError) as exc:
        print(f"quadsitl view: {exc}", file=sys.stderr)
        return 1
    finally:
        if web is not None:
            web.close()
    return 0


def _write_map(args: argparse.Namespace, tel) -> Path:
    from quadsitl.viz.plan import write_map

    path = args.tlog.with_suffix(".map.png") if args.map is True else args.map
    plan = tel.plan()
    note = "" if tel.home_geo() is not None or not tel.items[0] else " (no home in the log: waypoints not placed)"
    return write_map(path, [(f"vehicle {tel.sysid}", tel.track_ne())], plan,
                     title=f"{args.tlog.name}: flight over home (m), north up{note}")


def _serve_until_stopped(web) -> int:
    """Keep the web viewer up until Ctrl-C or SIGTERM (the recording stays in its server)."""
    import signal
    import threading

    stop = threading.Event()
    previous = signal.signal(signal.SIGTERM, lambda *_: stop.set())
    print("Ctrl-C stops the web viewer.", flush=True)
    try:
        while not stop.wait(0.5):
            if not web.running():
                print(f"quadsitl view: the web viewer stopped: {web.output()}", file=sys.stderr)
                return 1
    except KeyboardInterrupt:
        pass
    finally:
        signal.signal(signal.SIGTERM, previous)
    return 0
