"""Fly a Scenario offline: apply each timeline entry at its time and record every tick.

The timeline's entries are actions on the event queue the SITL's runner uses (core/events.py); the
horizon is split only where one is due, and each segment between them is one call of the compiled
kernel, so the paper's 200 steps cost one call. What an entry writes, and the window each
channel's metrics are taken over, come from timeline.plan: the Monte-Carlo flies the same plan.
"""

from __future__ import annotations

import numpy as np

from quadsitl.core import record as rec
from quadsitl.core.events import EventQueue
from quadsitl.core.fleet import Fleet, attitude_from_euler
from quadsitl.estimation import accuracy
from quadsitl.scenario import timeline
from quadsitl.scenario.definition import Scenario
from quadsitl.scenario.metrics import channel_metrics
from quadsitl.scenario.result import RunResult

_COMMAND_COLS = [rec.C_PHI, rec.C_THETA, rec.C_PSI, rec.C_ZDOT]
_OUTPUT_COLS = ([rec.U_T, rec.U_M1, rec.U_M2, rec.U_M3] + list(range(rec.W_1, rec.W_1 + 4))
                + list(range(rec.PID_ROLL, rec.PID_ZVEL + 3)))
RECORDED = list(range(12)) + _COMMAND_COLS + _OUTPUT_COLS + [rec.S_STATUS]
# With the sensors and the filter (SIM_SENSORS 1): the estimate of now, its quaternion, and the
# diagonal of the filter's covariance, the filter's gyro and accelerometer biases, the true ones.
ESTIMATE = [rec.WIDTH + c for c in (*range(rec.EO_X, rec.EO_QZ + 1), *rec.EK_P_DIAG,
                                     *range(rec.EK_BGX, rec.EK_BAZ + 1), *range(rec.SN_BG_X, rec.SN_BA_Z + 1))]


def _apply(fleet: Fleet, action: timeline.Action) -> None:
    for name, value in action.params:
        fleet.set_param(0, name, value)
    timeline.apply(action, fleet.ws)


def run(scenario: Scenario, initial_row: np.ndarray | None = None) -> RunResult:
    """Fly the scenario. `initial_row`, a whole vehicle record (state, controller and motor memory;
    the auxiliary record is not carried over: the quaternion is set from its Euler angles),
    replaces the scenario's initial state: it continues a vehicle exactly where another run left it."""
    fleet = Fleet(scenario.config, dt=scenario.dt, integrator=scenario.integrator)
    fleet.reset(0, scenario.initial_state, armed=scenario.armed)
    if initial_row is not None:
        fleet.ws[0] = initial_row
        attitude_from_euler(fleet.ws[0], fleet.aux[0])  # the quaternion body flies on from it
    n = scenario.n_steps
    plan = timeline.plan(scenario.timeline, scenario.dt, n)
    sensed = bool(scenario.config.sensors.enabled)
    cols = RECORDED + ESTIMATE if sensed else RECORDED
    chunks = []

    def segment(k0: int, k1: int) -> None:
        out = fleet.record(k1 - k0, cols)[:, 0, :]
        chunks.append(out if not chunks else out[1:])

    queue = EventQueue()
    for action in plan.actions:
        queue.at(action.k, lambda a=action: _apply(fleet, a))
    queue.fly(0, n, segment)
    data = np.concatenate(chunks) if chunks else fleet.record(0, cols)[:, 0, :]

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
    if sensed:
        e0 = len(RECORDED)
        result.estimate = data[:, e0 : e0 + 12].copy()
        result.estimate_q = data[:, e0 + 12 : e0 + 16].copy()
        b0 = e0 + 16 + rec.EKF_N
        result.estimate_sigma = np.sqrt(np.maximum(data[:, e0 + 16 : b0], 0.0))
        result.bias_estimate = data[:, b0 : b0 + 6].copy()
        result.bias_true = data[:, b0 + 6 : b0 + 12].copy()
    result.metrics = compute_metrics(result, scenario, plan)
    return result


def compute_metrics(result: RunResult, scenario: Scenario, plan: timeline.Plan) -> dict:
    channels = {}
    for name, window in plan.windows.items():
        ch = timeline.CHANNELS[name]
        y = result.state[window.k0 : window.k1 + 1, ch.state]
        ys = np.degrees(y) if ch.unit == "deg" else y
        channels[name] = channel_metrics(result.t[window.k0 : window.k1 + 1], ys, window.command,
                                         ch.unit)
    x, y, z = result.state[-1, :3]
    doc = {
        "scenario": scenario.name,
        "dt": scenario.dt,
        "duration_s": scenario.duration_s,
        "integrator": scenario.integrator,
        "airframe": scenario.airframe,
        "status": result.status,
        "channels": channels,
        "final_position_m": {"x": float(x), "y": float(y), "z": float(z)},
    }
    if result.estimate is not None:
        doc["estimation"] = accuracy.summary(result.state, result.estimate, result.estimate_q)
    return doc
