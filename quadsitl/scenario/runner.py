"""Fly a Scenario offline: apply each setpoint step at its time and record every tick.

The horizon is split only where the timeline changes a command, and each segment is one call of
the compiled kernel, so the paper's 200 steps cost one call.
"""

from __future__ import annotations

import math

import numpy as np

from quadsitl.core import record as rec
from quadsitl.core.fleet import Fleet
from quadsitl.scenario.definition import Scenario
from quadsitl.scenario.metrics import channel_metrics
from quadsitl.scenario.result import RunResult

_COMMAND_COLS = [rec.C_PHI, rec.C_THETA, rec.C_PSI, rec.C_ZDOT]
_OUTPUT_COLS = ([rec.U_T, rec.U_M1, rec.U_M2, rec.U_M3] + list(range(rec.W_1, rec.W_1 + 4))
                + list(range(rec.PID_ROLL, rec.PID_ZVEL + 3)))
RECORDED = list(range(12)) + _COMMAND_COLS + _OUTPUT_COLS + [rec.S_STATUS]

# (channel, state column, command column, to display units, unit)
CHANNELS = (
    ("roll", rec.PHI, rec.C_PHI, math.degrees, "deg"),
    ("pitch", rec.THETA, rec.C_THETA, math.degrees, "deg"),
    ("yaw", rec.PSI, rec.C_PSI, math.degrees, "deg"),
    ("zdot", rec.VZ, rec.C_ZDOT, float, "m/s"),
)
_STEP_FIELDS = {rec.C_PHI: "roll", rec.C_THETA: "pitch", rec.C_PSI: "yaw", rec.C_ZDOT: "zdot"}


def _apply_step(row: np.ndarray, step) -> None:
    for col, name in _STEP_FIELDS.items():
        value = getattr(step, name)
        if value is not None:
            row[col] = value


def run(scenario: Scenario, initial_row: np.ndarray | None = None) -> RunResult:
    """Fly the scenario. `initial_row`, a whole vehicle record (state, controller and motor memory;
    a motor-delay buffer is not carried over),
    replaces the scenario's initial state: it continues a vehicle exactly where another run left it."""
    fleet = Fleet(scenario.config, dt=scenario.dt, integrator=scenario.integrator)
    fleet.reset(0, scenario.initial_state, armed=scenario.armed)
    if initial_row is not None:
        fleet.ws[0] = initial_row
    row = fleet.ws[0]
    n = scenario.n_steps
    # Step index at which each timeline entry takes effect (the controller reads it at that step).
    at = [min(round(s.t / scenario.dt), n) for s in scenario.timeline]
    bounds = sorted(set([0, n] + at))
    chunks = []
    for k0, k1 in zip(bounds[:-1], bounds[1:]):
        for step, k in zip(scenario.timeline, at):
            if k == k0:
                _apply_step(row, step)
        out = fleet.record(k1 - k0, RECORDED)[:, 0, :]
        chunks.append(out if not chunks else out[1:])
    for step, k in zip(scenario.timeline, at):  # steps scheduled exactly at the horizon's end
        if k == n and n > 0 and k not in bounds[:-1]:
            _apply_step(row, step)
    data = np.concatenate(chunks) if chunks else fleet.record(0, RECORDED)[:, 0, :]

    # Row k + 1 of the recording holds what tick k computed from state k: shift it back by one.
    after = np.vstack([data[1:], data[-1:]])
    ncmd = len(_COMMAND_COLS)
    c0, o0 = 12, 12 + ncmd
    t = np.arange(n + 1) * scenario.dt
    result = RunResult(
        name=scenario.name,
        dt=scenario.dt,
        t=t,
        state=data[:, :12].copy(),
        commands=after[:, c0:o0].copy(),
        inputs=after[:, o0 : o0 + 4].copy(),
        rotor_speeds=after[:, o0 + 4 : o0 + 8].copy(),
        pid=after[:, o0 + 8 : o0 + 20].copy(),
        status=rec.STATUS_TEXT[fleet.status(0)],
        integrator=scenario.integrator,
        airframe=scenario.airframe,
    )
    result.metrics = compute_metrics(result, scenario)
    return result


def compute_metrics(result: RunResult, scenario: Scenario) -> dict:
    channels = {}
    for name, state_col, cmd_col, to_unit, unit in CHANNELS:
        field_name = _STEP_FIELDS[cmd_col]
        sets = [s for s in scenario.timeline if getattr(s, field_name) is not None]
        if not sets:
            continue
        last = sets[-1]
        k0 = min(round(last.t / scenario.dt), scenario.n_steps)
        y = result.state[k0:, state_col]
        ys = np.degrees(y) if unit == "deg" else y
        command = getattr(last, field_name)
        channels[name] = channel_metrics(result.t[k0:], ys, to_unit(command), unit)
    x, y, z = result.state[-1, :3]
    return {
        "scenario": scenario.name,
        "dt": scenario.dt,
        "duration_s": scenario.duration_s,
        "integrator": scenario.integrator,
        "airframe": scenario.airframe,
        "status": result.status,
        "channels": channels,
        "final_position_m": {"x": float(x), "y": float(y), "z": float(z)},
    }
