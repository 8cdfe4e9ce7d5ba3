"""`quadsitl compare --out DIR`: the paper's PID and the geometric controller on identical
conditions (quadsitl/compare): writes DIR/comparison.json, DIR/comparison.png and the report,
DIR/comparison.md or, with `--doc PATH` (e.g. docs/comparison.md), there instead, with the figure
linked relative to it."""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path

DEFAULT_SAMPLES = 10_000


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--out", type=Path, default=Path("out") / "comparison", help="output folder")
    p.add_argument("--samples", type=int, default=DEFAULT_SAMPLES,
                   help=f"Monte-Carlo samples per controller (default {DEFAULT_SAMPLES})")
    p.add_argument("--seed", type=int, default=0,
                   help="seed of the Monte-Carlo, the sensors' noise and the turbulence (default 0)")
    p.add_argument("--no-figure", action="store_true", help="skip comparison.png")
    p.add_argument("--doc", type=Path, default=None,
                   help="write the report there instead of DIR/comparison.md, e.g. docs/comparison.md")


def run(args: argparse.Namespace) -> int:
    from quadsitl.compare import report
    from quadsitl.core.params import ConfigError

    if args.samples < 1:
        raise ConfigError(f"--samples: expected at least 1, got {args.samples}")
    args.out.mkdir(parents=True, exist_ok=True)
    flights = report.fly_all(args.seed)
    doc = report.document(flights, args.samples, args.seed)
    written = [args.out / "comparison.json"]
    written[0].write_text(json.dumps(doc, indent=1, ensure_ascii=False) + "\n")
    figure = None
    if not args.no_figure:
        figure = report.write_figure(flights, args.out / "comparison.png")
        written.append(figure)
    for path in [args.doc or args.out / "comparison.md"]:
        rel = os.path.relpath(figure, path.parent) if figure else None
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(report.markdown(doc, rel))
        written.append(path)
    for path in written:
        print(f"wrote {path}")
    return 0
