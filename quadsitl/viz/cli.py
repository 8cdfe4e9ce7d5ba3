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
    out = args.out
    if out is None and not args.spawn and not args.connect:
        out = args.tlog.with_suffix(".rrd")
    try:
        tel, where = replay(args.tlog, out=out, spawn=args.spawn, connect=args.connect,
                            sysid=args.sysid)
    except (OSError, RuntimeError, ValueError) as exc:
        print(f"quadsitl view: {exc}", file=sys.stderr)
        return 1
    counts = ", ".join(f"{k} {v}" for k, v in sorted(tel.counts.items())) or "no known messages"
    span = tel.t_range
    span_text = f"{span[0]:.3f}–{span[1]:.3f} s" if span else "no timed telemetry"
    print(f"{args.tlog}: vehicle {tel.sysid}, {span_text}; {counts}")
    for w in where:
        print(f"recording: {w}")
    return 0
