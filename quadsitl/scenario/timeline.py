"""A scenario's timeline: what an entry (`[[setpoint]]`) can set, declared once, and how it is flown.

`FIELDS` is the one table of setpoint keys — unit, the record column an entry writes, the kernel
mode bit that has the kernel follow it, and the conversion on the way in. The loader
(definition.py) checks entries against it, `plan` turns a timeline into the record writes of each
step and the windows the metrics are taken over, `apply` writes one entry into a batch of rows
(the offline runner's one vehicle, a Monte-Carlo chunk's thousands), and docs/scenarios.md lists it.
Upper-case keys of an entry are parameters (quadsitl.core.params), applied before its setpoints.

The references are grouped by the axis they steer, and each axis follows one source at a time:

| axis | sources |
|---|---|
| horizontal (roll and pitch references) | angles roll_deg, pitch_deg; body rates roll_rate_dps, pitch_rate_dps; target x, y, vx, vy |
| heading (yaw reference) | angle yaw_deg; body rate yaw_rate_dps |
| vertical | zdot (the ż loop); thrust (collective, replaces the ż loop); target z, vz |

An entry switches each axis it names to the source of its keys and leaves the others as they are;
keys it does not name keep their values. `check` refuses what contradicts itself within one entry:
two sources on one axis, and angles together with rates (body rates move all three references
along the Euler kinematics, so an angle named beside them would not hold).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from quadsitl.core import record as rec
from quadsitl.core.params import ConfigError

HORIZONTAL, HEADING, VERTICAL = "horizontal", "heading", "vertical"
ANGLE, RATE, TARGET, CLIMB, THRUST = "angle", "rate", "target", "climb", "thrust"


@dataclass(frozen=True)
class Field:
    """One setpoint key of a timeline entry."""

    unit: str
    doc: str
    column: int  # the record column it is written to, in SI units
    axis: str  # HORIZONTAL, HEADING or VERTICAL: the references it steers
    source: str  # ANGLE, RATE, TARGET, CLIMB or THRUST: how it steers them
    mode: int  # the record.MODE_* bit that has the kernel follow it (0: the attitude and ż loops)
    to_record: str = ""  # "" as given, "rad" degrees to radians, "t_max" fraction of T_max to N
    channel: str | None = None  # the metrics channel whose command it is
    lo: float = -math.inf
    hi: float = math.inf


FIELDS: dict[str, Field] = {
    "roll_deg": Field("deg", "roll reference φ", rec.C_PHI, HORIZONTAL, ANGLE, 0, "rad", "roll"),
    "pitch_deg": Field("deg", "pitch reference θ", rec.C_THETA, HORIZONTAL, ANGLE, 0, "rad", "pitch"),
    "yaw_deg": Field("deg", "yaw reference ψ (absolute heading)", rec.C_PSI, HEADING, ANGLE, 0, "rad",
                     "yaw"),
    "roll_rate_dps": Field("deg/s", "body roll rate p, integrated into the attitude reference",
                           rec.C_P, HORIZONTAL, RATE, rec.MODE_RATES, "rad"),
    "pitch_rate_dps": Field("deg/s", "body pitch rate q, integrated into the attitude reference",
                            rec.C_Q, HORIZONTAL, RATE, rec.MODE_RATES, "rad"),
    "yaw_rate_dps": Field("deg/s", "body yaw rate r, integrated into the attitude reference",
                          rec.C_R, HEADING, RATE, rec.MODE_RATES, "rad"),
    "zdot": Field("m/s", "vertical-velocity reference ż of the paper's ż loop (NED: + descends)",
                  rec.C_ZDOT, VERTICAL, CLIMB, 0, "", "zdot"),
    "thrust": Field("0..1", "collective thrust as a fraction of T_max = 4·kT·Ω_max² (instead of the "
                    "ż loop)", rec.C_THRUST, VERTICAL, THRUST, rec.MODE_COLLECTIVE, "t_max",
                    lo=0.0, hi=1.0),
    "x": Field("m", "north position target (outer loop)", rec.C_X, HORIZONTAL, TARGET,
               rec.MODE_POS_XY),
    "y": Field("m", "east position target (outer loop)", rec.C_Y, HORIZONTAL, TARGET,
               rec.MODE_POS_XY),
    "vx": Field("m/s", "north velocity target (outer loop; beside x or y, a feed-forward)", rec.C_VX,
                HORIZONTAL, TARGET, rec.MODE_VEL_XY),
    "vy": Field("m/s", "east velocity target (outer loop; beside x or y, a feed-forward)", rec.C_VY,
                HORIZONTAL, TARGET, rec.MODE_VEL_XY),
    "z": Field("m", "down position target (outer loop; NED: −10 is 10 m up)", rec.C_Z, VERTICAL,
               TARGET, rec.MODE_POS_Z),
    "vz": Field("m/s", "down velocity target (outer loop; beside z, a feed-forward), limited to "
                "ZVEL_MAX_UP / ZVEL_MAX_DN", rec.C_VZ, VERTICAL, TARGET, rec.MODE_VEL_Z),
}


@dataclass(frozen=True)
class Channel:
    """A response the metrics are taken of: a state column against the command `key` sets."""

    key: str
    state: int
    unit: str


# The Table 4 channels, in this order everywhere (metrics.json, the Monte-Carlo's arrays).
CHANNELS: dict[str, Channel] = {
    "roll": Channel("roll_deg", rec.PHI, "deg"),
    "pitch": Channel("pitch_deg", rec.THETA, "deg"),
    "yaw": Channel("yaw_deg", rec.PSI, "deg"),
    "zdot": Channel("zdot", rec.VZ, "m/s"),
}

_XY_MODES = rec.MODE_POS_XY | rec.MODE_VEL_XY
_Z_MODES = rec.MODE_POS_Z | rec.MODE_VEL_Z | rec.MODE_COLLECTIVE
_RATE_KEYS = ("roll_rate_dps", "pitch_rate_dps", "yaw_rate_dps")


@dataclass(frozen=True)
class SetpointStep:
    """A timeline entry: from time t on, the setpoint keys it names (FIELDS, in the file's units)
    and the parameters it changes (MAVLink names), the parameters first."""

    t: float
    setpoints: tuple[tuple[str, float], ...] = ()
    params: tuple[tuple[str, float], ...] = ()

    @classmethod
    def of(cls, t: float, **values: float) -> SetpointStep:
        """An entry from keyword values: upper-case names are parameters, the rest setpoint keys."""
        return cls(t, tuple((k, v) for k, v in values.items() if not k.isupper()),
                   tuple((k, v) for k, v in values.items() if k.isupper()))

    def get(self, key: str) -> float | None:
        return dict(self.setpoints).get(key)


def check(keys: list[str]) -> None:
    """Refuse setpoint keys that contradict each other in one entry (ConfigError naming the later
    key): two sources on one axis, or angles beside body rates."""
    seen: dict[str, str] = {}  # axis → the first key that set its source
    for key in keys:
        f = FIELDS[key]
        first = seen.setdefault(f.axis, key)
        if FIELDS[first].source != f.source:
            raise ConfigError(f"{key}: cannot be combined with {first} in one entry (the {f.axis} "
                              f"axis follows one of: {_sources(f.axis)})")
    angles = [k for k in keys if FIELDS[k].source == ANGLE]
    rates = [k for k in keys if FIELDS[k].source == RATE]
    if angles and rates:
        later = max(angles[0], rates[0], key=keys.index)
        other = rates[0] if later == angles[0] else angles[0]
        raise ConfigError(f"{later}: cannot be combined with {other} in one entry (body rates move "
                          "all three attitude references; an angle beside them would not hold)")


def _sources(axis: str) -> str:
    by_source: dict[str, list[str]] = {}
    for key, f in FIELDS.items():
        if f.axis == axis:
            by_source.setdefault(f.source, []).append(key)
    return "; ".join("/".join(keys) for keys in by_source.values())


def to_record(key: str, value: float) -> float:
    """A setpoint value as the record holds it (SI, radians); thrust stays a fraction (see apply)."""
    return math.radians(value) if FIELDS[key].to_record == "rad" else float(value)


def thrust_max(ws: np.ndarray) -> np.ndarray:
    """Plant.thrust_max_n of every row, from the row's own kT and Ω_max (sampled or changed ones)."""
    return 4.0 * ws[:, rec.K_KT] * ws[:, rec.K_OMEGA_MAX] ** 2


@dataclass(frozen=True)
class Action:
    """What one entry writes into the record, at step k (after its parameters)."""

    k: int
    params: tuple[tuple[str, float], ...]
    hold: tuple[tuple[int, int], ...]  # (target column, state column): where each vehicle is now
    thrust: float | None  # a fraction of each vehicle's T_max → C_THRUST
    writes: tuple[tuple[int, float], ...]  # the same value for every vehicle (C_MODE last)


@dataclass(frozen=True)
class Window:
    """The stretch of samples k0..k1 a channel's metrics are taken over, and its command (display
    units): from the last entry that sets the command to the first later one that hands the
    channel to another source, or the horizon."""

    k0: int
    k1: int
    command: float


@dataclass(frozen=True)
class Plan:
    n_steps: int
    actions: tuple[Action, ...]
    windows: dict[str, Window] = field(default_factory=dict)


def _takes_over(key: str, channel_key: str) -> bool:
    f, c = FIELDS[key], FIELDS[channel_key]
    return (f.axis == c.axis and f.source != c.source) or (c.source == ANGLE and f.source == RATE)


def plan(timeline: tuple[SetpointStep, ...], dt: float, n_steps: int) -> Plan:
    """The record writes of each entry, at the step it takes effect (round(t/dt), the controller
    reads it at that step), from the scenario's start: commands holding the initial attitude, no
    targets, no rates (Fleet.reset)."""
    mode = 0
    rates = dict.fromkeys(_RATE_KEYS, 0.0)
    named: set[str] = set()
    actions = []
    for step in timeline:
        keys = [k for k, _ in step.setpoints]
        by_source = {FIELDS[k].source for k in keys}
        axes = {(FIELDS[k].axis, FIELDS[k].source) for k in keys}
        writes: list[tuple[int, float]] = []
        hold: list[tuple[int, int]] = []
        if ANGLE in by_source:
            rates = dict.fromkeys(_RATE_KEYS, 0.0)  # angles hold: every body rate stops
        if (HORIZONTAL, ANGLE) in axes or (HORIZONTAL, RATE) in axes:
            mode &= ~_XY_MODES
        if (HORIZONTAL, TARGET) in axes:
            mode &= ~_XY_MODES
            rates["roll_rate_dps"] = rates["pitch_rate_dps"] = 0.0  # the target steers roll, pitch
            if "x" in keys or "y" in keys:
                mode |= rec.MODE_POS_XY
                for other, state in (("x", rec.X), ("y", rec.Y)):
                    if other not in keys and other not in named:
                        hold.append((FIELDS[other].column, state))
            if "vx" in keys or "vy" in keys:
                mode |= rec.MODE_VEL_XY
        if any(FIELDS[k].axis == VERTICAL for k in keys):
            mode &= ~_Z_MODES
            for k in keys:
                if FIELDS[k].axis == VERTICAL:
                    mode |= FIELDS[k].mode
        thrust = None
        for key, value in step.setpoints:
            if key == "thrust":
                thrust = float(value)
            elif key in rates:
                rates[key] = to_record(key, value)
            else:
                writes.append((FIELDS[key].column, to_record(key, value)))
        named |= set(keys)
        if keys:
            writes += [(FIELDS[k].column, v) for k, v in rates.items()]
            mode = (mode | rec.MODE_RATES) if any(rates.values()) else (mode & ~rec.MODE_RATES)
            writes.append((rec.C_MODE, float(mode)))
        actions.append(Action(min(round(step.t / dt), n_steps), step.params, tuple(hold), thrust,
                              tuple(writes)))
    return Plan(n_steps, tuple(actions), _windows(timeline, actions, n_steps))


def _windows(timeline, actions, n_steps) -> dict[str, Window]:
    out = {}
    for name, ch in CHANNELS.items():
        last = max((i for i, s in enumerate(timeline) if s.get(ch.key) is not None), default=None)
        if last is None:
            continue
        end = next((actions[j].k for j in range(last + 1, len(timeline))
                    if any(_takes_over(k, ch.key) for k, _ in timeline[j].setpoints)), n_steps)
        command = to_record(ch.key, timeline[last].get(ch.key))
        out[name] = Window(actions[last].k, end, math.degrees(command) if ch.unit == "deg" else command)
    return out


def apply(action: Action, ws: np.ndarray) -> None:
    """Write an entry's setpoints into rows ws (N × WIDTH), after its parameters."""
    for col, state in action.hold:
        ws[:, col] = ws[:, state]
    if action.thrust is not None:
        ws[:, rec.C_THRUST] = action.thrust * thrust_max(ws)
    for col, value in action.writes:
        ws[:, col] = value
