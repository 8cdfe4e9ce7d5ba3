"""Parameter files, in a personality's names and units: QGroundControl's .params (tab-separated
`VEHICLE COMPONENT NAME VALUE TYPE`) and MAVProxy's .parm (`NAME VALUE`), both with '#' comments;
and the parameter storage behind `--eeprom` and MAV_CMD_PREFLIGHT_STORAGE.

A file is read whole before anything is applied: every unknown name, malformed line and refused
value is reported with its line, and one error means nothing is applied. A file is written whole
to a temporary file and renamed over the old one, so a reader never sees half of it. The format
written is QGroundControl's for a name ending in .params, MAVProxy's otherwise; either format is
read from any file, line by line.
"""

from __future__ import annotations

import os
from pathlib import Path

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from quadsitl.core.params import NAMES, PARAMS, Config, ConfigError, ParamName, by_name, suggest

QGC_SUFFIX = ".params"
AUTOPILOT_COMPONENT = mavlink.MAV_COMP_ID_AUTOPILOT1
_PARAM_TYPES = range(mavlink.MAV_PARAM_TYPE_UINT8, mavlink.MAV_PARAM_TYPE_REAL64 + 1)
_STACK = {"px4": "PX4 Pro", "ardupilot": "ArduPilot"}


def _unknown(name: str, personality: str) -> str:
    """Why a name is not one of the personality's, with the name it has there if it is the other's."""
    other = by_name(name)
    if other is not None:
        own = [n for n, b in NAMES[personality].items() if b.spec is other.spec]
        there = f"; {personality} calls it {own[0]}" if own else f"; {personality} has no such parameter"
        return f"{name} is not a parameter of {personality}{there}"
    return f"unknown parameter {name}{suggest(name, personality)}"


def _line(tokens: list[str]) -> tuple[str, str, str | None]:
    """(name, value text, error or None) of one line's tokens, in either format."""
    if len(tokens) == 2:
        return tokens[0], tokens[1], None
    if len(tokens) == 5:
        _vehicle, component, name, value, ptype = tokens
        if not (component.isdigit() and ptype.isdigit() and _vehicle.isdigit()):
            return name, value, "vehicle id, component id and type must be whole numbers"
        if int(component) != AUTOPILOT_COMPONENT:
            return name, value, f"component {component}: only the autopilot's (component 1) parameters exist here"
        if int(ptype) not in _PARAM_TYPES:
            return name, value, f"type {ptype} is not a MAV_PARAM_TYPE (1-10)"
        return name, value, None
    return "", "", ("expected NAME VALUE (MAVProxy .parm) or VEHICLE COMPONENT NAME VALUE TYPE "
                    "(QGroundControl .params)")


def parse(text: str, where: str, personality: str) -> dict[str, float]:
    """The values of a parameter file's text, by the simulator's names, in its units, in file order
    (a name given twice: the last). ConfigError listing every bad line, as "where:LINE: why"."""
    values: dict[str, float] = {}
    errors: list[str] = []
    for number, raw in enumerate(text.splitlines(), start=1):
        line = raw.split("#", 1)[0].strip()
        if not line:
            continue
        name, value_text, error = _line(line.replace(",", " ").split())
        n: ParamName | None = by_name(name, personality) if name else None
        if error is None and n is None:
            error = _unknown(name.upper(), personality)
        if error is None:
            try:
                value = float(value_text)
            except ValueError:
                error = f"{name}: {value_text!r} is not a number"
        if error is None:
            try:
                values[n.spec.name] = n.check(value, key=name)
            except ConfigError as exc:
                error = str(exc)
        if error is not None:
            errors.append(f"{where}:{number}: {error}")
    if errors:
        raise ConfigError("\n".join(errors))
    return values


def read(path: str | Path, personality: str) -> dict[str, float]:
    path = Path(path)
    try:
        text = path.read_text()
    except FileNotFoundError:
        raise ConfigError(f"{path}: no such file") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(f"{path}: cannot read: {getattr(exc, 'strerror', None) or exc}") from None
    return parse(text, str(path), personality)


