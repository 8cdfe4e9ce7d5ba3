"""How a link is made bad on purpose: the settings of each direction and their URL grammar.

A link's impairment is given after `?` in its endpoint URL (docs/sitl.md, Bad links on purpose):

    udpin:127.0.0.1:14540?loss=5%&delay=80ms&jitter=20ms&seed=3
    udpin:127.0.0.1:14540?up.loss=20%&down.delay=100ms&down.rate=57600baud

A key without a prefix sets both directions; `up.` sets only what the clients send to the vehicle,
`down.` only what the vehicle sends them. This module only describes; autopilot/impair.py applies it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace


class ImpairmentError(ValueError):
    """An impairment setting that cannot be used; the message says which and why."""


@dataclass(frozen=True)
class Direction:
    """One direction of a link. Loss, duplication and reordering are per datagram."""

    delay_s: float = 0.0  # added to every datagram
    jitter_s: float = 0.0  # ± uniformly on top of the delay (never before the previous datagram)
    loss: float = 0.0  # independent loss (Gilbert–Elliott: the loss in the good state)
    ge_p: float = 0.0  # Gilbert–Elliott: chance per datagram of going from good to bad
    ge_r: float = 1.0  # ... and from bad back to good (mean burst: 1/ge_r datagrams)
    ge_loss: float = 1.0  # ... loss in the bad state
    dup: float = 0.0  # share of datagrams delivered twice
    reorder: float = 0.0  # share held back by reorder_s, so later ones overtake them
    reorder_s: float = 0.05
    rate: float = 0.0  # bytes per second the link carries (0: unlimited)
    queue: int = 4096  # bytes waiting for the link before new datagrams are dropped (with rate)

    @property
    def active(self) -> bool:
        return self != Direction()

    def describe(self) -> str:
        base = Direction()
        return ", ".join(f"{name} {_show(name, getattr(self, name))}" for name in _FIELDS
                         if getattr(self, name) != getattr(base, name)) or "none"


@dataclass(frozen=True)
class LinkImpairment:
    up: Direction = field(default_factory=Direction)  # clients → vehicle
    down: Direction = field(default_factory=Direction)  # vehicle → clients
    seed: int = 0

    @property
    def active(self) -> bool:
        return self.up.active or self.down.active

    def describe(self) -> str:
        return f"up: {self.up.describe()}; down: {self.down.describe()}; seed {self.seed}"


_FIELDS = {  # URL key → how its value is read
    "delay_s": "time", "jitter_s": "time", "loss": "share", "ge_p": "share", "ge_r": "share",
    "ge_loss": "share", "dup": "share", "reorder": "share", "reorder_s": "time", "rate": "rate",
    "queue": "bytes",
}
_KEYS = {"delay": "delay_s", "jitter": "jitter_s", "reorder_delay": "reorder_s",
         **{name: name for name in _FIELDS if not name.endswith("_s")}}


def _show(name: str, value: float) -> str:
    kind = _FIELDS[name]
    if kind == "time":
        return f"{value * 1e3:g} ms"
    if kind == "share":
        return f"{value * 100:g}%"
    return f"{value:g} B/s" if kind == "rate" else f"{value:g} B"


def _number(text: str, key: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise ImpairmentError(f"{key}={text!r}: expected a number") from None
    if not math.isfinite(value) or value < 0:
        raise ImpairmentError(f"{key}={text}: must be a finite number ≥ 0")
    return value


def _value(kind: str, text: str, key: str) -> float:
    t = text.strip().lower()
    if kind == "time":  # 80ms, 0.08s, 0.08 (seconds)
        scale = 1e-3 if t.endswith("ms") else 1.0
        return _number(t.removesuffix("ms").removesuffix("s"), key) * scale
    if kind == "share":  # 5%, 0.05
        value = _number(t.removesuffix("%"), key) / (100.0 if t.endswith("%") else 1.0)
        if value > 1:
            raise ImpairmentError(f"{key}={text}: a share is at most 100% (1.0)")
        return value
    if kind == "rate":  # 57600baud (8N1: ten bits a byte), 5760B/s, 5760 (bytes per second)
        if t.endswith("baud"):
            return _number(t.removesuffix("baud"), key) / 10.0
        return _number(t.removesuffix("b/s"), key)
    value = _number(t.removesuffix("b"), key)
    if value != int(value):
        raise ImpairmentError(f"{key}={text}: a whole number of bytes")
    return int(value)


def parse(query: str, base: LinkImpairment | None = None) -> LinkImpairment:
    """`key=value&...` over base (or no impairment): loss, delay, ... , `up.`/`down.` prefixed or not."""
    imp = base or LinkImpairment()
    changes: dict[str, dict[str, float]] = {"up": {}, "down": {}}
    for item in filter(None, query.split("&")):
        key, sep, text = item.partition("=")
        key = key.strip().lower()
        if not sep:
            raise ImpairmentError(f"{item!r}: expected key=value")
        if key == "seed":
            seed = _number(text, key)
            if seed != int(seed):
                raise ImpairmentError(f"seed={text}: a whole number")
            imp = replace(imp, seed=int(seed))
            continue
        prefix, dot, bare = key.partition(".")
        directions = (prefix,) if dot and prefix in ("up", "down") else ("up", "down")
        name = _KEYS.get(bare if dot and prefix in ("up", "down") else key)
        if name is None:
            raise ImpairmentError(f"unknown link setting {key!r}; known: seed, "
                                  + ", ".join(sorted(_KEYS)) + " (each may start with up. or down.)")
        value = _value(_FIELDS[name], text, key)
        for d in directions:
            changes[d][name] = value
    up, down = replace(imp.up, **changes["up"]), replace(imp.down, **changes["down"])
    for d in (up, down):
        if d.rate and d.queue <= 0:
            raise ImpairmentError("queue must be > 0 bytes with a rate cap")
    return replace(imp, up=up, down=down)
