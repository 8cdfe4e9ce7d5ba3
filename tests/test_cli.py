"""The `quadsitl` command line: version, help, and errors that say what was wrong."""

from __future__ import annotations

import json

import pytest

import quadsitl
from quadsitl.cli import main
from quadsitl.runtime.testing import free_udp_ports


def fails(argv, capsys) -> str:
    """Run the CLI expecting argparse's refusal (exit 2); returns its stderr."""
    with pytest.raises(SystemExit) as exc:
        main(argv)
    assert exc.value.code == 2
    return capsys.readouterr().err


def test_version_and_bare_command(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["--version"])
    assert exc.value.code == 0
    assert capsys.readouterr().out.strip() == f"quadsitl {quadsitl.__version__}"
    assert main([]) == 0
    out = capsys.readouterr().out
    assert out.startswith("usage: quadsitl") and "sim" in out and "view" in out and "--version" in out


@pytest.mark.parametrize("argv, message", [
    (["--count", "0"], "argument --count: must be ≥ 1, got 0"),
    (["--instance", "-1"], "argument --instance: must be ≥ 0, got -1"),
    (["--start-altitude", "-2"], "argument --start-altitude: must be ≥ 0, got -2"),
    (["--count", "two"], "argument --count: expected a whole number, got 'two'"),
])
def test_each_bad_sim_number_is_named(argv, message, capsys):
    err = fails(["sim", *argv], capsys)
    assert err.startswith("usage: quadsitl sim") and err.strip().endswith(f"quadsitl sim: error: {message}")


def test_a_misspelt_sim_option_gets_the_sim_usage_and_a_suggestion(capsys):
    err = fails(["sim", "--speeed", "2"], capsys)
    assert err.startswith("usage: quadsitl sim")
    assert "unrecognized arguments: --speeed 2 (did you mean --speed?)" in err


def test_abbreviated_options_are_not_accepted(capsys):
    # bounded, in case the abbreviation were taken: a short run on a free port, not a hang
    port = free_udp_ports(1)[0]
    err = fails(["sim", "--persona", "ardupilot", "--quiet", "--duration", "0.01",
                 "--mavlink", f"udpout:127.0.0.1:{port}"], capsys)
    assert "unrecognized arguments: --persona ardupilot (did you mean --personality?)" in err


def test_view_refuses_a_file_that_is_not_a_tlog(tmp_path, capsys):
    path = tmp_path / "metrics.json"
    path.write_text(json.dumps({"scenario": "paper", "dt": 0.01}))
    assert main(["view", str(path)]) == 2
    err = capsys.readouterr().err
    assert f"quadsitl view: {path}: not a MAVLink .tlog" in err
    assert not (tmp_path / "metrics.rrd").exists()
    (tmp_path / "empty.tlog").write_bytes(b"")
    assert main(["view", str(tmp_path / "empty.tlog")]) == 2
    assert "empty file" in capsys.readouterr().err