def apply(config: Config, values: dict[str, float]) -> Config:
    """config with values (by the simulator's names, already checked) set."""
    for name, value in values.items():
        config = config.replace_param(name, value)
    return config


def _text(value: float, n: ParamName) -> str:
    # 15 significant digits: every value set from a decimal comes back as that decimal, and a
    # conversion's last-bit noise (0.3 m/s × 100 = 30.000000000000004 cm/s) does not show.
    return str(value) if n.kind is int else f"{value:.15g}"


def render(config: Config, personality: str, qgc: bool, sysid: int = 1,
           only: set[str] | None = None) -> str:
    """The personality's parameters (those of the quantities in `only`, by the simulator's names,
    when given) as a file's text, in the PARAM index order."""
    names = [n for n in NAMES[personality].values() if only is None or n.spec.name in only]
    if qgc:
        lines = [f"# Onboard parameters for Vehicle {sysid}", "#",
                 f"# Stack: {_STACK[personality]} (quadsitl sim, {personality} personality)", "#",
                 "# Vehicle-Id Component-Id Name Value Type"]
        for n in names:
            ptype = mavlink.MAV_PARAM_TYPE_INT32 if n.kind is int else mavlink.MAV_PARAM_TYPE_REAL32
            lines.append(f"{sysid}\t{AUTOPILOT_COMPONENT}\t{n.name}\t{_text(n.get(config), n)}\t{ptype}")
    else:
        lines = [f"# quadsitl sim parameters, {personality} personality (MAVProxy .parm: NAME VALUE)"]
        lines += [f"{n.name:<16} {_text(n.get(config), n)}" for n in names]
    return "\n".join(lines) + "\n"


def write(path: str | Path, text: str) -> None:
    """Replace the file at path with text at once (a temporary file renamed over it); OSError if
    it cannot be written."""
    path = Path(path)
    tmp = path.with_name(path.name + ".tmp")
    try:
        with open(tmp, "w") as f:
            f.write(text)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


def save(path: str | Path, config: Config, personality: str, sysid: int = 1) -> None:
    """`--save-params`: every parameter of the personality, in the format the file name asks for."""
    write(path, render(config, personality, str(path).endswith(QGC_SUFFIX), sysid))


class ParamStorage:
    """What an autopilot keeps in flash or EEPROM: the parameters set away from their defaults.

    In memory, or in a file (`--eeprom FILE`, read when the simulator starts and rewritten on every
    save) in the personality's names. The vehicle starts, and restarts after a reboot, with its
    defaults and these values over them."""

    def __init__(self, personality: str, path: str | Path | None = None, sysid: int = 1) -> None:
        self.personality = personality
        self.path = None if path is None else Path(path)
        self.sysid = sysid
        self.saved: dict[str, float] = {}
        if self.path is not None:
            if self.path.exists():
                self.saved = read(self.path, personality)
            else:
                self._write()  # created at once, as ArduPilot SITL creates eeprom.bin: a bad path fails now

    def apply(self, defaults: Config) -> Config:
        return apply(defaults, self.saved)

    def reload(self) -> None:
        """Read the file again, as an autopilot reads its flash (ConfigError if it has gone bad)."""
        if self.path is not None:
            self.saved = read(self.path, self.personality)

    def save(self, config: Config, defaults: Config) -> None:
        """Keep every parameter of the personality whose value differs from its default."""
        listed = {n.spec.name for n in NAMES[self.personality].values()}
        self.saved = {name: config.get_param(name) for name in PARAMS
                      if name in listed and config.get_param(name) != defaults.get_param(name)}
        self._write(config)

    def erase(self) -> None:
        """Forget every stored value (ArduPilot's PREFLIGHT_STORAGE 2): the next start has the defaults."""
        self.saved = {}
        self._write()

    def _write(self, config: Config | None = None) -> None:
        if self.path is None:
            return
        source = apply(Config(), self.saved) if config is None else config
        qgc = self.path.name.endswith(QGC_SUFFIX)
        write(self.path, render(source, self.personality, qgc, self.sysid, only=set(self.saved)))
