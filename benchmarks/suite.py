"""`bin/bench [--quick] [--json PATH] [--plot PATH]`: quadsitl's speed where a user gets it, each
figure the median of at least 5 warm runs, next to baselines measured in the same run.

Figures (through the code users run; compilation excluded and reported separately):
- montecarlo_paper_samples_per_s: `quadsitl montecarlo paper --samples N` through the CLI's own
  main() in this process, the samples per second the command reports (10⁶ samples; 10⁵ with --quick);
- single_steps_per_s: one vehicle, the paper scenario, `Fleet.step(200)`: one call for the 200 steps;
- single_tick_per_call_steps_per_s: `Fleet.step(1)` per tick, as a real-time loop calls it;
- scenario_runner_steps_per_s: `quadsitl.scenario.runner.run(paper())`, trajectory and metrics included;
- batch_vehicle_steps_per_s_per_core: `Fleet.step(200)` over N vehicles on one core (the slowest N);
- montecarlo_loop_vehicle_steps_per_s_per_core: the Monte-Carlo's chunk (`run_chunk`, its parallel
  loop over every core) per core;
- sitl_speed_max_realtime_factor: `quadsitl sim --speed max`, one vehicle, the default telemetry on
  both links, against the pymavlink encode ceiling measured beside each run;
- realtime_250_core_fraction: `quadsitl sim --count 250` at real time, against the pymavlink encode
  floor measured beside each run, and the server's median tick lateness.
Baselines: the paper's equations as a plain-Python loop (the same results to 1e-12, checked first),
RotorPy's simulate() on a comparable 2-s hover-and-step scenario, pymavlink's encode/parse cost.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import math
import os
import platform
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from benchmarks import mavlink_cost, pure_python, rotorpy_baseline, sitl
from quadsitl import cli
from quadsitl.core import record as rec
from quadsitl.core.fleet import Fleet
from quadsitl.core.params import paper
from quadsitl.montecarlo.batch import N_STEPS, build_rows, run_chunk, template_row
from quadsitl.montecarlo.cli import DEFAULT_CHUNK
from quadsitl.montecarlo.sampling import draw
from quadsitl.scenario import definition, runner
from quadsitl.autopilot.telemetry import DEFAULT_RATES_HZ

HORIZON = N_STEPS  # the paper scenario: 2 s at dt = 0.01 s
DT = 0.01
RUNS = 5  # warm runs per figure, at least
LATENESS_TARGET_MS = 1.5  # median tick lateness of realtime_250 (the server's own histogram)
LINKS = 2  # the default GCS and API links

# figure → (target, "min" or "max", what is compared with it)
TARGETS = {
    "montecarlo_paper_samples_per_s": (1.0e5, "min", "median"),
    "single_steps_per_s": (2.0e6, "min", "median"),
    "batch_vehicle_steps_per_s_per_core": (2.5e7, "min", "median"),
    "bytes_per_vehicle": (1024, "max", "value"),
    "sitl_speed_max_realtime_factor": (1.0, "min", "ratio_to_pymavlink_encode_ceiling"),
    "realtime_250_core_fraction": (0.25, "max", "median"),
    "realtime_250_vs_pymavlink_encode_floor": (0.5, "max", "median"),
    "realtime_250_median_lateness_ms": (LATENESS_TARGET_MS, "max", "median"),
}


def baseline_agrees(baseline_state, kernel_state) -> bool:
    """The plain-Python loop computes what the kernel computes: the same equations in the same
    order, its sines and cosines libm's instead of the kernel's (within an ulp of each other), so the
    final states agree to far below any modelling difference (measured: a few 1e-15)."""
    return bool(np.allclose(baseline_state, kernel_state, rtol=1e-12, atol=1e-12))


def stats(values: list[float], unit: str) -> dict:
    med = statistics.median(values)
    return {"median": med, "min": min(values), "max": max(values),
            "spread_pct": (max(values) - min(values)) / med * 100.0 if med else 0.0,
            "runs": len(values), "values": values, "unit": unit}


def verdict(name: str, fig: dict) -> dict:
    """fig with its target, whether it is met, and by how much it is missed."""
    if name not in TARGETS or fig.get("status", "ok") != "ok":
        return fig
    target, kind, key = TARGETS[name]
    value = fig[key]
    ok = value >= target if kind == "min" else value <= target
    fig.update(target=target, target_kind=kind, target_compares=key, meets_target=ok)
    if not ok:
        fig["shortfall"] = (f"{(1 - value / target) * 100:.0f} % below the target ({value / target:.2f}×)"
                            if kind == "min" else f"{(value / target - 1) * 100:.0f} % above the limit "
                                                  f"({value / target:.2f}×)")
    return fig


def _timed(fn, runs: int) -> tuple[float, list[float]]:
    """(the first call's seconds, the seconds of each of `runs` warm calls after it)."""
    t0 = time.perf_counter()
    fn()
    first = time.perf_counter() - t0
    warm = []
    for _ in range(runs):
        t0 = time.perf_counter()
        fn()
        warm.append(time.perf_counter() - t0)
    return first, warm


def _paper_fleet(n: int = 1) -> Fleet:
    """n copies of the paper's vehicle at the scenario's start, step commands set, as a user sets
    them: a Fleet, reset to the start, the commands written to their columns."""
    fleet = Fleet(paper(), n=n, dt=DT)
    fleet.ws[:] = template_row()
    return fleet


def montecarlo(samples: int, runs: int) -> dict:
    """`quadsitl montecarlo paper --samples N` through the CLI's main(), in this process."""
    with tempfile.TemporaryDirectory() as out:
        argv = ["montecarlo", "paper", "--samples", str(samples), "--seed", "1", "--out", out, "--no-progress"]
        reported = []

        def once():
            with contextlib.redirect_stdout(io.StringIO()):
                if cli.main(argv) != 0:
                    raise SystemExit("bench: quadsitl montecarlo failed")
            reported.append(json.loads((Path(out) / "summary.json").read_text())["wall_time_s"])

        first, warm = _timed(once, runs)
    per_s = [samples / s for s in reported[1:]]
    whole = [samples / s for s in warm]
    return {**stats(per_s, "samples/s"), "samples": samples,
            "what": "the samples per second the command prints (its wall time from the start of the run "
                    "to the last chunk)",
            "whole_command_samples_per_s": statistics.median(whole),
            "compile_s": max(0.0, reported[0] - statistics.median(reported[1:])),
            "cold_run_s": first}


def single(runs: int, reps: int) -> dict:
    fleet = _paper_fleet()
    w0 = fleet.ws.copy()
    fleet.step(HORIZON)
    if not baseline_agrees(np.array(pure_python.paper_run(HORIZON)), fleet.ws[0, :12]):
        raise SystemExit("bench: the plain-Python baseline no longer agrees with the kernel")

    def once():
        for _ in range(reps):
            fleet.ws[:] = w0
            fleet.step(HORIZON)

    first, warm = _timed(once, runs)
    return stats([reps * HORIZON / s for s in warm], "steps/s") | {"call": "Fleet.step(200)"}


def single_per_tick(runs: int, reps: int) -> dict:
    fleet = _paper_fleet()
    w0 = fleet.ws.copy()

    def once():
        for _ in range(reps):
            fleet.ws[:] = w0
            for _ in range(HORIZON):
                fleet.step(1)

    _, warm = _timed(once, runs)
    return stats([reps * HORIZON / s for s in warm], "steps/s") | {"call": "Fleet.step(1) per tick"}


def scenario_runner(runs: int, reps: int) -> dict:
    scenario = definition.paper()

    def once():
        for _ in range(reps):
            runner.run(scenario)

    _, warm = _timed(once, runs)
    return stats([reps * scenario.n_steps / s for s in warm], "steps/s") | {
        "call": "scenario.runner.run(paper()): every step recorded, Table 4 metrics"}


def batch(sizes: list[int], runs: int) -> dict:
    per_n = {}
    for n in sizes:
        fleet = _paper_fleet(n)
        fleet.ws[:] = build_rows(draw(0, 0, n), template_row())  # Table 2 draws, as the Monte-Carlo's
        base = fleet.ws.copy()
        fleet.step(1)  # touch the pages
        values = []
        for _ in range(runs):
            fleet.ws[:] = base  # each from the scenario's start: flown on, the vehicles land
            t0 = time.perf_counter()
            fleet.step(HORIZON)
            values.append(n * HORIZON / (time.perf_counter() - t0))
        per_n[str(n)] = stats(values, "vehicle-steps/s per core")
    worst = min(per_n.values(), key=lambda f: f["median"])
    return {**worst, "cores": 1, "at_n": per_n, "call": "Fleet.step(200), one core",
            "headline": "the slowest N"}


def montecarlo_loop(runs: int, n: int = DEFAULT_CHUNK) -> dict:
    cores = os.cpu_count() or 1
    first, warm = _timed(lambda: run_chunk(1, 0, n), runs)
    return stats([n * HORIZON / s / cores for s in warm], "vehicle-steps/s per core") | {
        "cores": cores, "vehicles": n, "compile_s": max(0.0, first - statistics.median(warm)),
        "call": "montecarlo.batch.run_chunk: draws, rows, the parallel loop folding the metrics"}


def memory() -> dict:
    fleet = _paper_fleet()
    value = fleet.ws[0].nbytes + fleet.aux[0].nbytes
    return {"status": "ok", "value": value, "unit": "bytes",
            "what": f"one record row of {rec.WIDTH} float64 and no motor-delay buffer (the paper's "
                    "vehicle has no delay)"}


def encode_cost(quick: bool) -> float:
    """pymavlink's cost of encoding one ATTITUDE (µs), the median of 5 measurements."""
    return statistics.median(mavlink_cost.encode_us(5000 if quick else 20000) for _ in range(5))


def encode_seconds_per_sim_second(encode_us: float) -> float:
    """What pymavlink's encoding alone costs for one vehicle's default telemetry on both links, per
    simulated second (each message at the measured cost of one ATTITUDE)."""
    return LINKS * sum(DEFAULT_RATES_HZ.values()) * encode_us * 1e-6


def sitl_speed_max(runs: int, window_s: float, quick: bool) -> dict:
    """The SITL at --speed max, each run beside a measurement of pymavlink's encode ceiling."""
    why = sitl.available()
    if why is not None:
        return {"status": why}
    values, ceilings, startups = [], [], []
    for _ in range(runs):
        ceiling = 1.0 / encode_seconds_per_sim_second(encode_cost(quick))
        r = sitl.speed_max_factor(window_s)
        if r["status"] != "ok":
            return {"status": r["status"]}
        values.append(r["value"])
        ceilings.append(ceiling)
        startups.append(r["startup_s"])
    ratios = [v / c for v, c in zip(values, ceilings)]
    return {"status": "ok", **stats(values, "× real time"),
            "ratio_to_pymavlink_encode_ceiling": statistics.median(ratios), "ratios": ratios,
            "pymavlink_encode_ceiling": statistics.median(ceilings), "ceilings": ceilings,
            "startup_s": statistics.median(startups), "simulator_report": r.get("simulator_report")}


def sitl_realtime(runs: int, count: int, window_s: float, quick: bool) -> dict:
    """`quadsitl sim --count N` at real time, each run beside a measurement of pymavlink's floor."""
    why = sitl.available()
    if why is not None:
        return {"status": why}
    results, floors = [], []
    for _ in range(runs):
        floor = count * encode_seconds_per_sim_second(encode_cost(quick))
        r = sitl.realtime_core_fraction(count, window_s)
        if r["status"] != "ok":
            return {"status": r["status"]}
        results.append(r)
        floors.append(floor)
    values = [r["value"] for r in results]
    lateness = [r["median_lateness_ms"] for r in results if "median_lateness_ms" in r]
    out = {"status": "ok", **stats(values, "fraction of one core"),
           "pymavlink_encode_floor": statistics.median(floors), "floors": floors,
           "ratio_to_pymavlink_encode_floor": statistics.median(v / f for v, f in zip(values, floors)),
           "startup_s": statistics.median(r["startup_s"] for r in results),
           "vehicles_seen": min(r["vehicles_seen"] for r in results),
           "late_ticks": [r.get("late_ticks") for r in results], "ticks": [r.get("ticks") for r in results],
           "simulator_report": results[-1].get("simulator_report")}
    if lateness:
        out["median_lateness"] = stats(lateness, "ms")
    return out


def baselines(quick: bool, runs: int) -> dict:
    py = []
    for _ in range(runs):
        t0 = time.perf_counter()
        for _ in range(5):
            pure_python.paper_run(HORIZON)
        py.append(5 * HORIZON / (time.perf_counter() - t0))
    out = {"pure_python_steps_per_s": stats(py, "steps/s")}
    why = rotorpy_baseline.available()
    if why is None:
        rotorpy_baseline.steps_per_s()  # first run pays for imports and caches
        out["rotorpy_simulate_steps_per_s"] = stats([rotorpy_baseline.steps_per_s() for _ in range(runs)],
                                                    "steps/s")
    else:
        out["rotorpy_simulate_steps_per_s"] = {"status": why}
    n = 5000 if quick else 20000
    for key, fn in (("pymavlink_encode_attitude_us", lambda: mavlink_cost.encode_us(n)),
                    ("pymavlink_parse_attitude_us", lambda: mavlink_cost.parse_us("attitude", n)),
                    ("pymavlink_parse_set_attitude_target_us",
                     lambda: mavlink_cost.parse_us("set_attitude_target", n))):
        out[key] = stats([fn() for _ in range(runs)], "µs/message")
    return out


def _ratio(a: dict, b: dict) -> float | None:
    if a.get("status", "ok") != "ok" or b.get("status", "ok") != "ok":
        return None
    return a["median"] / b["median"]


def default_streams() -> dict[str, float]:
    from pymavlink.dialects.v20 import ardupilotmega as mavlink

    return {mavlink.mavlink_map[m].msgname: hz for m, hz in DEFAULT_RATES_HZ.items()}


def load_average() -> list[float] | None:
    try:
        return [round(x, 2) for x in os.getloadavg()]
    except OSError:
        return None


def measure(quick: bool, plot: Path | None = None) -> dict:
    report: dict = {
        "machine": {"cpus": os.cpu_count(), "python": platform.python_version(),
                    "numpy": np.__version__, "numba": __import__("numba").__version__,
                    "platform": platform.platform(), "load_average_at_start": load_average()},
        "quick": quick,
        "default_streams_hz": default_streams(),
        "messages_per_sim_second_per_link": sum(DEFAULT_RATES_HZ.values()),
    }
    report["baselines"] = baselines(quick, RUNS)
    base = report["baselines"]
    report["montecarlo_paper_samples_per_s"] = montecarlo(100_000 if quick else 1_000_000, RUNS)
    report["single_steps_per_s"] = single(RUNS, 300 if quick else 2000)
    report["single_tick_per_call_steps_per_s"] = single_per_tick(RUNS, 30 if quick else 200)
    report["scenario_runner_steps_per_s"] = scenario_runner(RUNS, 5 if quick else 20)
    report["batch_vehicle_steps_per_s_per_core"] = batch([10_000] if quick else [10_000, 100_000], RUNS)
    report["montecarlo_loop_vehicle_steps_per_s_per_core"] = montecarlo_loop(RUNS)
    report["bytes_per_vehicle"] = memory()
    report["sitl_speed_max_realtime_factor"] = sitl_speed_max(RUNS, 2.0 if quick else 4.0, quick)
    rt = report["realtime_250_core_fraction"] = sitl_realtime(RUNS, 250, 3.0 if quick else 6.0, quick)
    if rt.get("status") == "ok":
        report["realtime_250_vs_pymavlink_encode_floor"] = {
            "status": "ok", "median": rt["ratio_to_pymavlink_encode_floor"], "unit": "× the encode floor"}
        if "median_lateness" in rt:
            report["realtime_250_median_lateness_ms"] = rt["median_lateness"]
    py, rp = base["pure_python_steps_per_s"], base["rotorpy_simulate_steps_per_s"]
    for key in ("single_steps_per_s", "single_tick_per_call_steps_per_s", "scenario_runner_steps_per_s",
                "batch_vehicle_steps_per_s_per_core", "montecarlo_loop_vehicle_steps_per_s_per_core"):
        report[key]["ratio"] = {"pure_python": _ratio(report[key], py),
                                "rotorpy_simulate": _ratio(report[key], rp)}
    for key in TARGETS:
        if key in report:
            verdict(key, report[key])
    report["machine"]["load_average_at_end"] = load_average()
    if plot is not None:
        report["scaling"] = scaling([1, 10, 100, 1000, 10_000, 100_000])
        plot_scaling(report["scaling"], plot)
    return report


def scaling(sizes: list[int]) -> dict:
    """Wall time per vehicle-step of Fleet.step(200) against N, one core (best of 3)."""
    out = {"n": sizes, "ns_per_vehicle_step": []}
    for n in sizes:
        fleet = _paper_fleet(n)
        fleet.ws[:] = build_rows(draw(0, 0, n), template_row())
        base = fleet.ws.copy()
        reps = max(1, int(2e6 // (n * HORIZON)))
        best = math.inf
        for _ in range(3):
            elapsed = 0.0
            for _ in range(reps):
                fleet.ws[:] = base
                t0 = time.perf_counter()
                fleet.step(HORIZON)
                elapsed += time.perf_counter() - t0
            best = min(best, elapsed / (reps * n * HORIZON) * 1e9)
        out["ns_per_vehicle_step"].append(best)
    return out


def plot_scaling(data: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.ticker import ScalarFormatter

    target_ns = 1e9 / TARGETS["batch_vehicle_steps_per_s_per_core"][0]
    fig, ax = plt.subplots(figsize=(7.5, 4.5))
    ax.loglog(np.array(data["n"]), data["ns_per_vehicle_step"], "o-", color="tab:blue",
              label="Fleet.step(200), one core")
    ax.axhline(target_ns, color="tab:blue", ls="--", lw=1, label=f"target ({target_ns:.0f} ns)")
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


def _fmt(v: float | None, unit: str = "") -> str:
    if v is None:
        return "—"
    if unit.startswith("µs"):
        return f"{v:.2f} µs"
    return f"{v:.3g}" if abs(v) < 1000 else f"{v:.3e}"


FIGURES = ("montecarlo_paper_samples_per_s", "single_steps_per_s", "single_tick_per_call_steps_per_s",
           "scenario_runner_steps_per_s", "batch_vehicle_steps_per_s_per_core",
           "montecarlo_loop_vehicle_steps_per_s_per_core", "bytes_per_vehicle",
           "sitl_speed_max_realtime_factor", "realtime_250_core_fraction",
           "realtime_250_vs_pymavlink_encode_floor", "realtime_250_median_lateness_ms")


def table(report: dict) -> str:
    rows = [("figure", "median", "spread (min–max)", "target", "vs baselines")]
    for key in FIGURES:
        f = report.get(key)
        if f is None:
            continue
        if f.get("status", "ok") != "ok":
            rows.append((key, f["status"], "", "", ""))
            continue
        target = ""
        if "target" in f:
            shown = f[f["target_compares"]]
            target = (f"{'≥' if f['target_kind'] == 'min' else '≤'} {_fmt(f['target'])} "
                      f"({f['target_compares']} {_fmt(shown)}): "
                      f"{'met' if f['meets_target'] else 'MISSED, ' + f['shortfall']}")
        ratios = ", ".join(f"{k} ×{v:.3g}" for k, v in f.get("ratio", {}).items() if v is not None)
        value = f.get("median", f.get("value"))
        spread = f"{_fmt(f['min'])}–{_fmt(f['max'])}" if "min" in f else ""
        rows.append((key, _fmt(value), spread, target, ratios))
    for n, f in report["batch_vehicle_steps_per_s_per_core"].get("at_n", {}).items():
        rows.append((f"  batch, one core, N = {int(n):.0e}", _fmt(f["median"]),
                     f"{_fmt(f['min'])}–{_fmt(f['max'])}", "", ""))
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
    parser.add_argument("--quick", action="store_true", help="smaller figures (≈ 2 min)")
    parser.add_argument("--json", type=Path, help="write the report as JSON here")
    parser.add_argument("--plot", type=Path, help="also sweep N = 1 … 1e5 and plot cost against N")
    args = parser.parse_args(argv)
    t0 = time.perf_counter()
    report = measure(args.quick, args.plot)
    report["wall_time_s"] = round(time.perf_counter() - t0, 1)
    print(table(report))
    print(f"({report['wall_time_s']} s; load average {report['machine']['load_average_at_start']} at the "
          f"start, {report['machine']['load_average_at_end']} at the end)")
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(report, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
