"""`quadsitl montecarlo paper|FILE.toml --samples N --seed S`: a scenario over sampled parameters.

`paper` is the paper's scenario over Table 2's uncertainties; a study file (montecarlo/study.py,
docs/scenarios.md) names any scenario and samples any parameter the physics reads. Writes
DIR/summary.json (percentiles per channel, fraction diverged, worst cases with their parameters)
and DIR/histogram.png; `--save-samples` adds DIR/samples.npz (every sample's parameters, status and
metrics). Chunks run here (both cores, through the compiled batch) or on a Dask cluster
(`--scheduler ADDRESS`, or `--workers K` for a LocalCluster on this machine); the result is the same
for the same seed however the samples are split.

From Python: `run_study(study)` for any Study, `simulate(seed, n, distribution, integrator)` for
`paper`; both return (params, status, metrics).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys
import time
from pathlib import Path

import numpy as np

from quadsitl.core.params import ConfigError
from quadsitl.montecarlo import study as studies
from quadsitl.montecarlo.batch import METRICS, UNITS, fly_chunk, small_pages
from quadsitl.montecarlo.sampling import DISTRIBUTIONS
from quadsitl.montecarlo.study import Study
from quadsitl.montecarlo.summary import histogram, summarise

DEFAULT_CHUNK = 1 << 16
PROGRESS_FROM = 50_000  # samples; smaller runs finish before a bar would help


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("scenario", metavar="paper|FILE.toml",
                        help="`paper` (the paper's scenario over Table 2's uncertainties) or a study "
                             "file naming a scenario and the parameters to sample (docs/scenarios.md)")
    parser.add_argument("--samples", type=int, default=None,
                        help=f"number of samples (default: the file's, else {studies.DEFAULT_SAMPLES})")
    parser.add_argument("--seed", type=int, default=None,
                        help="random seed (default: the file's, else 0)")
    parser.add_argument("--distribution", choices=DISTRIBUTIONS, default=None,
                        help="`paper` only: uniform over Table 2's range (default), or normal with "
                             "σ = range/3 truncated to the range")
    parser.add_argument("--integrator", choices=["euler", "rk4"], default=None,
                        help="replace the scenario's integrator (default: the file's, else the "
                             "scenario's)")
    parser.add_argument("--out", type=Path, default=Path("montecarlo-out"), help="output folder")
    parser.add_argument("--chunk", type=int, default=None,
                        help=f"samples per chunk (default {DEFAULT_CHUNK}, or samples/(4·workers) "
                             "on a cluster)")
    where = parser.add_mutually_exclusive_group()
    where.add_argument("--scheduler", metavar="ADDRESS",
                       help="run the chunks on this Dask distributed scheduler (tcp://host:port)")
    where.add_argument("--workers", type=int, metavar="K",
                       help="start a Dask LocalCluster of K worker processes and run the chunks there")
    parser.add_argument("--save-samples", action="store_true", help="also write samples.npz")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")


def _chunk_task(study, start, stop, threads):
    """What a Dask worker runs: one chunk, with the compiled batch limited to `threads` threads."""
    import numba

    numba.set_num_threads(max(1, min(threads, numba.config.NUMBA_NUM_THREADS)))
    return fly_chunk(study, start, stop)


def _bounds(n: int, chunk: int) -> list[tuple[int, int]]:
    return [(a, min(a + chunk, n)) for a in range(0, n, chunk)]


def _progress(total: int, disabled: bool):
    try:
        from tqdm import tqdm
    except ModuleNotFoundError:
        tqdm = None
    if tqdm is None or disabled or total < PROGRESS_FROM:
        return None
    return tqdm(total=total, unit="sample", unit_scale=True, file=sys.stderr, desc="montecarlo")


def _run_local(study: Study, chunk: int, bar=None) -> list[dict]:
    parts = []
    for a, b in _bounds(study.samples, chunk):
        parts.append(fly_chunk(study, a, b))
        if bar is not None:
            bar.update(b - a)
    return parts


def _run_dask(client, study: Study, chunk: int, bar=None) -> list[dict]:
    from distributed import as_completed

    futures = [client.submit(_chunk_task, study, a, b, 1, pure=False)
               for a, b in _bounds(study.samples, chunk)]
    parts = []
    for fut in as_completed(futures):
        part = fut.result()
        parts.append(part)
        if bar is not None:
            bar.update(part["params"].shape[0])
    return parts


def _join(study: Study, parts: list[dict]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    parts = sorted(parts, key=lambda p: p["start"])
    if not parts:
        return (np.empty((0, len(study.sampled))), np.empty(0, np.int8),
                np.empty((0, len(study.channels()), len(METRICS))))
    with small_pages():  # (the joined metrics alone are 160 B a sample)
        return (np.concatenate([p["params"] for p in parts]),
                np.concatenate([p["status"] for p in parts]),
                np.concatenate([p["metrics"] for p in parts]))


def run_study(study: Study, chunk: int | None = None, client=None, bar=None):
    """All the study's samples: (params (n, sampled), status (n,), metrics (n, channels, METRICS))."""
    if client is None:
        return _join(study, _run_local(study, chunk or DEFAULT_CHUNK, bar))
    if chunk is None:
        workers = max(1, len(client.scheduler_info().get("workers", {})))
        chunk = max(1024, min(DEFAULT_CHUNK, math.ceil(study.samples / (4 * workers))))
    return _join(study, _run_dask(client, study, chunk, bar))


