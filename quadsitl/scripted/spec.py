"""Mission files: a timeline of actions and a list of expectations on telemetry (docs/missions.md).

```toml
name = "takeoff-land"
timeout = 60.0                  # s of simulated time for the whole mission

[[action]]
do = "arm"
[[action]]
do = "takeoff"
altitude = 5.0
[[action]]
at = 20.0                       # mission time (s); default: as soon as the previous action is done
do = "land"
label = "land"                  # a name for `after`

[[expect]]                      # every sample from 12 s to 18 s
what = "altitude_m"
above = 4.0
from = 12.0
to = 18.0

[[expect]]                      # false when "land" starts, becomes true, and still true at 50 s
what = "landed"
equals = true
after = "land"
by = 50.0
```

Every key is checked; an error names the table, its index and its line in the file.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from quadsitl.core.params import ConfigError, read_toml

# action → {key: (type, required, doc)}
_NUM = "number"
ACTIONS: dict[str, dict[str, tuple[str, bool, str]]] = {
    "wait_vehicle": {},
    "set_param": {"name": ("str", True, "parameter name"), "value": (_NUM, True, "new value")},
    "arm": {"force": ("bool", False, "arm even if checks fail")},
    "disarm": {"force": ("bool", False, "disarm in the air")},
    "mode": {"name": ("str", True, "mode name, e.g. OFFBOARD, LOITER (px4) / GUIDED (ardupilot)")},
    "takeoff": {"altitude": (_NUM, True, "m above home"),
                "wait": ("bool", False, "wait until the altitude is reached (default true)")},
    "land": {"wait": ("bool", False, "wait until landed (default true)")},
    "hold": {},
    "upload_mission": {
        "file": ("str", True, "a QGroundControl .plan or a QGC WPL 110 file, relative to the mission file "
                              "(else to the current directory)"),
        "start": ("bool", False, "then MAV_CMD_MISSION_START: into the mission mode, and fly (default false)"),
    },
    "wait": {"duration": (_NUM, True, "s of simulated time")},
    "stream": {
        "kind": ("str", True, "attitude | rates | velocity | position"),
        "duration": (_NUM, True, "s of simulated time"),
        "rate_hz": (_NUM, False, "setpoints per simulated second (default 50)"),
        "offboard": ("bool", False, "switch to OFFBOARD/GUIDED after the first setpoints (default true)"),
        "roll_deg": (_NUM, False, "attitude"), "pitch_deg": (_NUM, False, "attitude"),
        "yaw_deg": (_NUM, False, "attitude, velocity, position"),
        "thrust": (_NUM, False, "0..1, attitude and rates"),
        "roll_rate_dps": (_NUM, False, "rates"), "pitch_rate_dps": (_NUM, False, "rates"),
        "yaw_rate_dps": (_NUM, False, "rates"),
        "vx": (_NUM, False, "velocity, m/s NED"), "vy": (_NUM, False, "velocity"),
        "vz": (_NUM, False, "velocity"),
        "x": (_NUM, False, "position, m NED"), "y": (_NUM, False, "position"),
        "z": (_NUM, False, "position"),
    },
}
STREAM_KINDS = ("attitude", "rates", "velocity", "position")
QUANTITIES = {
    "roll_deg": "ATTITUDE roll", "pitch_deg": "ATTITUDE pitch", "yaw_deg": "ATTITUDE yaw",
    "x_m": "LOCAL_POSITION_NED x", "y_m": "LOCAL_POSITION_NED y", "z_m": "LOCAL_POSITION_NED z",
    "altitude_m": "−LOCAL_POSITION_NED z", "vz_m_s": "LOCAL_POSITION_NED vz",
    "armed": "HEARTBEAT armed bit", "landed": "EXTENDED_SYS_STATE landed_state == ON_GROUND",
    "mode": "HEARTBEAT mode name",
    "mission_item": "MISSION_CURRENT seq: the item being flown",
    "mission_reached": "the MISSION_ITEM_REACHED seqs so far, in order (equals = [0, 1, 2] checks the order)",
}


@dataclass(frozen=True)
class Action:
    do: str
    at: float | None = None  # mission time; None: right after the previous action
    args: dict[str, Any] = field(default_factory=dict)
    line: int = 0
    label: str | None = None  # what an expectation's `after` may call it

    def ref(self, index: int) -> str:
        """How verdicts name this action."""
        return f"action '{self.label}'" if self.label else f"action[{index}] ({self.do})"


def find_action(actions: tuple[Action, ...] | list[Action], ref: Any) -> tuple[int, str]:
    """The index and display name of the action `ref` names: its label, or its index."""
    if isinstance(ref, str):
        for i, a in enumerate(actions):
            if a.label == ref:
                return i, a.ref(i)
        labels = [a.label for a in actions if a.label]
        raise ValueError(f"no action has label {ref!r} (labels: {', '.join(labels) or 'none'})")
    if isinstance(ref, int) and not isinstance(ref, bool):
        if 0 <= ref < len(actions):
            return ref, actions[ref].ref(ref)
        raise ValueError(f"no action[{ref}]: the mission has {len(actions)} actions (0 … {len(actions) - 1})")
    raise ValueError(f"expected an action's label or index, got {ref!r}")


@dataclass(frozen=True)
class Expectation:
    """What `what` must do in a window (docs/missions.md, "Expectations").

    - `t_from` and `t_to`: every sample in [t_from, t_to] satisfies the condition.
    - `by`: the condition becomes true (a false sample, then a true one) in the window, and the last
      sample at or before `by` satisfies it.
    - `reaches_by`: the condition becomes true in the window at or before `reaches_by`.
    The window of `by` / `reaches_by` starts at `t_from`, or when action `after` starts, or at the
    mission's start; it ends at the deadline. Starting true is not becoming true, so a vehicle
    already in the expected state cannot pass for an event that never happens.
    """

    what: str
    near: float | None = None
    within: float | None = None
    above: float | None = None
    below: float | None = None
    equals: Any = None
    t_from: float | None = None
    t_to: float | None = None
    by: float | None = None
    line: int = 0  # in the mission file; 0 for a built-in mission
    reaches_by: float | None = None
    after: int | None = None  # index of the action whose start opens the window
    after_name: str = ""  # how to name that action (Action.ref)

    @property
    def deadline(self) -> float | None:
        return self.by if self.by is not None else self.reaches_by

    @property
    def end(self) -> float:
        """The last mission time this expectation looks at."""
        return self.t_to if self.deadline is None else self.deadline

    @property
    def after_ref(self) -> str:
        return self.after_name or f"action[{self.after}]"

    @property
    def location(self) -> str:
        return f"line {self.line}" if self.line else "built-in"

    def describe(self) -> str:
        if self.near is not None:
            cond = f"within {self.within:g} of {self.near:g}"
        elif self.equals is not None:
            cond = f"== {self.equals}"
        else:
            parts = []
            if self.above is not None:
                parts.append(f"> {self.above:g}")
            if self.below is not None:
                parts.append(f"< {self.below:g}")
            cond = " and ".join(parts)
        if self.deadline is None:
            return f"{self.what} {cond} from t = {self.t_from:g} s to {self.t_to:g} s"
        when = f"by t = {self.by:g} s" if self.by is not None else f"reached by t = {self.reaches_by:g} s"
        if self.after is not None:
            when += f", after {self.after_ref}"
        elif self.t_from is not None:
            when += f", from t = {self.t_from:g} s"
        return f"{self.what} {cond} {when}"

    def holds(self, value: Any) -> bool:
        if self.equals is not None:
            return value == self.equals
        if value is None or (isinstance(value, float) and not math.isfinite(value)):
            return False
        if self.near is not None:
            return abs(value - self.near) <= self.within
        ok = True
        if self.above is not None:
            ok &= value > self.above
        if self.below is not None:
            ok &= value < self.below
        return bool(ok)


@dataclass(frozen=True)
class Mission:
    name: str
    actions: tuple[Action, ...]
    expectations: tuple[Expectation, ...] = ()
    timeout_s: float = 60.0
    start_altitude: float | None = None  # for --spawn / deterministic runs: start airborne there
    personality: str = "px4"
    record_from_s: float = 0.0  # mission time at which Table-4 style metrics start (paper)
    paper_metrics: bool = False


# --- loading -----------------------------------------------------------------------------------


class _Lines:
    """Find the line of the n-th [[table]] (and a key inside it) for error messages."""

    def __init__(self, text: str) -> None:
        self.lines = text.splitlines()

    def of(self, table: str, index: int | None = None, key: str | None = None) -> int:
        starts = [i for i, l in enumerate(self.lines) if re.match(rf"\s*\[\[\s*{table}\s*\]\]", l)]
        if index is None or index >= len(starts):
            start, end = 0, len(self.lines)
        else:
            start = starts[index]
            end = starts[index + 1] if index + 1 < len(starts) else len(self.lines)
            if key is None:
                return start + 1
        for i in range(start, end):
            if key is not None and re.match(rf"\s*{re.escape(key)}\s*=", self.lines[i]):
                return i + 1
        return start + 1


def _err(path: str, line: int, where: str, what: str) -> ConfigError:
    return ConfigError(f"{path}:{line}: {where}: {what}")


def _num(v: Any) -> bool:
    return not isinstance(v, bool) and isinstance(v, (int, float)) and math.isfinite(v)


def from_table(doc: dict[str, Any], text: str = "", path: str = "<mission>") -> Mission:
    lines = _Lines(text)
    allowed = {"name", "timeout", "action", "expect", "start_altitude", "personality"}
    for key in doc:
        if key not in allowed:
            raise _err(path, lines.of("", None, key), key,
                       f"unknown key (expected one of: {', '.join(sorted(allowed))})")
    timeout = doc.get("timeout", 60.0)
    if not _num(timeout) or timeout <= 0:
        raise _err(path, lines.of("", None, "timeout"), "timeout", f"must be > 0 s, got {timeout!r}")
    start_alt = doc.get("start_altitude")
    if start_alt is not None and (not _num(start_alt) or start_alt < 0):
        raise _err(path, lines.of("", None, "start_altitude"), "start_altitude",
                   f"must be ≥ 0 m, got {start_alt!r}")

    actions = []
    last_at = 0.0
    for i, a in enumerate(doc.get("action", [])):
        where = f"action[{i}]"
        line = lines.of("action", i)
        do = a.get("do")
        if do not in ACTIONS:
            raise _err(path, line, f"{where}.do", f"expected one of {', '.join(ACTIONS)}, got {do!r}")
        spec = ACTIONS[do]
        args = {}
        for key, value in a.items():
            if key in ("do", "at", "label"):
                continue
            if key not in spec:
                raise _err(path, lines.of("action", i, key), f"{where}.{key}",
                           f"unknown key for '{do}' (expected: {', '.join(spec) or 'none'})")
            typ = spec[key][0]
            ok = (_num(value) if typ == _NUM else isinstance(value, bool) if typ == "bool"
                  else isinstance(value, str))
            if not ok:
                raise _err(path, lines.of("action", i, key), f"{where}.{key}",
                           f"expected a {'finite number' if typ == _NUM else typ}, got {value!r}")
            args[key] = value
        for key, (_, required, _) in spec.items():
            if required and key not in args:
                raise _err(path, line, f"{where}.{key}", f"missing (required by '{do}')")
        at = a.get("at")
        if at is not None:
            if not _num(at) or at < 0:
                raise _err(path, lines.of("action", i, "at"), f"{where}.at",
                           f"must be a time ≥ 0 s, got {at!r}")
            if at < last_at:
                raise _err(path, lines.of("action", i, "at"), f"{where}.at",
                           f"{at} s comes before an earlier action at {last_at} s")
            if at > timeout:
                raise _err(path, lines.of("action", i, "at"), f"{where}.at",
                           f"{at} s is after the mission timeout {timeout} s")
            last_at = at
        if do == "stream":
            if args["kind"] not in STREAM_KINDS:
                raise _err(path, lines.of("action", i, "kind"), f"{where}.kind",
                           f"expected one of {', '.join(STREAM_KINDS)}, got {args['kind']!r}")
            if args["duration"] <= 0:
                raise _err(path, lines.of("action", i, "duration"), f"{where}.duration", "must be > 0 s")
            rate = args.get("rate_hz", 50.0)
            if not 0 < rate <= 1000:
                raise _err(path, lines.of("action", i, "rate_hz"), f"{where}.rate_hz",
                           f"must be in (0, 1000] Hz, got {rate!r}")
            thrust = args.get("thrust")
            if thrust is not None and not 0.0 <= thrust <= 1.0:
                raise _err(path, lines.of("action", i, "thrust"), f"{where}.thrust",
                           f"must be in [0, 1], got {thrust!r}")
        if do == "upload_mission":
            args["plan"] = _plan(args["file"], path, lines.of("action", i, "file"), f"{where}.file")
        if do == "wait" and args["duration"] <= 0:
            raise _err(path, lines.of("action", i, "duration"), f"{where}.duration", "must be > 0 s")
        label = a.get("label")
        if label is not None:
            if not isinstance(label, str) or not label:
                raise _err(path, lines.of("action", i, "label"), f"{where}.label",
                           f"expected a non-empty string, got {label!r}")
            if any(b.label == label for b in actions):
                raise _err(path, lines.of("action", i, "label"), f"{where}.label",
                           f"{label!r} already labels an earlier action")
        actions.append(Action(do, at, args, line, label))

    expectations = []
    for i, e in enumerate(doc.get("expect", [])):
        where = f"expect[{i}]"
        line = lines.of("expect", i)
        known = {"what", "near", "within", "above", "below", "equals", "from", "to", "by", "reaches_by",
                 "after"}
        for key in e:
            if key not in known:
                raise _err(path, lines.of("expect", i, key), f"{where}.{key}",
                           f"unknown key (expected one of: {', '.join(sorted(known))})")
        what = e.get("what")
        if what not in QUANTITIES:
            raise _err(path, line, f"{where}.what", f"expected one of {', '.join(QUANTITIES)}, got {what!r}")
        for key in ("near", "within", "above", "below", "from", "to", "by", "reaches_by"):
            if key in e and not _num(e[key]):
                raise _err(path, lines.of("expect", i, key), f"{where}.{key}",
                           f"expected a finite number, got {e[key]!r}")
        if ("near" in e) != ("within" in e):
            raise _err(path, line, where, "'near' and 'within' go together")
        conds = sum(k in e for k in ("near", "equals")) + (1 if ("above" in e or "below" in e) else 0)
        if conds != 1:
            raise _err(path, line, where, "give exactly one condition: near/within, above/below, or equals")
        after, after_name = _window(e, i, actions, timeout, lines, path)
        expectations.append(Expectation(
            what, e.get("near"), e.get("within"), e.get("above"), e.get("below"), e.get("equals"),
            e.get("from"), e.get("to"), e.get("by"), line, e.get("reaches_by"), after, after_name))

    personality = doc.get("personality", "px4")
    if personality not in ("px4", "ardupilot"):
        raise _err(path, lines.of("", None, "personality"), "personality",
                   f"expected px4 or ardupilot, got {personality!r}")
    return Mission(str(doc.get("name", Path(path).stem)), tuple(actions), tuple(expectations),
                   float(timeout), start_alt, personality)


def _plan(name: str, path: str, line: int, where: str):
    """The plan file of an upload_mission action: next to the mission file, else in the current
    directory; loaded now, so that a bad file is reported with the mission's line."""
    from quadsitl.scripted.plans import load_plan

    found = Path(path).parent / name
    try:
        return load_plan(found if found.exists() or not Path(name).exists() else Path(name))
    except ConfigError as exc:
        raise _err(path, line, where, str(exc)) from None


