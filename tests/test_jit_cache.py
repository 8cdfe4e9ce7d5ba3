"""Changing a stage and running again never runs stale compiled code (core/jit_cache.py)."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import quadsitl
from quadsitl.core import jit_cache

PACKAGE = Path(quadsitl.__file__).parent
# One explicit-Euler step of the quaternion body from rest with a unit roll moment: ṗ = M1/Ixx.
# euler_step is a cached, called stage whose own file does not change in the test below; the
# rate dynamics it compiles in are model/rigid_body.py's (the Euler body's, shared by both bodies).
ROLL = ("import numpy as np; from quadsitl.model import rigid_body_quat as b; "
        "x, qa = b.euler_step((1.0, 0.0, 0.0, 0.0, 1.0, 1.0, 1.0, 9.81), 0.01, np.zeros(12), "
        "np.array([1.0, 0.0, 0.0, 0.0]), np.array([0.0, 1.0, 0.0, 0.0])); print(repr(float(x[9])))")


def _copy(tmp_path: Path) -> Path:
    shutil.copytree(PACKAGE, tmp_path / "quadsitl", ignore=shutil.ignore_patterns("__pycache__"))
    return tmp_path / "quadsitl"


def test_the_fingerprint_covers_every_stage_and_the_record():
    names = {p.relative_to(PACKAGE).as_posix() for p in jit_cache.compiled_sources()}
    for module in ("core/kernel.py", "core/record.py", "core/params.py", "core/trig.py",
                   "model/rigid_body.py", "model/actuators.py", "model/contact.py",
                   "control/paper_pid.py", "control/outer_loop.py", "estimation/truth.py"):
        assert module in names, module
    assert "runtime/cli.py" not in names  # a module the tick does not compile from
    assert not any("__pycache__" in n for n in names)  # generated code follows its sources


def test_generated_code_beside_the_cache_does_not_change_the_fingerprint(tmp_path):
    """The telemetry encoders are generated into __pycache__ per table: a new one (a test's edited
    table) must not drop every cached function."""
    copy = _copy(tmp_path)
    before = jit_cache.fingerprint(copy)
    generated = copy / "autopilot" / "__pycache__" / "generated"
    generated.mkdir(parents=True)
    (generated / "quadsitl_telemetry_0123.py").write_text("from numba import njit\n")
    assert jit_cache.fingerprint(copy) == before


def test_the_fingerprint_changes_with_a_stage(tmp_path):
    copy = _copy(tmp_path)
    before = jit_cache.fingerprint(copy)
    body = copy / "model" / "rigid_body.py"
    body.write_text(body.read_text() + "\n# an edit\n")
    after = jit_cache.fingerprint(copy)
    assert after != before
    (copy / "runtime" / "cli.py").write_text((copy / "runtime" / "cli.py").read_text() + "\n# an edit\n")
    assert jit_cache.fingerprint(copy) == after  # a module nothing compiled imports


def test_an_edited_stage_runs_in_the_next_process_not_its_cached_predecessor(tmp_path):
    """Run the quaternion body's step in a copy of the package (compiling and caching it), double
    the roll moment's effect in the Euler body's rate dynamics it compiles in, run again: the new
    code runs, though rigid_body_quat.py itself did not change (numba's own cache would not see it)."""
    copy = _copy(tmp_path)
    env = dict(os.environ, PYTHONPATH=str(tmp_path))
    env.pop("NUMBA_CACHE_DIR", None)

    def roll_rate() -> float:
        out = subprocess.run([sys.executable, "-c", ROLL], env=env, cwd=tmp_path, capture_output=True,
                             text=True, timeout=300, check=True)
        return float(out.stdout.strip())

    assert roll_rate() == 0.01
    assert any((copy / "model" / "__pycache__").glob("rigid_body_quat.*.nbi"))  # it was cached
    body = copy / "model" / "rigid_body.py"
    text = body.read_text()
    assert "M1 / ixx," in text
    body.write_text(text.replace("M1 / ixx,", "2.0 * M1 / ixx,"))
    assert roll_rate() == 0.02
