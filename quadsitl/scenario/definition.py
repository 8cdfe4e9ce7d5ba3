"""A scenario: vehicle, initial state, integrator, horizon and a timeline of entries.

`paper()` is section 4 of the paper; `load(path)` reads the same from a TOML file (see
docs/scenarios.md and examples/step.toml). Every key is checked: an unknown key or an impossible
value raises ConfigError naming it. What a timeline entry can set is declared in timeline.py.
"""

from __future__ import annotations

import difflib
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from quadsitl.core import kernel
from quadsitl.core import record as rec
from quadsitl.core.fleet import write_params
from quadsitl.core.params import (
    AIRFRAMES, PARAMS, Config, ConfigError, apply_params, paper as paper_config, read_toml,
    wind_without_effect,
)
from quadsitl.scenario import timeline as tl
from quadsitl.scenario.timeline import SetpointStep


@dataclass(frozen=True)
class Scenario:
    name: str
    config: Config = field(default_factory=paper_config)
    airframe: str = "paper"
    integrator: str = "euler"
    dt: float = 0.01
    duration_s: float = 2.0
    initial_state: tuple[float, ...] = (0.0,) * 12
    armed: bool = True
    timeline: tuple[SetpointStep, ...] = ()

    @property
    def n_steps(self) -> int:
        return round(self.duration_s / self.dt)


def paper() -> Scenario:
    """Paper section 4: hover at (0, 0, −5) m; at t = 0 roll −10°, pitch +10°, yaw +10°, ż = +1 m/s;
    explicit Euler, dt = 0.01 s, 2 s."""
    return Scenario(
        name="paper",
        initial_state=(0.0, 0.0, -5.0) + (0.0,) * 9,
        timeline=(SetpointStep.of(0.0, roll_deg=-10.0, pitch_deg=10.0, yaw_deg=10.0, zdot=1.0),),
    )


BUILT_IN = {"paper": paper}


def air_notes(scenario: Scenario) -> list[str]:
    """What the SITL says by STATUSTEXT when a wind is set that cannot move the vehicle, for each
    time the scenario's parameters (its [params], then each timeline entry's) give a new reason:
    the paper airframe's Euler-angle body is the paper's drag-free equations, so air moving past it
    exerts no force (docs/environment.md)."""
    notes, said = [], None
    config = scenario.config
    for t, params in ((0.0, ()), *((step.t, step.params) for step in scenario.timeline)):
        for name, value in params:
            config = config.replace_param(name, value)
        note = wind_without_effect(config)
        if note is not None and note != said:
            notes.append(f"{note} (from t = {t:g} s): the wind is computed and recorded, but the "
                         "vehicle flies as in still air")
        said = note
    return notes


