"""Mission files: loading, and errors that name the line."""

from pathlib import Path

import pytest

from quadsitl.core.params import ConfigError
from quadsitl.scripted import builtin, spec

EXAMPLES = Path(__file__).parent.parent / "examples" / "missions"


LAND = '[[action]]\ndo = "land"\nlabel = "down"\n'  # lines 1-3
EXPECT = '[[expect]]\nwhat = "landed"\nequals = true\n'  # lines 4-6 (the key after it: line 7)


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
    # windows of by / reaches_by
    (LAND + EXPECT + "by = 30\nreaches_by = 20\n", "expect[0]", 4),
    (LAND + EXPECT, "expect[0]", 4),
    (LAND + EXPECT + "by = 30\nto = 40\n", "expect[0]", 4),
    (LAND + EXPECT + "by = 30\nafter = \"dwon\"\n", "expect[0].after", 8),
    (LAND + EXPECT + "by = 30\nafter = 1\n", "expect[0].after", 8),
    (LAND + EXPECT + "by = 30\nafter = -1\n", "expect[0].after", 8),
    (LAND + EXPECT + "by = 30\nafter = true\n", "expect[0].after", 8),
    (LAND + EXPECT + "by = 30\nafter = \"down\"\nfrom = 2\n", "expect[0]", 4),
    (LAND + EXPECT + "from = 1\nto = 30\nafter = \"down\"\n", "expect[0].after", 9),
    (LAND + EXPECT + "reaches_by = 10\nfrom = 20\n", "expect[0]", 4),
    (LAND + EXPECT + "reaches_by = 100\n", "expect[0]", 4),
    (LAND + EXPECT + "reaches_by = \"soon\"\n", "expect[0].reaches_by", 7),
    ("[[action]]\ndo = \"arm\"\nlabel = \"a\"\n[[action]]\ndo = \"land\"\nlabel = \"a\"\n",
     "action[1].label", 6),
    ("[[action]]\ndo = \"arm\"\nlabel = 3\n", "action[0].label", 3),
    ("[[action]]\ndo = \"arm\"\nlabel = \"\"\n", "action[0].label", 3),
])
def test_errors_name_the_key_and_line(tmp_path, text, where, line):
    with pytest.raises(ConfigError) as err:
        spec.load(write(tmp_path, text))
    msg = str(err.value)
    assert f"m.toml:{line}: {where}" in msg, msg


def test_after_names_an_action_by_label_or_index(tmp_path):
    text = ('[[action]]\ndo = "arm"\n[[action]]\ndo = "land"\nlabel = "down"\n'
            '[[expect]]\nwhat = "landed"\nequals = true\nby = 30\nafter = "down"\n'
            '[[expect]]\nwhat = "armed"\nequals = true\nreaches_by = 5\nafter = 0\n'
            '[[expect]]\nwhat = "landed"\nequals = true\nby = 30\nfrom = 2\n')
    m = spec.load(write(tmp_path, text))
    assert m.actions[1].label == "down" and "label" not in m.actions[1].args
    by, reaches, since = m.expectations
    assert (by.after, by.by, by.reaches_by) == (1, 30.0, None)
    assert (reaches.after, reaches.reaches_by) == (0, 5.0)
    assert (since.after, since.t_from) == (None, 2.0)
    assert "after action 'down'" in by.describe() and "after action[0] (arm)" in reaches.describe()
    assert by.location == "line 6"
