"""Transient-response metrics of paper Table 4, as docs/conventions.md defines them.

- peak: the extreme of the response in the command's direction, with its time;
- overshoot: (peak − command) / command · 100 % (≤ 0 means the response never passed the command);
- settling time: the last sample time at which the response is outside a ±5 % band around the
  command (the first sample's time if it never is); None if the response is outside the band at
  the end (it never settles in the horizon). Times are on the scenario's clock, so a step at
  t = 1 s that settles 0.4 s later has settling time 1.4 s;
- final: the response at the last sample.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

SETTLING_BAND = 0.05


def channel_metrics(t: np.ndarray, y: np.ndarray, command: float, unit: str) -> dict[str, Any]:
    t = np.asarray(t, dtype=float)
    y = np.asarray(y, dtype=float)
    k = int(np.argmax(y)) if command >= 0 else int(np.argmin(y))
    peak = float(y[k])
    overshoot = (peak - command) / command * 100.0 if command != 0 else math.nan
    outside = np.abs(y - command) > SETTLING_BAND * abs(command)
    if outside[-1]:
        settling = None
    elif not outside.any():
        settling = float(t[0])
    else:
        settling = float(t[np.flatnonzero(outside)[-1]])
    return {
        "unit": unit,
        "command": float(command),
        "peak": peak,
        "t_peak_s": float(t[k]),
        "overshoot_pct": float(overshoot),
        "settling_time_s": settling,
        "final": float(y[-1]),
    }
