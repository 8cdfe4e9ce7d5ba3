"""What live rerun logging costs the simulator, per tick: `python -m quadsitl.viz.bench`.

The paper's vehicle is stepped one tick at a time, as the SITL does, with and without a RerunSink
saving to a temporary file; the difference per tick is the logging cost (the final flush and close
included, amortised over the run). Results are medians of `repeats` runs.
"""

from __future__ import annotations

import argparse
import json
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np

from quadsitl.core import record as rec
from quadsitl.core.fleet import Fleet
from quadsitl.core.params import paper
from quadsitl.viz.rerun_log import RerunSink


def _paper_fleet() -> Fleet:
    f = Fleet(paper(), dt=0.01)
    f.reset(0, [0, 0, -5, 0, 0, 0, 0, 0, 0, 0, 0, 0], armed=True)
    w = f.ws[0]
    w[rec.C_PHI], w[rec.C_THETA], w[rec.C_PSI] = np.radians([-10.0, 10.0, 10.0])
    w[rec.C_ZDOT] = 1.0
    return f


def _run(n_ticks: int, sink: RerunSink | None) -> float:
    f = _paper_fleet()
    f.step()  # compile / warm the kernel outside the timing
    t0 = time.perf_counter()
    for k in range(n_ticks):
        f.step()
        if sink is not None:
            sink.on_tick(k * f.dt, f)
    if sink is not None:
        sink.close()
    return (time.perf_counter() - t0) / n_ticks


def bench_live_logging(n_ticks: int = 3000, every: int = 1, block: int = 10,
                       repeats: int = 5) -> dict:
    """Seconds per tick without logging, with it, and the difference, in µs."""
    base, logged = [], []
    with tempfile.TemporaryDirectory() as tmp:
        for r in range(repeats):
            base.append(_run(n_ticks, None))
            sink = RerunSink("save", Path(tmp) / f"b{r}.rrd", every=every, block=block)
            logged.append(_run(n_ticks, sink))
    b, w = statistics.median(base), statistics.median(logged)
    return {
        "ticks": n_ticks, "every": every, "block": block, "repeats": repeats,
        "step_us": round(b * 1e6, 2),
        "step_and_log_us": round(w * 1e6, 2),
        "logging_us_per_tick": round((w - b) * 1e6, 2),
        "logging_us_per_logged_tick": round((w - b) * 1e6 * every, 2),
    }


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--ticks", type=int, default=3000)
    p.add_argument("--repeats", type=int, default=5)
    args = p.parse_args(argv)
    for every, block in ((1, 1), (1, 10), (1, 20), (1, 50), (10, 20)):
        print(json.dumps(bench_live_logging(args.ticks, every, block, args.repeats)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
