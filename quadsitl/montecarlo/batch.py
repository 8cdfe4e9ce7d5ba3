"""One chunk of the Monte-Carlo: N perturbed copies of the paper's vehicle flown as one compiled batch.

No trajectory is kept: the compiled loop walks each vehicle through the horizon and folds every
sample into its Table 4 metrics as it goes (peak, time of peak, last time outside the ±5 % band,
final value), with the same definitions as quadsitl/scenario/metrics.py. Memory is one record row
(record.WIDTH floats) plus 4 × len(METRICS) floats per vehicle: the paper's vehicle has no motor
delay, so no delay buffer.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from quadsitl.core import kernel
from quadsitl.core import record as rec
from quadsitl.core.fleet import Fleet
from quadsitl.core.params import PARAMS, paper
from quadsitl.montecarlo.sampling import UNCERTAIN, draw

# The paper's scenario (section 4, CONVENTIONS.md): hover at 5 m, step commands at t = 0.
DT = 0.01
N_STEPS = 200
INITIAL_STATE = (0.0, 0.0, -5.0) + (0.0,) * 9
COMMANDS = {"roll": -10.0, "pitch": 10.0, "yaw": 10.0, "zdot": 1.0}  # deg, deg, deg, m/s
UNITS = {"roll": "deg", "pitch": "deg", "yaw": "deg", "zdot": "m/s"}
CHANNELS = tuple(COMMANDS)
METRICS = ("overshoot_pct", "settling_time_s", "final_error", "peak", "t_peak_s")
SETTLING_BAND = 0.05

# Where each sampled parameter lands in the row: its declared state column.
_PARAM_COLS = np.array(rec.LAYOUT.cols(*(PARAMS[n].state for n in UNCERTAIN)), dtype=np.int64)


def template_row(integrator: str = "euler") -> np.ndarray:
    """The nominal vehicle's record row, reset to the paper's start with the step commands set."""
    fleet = Fleet(paper(), dt=DT, integrator=integrator)
    fleet.reset(0, INITIAL_STATE, armed=True)
    w = fleet.ws[0]
    w[rec.C_PHI] = math.radians(COMMANDS["roll"])
    w[rec.C_THETA] = math.radians(COMMANDS["pitch"])
    w[rec.C_PSI] = math.radians(COMMANDS["yaw"])
    w[rec.C_ZDOT] = COMMANDS["zdot"]
    return w.copy()


def build_rows(params: np.ndarray, template: np.ndarray) -> np.ndarray:
    """(N, WIDTH) rows: the template with each vehicle's parameters, reset exactly as Fleet.reset
    would (the hover rotor speeds depend on the mass)."""
    ws = np.empty((params.shape[0], rec.WIDTH))
    ws[:] = template
    ws[:, _PARAM_COLS] = params
    hover = np.sqrt(ws[:, rec.K_MASS] * ws[:, rec.K_G] / (4 * ws[:, rec.K_KT]))
    ws[:, rec.MOTOR] = hover[:, None]
    return ws


@njit(cache=True, inline="always")
def _fold(out, i, c, k, y, cmd, dt):
    # out[i, c]: peak, k_peak, last k outside the band (−1: none), final — updated with sample k.
    if k == 0 or (y > out[i, c, 0] if cmd >= 0.0 else y < out[i, c, 0]):
        out[i, c, 0] = y
        out[i, c, 1] = k
    if abs(y - cmd) > SETTLING_BAND * abs(cmd):
        out[i, c, 2] = k
    out[i, c, 3] = y


# Cached: core/jit_cache.py drops the cache when kernel.tick or any stage it inlines changes.
@njit(cache=True, parallel=True)
def fly(ws, dt, integrator, n_steps, cmd, acc, status):
    """Fly every row of ws for n_steps ticks, folding roll/pitch/yaw (deg) and ż into acc (N, 4, 4)."""
    no_ring = np.zeros(0)
    for i in prange(ws.shape[0]):
        w = ws[i]
        for c in range(4):
            acc[i, c, 2] = -1.0
        for k in range(n_steps + 1):
            if k > 0:
                kernel.tick(w, no_ring, dt, integrator)
            _fold(acc, i, 0, k, math.degrees(w[rec.PHI]), cmd[0], dt)
            _fold(acc, i, 1, k, math.degrees(w[rec.THETA]), cmd[1], dt)
            _fold(acc, i, 2, k, math.degrees(w[rec.PSI]), cmd[2], dt)
            _fold(acc, i, 3, k, w[rec.VZ], cmd[3], dt)
        status[i] = w[rec.S_STATUS]


def run_chunk(seed: int, start: int, stop: int, distribution: str = "uniform",
              integrator: str = "euler") -> dict[str, np.ndarray]:
    """Samples start..stop−1: their parameters, status and metrics (N, 4 channels, METRICS).

    A settling time of NaN means the response is outside the band at the end (metrics.py: None).
    """
    params = draw(seed, start, stop, distribution)
    ws = build_rows(params, template_row(integrator))
    n = ws.shape[0]
    cmd = np.array([COMMANDS[c] for c in CHANNELS])
    acc = np.zeros((n, 4, 4))
    status = np.zeros(n)
    fly(ws, DT, kernel.INTEGRATORS[integrator], N_STEPS, cmd, acc, status)
    t = np.arange(N_STEPS + 1) * DT
    metrics = np.empty((n, 4, len(METRICS)))
    peak, kpeak, last_out, final = acc[..., 0], acc[..., 1].astype(np.int64), acc[..., 2], acc[..., 3]
    metrics[..., 0] = (peak - cmd) / cmd * 100.0
    settled = last_out < N_STEPS
    lo = np.clip(last_out, 0, N_STEPS).astype(np.int64)
    metrics[..., 1] = np.where(settled, np.where(last_out < 0, 0.0, t[lo]), np.nan)
    metrics[..., 2] = final - cmd
    metrics[..., 3] = peak
    metrics[..., 4] = t[kpeak]
    return {"start": start, "params": params, "status": status.astype(np.int8), "metrics": metrics}
