"""docs/scenarios.md: its table of timeline keys is timeline.FIELDS, and every example in it runs."""

from __future__ import annotations

import dataclasses
import re
import tomllib
from pathlib import Path

import pytest

from quadsitl.montecarlo import study
from quadsitl.montecarlo.cli import run_study
from quadsitl.scenario import definition, runner, timeline

DOC = (Path(__file__).parent.parent / "docs" / "scenarios.md").read_text()
EXAMPLES = re.findall(r"```toml\n(.*?)```", DOC, re.S)


def test_the_timeline_table_is_the_declaration():
    rows = re.findall(r"^\| `([a-z_]+)` \| ([^|]+) \| ([^|]+) \|$", DOC, re.M)
    documented = {key: (unit.strip(), text.strip()) for key, unit, text in rows if key in timeline.FIELDS}
    assert documented == {k: (f.unit, f.doc) for k, f in timeline.FIELDS.items()}


def test_there_are_scenario_and_study_examples():
    kinds = ["[sample." in text for text in EXAMPLES]
    assert kinds.count(False) >= 4 and kinds.count(True) >= 2


@pytest.mark.parametrize("text", EXAMPLES, ids=lambda t: t.split("\n", 1)[0])
def test_every_example_runs(tmp_path, text):
    if "[sample." in text:
        path = tmp_path / "study.toml"
        path.write_text(text)
        s = dataclasses.replace(study.load(path), samples=64)
        params, status, metrics = run_study(s)
        assert params.shape == (64, len(s.sampled)) and (status == 0).all()
        assert metrics.shape[1] == len(s.channels()) >= 1
    else:
        result = runner.run(definition.from_table(tomllib.loads(text), name="doc"))
        assert result.status == "ok" and result.metrics["channels"]
        for m in result.metrics["channels"].values():
            assert m["command"] == 0.0 or m["settling_time_s"] is not None, m  # the steps settle
