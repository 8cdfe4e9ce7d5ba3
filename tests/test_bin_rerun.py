"""`bin/rerun`, the README's way to open and check recordings on a fresh clone: it runs the rerun CLI
of the rerun-sdk in the checkout's .venv. The script runs in a copy of the checkout whose .venv is
the running interpreter's, already installed, so the test needs no install and no network."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from quadsitl.scenario.definition import paper
from quadsitl.scenario.runner import run
from quadsitl.viz.rerun_log import write_recording

ROOT = Path(__file__).resolve().parents[1]
RERUN = Path(sys.executable).with_name("rerun")


@pytest.fixture
def checkout(tmp_path):
    """tmp_path/bin/rerun as in the repository, with a .venv that holds quadsitl already."""
    (tmp_path / "bin").mkdir()
    for name in ("rerun", "_venv.sh"):
        shutil.copy2(ROOT / "bin" / name, tmp_path / "bin" / name)
    shutil.copy2(ROOT / "pyproject.toml", tmp_path / "pyproject.toml")
    venv_bin = tmp_path / ".venv" / "bin"
    venv_bin.mkdir(parents=True)
    (venv_bin / "python").symlink_to(sys.executable)
    (venv_bin / "rerun").symlink_to(RERUN)
    (tmp_path / ".venv" / ".installed").touch()  # newer than pyproject.toml: nothing to install
    return tmp_path


def bin_rerun(checkout: Path, *args: str) -> subprocess.CompletedProcess:
    return subprocess.run([str(checkout / "bin" / "rerun"), *args], capture_output=True, text=True,
                          timeout=60, stdin=subprocess.DEVNULL)


@pytest.mark.skipif(not RERUN.exists(), reason="the rerun CLI of rerun-sdk is not installed")
def test_bin_rerun_verifies_a_scenario_recording(checkout, tmp_path):
    assert os.access(ROOT / "bin" / "rerun", os.X_OK)
    rrd = tmp_path / "out" / "recording.rrd"
    rrd.parent.mkdir()
    write_recording(run(paper()), rrd)  # what `quadsitl scenario paper` writes as recording.rrd
    ok = bin_rerun(checkout, "rrd", "verify", str(rrd))
    assert ok.returncode == 0, ok.stderr
    assert "1 file verified without error" in ok.stdout + ok.stderr
    assert "installing" not in ok.stderr and "creating" not in ok.stderr  # used the .venv as it was
    # rerun counts a file it cannot read as "0 files verified" and still exits 0: the count is the check
    junk = tmp_path / "junk.rrd"
    junk.write_text("not a recording\n")
    bad = bin_rerun(checkout, "rrd", "verify", str(junk))
    assert "1 file verified without error" not in bad.stdout + bad.stderr
