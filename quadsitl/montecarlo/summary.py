"""Per-vehicle metrics → the JSON summary (percentiles, divergence, worst cases) and a histogram."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from quadsitl.core import record as rec
from quadsitl.montecarlo.batch import METRICS, UNITS
from quadsitl.montecarlo.study import Study

PERCENTILES = (0, 1, 5, 25, 50, 75, 95, 99, 100)
SUMMARISED = ("overshoot_pct", "settling_time_s", "final_error")
N_WORST = 5


def _f(x: float) -> float | None:
    return None if not math.isfinite(x) else float(x)


def _percentiles(values: np.ndarray) -> dict[str, float | None]:
    values = values[np.isfinite(values)]
    if values.size == 0:
        return {f"p{p}": None for p in PERCENTILES}
    return {f"p{p}": float(v) for p, v in zip(PERCENTILES, np.percentile(values, PERCENTILES))}


def _case(i: int, names: tuple[str, ...], params: np.ndarray, status: np.ndarray,
          metrics: np.ndarray, c: int) -> dict:
    return {
        "sample": int(i),
        "params": {n: float(params[i, j]) for j, n in enumerate(names)},
        "status": rec.STATUS_TEXT[int(status[i])],
        **{m: _f(metrics[i, c, j]) for j, m in enumerate(METRICS)},
    }


def _parameters(study: Study, params: np.ndarray) -> dict[str, Any]:
    """Each sampled parameter: its value without sampling, the bounds of its draws, what was drawn;
    and, for a study file, the distribution as the file gave it."""
    n = params.shape[0]
    out = {}
    for j, s in enumerate(study.sampled):
        out[s.name] = {"nominal": study.scenario.config.get_param(s.name), "low": s.low,
                       "high": s.high, "sample_min": _f(params[:, j].min()) if n else None,
                       "sample_max": _f(params[:, j].max()) if n else None}
        if study.file is not None:
            out[s.name].update(dict(s.described))
    return out


def summarise(study: Study, params: np.ndarray, status: np.ndarray,
              metrics: np.ndarray) -> dict[str, Any]:
    """The JSON summary of a study's samples: metrics (N, the study's channels, METRICS)."""
    n = params.shape[0]
    plan = study.plan()
    names = study.channels()
    windows = [plan.windows[c] for c in names]
    not_ok = status != rec.STATUS_OK
    unsettled = np.isnan(metrics[:, :, METRICS.index("settling_time_s")])
    banded = np.array([w.command != 0.0 for w in windows], dtype=bool)  # 5 % of 0 is no band
    diverged = not_ok | (unsettled & banded).any(axis=1)
    channels = {}
    for c, name in enumerate(names):
        ch: dict[str, Any] = {"unit": UNITS[name], "command": windows[c].command}
        if study.file is not None:
            ch["window_s"] = [windows[c].k0 * study.scenario.dt, windows[c].k1 * study.scenario.dt]
        ch["fraction_not_settled"] = float(unsettled[:, c].mean()) if n else 0.0
        for m in SUMMARISED:
            ch[m] = _percentiles(metrics[:, c, METRICS.index(m)])
        over = metrics[:, c, METRICS.index("overshoot_pct")]
        settle = np.where(unsettled[:, c], np.inf, metrics[:, c, METRICS.index("settling_time_s")])
        err = np.abs(metrics[:, c, METRICS.index("final_error")])
        worst = {}
        # Ranked with the sample index as tie-breaker, so the choice is reproducible.
        for key, score in (("overshoot_pct", over), ("settling_time_s", settle), ("final_error", err)):
            order = np.lexsort((np.arange(n), -np.nan_to_num(score, nan=np.inf)))[:N_WORST]
            worst[key] = [_case(i, study.names, params, status, metrics, c) for i in order]
        ch["worst"] = worst
        channels[name] = ch
    at_end = all(w.k1 == plan.n_steps for w in windows)
    horizon = f"t = {study.scenario.duration_s:g} s"
    head: dict[str, Any] = {"scenario": study.scenario.name}
    if study.file is not None:
        head["study"] = study.file
    return {
        **head,
        "samples": int(n),
        "seed": int(study.seed),
        "distribution": study.distribution,
        "integrator": study.scenario.integrator,
        "parameters": _parameters(study, params),
        "fraction_diverged": float(diverged.mean()) if n else 0.0,
        "fraction_status_not_ok": float(not_ok.mean()) if n else 0.0,
        "definitions": {
            "overshoot_pct": "(peak − command)/command·100, peak = extreme in the command's direction",
            "settling_time_s": "last sample time outside ±5 % of the command; non-settled excluded",
            "final_error": f"response at {horizon if at_end else 'the end of the window_s'} minus "
                           "the command (deg or m/s)",
            "diverged": f"status ≠ ok, or some channel outside its ±5 % band at "
                        f"{horizon if at_end else 'the end of its window_s'}",
        },
        "percentiles": list(PERCENTILES),
        "channels": channels,
    }


def histogram(metrics: np.ndarray, path: Path, title: str, channels: tuple[str, ...],
              dt: float) -> None:
    """One row per channel (overshoot, settling time, final error); settling times in bins of dt."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    height = max(3.5, 2.5 * len(channels))
    fig, axes = plt.subplots(len(channels), len(SUMMARISED), figsize=(12, height), squeeze=False)
    labels = {"overshoot_pct": "overshoot (%)", "settling_time_s": "settling time (s)",
              "final_error": "final error"}
    for c, name in enumerate(channels):
        for j, m in enumerate(SUMMARISED):
            ax = axes[c, j]
            v = metrics[:, c, METRICS.index(m)]
            v = v[np.isfinite(v)]
            if v.size:
                bins = 60
                if m == "settling_time_s":  # sample times: one bin per step of dt
                    bins = np.arange(v.min() - dt / 2, v.max() + dt, dt)
                ax.hist(v, bins=bins, color="tab:blue")
            unit = f" ({UNITS[name]})" if m == "final_error" else ""
            ax.set_xlabel(f"{name}: {labels[m]}{unit}")
            ax.set_yticks([])
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
