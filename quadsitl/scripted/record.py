"""What a mission received, written out: telemetry.csv, and a RunResult for the figure and rerun."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from quadsitl.scripted.engine import MissionClient
from quadsitl.scenario.result import RunResult

NUMERIC = ("roll_deg", "pitch_deg", "yaw_deg", "x_m", "y_m", "z_m", "vx_m_s", "vy_m_s", "vz_m_s")


def write_csv(client: MissionClient, path: Path) -> None:
    """One row per ATTITUDE sample (mission time), other quantities at their latest value."""
    att = client.series["roll_deg"]
    with path.open("w") as f:
        f.write("t," + ",".join(NUMERIC) + ",armed,landed,mode\n")
        idx = {k: 0 for k in client.series}
        for t in att.t:
            row = [repr(t)]
            for name in NUMERIC + ("armed", "landed", "mode"):
                s = client.series[name]
                while idx[name] + 1 < len(s.t) and s.t[idx[name] + 1] <= t:
                    idx[name] += 1
                v = s.v[idx[name]] if s.t and s.t[idx[name]] <= t else ""
                row.append(repr(v) if isinstance(v, float) else str(v))
            f.write(",".join(row) + "\n")


def to_result(client: MissionClient, name: str, t_from: float = 0.0, t_to: float | None = None,
              commands: tuple[float, float, float, float] | None = None) -> RunResult:
    """Resample the received telemetry onto the ATTITUDE times in [t_from, t_to], with t = 0 at
    t_from, as a RunResult (so the Figure-1 PNG and rerun recording work on flown missions too)."""
    att_t = np.array(client.series["roll_deg"].t)
    keep = (att_t >= t_from - 1e-9) & (att_t <= (t_to if t_to is not None else math.inf) + 1e-9)
    t = att_t[keep]
    state = np.zeros((len(t), 12))

    def sample(series):
        s = client.series[series]
        if not s.t:
            return np.zeros(len(t))
        return np.interp(t, np.array(s.t), np.array(s.v, dtype=float))

    for col, series in enumerate(("x_m", "y_m", "z_m", "vx_m_s", "vy_m_s", "vz_m_s")):
        state[:, col] = sample(series)
    for col, series in zip((6, 7, 8), ("roll_deg", "pitch_deg", "yaw_deg")):
        state[:, col] = np.radians(sample(series))
    cmd = np.zeros((len(t), 4))
    if commands is not None:
        cmd[:] = commands
    dt = round(float(np.median(np.diff(t))), 6) if len(t) > 1 else 0.02
    return RunResult(name=name, dt=dt, t=t - t_from, state=state, commands=cmd,
                     inputs=np.zeros((len(t), 4)), rotor_speeds=np.zeros((len(t), 4)),
                     pid=np.zeros((len(t), 12)), status="ok" if client.error is None else client.error,
                     integrator="telemetry", airframe="sitl")