def _window(e: dict[str, Any], i: int, actions: list[Action], timeout: float, lines: _Lines,
            path: str) -> tuple[int | None, str]:
    """Check the keys that say when expect[i] is judged; return its `after` action (index, name)."""
    where, line = f"expect[{i}]", lines.of("expect", i)
    ends = [k for k in ("to", "by", "reaches_by") if k in e]
    if len(ends) != 1:
        raise _err(path, line, where,
                   "give one of: a window (from, to: every sample holds), a deadline (by: becomes true "
                   "and still holds then) or reaches_by (becomes true by then)"
                   + (f"; got {', '.join(ends)}" if ends else ""))
    end = e[ends[0]]
    if "to" in e and "after" in e:
        raise _err(path, lines.of("expect", i, "after"), f"{where}.after",
                   "'after' starts a by / reaches_by window; a from/to window is in mission times")
    if "to" in e and not ("from" in e and e["from"] <= e["to"]):
        raise _err(path, line, where, "a window needs from ≤ to")
    if "from" in e and "after" in e:
        raise _err(path, line, where, "give the window's start as 'from' (a mission time) or 'after' "
                                      "(an action), not both")
    if "from" in e and e["from"] > end:
        raise _err(path, line, where, f"the window starts at {e['from']} s, after its deadline {end} s")
    if end > timeout:
        raise _err(path, line, where, f"ends at {end} s, after the mission timeout {timeout} s")
    if "after" not in e:
        return None, ""
    try:
        return find_action(actions, e["after"])
    except ValueError as exc:
        raise _err(path, lines.of("expect", i, "after"), f"{where}.after", str(exc)) from None


def load(path: str | Path) -> Mission:
    doc, text = read_toml(path)
    return from_table(doc, text, str(path))
