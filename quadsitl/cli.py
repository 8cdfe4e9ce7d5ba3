"""The `quadsitl` command: one sub-command per job, each defined in the module that does the job.

Each sub-command module exposes `add_arguments(parser)` and `run(args) -> int`; this file only wires
them together, importing a module when its sub-command is used so that `quadsitl scenario` does not
pay for the MAVLink stack and `quadsitl sim` does not pay for matplotlib.
"""

from __future__ import annotations

import argparse
import importlib
import sys

from quadsitl.core.params import ConfigError

# name → (module, one-line help)
COMMANDS = {
    "sim": ("quadsitl.sitl.cli", "run the MAVLink SITL server (the main job)"),
    "scenario": ("quadsitl.scenario.cli", "run an offline scenario (`paper` or a TOML file)"),
    "mission": ("quadsitl.mission.cli", "fly a mission file against a simulator over MAVLink"),
    "view": ("quadsitl.viz.cli", "turn a MAVLink .tlog into a rerun recording"),
    "montecarlo": ("quadsitl.montecarlo.cli", "Monte-Carlo robustness over Table 2's uncertainties"),
}


def _load(module: str):
    try:
        return importlib.import_module(module)
    except ModuleNotFoundError as exc:
        if exc.name and module.startswith(exc.name):
            return None
        raise


def build_parser(argv: list[str]) -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="quadsitl",
        description="MAVLink SITL quadrotor simulator: the 12-state Quad(+) model and its PID controller.",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    # Only the chosen sub-command's module is imported; the others get a bare help line.
    chosen = next((a for a in argv if a in COMMANDS), None)
    for name, (module, help_text) in COMMANDS.items():
        p = sub.add_parser(name, help=help_text, description=help_text)
        p.set_defaults(_module=module)
        if name == chosen:
            mod = _load(module)
            if mod is not None:
                mod.add_arguments(p)
    return parser


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    args, unknown = build_parser(argv).parse_known_args(argv)
    mod = _load(args._module)
    if mod is None:
        print(f"quadsitl {args.command}: not built yet in this version", file=sys.stderr)
        return 2
    if unknown:
        build_parser(argv).parse_args(argv)  # reports the unknown options the argparse way
    try:
        return int(mod.run(args) or 0)
    except ConfigError as exc:
        print(f"quadsitl {args.command}: configuration error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130
