"""What a Monte-Carlo flies: a scenario, the parameters it samples and how, the seed and the count.

`paper_study` is `quadsitl montecarlo paper` (Table 2's five uncertain parameters on the paper's
scenario); `load(path)` reads a study file (docs/scenarios.md, "Monte-Carlo studies"):

    scenario = "paper"          # a built-in name, a scenario file (relative to this file), or a table
    samples = 10000
    seed = 1
    integrator = "euler"        # optional: replaces the scenario's
    [sample.ATT_ROLL_P]
    distribution = "normal"     # uniform (low, high) | normal (mean, sigma, truncate = 3) | table2
    mean = 0.2
    sigma = 0.02

Every key is checked, and the error names it: an unknown parameter (with the nearest name), a bad
range, a parameter the physics does not read, a switch, one the scenario's timeline also sets.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from quadsitl.core import kernel
from quadsitl.core import record as rec
from quadsitl.core.fleet import write_params
from quadsitl.core.params import PARAMS, ConfigError, read_toml, suggest
from quadsitl.montecarlo import sampling
from quadsitl.montecarlo.sampling import Sampled
from quadsitl.scenario import definition, timeline
from quadsitl.scenario.definition import Scenario

DEFAULT_SAMPLES = 10_000
_KEYS = {"scenario", "samples", "seed", "integrator", "sample"}
_DISTRIBUTION_KEYS = {
    "uniform": ({"low", "high"}, set()),  # (required, optional) besides `distribution`
    "normal": ({"mean", "sigma"}, {"truncate"}),
    "table2": (set(), set()),
}


@dataclass(frozen=True)
class Study:
    scenario: Scenario
    sampled: tuple[Sampled, ...]
    samples: int = DEFAULT_SAMPLES
    seed: int = 0
    file: str | None = None  # the study file; None for the built-in `paper`
    distribution: str = "per parameter"  # `paper`: the one distribution of all five

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(s.name for s in self.sampled)

    def plan(self) -> timeline.Plan:
        return timeline.plan(self.scenario.timeline, self.scenario.dt, self.scenario.n_steps)

    def channels(self) -> tuple[str, ...]:
        """The channels with metrics (those the timeline commands), in timeline.CHANNELS order."""
        return tuple(self.plan().windows)

    def with_integrator(self, integrator: str) -> Study:
        if integrator not in kernel.INTEGRATORS:
            raise ConfigError(f"integrator: expected one of {', '.join(kernel.INTEGRATORS)}, "
                              f"got {integrator!r}")
        return dataclasses.replace(
            self, scenario=dataclasses.replace(self.scenario, integrator=integrator))


def paper_study(seed: int = 0, samples: int = DEFAULT_SAMPLES, distribution: str = "uniform",
                integrator: str = "euler") -> Study:
    """`quadsitl montecarlo paper`: the paper's scenario over Table 2's uncertainties."""
    return Study(definition.paper(), sampling.paper_sampled(distribution), samples, seed,
                 distribution=distribution).with_integrator(integrator)


def load(path: str | Path) -> Study:
    doc, _ = read_toml(path)
    where = f"{path}: "
    for key in doc:
        if key not in _KEYS:
            raise ConfigError(f"{where}{key}: unknown key (a study file has: "
                              f"{', '.join(sorted(_KEYS))}; scenario keys go in its scenario file "
                              "or a [scenario] table)")
    scenario = _scenario(doc.get("scenario"), Path(path), where)
    samples = _whole(doc.get("samples", DEFAULT_SAMPLES), f"{where}samples", 1)
    seed = _whole(doc.get("seed", 0), f"{where}seed", 0)
    study = Study(scenario, (), samples, seed, file=str(path))
    if "integrator" in doc:
        try:
            study = study.with_integrator(doc["integrator"])
        except ConfigError as exc:
            raise ConfigError(f"{where}{exc}") from None
    if not study.channels():
        raise ConfigError(f"{where}scenario: its timeline commands none of roll_deg, pitch_deg, "
                          "yaw_deg, zdot: the Monte-Carlo would have no response to measure")
    tables = doc.get("sample")
    if not isinstance(tables, dict) or not tables:
        raise ConfigError(f"{where}sample: expected one [sample.NAME] table per sampled parameter")
    sampled: list[Sampled] = []
    for key, table in tables.items():
        s = _sampled(key, table, study.scenario, f"{where}sample.{key}")
        if any(p.name == s.name for p in sampled):
            raise ConfigError(f"{where}sample.{key}: {s.name} is sampled twice")
        sampled.append(s)
    return dataclasses.replace(study, sampled=tuple(sampled))


def _scenario(value: Any, path: Path, where: str) -> Scenario:
    if isinstance(value, dict):
        return definition.from_table(value, name=path.stem, where=f"{where}scenario.")
    if not isinstance(value, str):
        raise ConfigError(f"{where}scenario: expected a built-in name "
                          f"({', '.join(definition.BUILT_IN)}), a scenario file or a [scenario] table")
    if value in definition.BUILT_IN:
        return definition.BUILT_IN[value]()
    file = path.parent / value
    if not file.exists():
        raise ConfigError(f"{where}scenario: {value!r} is neither built in "
                          f"({', '.join(definition.BUILT_IN)}) nor a file (looked for {file})")
    return definition.load(file)


def _whole(value: Any, key: str, least: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < least:
        raise ConfigError(f"{key}: expected a whole number ≥ {least}, got {value!r}")
    return value


def _sampled(key: str, table: Any, scenario: Scenario, here: str) -> Sampled:
    name = key.upper()
    if name not in PARAMS:
        raise ConfigError(f"{here}: unknown parameter{suggest(name)}")
    spec = PARAMS[name]
    if spec.state is None:
        raise ConfigError(f"{here}: the autopilot's parameter, not the physics': the Monte-Carlo "
                          "flies the physics only, so sampling it would change nothing")
    if spec.kind is int:
        raise ConfigError(f"{here}: a switch (whole numbers only); it cannot be sampled")
    for i, step in enumerate(scenario.timeline):
        if any(p == name for p, _ in step.params):
            raise ConfigError(f"{here}: the scenario's timeline also sets it (setpoint[{i}]); "
                              "sample it or set it, not both")
    if not isinstance(table, dict):
        raise ConfigError(f"{here}: expected a table with distribution = \"uniform\", \"normal\" or "
                          "\"table2\"")
    dist = table.get("distribution")
    if dist not in _DISTRIBUTION_KEYS:
        raise ConfigError(f"{here}.distribution: expected \"uniform\" (low, high), \"normal\" (mean, "
                          f"sigma, truncate) or \"table2\", got {dist!r}")
    required, optional = _DISTRIBUTION_KEYS[dist]
    for k in table:
        if k != "distribution" and k not in required | optional:
            raise ConfigError(f"{here}.{k}: unknown key for a {dist} distribution (expected: "
                              f"{', '.join(sorted(required | optional)) or 'none'})")
    for k in sorted(required):
        if k not in table:
            raise ConfigError(f"{here}.{k}: missing (a {dist} distribution needs "
                              f"{', '.join(sorted(required))})")
    g = {k: definition.finite_number(v, f"{here}.{k}")
         for k, v in table.items() if k != "distribution"}
    if dist == "uniform":
        if not g["low"] < g["high"]:
            raise ConfigError(f"{here}.high: {g['high']} must be above low = {g['low']}")
        s = Sampled(name, "uniform", (g["low"] + g["high"]) / 2, (g["high"] - g["low"]) / 2,
                    g["low"], g["high"], described=(("distribution", "uniform"), ("low", g["low"]),
                                                    ("high", g["high"])))
        ends = (("low", s.low), ("high", s.high))
    elif dist == "normal":
        t = g.get("truncate", sampling.TRUNCATE_SIGMA)
        if g["sigma"] <= 0.0:
            raise ConfigError(f"{here}.sigma: must be > 0, got {g['sigma']}")
        if t <= 0.0:
            raise ConfigError(f"{here}.truncate: must be > 0 (in σ), got {t}")
        s = Sampled(name, "normal", g["mean"], g["sigma"] * t, g["mean"] - t * g["sigma"],
                    g["mean"] + t * g["sigma"], t,
                    described=(("distribution", "normal"), ("mean", g["mean"]),
                               ("sigma", g["sigma"]), ("truncate", t)))
        ends = ((f"sigma: mean − {t:g}σ", s.low), (f"sigma: mean + {t:g}σ", s.high))
    else:
        if spec.uncertainty is None:
            raise ConfigError(f"{here}.distribution: {name} has no declared uncertainty (Table 2 "
                              f"gives one for {', '.join(sampling.UNCERTAIN)})")
        s = dataclasses.replace(sampling.table2(name, nominal=scenario.config.get_param(name)),
                                described=(("distribution", "table2"),))
        ends = (("distribution: the low end", s.low), ("distribution: the high end", s.high))
    for label, value in ends:
        try:
            write_params(np.zeros(rec.WIDTH), scenario.config.replace_param(name, value), scenario.dt)
        except ConfigError as exc:
            raise ConfigError(f"{here}.{label} = {value:g} cannot be flown: {exc}") from None
    return s
