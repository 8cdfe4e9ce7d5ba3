"""`quadsitl scenario paper|FILE.toml --out DIR`: run an offline scenario and report it."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from quadsitl.scenario import definition, report, runner


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("scenario", help="`paper` (the paper's section 4) or a scenario TOML file")
    p.add_argument("--out", type=Path, default=None,
                   help="output folder (default: out/<scenario name>)")
    p.add_argument("--integrator", choices=["euler", "rk4"], default=None,
                   help="override the scenario's integrator")
    p.add_argument("--no-figure", action="store_true", help="skip figure.png")
    p.add_argument("--no-recording", action="store_true", help="skip recording.rrd")
    from quadsitl.viz.rerun_log import add_rerun_option

    add_rerun_option(p)
    p.add_argument("--doc", type=Path, default=None,
                   help="also write the reproduction report (Markdown) there, e.g. docs/reproduction.md")


def run(args: argparse.Namespace) -> int:
    import dataclasses

    scenario = definition.resolve(args.scenario)
    if args.integrator:
        scenario = dataclasses.replace(scenario, integrator=args.integrator)
    for note in definition.air_notes(scenario):
        print(f"quadsitl scenario: note: {note}", file=sys.stderr)
    result = runner.run(scenario)
    out = args.out or Path("out") / scenario.name
    written = report.write_outputs(result, out, figure=not args.no_figure,
                                   recording=not args.no_recording)
    print(f"scenario {scenario.name}: {scenario.n_steps} steps of {scenario.dt:g} s "
          f"({scenario.integrator}, airframe {scenario.airframe})\n")
    print(report.table4(result))
    print()
    if args.rerun:
        from quadsitl.viz.rerun_log import log_result, parse_rerun_option

        mode, target = parse_rerun_option(args.rerun)
        try:
            written.append(log_result(result, mode, target))
        except Exception as exc:  # noqa: BLE001 - a missing viewer must not lose the run
            print(f"quadsitl: rerun: {exc}; the outputs above are written", file=sys.stderr)
    if args.doc:
        figure = out / "figure.png"
        rel = None
        if figure.exists():
            import os

            rel = os.path.relpath(figure, args.doc.parent)
        args.doc.parent.mkdir(parents=True, exist_ok=True)
        args.doc.write_text(report.reproduction_markdown(result, rel))
        written.append(args.doc)
    for path in written:
        print(f"wrote {path}")
    return 0 if result.status == "ok" else 1
