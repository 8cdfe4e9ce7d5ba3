"""The paper's scenario over Table 2's uncertainties, once per controller: `quadsitl montecarlo
paper`'s study (montecarlo/study.py) with the vehicle of the comparison's `ideal` condition (the
quaternion body) and ATT_CTRL set, flown by the same batch code and summarised by the same
summary (its Table 4 metrics, with the ±5 % settling band of docs/conventions.md)."""

from __future__ import annotations

import dataclasses
from typing import Any

from quadsitl.compare.study import CONDITIONS, CONTROLLERS
from quadsitl.montecarlo import sampling
from quadsitl.montecarlo.cli import run_study
from quadsitl.montecarlo.study import Study
from quadsitl.montecarlo.summary import summarise
from quadsitl.scenario import definition

CONDITION = "ideal"
DISTRIBUTION = "uniform"


def study(controller: int, samples: int, seed: int) -> Study:
    config = CONDITIONS[CONDITION](seed).replace_param("ATT_CTRL", controller)
    scenario = dataclasses.replace(definition.paper(), config=config)
    return Study(scenario, sampling.paper_sampled(DISTRIBUTION), samples, seed,
                 distribution=DISTRIBUTION)


def run(samples: int, seed: int) -> dict[str, Any]:
    """comparison.json's "montecarlo": per controller, the summary without its worst cases."""
    out: dict[str, Any] = {"condition": CONDITION, "samples": samples, "seed": seed,
                           "distribution": DISTRIBUTION}
    for name, value in CONTROLLERS.items():
        s = study(value, samples, seed)
        summary = summarise(s, *run_study(s))
        for ch in summary["channels"].values():
            ch.pop("worst")
        out[name] = {k: summary[k] for k in ("fraction_diverged", "fraction_status_not_ok",
                                              "channels")}
        out.setdefault("parameters", summary["parameters"])
        out.setdefault("definitions", summary["definitions"])
    return out
