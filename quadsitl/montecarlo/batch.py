"""One chunk of a Monte-Carlo: N perturbed copies of a scenario's vehicle flown as one compiled batch.

Each sample is the scenario's vehicle with its sampled parameters written into their record
columns (through each parameter's declared conversion, for the whole chunk at once), those of the
auxiliary record into it as it is made, before its sensors start. The chunk
flies the scenario's timeline as the offline runner does (scenario/timeline.py: the same plan, one
compiled call per stretch between entries), and no trajectory is kept: the compiled loop walks each
vehicle through the stretch and folds every sample of a channel's window into its Table 4 metrics
as it goes (peak, time of peak, last time outside the ±5 % band, final value), with the definitions
of quadsitl/scenario/metrics.py. Memory is one record row (record.WIDTH floats) plus 4 × 4 floats of
metrics per vehicle, and an auxiliary record only when a vehicle needs one (Fleet's rule).
"""

from __future__ import annotations

import contextlib
import math

import numpy as np
from numba import njit, prange

from quadsitl.core import kernel
from quadsitl.core.events import EventQueue
from quadsitl.core import record as rec
from quadsitl.core.fleet import GUST_PARAMS, Fleet, aux_records, needs_aux
from quadsitl.core.params import PARAMS
from quadsitl.montecarlo import sampling
from quadsitl.montecarlo.study import Study, paper_study
from quadsitl.scenario import definition, timeline
from quadsitl.scenario.metrics import SETTLING_BAND
from quadsitl.scenario.timeline import Action

CHANNELS = tuple(timeline.CHANNELS)
"""roll, pitch, yaw, zdot: the channels `fly` folds, in the order of its accumulator."""
assert CHANNELS == ("roll", "pitch", "yaw", "zdot"), "fly folds these state columns in this order"
METRICS = ("overshoot_pct", "settling_time_s", "final_error", "peak", "t_peak_s")
UNITS = {name: ch.unit for name, ch in timeline.CHANNELS.items()}

# The paper's scenario (section 4, docs/conventions.md), for callers that fly it directly.
_PAPER = definition.paper()
DT = _PAPER.dt
N_STEPS = _PAPER.n_steps
INITIAL_STATE = _PAPER.initial_state
COMMANDS = {name: w.command for name, w in timeline.plan(_PAPER.timeline, DT, N_STEPS).windows.items()}


def _madvise_switch():
    """numpy's switch of MADV_HUGEPAGE for new arrays (numpy ≥ 2: numpy._core; 1.26: numpy.core),
    or None where this numpy has none."""
    for name in ("numpy._core.multiarray", "numpy.core.multiarray"):
        with contextlib.suppress(ImportError):
            module = __import__(name, fromlist=["_set_madvise_hugepage"])
            return getattr(module, "_set_madvise_hugepage", None)
    return None


@contextlib.contextmanager
def small_pages():
    """The Monte-Carlo's arrays (a chunk's rows, its metrics, the joined results: hundreds of MB,
    each written once or twice) in ordinary pages: numpy asks Linux for transparent huge pages for
    every large array, and where a huge page must first be backed by the host (a virtual machine
    whose balloon takes free memory back in 2-MB blocks, as on this project's machine) its first
    touch costs ≈ 15 ms per MB against ≈ 0.6 ms in 4-KB pages. Restores numpy's setting after."""
    switch = _madvise_switch()
    if switch is None:
        yield
        return
    before = switch(False)
    try:
        yield
    finally:
        switch(before)


def _start(scenario) -> np.ndarray:
    """The nominal vehicle's row at the scenario's start (Fleet.reset)."""
    fleet = Fleet(scenario.config, dt=scenario.dt, integrator=scenario.integrator)
    fleet.reset(0, scenario.initial_state, armed=scenario.armed)
    return fleet.ws[0].copy()


def template_row(integrator: str = "euler") -> np.ndarray:
    """The paper's nominal vehicle row, reset to its start with the step commands set."""
    row = _start(_PAPER)[None, :]
    for action in timeline.plan(_PAPER.timeline, DT, N_STEPS).actions:
        timeline.apply(action, row)
    return row[0]


def build_rows(params: np.ndarray, template: np.ndarray, names: tuple[str, ...] = sampling.UNCERTAIN,
               dt: float = DT) -> np.ndarray:
    """(N, WIDTH) rows: the template with each vehicle's parameters `names` (columns of params, in
    the parameters' units), reset exactly as Fleet.reset would (the hover rotor speeds of an
    airborne armed vehicle depend on its mass, g and kT)."""
    ws = np.empty((params.shape[0], rec.WIDTH))
    ws[:] = template
    for j, name in enumerate(names):
        spec = PARAMS[name]
        if not spec.aux:
            ws[:, rec.LAYOUT.index[spec.state]] = spec.state_value(params[:, j], dt)
    if template[rec.S_ARMED] != 0.0 and template[rec.S_LANDED] == 0.0:
        hover = np.sqrt(ws[:, rec.K_MASS] * ws[:, rec.K_G] / (4 * ws[:, rec.K_KT]))
        ws[:, rec.MOTOR] = hover[:, None]
    return ws