def finite_number(value: Any, key: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ConfigError(f"{key}: expected a finite number, got {value!r}")
    return float(value)


def _vector(value: Any, key: str, n: int = 3) -> tuple[float, ...]:
    if not isinstance(value, list) or len(value) != n:
        raise ConfigError(f"{key}: expected a list of {n} numbers, got {value!r}")
    return tuple(finite_number(v, f"{key}[{i}]") for i, v in enumerate(value))


def _check_keys(table: dict[str, Any], allowed: set[str], where: str) -> None:
    for key in table:
        if key not in allowed:
            raise ConfigError(f"{where}{key}: unknown key (expected one of: {', '.join(sorted(allowed))})")


def _entry(step: Any, here: str, config: Config, dt: float,
           duration: float) -> tuple[SetpointStep, Config]:
    """One [[setpoint]] table → the entry and the parameters as it leaves them."""
    if not isinstance(step, dict):
        raise ConfigError(f"{here[:-1]}: expected a table")
    if "t" not in step:
        raise ConfigError(f"{here}t: missing (every setpoint step needs a time)")
    t = finite_number(step["t"], f"{here}t")
    if not 0.0 <= t <= duration:
        raise ConfigError(f"{here}t: {t} s is outside the horizon [0, {duration}] s")
    params, setpoints = [], []
    for key, value in step.items():
        if key == "t":
            continue
        if key.isupper():
            config = apply_params(config, {key: value}, where=here[:-1])
            if PARAMS[key].state is None:
                raise ConfigError(f"{here}{key}: the autopilot's parameter, not the physics': an "
                                  "offline scenario flies no autopilot, so it would change nothing")
            try:
                write_params(np.zeros(rec.WIDTH), config, dt)
            except ConfigError as exc:
                raise ConfigError(f"{here}{exc}") from None
            params.append((key, config.get_param(key)))
        elif key in tl.FIELDS:
            setpoints.append((key, _setpoint_value(key, value, here, config)))
        else:
            raise ConfigError(f"{here}{key}: unknown key (expected t, a setpoint key "
                              f"{', '.join(tl.FIELDS)}, or a parameter NAME in upper case)"
                              f"{_key_hint(key)}")
    try:
        tl.check([k for k, _ in setpoints])
    except ConfigError as exc:
        raise ConfigError(f"{here}{exc}") from None
    return SetpointStep(t, tuple(setpoints), tuple(params)), config


def _setpoint_value(key: str, value: Any, here: str, config: Config) -> float:
    v = finite_number(value, f"{here}{key}")
    f = tl.FIELDS[key]
    if not f.lo <= v <= f.hi:
        raise ConfigError(f"{here}{key}: {v} is outside [{f.lo:g}, {f.hi:g}] ({f.unit})")
    if key in ("roll_deg", "pitch_deg") and abs(v) >= config.plant.tilt_guard_deg:
        raise ConfigError(f"{here}{key}: {v}° is beyond the singularity guard")
    return v


def _key_hint(key: str) -> str:
    if key.upper() in PARAMS:
        return f"; parameters are written in upper case: {key.upper()}"
    close = difflib.get_close_matches(key, tl.FIELDS, n=1)
    return f" (did you mean {close[0]}?)" if close else ""


def from_table(doc: dict[str, Any], name: str, where: str = "") -> Scenario:
    _check_keys(doc, {"name", "airframe", "integrator", "dt", "duration", "params", "initial",
                      "setpoint"}, where)
    airframe = doc.get("airframe", "paper")
    if airframe not in AIRFRAMES:
        raise ConfigError(f"{where}airframe: expected one of {', '.join(AIRFRAMES)}, got {airframe!r}")
    config = AIRFRAMES[airframe]()
    params = doc.get("params", {})
    if not isinstance(params, dict):
        raise ConfigError(f"{where}params: expected a table of PARAM = value")
    config = apply_params(config, params, where=f"{where}params")
    integrator = doc.get("integrator", "euler")
    if integrator not in kernel.INTEGRATORS:
        raise ConfigError(f"{where}integrator: expected one of {', '.join(kernel.INTEGRATORS)}, "
                          f"got {integrator!r}")
    dt = finite_number(doc.get("dt", 0.01), f"{where}dt")
    if dt <= 0:
        raise ConfigError(f"{where}dt: must be > 0 s, got {dt!r}")
    duration = finite_number(doc.get("duration", 2.0), f"{where}duration")
    if duration <= 0 or duration / dt > 1e8:
        raise ConfigError(f"{where}duration: must be > 0 s and at most 1e8 steps, got {duration!r}")

    initial = doc.get("initial", {})
    if not isinstance(initial, dict):
        raise ConfigError(f"{where}initial: expected a table")
    _check_keys(initial, {"position", "velocity", "attitude_deg", "rates", "armed"}, f"{where}initial.")
    pos = _vector(initial.get("position", [0.0, 0.0, -5.0]), f"{where}initial.position")
    vel = _vector(initial.get("velocity", [0.0, 0.0, 0.0]), f"{where}initial.velocity")
    att = _vector(initial.get("attitude_deg", [0.0, 0.0, 0.0]), f"{where}initial.attitude_deg")
    rates = _vector(initial.get("rates", [0.0, 0.0, 0.0]), f"{where}initial.rates")
    if abs(att[1]) >= config.plant.tilt_guard_deg:
        raise ConfigError(f"{where}initial.attitude_deg[1]: pitch {att[1]}° is beyond the "
                          f"singularity guard ±{config.plant.tilt_guard_deg}°")
    armed = initial.get("armed", True)
    if not isinstance(armed, bool):
        raise ConfigError(f"{where}initial.armed: expected true or false, got {armed!r}")

    steps = doc.get("setpoint", [])
    if not isinstance(steps, list):
        raise ConfigError(f"{where}setpoint: expected an array of tables ([[setpoint]])")
    timeline = []
    flown = config  # the parameters as the timeline leaves them, entry by entry
    for i, step in enumerate(steps):
        entry, flown = _entry(step, f"{where}setpoint[{i}].", flown, dt, duration)
        if timeline and entry.t < timeline[-1].t:
            raise ConfigError(f"{where}setpoint[{i}].t: {entry.t} s comes before the previous step "
                              f"at {timeline[-1].t} s")
        timeline.append(entry)

    return Scenario(
        name=str(doc.get("name", name)),
        config=config,
        airframe=airframe,
        integrator=integrator,
        dt=dt,
        duration_s=duration,
        initial_state=pos + vel + tuple(math.radians(a) for a in att) + rates,
        armed=armed,
        timeline=tuple(timeline),
    )


def load(path: str | Path) -> Scenario:
    doc, _ = read_toml(path)
    return from_table(doc, name=Path(path).stem, where=f"{path}: ")


def resolve(name_or_path: str) -> Scenario:
    if name_or_path in BUILT_IN:
        return BUILT_IN[name_or_path]()
    if name_or_path.endswith(".toml") or Path(name_or_path).exists():
        return load(name_or_path)
    raise ConfigError(f"scenario: unknown {name_or_path!r} (built in: {', '.join(BUILT_IN)}, or a .toml file)")
