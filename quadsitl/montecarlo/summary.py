"""Per-vehicle metrics → the JSON summary (percentiles, divergence, worst cases) and a histogram."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from quadsitl.core import record as rec
from quadsitl.montecarlo.batch import CHANNELS, COMMANDS, DT, METRICS, UNITS
from quadsitl.montecarlo.sampling import UNCERTAIN, ranges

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


def _case(i: int, params: np.ndarray, status: np.ndarray, metrics: np.ndarray, c: int) -> dict:
    return {
        "sample": int(i),
        "params": {n: float(params[i, j]) for j, n in enumerate(UNCERTAIN)},
        "status": rec.STATUS_TEXT[int(status[i])],
        **{m: _f(metrics[i, c, j]) for j, m in enumerate(METRICS)},
    }


def summarise(params: np.ndarray, status: np.ndarray, metrics: np.ndarray, *, seed: int,
              distribution: str, integrator: str = "euler") -> dict[str, Any]:
    n = params.shape[0]
    not_ok = status != rec.STATUS_OK
    unsettled = np.isnan(metrics[:, :, METRICS.index("settling_time_s")])
    diverged = not_ok | unsettled.any(axis=1)
    channels = {}
    for c, name in enumerate(CHANNELS):
        ch: dict[str, Any] = {"unit": UNITS[name], "command": COMMANDS[name],
                              "fraction_not_settled": float(unsettled[:, c].mean()) if n else 0.0}
        for m in SUMMARISED:
            ch[m] = _percentiles(metrics[:, c, METRICS.index(m)])
        over = metrics[:, c, METRICS.index("overshoot_pct")]
        settle = np.where(unsettled[:, c], np.inf, metrics[:, c, METRICS.index("settling_time_s")])
        err = np.abs(metrics[:, c, METRICS.index("final_error")])
        worst = {}
        # Ranked with the sample index as tie-breaker, so the choice is reproducible.
        for key, score in (("overshoot_pct", over), ("settling_time_s", settle), ("final_error", err)):
            order = np.lexsort((np.arange(n), -np.nan_to_num(score, nan=np.inf)))[:N_WORST]
            worst[key] = [_case(i, params, status, metrics, c) for i in order]
        ch["worst"] = worst
        channels[name] = ch
    r = ranges()
    return {
        "scenario": "paper",
        "samples": int(n),
        "seed": int(seed),
        "distribution": distribution,
        "integrator": integrator,
        "parameters": {name: {"nominal": r[name][0], "low": r[name][1], "high": r[name][2],
                              "sample_min": _f(params[:, j].min()) if n else None,
                              "sample_max": _f(params[:, j].max()) if n else None}
                       for j, name in enumerate(UNCERTAIN)},
        "fraction_diverged": float(diverged.mean()) if n else 0.0,
        "fraction_status_not_ok": float(not_ok.mean()) if n else 0.0,
        "definitions": {
            "overshoot_pct": "(peak − command)/command·100, peak = extreme in the command's direction",
            "settling_time_s": "last sample time outside ±5 % of the command; non-settled excluded",
            "final_error": "response at t = 2 s minus the command (deg or m/s)",
            "diverged": "status ≠ ok, or some channel outside its ±5 % band at t = 2 s",
        },
        "percentiles": list(PERCENTILES),
        "channels": channels,
    }


def histogram(metrics: np.ndarray, path: Path, title: str) -> None:
    """A 4 × 3 grid: one row per channel, overshoot / settling time / final error."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(len(CHANNELS), len(SUMMARISED), figsize=(12, 10), squeeze=False)
    labels = {"overshoot_pct": "overshoot (%)", "settling_time_s": "settling time (s)",
              "final_error": "final error"}
    for c, name in enumerate(CHANNELS):
        for j, m in enumerate(SUMMARISED):
            ax = axes[c, j]
            v = metrics[:, c, METRICS.index(m)]
            v = v[np.isfinite(v)]
            if v.size:
                bins = 60
                if m == "settling_time_s":  # sample times: one bin per step of dt
                    bins = np.arange(v.min() - DT / 2, v.max() + DT, DT)
                ax.hist(v, bins=bins, color="tab:blue")
            unit = f" ({UNITS[name]})" if m == "final_error" else ""
            ax.set_xlabel(f"{name}: {labels[m]}{unit}")
            ax.set_yticks([])
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