def aux_values(params: np.ndarray, names: tuple[str, ...], dt: float) -> dict[int, np.ndarray]:
    """The sampled parameters of the auxiliary record (the air's, the battery's, the sensors'…):
    column → each row's value in the record's units, for aux_records to write over the scenario's."""
    return {rec.AUX.index[PARAMS[name].state]: PARAMS[name].state_value(params[:, j], dt)
            for j, name in enumerate(names) if PARAMS[name].aux}


def _auxs(ws: np.ndarray, scenario, first: int, auxs: np.ndarray | None = None,
          values: dict[int, np.ndarray] | None = None) -> np.ndarray:
    """The rows' auxiliary records (Fleet's rule): auxs if allocated, new ones if a row needs them
    now (vehicles first, first + 1, …: their sensors' streams; with the sampled values), else none.
    Without one a vehicle reads none of its parameters, so a sampled one changes nothing there."""
    if auxs is not None and auxs.shape[1]:
        return auxs
    return (aux_records(ws, [scenario.config], scenario.dt, first, values) if needs_aux(ws)
            else np.zeros((ws.shape[0], 0)))


def _apply(action: Action, ws: np.ndarray, auxs: np.ndarray, scenario, first: int,
           values: dict[int, np.ndarray] | None = None) -> np.ndarray:
    """A timeline entry for every row: its parameters (as Fleet.set_param writes them), then its
    setpoints. Returns the auxiliary records, allocated (with the sampled values) if the entry
    switched on what needs them."""
    dt = scenario.dt
    for name, value in action.params:
        spec = PARAMS[name]
        if not spec.aux:
            ws[:, rec.LAYOUT.index[spec.state]] = spec.state_value(value, dt)
    auxs = _auxs(ws, scenario, first, auxs, values)
    for name, value in action.params:
        spec = PARAMS[name]
        if spec.aux and auxs.shape[1]:
            auxs[:, rec.AUX.index[spec.state]] = spec.state_value(value, dt)
    if auxs.shape[1] and any(name in GUST_PARAMS for name, _ in action.params):
        auxs[:, rec.ENV_GUST_T] = 0.0  # a gust set is a gust started (as Fleet.set_config)
    timeline.apply(action, ws)
    return auxs


@njit(cache=True, inline="always")
def _fold(acc, i, c, trace, col, degrees, k_start, lo, hi, cmd, k_first):
    """Fold samples lo..hi of channel c (state column col, in degrees if asked) of the stretch
    traced from k_start into acc[i, c]: peak, k of the peak, last k outside the ±5 % band (−1:
    none), final value; the four in locals over the window, stored once."""
    peak, k_peak, last_out, final = acc[i, c, 0], acc[i, c, 1], acc[i, c, 2], acc[i, c, 3]
    band = SETTLING_BAND * abs(cmd)
    rising = cmd >= 0.0
    for k in range(lo, hi + 1):
        y = trace[12 * (k - k_start) + col]
        if degrees:
            y = math.degrees(y)
        if k == k_first or (y > peak if rising else y < peak):
            peak = y
            k_peak = k
        if abs(y - cmd) > band:
            last_out = k
        final = y
    acc[i, c, 0] = peak
    acc[i, c, 1] = k_peak
    acc[i, c, 2] = last_out
    acc[i, c, 3] = final


_ROWS_PER_TRACE = 256  # rows flown one after another on one trace buffer (one allocation each)


