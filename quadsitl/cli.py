"""The `quadsitl` command: one sub-command per job, each defined in the module that does the job.

Each sub-command module exposes `add_arguments(parser)` and `run(args) -> int`; this file only wires
them together, importing a module when its sub-command is used so that `quadsitl scenario` does not
pay for the MAVLink stack and `quadsitl sim` does not pay for matplotlib.
"""

from __future__ import annotations

import argparse
import difflib
import importlib
import sys

from quadsitl import __version__
from quadsitl.core.params import ConfigError

# name → (module, one-line help)
COMMANDS = {
    "sim": ("quadsitl.runtime.cli", "run the MAVLink SITL server (the main job)"),
    "replay": ("quadsitl.runtime.tape", "fly a session recorded with `quadsitl sim --tape` again, no client"),
    "scenario": ("quadsitl.scenario.cli", "run an offline scenario (`paper` or a TOML file)"),
    "mission": ("quadsitl.scripted.cli", "fly a mission file against a simulator over MAVLink"),
    "view": ("quadsitl.viz.cli", "turn a MAVLink .tlog into a rerun recording, a web view or a map"),
    "montecarlo": ("quadsitl.montecarlo.cli",
                   "Monte-Carlo over sampled parameters (`paper` or a study file)"),
    "compare": ("quadsitl.compare.cli",
                "the paper's PID beside the geometric controller on identical conditions"),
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
        prog="quadsitl", allow_abbrev=False,
        description="MAVLink SITL quadrotor simulator: the 12-state Quad(+) model and its PID controller.",
    )
    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    # Only the chosen sub-command's module is imported; the others get a bare help line.
    chosen = next((a for a in argv if a in COMMANDS), None)
    for name, (module, help_text) in COMMANDS.items():
        # No abbreviations: `--persona` must not quietly mean `--personality`.
        p = sub.add_parser(name, help=help_text, description=help_text, allow_abbrev=False)
        p.set_defaults(_module=module, _parser=p)
        if name == chosen:
            mod = _load(module)
            if mod is not None:
                mod.add_arguments(p)
    return parser


def _refuse_unknown(parser: argparse.ArgumentParser, unknown: list[str]) -> None:
    """The sub-command's usage and an error naming the unknown arguments, with the nearest option
    for a misspelt one ("did you mean --speed?"); exits with status 2, as argparse does."""
    options = list(parser._option_string_actions)  # argparse keeps every option string here
    near = {word: match[0] for word in unknown if word.startswith("-")
            for match in [difflib.get_close_matches(word.split("=", 1)[0], options, n=1)] if match}
    text = "unrecognized arguments: " + " ".join(unknown)
    if len(near) == 1:
        text += f" (did you mean {next(iter(near.values()))}?)"
    elif near:
        text += " (did you mean " + ", ".join(f"{m} for {w}" for w, m in near.items()) + "?)"
    parser.error(text)


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    parser = build_parser(argv)
    if not argv:  # a bare `quadsitl`: what it can do, not an error about what is missing
        parser.print_help()
        return 0
    args, unknown = parser.parse_known_args(argv)
    mod = _load(args._module)
    if mod is None:
        print(f"quadsitl {args.command}: not built yet in this version", file=sys.stderr)
        return 2
    if unknown:
        _refuse_unknown(args._parser, unknown)
    try:
        return int(mod.run(args) or 0)
    except ConfigError as exc:
        print(f"quadsitl {args.command}: configuration error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130
