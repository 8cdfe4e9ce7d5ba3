"""Never run stale compiled code: drop numba's on-disk cache when any compiled source changed.

numba caches a compiled function keyed on the file that defines it (its path, size and mtime) and
nothing else. The tick (core/kernel.py) inlines its stages from other modules and freezes the record's
column numbers in as constants, so an edit to a stage, to the record layout or to a parameter
declaration would leave kernel.py's cache as it was, and the next run would execute the old tick.

So the sources of everything compiled are fingerprinted together — every module of the package that
compiles with numba, and every package module those import — and when the fingerprint differs from
the one stored beside the cache, every cached function of the package is dropped and compiled again
on first use. The check reads a few dozen small files once per process (≈ 1 ms).
"""

from __future__ import annotations

import hashlib
import os
import re
from pathlib import Path

PACKAGE = Path(__file__).resolve().parent.parent
STAMP = PACKAGE / "__pycache__" / "numba-sources.sha256"
_IMPORT = re.compile(r"^\s*(?:from|import)\s+quadsitl((?:\.\w+)+)", re.M)


def compiled_sources(package: Path = PACKAGE) -> list[Path]:
    """The package's modules that use numba, and the package modules they import, transitively."""
    by_module = {}
    for path in package.rglob("*.py"):
        parts = path.relative_to(package).with_suffix("").parts
        if "__pycache__" in parts:  # generated code (the telemetry encoders): derived from sources
            continue
        by_module[".".join(parts[:-1] if parts[-1] == "__init__" else parts)] = path
    texts = {m: p.read_text(encoding="utf-8") for m, p in by_module.items()}
    todo = [m for m, t in texts.items() if "njit" in t]
    seen: set[str] = set()
    while todo:
        m = todo.pop()
        if m in seen:
            continue
        seen.add(m)
        for dotted in _IMPORT.findall(texts[m]):
            name = dotted.lstrip(".")
            while name and name not in by_module:  # `from quadsitl.core.record import X`
                name = name.rpartition(".")[0]
            if name:
                todo.append(name)
    return sorted(by_module[m] for m in seen)


def fingerprint(package: Path = PACKAGE) -> str:
    digest = hashlib.sha256()
    for path in compiled_sources(package):
        digest.update(str(path.relative_to(package)).encode())
        digest.update(path.read_bytes())
    return digest.hexdigest()


def _cache_dirs() -> list[Path]:
    """Where numba keeps the package's cache: each module's __pycache__, or, with NUMBA_CACHE_DIR
    (or a read-only package), the same folders mirrored under that directory."""
    dirs = [p for p in PACKAGE.rglob("__pycache__") if p.is_dir()]
    roots = [os.environ.get("NUMBA_CACHE_DIR"), str(Path.home() / ".cache" / "numba")]
    for root in filter(None, roots):
        mirror = Path(root) / PACKAGE.relative_to(PACKAGE.anchor)
        if mirror.is_dir():
            dirs.append(mirror)
    return dirs


def drop_if_stale() -> bool:
    """Drop the package's cached machine code if its sources changed since it was compiled.
    Returns whether anything was dropped. A read-only install is left as it is."""
    current = fingerprint()
    try:
        if STAMP.read_text() == current:
            return False
    except OSError:
        pass
    dropped = False
    for d in _cache_dirs():
        for pattern in ("*.nbi", "*.nbc"):
            for f in d.rglob(pattern):
                try:
                    f.unlink()
                    dropped = True
                except OSError:
                    pass
    try:
        STAMP.parent.mkdir(exist_ok=True)
        tmp = STAMP.with_suffix(f".{os.getpid()}.tmp")
        tmp.write_text(current)
        tmp.replace(STAMP)
    except OSError:
        pass
    return dropped
