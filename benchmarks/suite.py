"""`bin/bench [--quick] [--json PATH] [--plot PATH]`: quadsitl's speed figures, each as the median
and spread of several runs, next to baselines measured in the same run.

Figures (targets from the performance issue):
- single_steps_per_s: the paper scenario, one vehicle, 200 steps in one kernel call (≥ 2e6);
- single_tick_per_call_steps_per_s: one kernel call per tick, as a real-time loop calls it;
- batch_vehicle_steps_per_s_per_core: N vehicles in one call on one core, N = 1e4 … 1e6 (≥ 2.5e7);
  the headline is the slowest N; the same on both cores (prange) is reported per core too;
- sitl_speed_max_realtime_factor: `quadsitl sim --speed max`, one vehicle (≥ 500);
- realtime_250_core_fraction: `quadsitl sim --count 250` at real time (≤ 0.25 of one core).
Baselines: the paper's equations as a plain-Python loop (the same results to 1e-12, checked first),
RotorPy's simulate() on a comparable 2-s hover-and-step scenario, pymavlink's encode/parse cost.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import statistics
import sys
import time
from pathlib import Path

import numpy as np
from numba import get_num_threads, njit, prange

from benchmarks import mavlink_cost, pure_python, rotorpy_baseline, sitl
from quadsitl.core import kernel
from quadsitl.core import record as rec
from quadsitl.montecarlo.batch import build_rows, template_row
from quadsitl.montecarlo.sampling import draw
from quadsitl.sitl.telemetry import DEFAULT_RATES_HZ

TARGETS = {
    "single_steps_per_s": (2.0e6, "min"),
    "batch_vehicle_steps_per_s_per_core": (2.5e7, "min"),
    "sitl_speed_max_realtime_factor": (500.0, "min"),
    "realtime_250_core_fraction": (0.25, "max"),
}
LATENESS_TARGET_MS = 1.5  # median tick lateness of realtime_250 (the server's own histogram)
DT = 0.01
HORIZON = 200
NO_RING = np.zeros((1, 0))  # the paper's vehicle has no motor delay: its buffer is empty


# Not cached: numba does not notice when kernel.tick (another file) changes, and would keep
# running the old tick from its cache.
@njit(cache=False, parallel=True)
def step_parallel(ws, rings, dt, integrator, n_steps):
    """kernel.step with the vehicles spread over all cores in contiguous chunks (each vehicle is
    independent)."""
    n = ws.shape[0]
    chunks = max(1, min(4 * get_num_threads(), n))
    for c in prange(chunks):
        lo, hi = c * n // chunks, (c + 1) * n // chunks
        kernel.step(ws[lo:hi], rings[lo:hi], dt, integrator, n_steps)


def baseline_agrees(baseline_state, kernel_state) -> bool:
    """The plain-Python loop computes what the kernel computes: the same equations in the same
    order, its sines and cosines libm's instead of the kernel's (within an ulp of each other), so the
    final states agree to far below any modelling difference (measured: a few 1e-15)."""
    return bool(np.allclose(baseline_state, kernel_state, rtol=1e-12, atol=1e-12))


def _stats(values: list[float], unit: str) -> dict:
    med = statistics.median(values)
    return {"median": med, "min": min(values), "max": max(values),
            "spread_pct": (max(values) - min(values)) / med * 100.0 if med else 0.0,
            "runs": len(values), "values": values, "unit": unit}


def _verdict(name: str, fig: dict) -> None:
    if name not in TARGETS or fig.get("status", "ok") != "ok":
        return
    target, kind = TARGETS[name]
    fig["target"] = target
    med = fig["median"]
    ok = med >= target if kind == "min" else med <= target
    fig["meets_target"] = ok
    if not ok:
        fig["shortfall"] = (f"{(1 - med / target) * 100:.0f} % below the target ({med / target:.2f}×)"
                            if kind == "min" else f"{(med / target - 1) * 100:.0f} % above the limit")


def single(runs: int, reps: int) -> dict:
    ws = template_row()[None, :].copy()
    w0 = ws.copy()
    kernel.step(ws, NO_RING, DT, kernel.EULER, HORIZON)
    if not baseline_agrees(np.array(pure_python.paper_run(HORIZON)), ws[0, :12]):
        raise SystemExit("bench: the plain-Python baseline no longer agrees with the kernel")
    values = []
    for _ in range(runs):
        t0 = time.perf_counter()
        for _ in range(reps):
            ws[:] = w0
            kernel.step(ws, NO_RING, DT, kernel.EULER, HORIZON)
        values.append(reps * HORIZON / (time.perf_counter() - t0))
    return _stats(values, "steps/s")


def single_per_tick(runs: int, reps: int) -> dict:
    ws = template_row()[None, :].copy()
    w0 = ws.copy()
    values = []
    for _ in range(runs):
        t0 = time.perf_counter()
        for _ in range(reps):
            ws[:] = w0
            for _ in range(HORIZON):
                kernel.step(ws, NO_RING, DT, kernel.EULER, 1)
        values.append(reps * HORIZON / (time.perf_counter() - t0))
    return _stats(values, "steps/s")


def batch(sizes: list[int], runs: int, parallel: bool = False) -> dict:
    template = template_row()
    fn = step_parallel if parallel else kernel.step
    cores = (os.cpu_count() or 1) if parallel else 1
    per_n = {}
    for n in sizes:
        base = build_rows(draw(0, 0, n), template)
        ws = base.copy()
        rings = np.zeros((n, 0))
        # The whole scenario at every N: its later steps cost more than its first ones (the
        # attitudes have moved), so shorter calls at large N would not measure the same work.
        n_steps = HORIZON
        fn(ws, rings, DT, kernel.EULER, 1)  # compile or load; touch the pages
        values = []
        for _ in range(runs if n < 1_000_000 else min(runs, 3)):
            ws[:] = base
            t0 = time.perf_counter()
            fn(ws, rings, DT, kernel.EULER, n_steps)
            values.append(n * n_steps / (time.perf_counter() - t0) / cores)
        per_n[str(n)] = _stats(values, "vehicle-steps/s per core") | {"steps_per_call": n_steps}
    worst = min(per_n.values(), key=lambda f: f["median"])
    return {**worst, "cores": cores, "at_n": per_n, "bytes_per_vehicle": rec.WIDTH * 8,
            "headline": "the slowest N"}


def scaling(sizes: list[int]) -> dict:
    """Wall time per vehicle-step against N, one core and both cores (best of 3)."""
    template = template_row()
    out = {"n": sizes, "ns_per_vehicle_step_1core": [], "ns_per_vehicle_step_all_cores": []}
    for n in sizes:
        base = build_rows(draw(0, 0, n), template)
        rings = np.zeros((n, 0))
        n_steps = HORIZON  # the whole scenario at every N, as in batch()
        reps = max(1, int(2e6 // (n * n_steps)))
        for key, fn in (("ns_per_vehicle_step_1core", kernel.step),
                        ("ns_per_vehicle_step_all_cores", step_parallel)):
            best = math.inf
            ws = base.copy()
            fn(ws, rings, DT, kernel.EULER, 1)
            for _ in range(3):
                elapsed = 0.0
                for _ in range(reps):  # each from the scenario's start: flown on, the vehicles land
                    ws[:] = base       # (ż = +1 m/s) and a landed vehicle's tick is cheaper
                    t0 = time.perf_counter()
                    fn(ws, rings, DT, kernel.EULER, n_steps)
                    elapsed += time.perf_counter() - t0
                best = min(best, elapsed / (reps * n * n_steps) * 1e9)
            out[key].append(best)
    return out


def plot_scaling(data: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.ticker import ScalarFormatter

    cores = os.cpu_count() or 1
    target_ns = 1e9 / TARGETS["batch_vehicle_steps_per_s_per_core"][0]
    fig, ax = plt.subplots(figsize=(7.5, 4.5))
    n = np.array(data["n"])
    ax.loglog(n, data["ns_per_vehicle_step_1core"], "o-", color="tab:blue",
              label="kernel.step, one core")
    ax.loglog(n, data["ns_per_vehicle_step_all_cores"], "s-", color="tab:orange",
              label=f"prange over {cores} cores")
    ax.axhline(target_ns, color="tab:blue", ls="--", lw=1, label=f"target, one core ({target_ns:.0f} ns)")
    ax.axhline(target_ns / cores, color="tab:orange", ls="--", lw=1,
               label=f"target, {cores} cores ({target_ns / cores:.0f} ns)")
    ax.yaxis.set_major_formatter(ScalarFormatter())
    ax.yaxis.set_minor_formatter(ScalarFormatter())
    ax.set_xlabel("vehicles in the batch, N")
    ax.set_ylabel("wall time per vehicle-step (ns)")
    ax.set_title("Batch cost against N (paper scenario, Euler, dt = 0.01 s)")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def baselines(quick: bool) -> dict:
    runs = 3 if quick else 7
    py = []
    for _ in range(runs):
        t0 = time.perf_counter()
        for _ in range(5):
            pure_python.paper_run(HORIZON)
        py.append(5 * HORIZON / (time.perf_counter() - t0))
    out = {"pure_python_steps_per_s": _stats(py, "steps/s")}
    why = rotorpy_baseline.available()
    if why is None:
        rotorpy_baseline.steps_per_s()  # first run pays for imports and caches
        out["rotorpy_simulate_steps_per_s"] = _stats(
            [rotorpy_baseline.steps_per_s() for _ in range(2 if quick else 5)], "steps/s")
    else:
        out["rotorpy_simulate_steps_per_s"] = {"status": why}
    n = 5000 if quick else 20000
    for key, fn in (("pymavlink_encode_attitude_us", lambda: mavlink_cost.encode_us(n)),
                    ("pymavlink_parse_attitude_us", lambda: mavlink_cost.parse_us("attitude", n)),
                    ("pymavlink_parse_set_attitude_target_us",
                     lambda: mavlink_cost.parse_us("set_attitude_target", n))):
        out[key] = _stats([fn() for _ in range(runs)], "µs/message")
    return out


def _ratio(a: dict, b: dict) -> float | None:
    if a.get("status", "ok") != "ok" or b.get("status", "ok") != "ok":
        return None
    return a["median"] / b["median"]


def _sitl(fn, runs: int) -> dict:
    why = sitl.available()
    if why is not None:
        return {"status": why}
    results = [fn() for _ in range(runs)]
    values = [r["value"] for r in results if r["status"] == "ok"]
    if not values:
        return {"status": results[0]["status"]}
    out = {"status": "ok", **_stats(values, ""), **{k: v for k, v in results[-1].items()
                                                    if k not in ("status", "value")}}
    lateness = [r["median_lateness_ms"] for r in results if "median_lateness_ms" in r]
    if lateness:  # the median over runs of each run's median tick lateness
        out["median_lateness_ms"] = statistics.median(lateness)
        out["median_lateness_ms_runs"] = lateness
        out["median_lateness_target_ms"] = LATENESS_TARGET_MS
        out["median_lateness_meets_target"] = out["median_lateness_ms"] <= LATENESS_TARGET_MS
    return out


def measure(quick: bool, plot: Path | None = None) -> dict:
    runs = 5 if quick else 9
    report: dict = {
        "machine": {"cpus": os.cpu_count(), "python": platform.python_version(),
                    "numpy": np.__version__, "numba": __import__("numba").__version__,
                    "platform": platform.platform()},
        "quick": quick,
    }
    report["baselines"] = baselines(quick)
    base = report["baselines"]
    report["single_steps_per_s"] = single(runs, 300 if quick else 2000)
    report["single_tick_per_call_steps_per_s"] = single_per_tick(runs, 30 if quick else 200)
    sizes = [10_000, 100_000] if quick else [10_000, 100_000, 1_000_000]
    report["batch_vehicle_steps_per_s_per_core"] = batch(sizes, 3 if quick else 5)
    report["batch_all_cores_vehicle_steps_per_s_per_core"] = batch(sizes, 3 if quick else 5,
                                                                    parallel=True)
    report["sitl_speed_max_realtime_factor"] = _sitl(
        lambda: sitl.speed_max_factor(2.0 if quick else 4.0), 1 if quick else 3)
    report["sitl_speed_max_realtime_factor"]["unit"] = "× real time"
    report["realtime_250_core_fraction"] = _sitl(
        lambda: sitl.realtime_core_fraction(250, 3.0 if quick else 6.0), 1 if quick else 3)
    report["realtime_250_core_fraction"]["unit"] = "fraction of one core"
    py, rp = base["pure_python_steps_per_s"], base["rotorpy_simulate_steps_per_s"]
    for key in ("single_steps_per_s", "single_tick_per_call_steps_per_s",
                "batch_vehicle_steps_per_s_per_core",
                "batch_all_cores_vehicle_steps_per_s_per_core"):
        report[key]["ratio"] = {"pure_python": _ratio(report[key], py),
                                "rotorpy_simulate": _ratio(report[key], rp)}
    # What pymavlink's encoding alone would cost for the default telemetry (every default stream on
    # two links, each message at the measured cost of one ATTITUDE): a floor under the CPU figure
    # of 250 vehicles and a ceiling over one vehicle's speed-max factor, had every message gone
    # through pymavlink.
    encode_s = 2 * sum(DEFAULT_RATES_HZ.values()) * base["pymavlink_encode_attitude_us"]["median"] * 1e-6
    for key, name, bound in (
            ("realtime_250_core_fraction", "pymavlink_encode_floor", 250 * encode_s),
            ("sitl_speed_max_realtime_factor", "pymavlink_encode_ceiling", 1 / encode_s)):
        fig = report[key]
        fig["ratio"] = {name: fig["median"] / bound if fig.get("status") == "ok" else None,
                        name + "_value": bound}
    for key in TARGETS:
        _verdict(key, report[key])
    if plot is not None:
        report["scaling"] = scaling([1, 10, 100, 1000, 10_000, 100_000, 1_000_000])
        plot_scaling(report["scaling"], plot)
    return report


def _fmt(v: float | None, unit: str = "") -> str:
    if v is None:
        return "—"
    if unit.startswith("µs"):
        return f"{v:.2f} µs"
    return f"{v:.3g}" if abs(v) < 1000 else f"{v:.3e}"


def table(report: dict) -> str:
    rows = [("figure", "median", "spread (min–max)", "target", "vs baselines")]
    for key in ("single_steps_per_s", "single_tick_per_call_steps_per_s",
                "batch_vehicle_steps_per_s_per_core", "batch_all_cores_vehicle_steps_per_s_per_core",
                "sitl_speed_max_realtime_factor", "realtime_250_core_fraction"):
        f = report[key]
        if f.get("status", "ok") != "ok":
            rows.append((key, f["status"], "", _fmt(TARGETS.get(key, (None,))[0]), ""))
            continue
        target = ""
        if "target" in f:
            target = f"{_fmt(f['target'])} {'ok' if f['meets_target'] else 'MISSED: ' + f['shortfall']}"
        ratios = ", ".join(f"{k} ×{v:.3g}" for k, v in f.get("ratio", {}).items()
                           if v is not None and not k.endswith("_value"))
        rows.append((key, _fmt(f["median"]), f"{_fmt(f['min'])}–{_fmt(f['max'])}", target, ratios))
    f = report["realtime_250_core_fraction"]
    if "median_lateness_ms" in f:
        ok = f["median_lateness_meets_target"]
        rows.append(("  realtime_250 median tick lateness (ms)", f"{f['median_lateness_ms']:.2f}",
                     f"{min(f['median_lateness_ms_runs']):.2f}–{max(f['median_lateness_ms_runs']):.2f}",
                     f"{LATENESS_TARGET_MS:g} {'ok' if ok else 'MISSED'}", ""))
    for n, f in report["batch_vehicle_steps_per_s_per_core"]["at_n"].items():
        rows.append((f"  batch, one core, N = {int(n):.0e}", _fmt(f["median"]),
                     f"{_fmt(f['min'])}–{_fmt(f['max'])}", "", ""))
    for n, f in report["batch_all_cores_vehicle_steps_per_s_per_core"]["at_n"].items():
        rows.append((f"  batch, all cores, N = {int(n):.0e}", _fmt(f["median"]),
                     f"{_fmt(f['min'])}–{_fmt(f['max'])}", "", "(per core)"))
    for key, f in report["baselines"].items():
        if f.get("status", "ok") != "ok":
            rows.append((f"baseline: {key}", f["status"], "", "", ""))
        else:
            rows.append((f"baseline: {key}", _fmt(f["median"], f["unit"]),
                         f"{_fmt(f['min'], f['unit'])}–{_fmt(f['max'], f['unit'])}", "", ""))
    widths = [max(len(r[i]) for r in rows) for i in range(5)]
    lines = [" | ".join(c.ljust(w) for c, w in zip(r, widths)).rstrip() for r in rows]
    lines.insert(1, "-+-".join("-" * w for w in widths))
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="bench", description=__doc__.split("\n\n")[0])
    parser.add_argument("--quick", action="store_true", help="fewer and shorter runs (< 1 min)")
    parser.add_argument("--json", type=Path, help="write the report as JSON here")
    parser.add_argument("--plot", type=Path, help="also sweep N = 1 … 1e6 and plot cost against N")
    args = parser.parse_args(argv)
    t0 = time.perf_counter()
    report = measure(args.quick, args.plot)
    report["wall_time_s"] = round(time.perf_counter() - t0, 1)
    print(table(report))
    print(f"({report['wall_time_s']} s; memory {rec.WIDTH * 8} B per vehicle)")
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(report, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