# Cached: core/jit_cache.py drops the cache when the kernel or any stage it inlines changes.
@njit(cache=True, parallel=True)
def fly(ws, auxs, dt, integrator, k_start, k_stop, cmd, k0, k1, acc):
    """Fly every row of ws from step k_start to k_stop, folding each sample k of channel c's window
    k0[c]..k1[c] into acc (N, 4, 4): roll, pitch, yaw (deg) and ż, against the commands cmd. The
    sample at k_start is folded only when k_start = 0 (otherwise the stretch before ended on it).
    Each vehicle flies the stretch in one kernel call that traces its states (advance_traced), then
    each channel folds its part of the trace."""
    n = k_stop - k_start
    first = k_start + 1 if k_start > 0 else 0
    # Each channel's window, its samples within this stretch (none where lo > hi) and command.
    a0, a1, a2, a3 = k0[0], k0[1], k0[2], k0[3]
    lo0, lo1, lo2, lo3 = max(a0, first), max(a1, first), max(a2, first), max(a3, first)
    hi0, hi1, hi2, hi3 = min(k1[0], k_stop), min(k1[1], k_stop), min(k1[2], k_stop), min(k1[3], k_stop)
    c0, c1, c2, c3 = cmd[0], cmd[1], cmd[2], cmd[3]
    n_rows = ws.shape[0]
    for b in prange((n_rows + _ROWS_PER_TRACE - 1) // _ROWS_PER_TRACE):
        trace = np.empty(12 * (n + 1))  # the states at k_start, then after each tick
        for i in range(b * _ROWS_PER_TRACE, min(n_rows, (b + 1) * _ROWS_PER_TRACE)):
            w = ws[i]
            for c in range(12):
                trace[c] = w[c]
            kernel.advance_traced(w, auxs[i], dt, integrator, n, trace[12:])
            _fold(acc, i, 0, trace, rec.PHI, True, k_start, lo0, hi0, c0, a0)
            _fold(acc, i, 1, trace, rec.THETA, True, k_start, lo1, hi1, c1, a1)
            _fold(acc, i, 2, trace, rec.PSI, True, k_start, lo2, hi2, c2, a2)
            _fold(acc, i, 3, trace, rec.VZ, False, k_start, lo3, hi3, c3, a3)


def _windows(plan: timeline.Plan) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """cmd, k0, k1 of the four channels; a channel without metrics has the empty window −1..−1."""
    ws = [plan.windows.get(name) for name in CHANNELS]
    cmd = np.array([w.command if w else 1.0 for w in ws])
    k0 = np.array([w.k0 if w else -1 for w in ws], dtype=np.int64)
    k1 = np.array([w.k1 if w else -1 for w in ws], dtype=np.int64)
    return cmd, k0, k1


def _metrics(acc: np.ndarray, cmd: np.ndarray, k0: np.ndarray, k1: np.ndarray,
             t: np.ndarray) -> np.ndarray:
    """(N, 4, METRICS) from the folded peaks, last times outside the band and final values. A
    settling time of NaN means the response is outside the band at its window's end (metrics.py:
    None); a command of 0 has no overshoot (NaN)."""
    metrics = np.empty(acc.shape[:2] + (len(METRICS),))
    peak, kpeak, last_out, final = acc[..., 0], acc[..., 1].astype(np.int64), acc[..., 2], acc[..., 3]
    with np.errstate(divide="ignore", invalid="ignore"):
        metrics[..., 0] = (peak - cmd) / cmd * 100.0
    metrics[:, cmd == 0.0, 0] = np.nan
    settled = last_out < k1
    lo = np.clip(last_out, 0, len(t) - 1).astype(np.int64)
    first = t[np.clip(k0, 0, None)]
    metrics[..., 1] = np.where(settled, np.where(last_out < 0, first, t[lo]), np.nan)
    metrics[..., 2] = final - cmd
    metrics[..., 3] = peak
    metrics[..., 4] = t[kpeak]
    return metrics


def fly_chunk(study: Study, start: int, stop: int) -> dict[str, np.ndarray]:
    """Samples start..stop−1 of the study: their parameters (N, sampled), status (N,) and metrics
    (N, the study's channels, METRICS)."""
    with small_pages():
        return _fly_chunk(study, start, stop)


def _fly_chunk(study: Study, start: int, stop: int) -> dict[str, np.ndarray]:
    scenario = study.scenario
    params = sampling.draw_sampled(study.seed, study.sampled, start, stop)
    ws = build_rows(params, _start(scenario), study.names, scenario.dt)
    n = ws.shape[0]
    values = aux_values(params, study.names, scenario.dt)
    auxs = _auxs(ws, scenario, start, values=values)
    plan = study.plan()
    cmd, k0, k1 = _windows(plan)
    acc = np.zeros((n, 4, 4))
    acc[:, :, 2] = -1.0
    integrator = kernel.INTEGRATORS[scenario.integrator]

    def apply(action: Action) -> None:
        nonlocal auxs  # an entry may give the chunk its auxiliary record
        auxs = _apply(action, ws, auxs, scenario, start, values)

    def segment(k_start: int, k_stop: int) -> None:
        fly(ws, auxs, scenario.dt, integrator, k_start, k_stop, cmd, k0, k1, acc)

    queue = EventQueue()  # the runner's queue (core/events.py), flown in whole segments
    for action in plan.actions:
        queue.at(action.k, lambda a=action: apply(a))
    queue.fly(0, scenario.n_steps, segment)
    t = np.arange(scenario.n_steps + 1) * scenario.dt
    metrics = _metrics(acc, cmd, k0, k1, t)
    if len(plan.windows) < len(CHANNELS):
        metrics = metrics[:, [CHANNELS.index(c) for c in plan.windows]]
    return {"start": start, "params": params, "status": ws[:, rec.S_STATUS].astype(np.int8),
            "metrics": metrics}


def run_chunk(seed: int, start: int, stop: int, distribution: str = "uniform",
              integrator: str = "euler") -> dict[str, np.ndarray]:
    """Samples start..stop−1 of `montecarlo paper` (Table 2's parameters, one distribution)."""
    return fly_chunk(paper_study(seed, stop, distribution, integrator), start, stop)