def simulate(seed: int, n: int, distribution: str = "uniform", integrator: str = "euler",
             chunk: int | None = None, client=None, bar=None):
    """`montecarlo paper`'s n samples: (params (n, 5), status (n,), metrics (n, 4, len(METRICS)))."""
    return run_study(studies.paper_study(seed, n, distribution, integrator), chunk, client, bar)


def _client(args):
    if args.scheduler:
        from distributed import Client

        return Client(args.scheduler, timeout="30s"), None
    if args.workers:
        from distributed import Client, LocalCluster

        cluster = LocalCluster(n_workers=args.workers, threads_per_worker=1, processes=True,
                               host="127.0.0.1", dashboard_address=None)
        return Client(cluster), cluster
    return None, None


def _study(args: argparse.Namespace) -> Study:
    """The study the command line names, with its flags applied over the file's values."""
    if args.scenario == "paper":
        return studies.paper_study(0 if args.seed is None else args.seed,
                                   args.samples or studies.DEFAULT_SAMPLES,
                                   args.distribution or "uniform", args.integrator or "euler")
    if args.distribution is not None:
        raise ConfigError("--distribution: only for `paper`; a study file gives each parameter's "
                          "distribution in its [sample.NAME] table")
    if not args.scenario.endswith(".toml") and not Path(args.scenario).exists():
        raise ConfigError(f"{args.scenario!r}: neither `paper` nor a study file (.toml)")
    study = studies.load(args.scenario)
    if args.samples is not None:
        study = dataclasses.replace(study, samples=args.samples)
    if args.seed is not None:
        study = dataclasses.replace(study, seed=args.seed)
    return study.with_integrator(args.integrator) if args.integrator else study


def air_notes(study: Study) -> list[str]:
    """The scenario's notes of a wind that cannot move its vehicle (scenario.definition.air_notes),
    with each sampled parameter at the high end of its draws (a sampled wind is then set)."""
    from quadsitl.scenario import definition

    config = study.scenario.config
    for s in study.sampled:
        config = config.replace_param(s.name, s.high)
    return definition.air_notes(dataclasses.replace(study.scenario, config=config))


def _title(study: Study) -> str:
    if study.file is None:
        return (f"{study.scenario.name} scenario, {study.samples} samples, {study.distribution} "
                f"(seed {study.seed})")
    return (f"{study.scenario.name}: {study.samples} samples of {', '.join(study.names)} "
            f"(seed {study.seed})")


def run(args: argparse.Namespace) -> int:
    if args.samples is not None and args.samples < 1:
        print("quadsitl montecarlo: --samples must be ≥ 1", file=sys.stderr)
        return 2
    if args.chunk is not None and args.chunk < 1:
        print("quadsitl montecarlo: --chunk must be ≥ 1", file=sys.stderr)
        return 2
    if (args.scheduler or args.workers) and not _has_distributed():
        print("quadsitl montecarlo: --scheduler/--workers need dask.distributed "
              "(pip install 'quadsitl[bench]')", file=sys.stderr)
        return 2
    study = _study(args)
    for note in air_notes(study):
        print(f"quadsitl montecarlo: note: {note}", file=sys.stderr)
    t0 = time.perf_counter()
    client, cluster = _client(args)
    bar = _progress(study.samples, args.no_progress)
    try:
        params, status, metrics = run_study(study, args.chunk, client, bar)
    finally:
        if bar is not None:
            bar.close()
        if client is not None:
            client.close()
        if cluster is not None:
            cluster.close()
    elapsed = time.perf_counter() - t0
    summary = summarise(study, params, status, metrics)
    summary["wall_time_s"] = round(elapsed, 3)
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    histogram(metrics, args.out / "histogram.png", _title(study), study.channels(), study.scenario.dt)
    if args.save_samples:
        np.savez_compressed(args.out / "samples.npz", params=params, status=status, metrics=metrics,
                            param_names=np.array(study.names), metric_names=np.array(METRICS),
                            channels=np.array(study.channels()))
    _print(summary, elapsed)
    print(f"wrote {args.out / 'summary.json'}, {args.out / 'histogram.png'}")
    return 0


def _has_distributed() -> bool:
    try:
        import distributed  # noqa: F401
    except ModuleNotFoundError:
        return False
    return True


def _print(summary: dict, elapsed: float) -> None:
    n = summary["samples"]
    print(f"{n} samples in {elapsed:.1f} s ({n / elapsed:,.0f} samples/s); "
          f"diverged: {summary['fraction_diverged'] * 100:.3f} %")
    print(f"{'channel':8} {'metric':16} {'p5':>10} {'p50':>10} {'p95':>10} {'max':>10}")
    for name, ch in summary["channels"].items():
        for m, label in (("overshoot_pct", "overshoot %"), ("settling_time_s", "settling s"),
                         ("final_error", f"final err {UNITS[name]}")):
            p = ch[m]
            cells = [f"{p[k]:10.4g}" if p[k] is not None else f"{'—':>10}"
                     for k in ("p5", "p50", "p95", "p100")]
            print(f"{name:8} {label:16} {' '.join(cells)}")
