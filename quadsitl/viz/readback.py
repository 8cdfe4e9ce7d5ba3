"""Read an .rrd back with rerun's own reader (rerun.chunk.RrdReader): entities and their values.

For checks and scripts: `entities(path)` lists what a recording holds, `series(path, entity)`
returns one entity's time column (s) and values, in time order.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pyarrow as pa
from rerun.chunk import RrdReader

from quadsitl.viz.layout import TIMELINE


def chunk_columns(chunk) -> dict[str, list]:
    """A chunk's columns as Python lists. Time columns come out as int64 nanoseconds: pyarrow
    would otherwise convert them to datetime objects, which cannot hold nanoseconds without pandas."""
    batch = chunk.to_record_batch()
    out = {}
    for name, col in zip(batch.schema.names, batch.columns):
        if pa.types.is_temporal(col.type):
            col = col.cast(pa.int64())
        out[name] = col.to_pylist()
    return out


def chunks_by_entity(path: str | os.PathLike) -> dict[str, list]:
    """entity path (without the leading "/") → its chunks, recording store only."""
    out: dict[str, list] = {}
    for chunk in RrdReader(Path(path)).stream():
        out.setdefault(chunk.entity_path.lstrip("/"), []).append(chunk)
    return out


def entities(path: str | os.PathLike) -> set[str]:
    return set(chunks_by_entity(path))


def component(path: str | os.PathLike, entity: str, name: str) -> tuple[np.ndarray, list]:
    """Times (s; nan for static rows) and per-row values of one component, e.g. "Scalars:scalars"."""
    times, values = [], []
    for chunk in chunks_by_entity(path).get(entity.lstrip("/"), []):
        d = chunk_columns(chunk)
        if name not in d:
            continue
        col = d.get(TIMELINE)
        for k, v in enumerate(d[name]):
            times.append(col[k] / 1e9 if col is not None and col[k] is not None else np.nan)
            values.append(v)
    order = np.argsort(np.asarray(times), kind="stable")
    return np.asarray(times)[order], [values[k] for k in order]


def series(path: str | os.PathLike, entity: str) -> tuple[np.ndarray, np.ndarray]:
    """(t, values) of a Scalars entity; values (n,) or (n, m) for m scalars per row."""
    t, vals = component(path, entity, "Scalars:scalars")
    v = np.array(vals, dtype=float)
    return t, (v[:, 0] if v.ndim == 2 and v.shape[1] == 1 else v)


def verify(path: str | os.PathLike) -> subprocess.CompletedProcess:
    """Run `rerun rrd verify PATH` with the viewer CLI the rerun-sdk package installs."""
    exe = Path(sys.executable).with_name("rerun")
    cmd = [str(exe) if exe.exists() else "rerun", "rrd", "verify", str(path)]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=60)
