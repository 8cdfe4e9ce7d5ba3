"""Mission files: loading, and errors that name the line."""

from pathlib import Path

import pytest

from quadsitl.core.params import ConfigError
from quadsitl.mission import builtin, spec

EXAMPLES = Path(__file__).parent.parent / "examples" / "missions"


def write(tmp_path, text):
    p = tmp_path / "m.toml"
    p.write_text(text)
    return p


def test_example_and_builtins_load():
    m = spec.load(EXAMPLES / "offboard-roll.toml")
    assert [a.do for a in m.actions] == ["wait_vehicle", "set_param", "stream", "stream"]
    assert m.start_altitude == 10.0 and len(m.expectations) == 3
    for make in builtin.BUILT_IN.values():
        assert make().actions


@pytest.mark.parametrize("text,where,line", [
    ("[[action]]\ndo = \"fly\"\n", "action[0].do", 1),
    ("[[action]]\ndo = \"arm\"\n\n[[action]]\ndo = \"wait\"\nlenght = 3\n", "action[1].lenght", 6),
    ("[[action]]\ndo = \"wait\"\n", "action[0].duration", 1),
    ("[[action]]\ndo = \"arm\"\nat = 5\n[[action]]\ndo = \"land\"\nat = 2\n", "action[1].at", 6),
    ("timeout = 10\n[[action]]\ndo = \"arm\"\nat = 50\n", "action[0].at", 4),
    ("[[action]]\ndo = \"stream\"\nkind = \"attitude\"\nduration = 1\nthrust = 1.5\n", "action[0].thrust", 5),
    ("[[action]]\ndo = \"stream\"\nkind = \"dance\"\nduration = 1\n", "action[0].kind", 3),
    ("[[expect]]\nwhat = \"roll_deg\"\nnear = 1\nwithin = 1\nfrom = 3\nto = 1\n", "expect[0]", 1),
    ("[[expect]]\nwhat = \"speed\"\nabove = 1\nby = 3\n", "expect[0].what", 1),
    ("[[expect]]\nwhat = \"roll_deg\"\nnear = 1\nby = 3\n", "expect[0]", 1),
    ("colour = 1\n", "colour", 1),
])
def test_errors_name_the_key_and_line(tmp_path, text, where, line):
    with pytest.raises(ConfigError) as err:
        spec.load(write(tmp_path, text))
    msg = str(err.value)
    assert f"m.toml:{line}: {where}" in msg, msg
