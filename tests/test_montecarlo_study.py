"""Monte-Carlo studies: any scenario, any parameter the physics reads, the paper's output unchanged."""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

import numpy as np
import pytest

from quadsitl.cli import main
from quadsitl.core.params import ConfigError
from quadsitl.montecarlo import batch, sampling, study
from quadsitl.montecarlo.cli import run_study
from quadsitl.scenario import runner

DATA = Path(__file__).parent / "data"
EXAMPLES = Path(__file__).parent.parent / "examples"


def write(tmp_path, text, name="study.toml"):
    path = tmp_path / name
    path.write_text(text)
    return path


def summary(out):
    s = json.loads((out / "summary.json").read_text())
    s.pop("wall_time_s")
    return s


@pytest.mark.parametrize("args,golden", [
    (["--samples", "300", "--seed", "5"], "montecarlo_paper_uniform_seed5_n300.json"),
    (["--samples", "300", "--seed", "7", "--distribution", "normal", "--integrator", "rk4"],
     "montecarlo_paper_normal_rk4_seed7_n300.json"),
])
def test_the_paper_command_writes_the_summary_it_always_wrote(tmp_path, args, golden):
    # The golden files are the output of `montecarlo paper` before studies existed.
    assert main(["montecarlo", "paper", *args, "--out", str(tmp_path), "--no-progress"]) == 0
    assert summary(tmp_path) == json.loads((DATA / golden).read_text())


ROLL_P = """
scenario = "paper"
samples = 1500
seed = 3
[sample.ATT_ROLL_P]
distribution = "normal"
mean = 0.2
sigma = 0.02
"""


def spread(s, channel, metric):
    p = s["channels"][channel][metric]
    return p["p100"] - p["p0"]


def test_a_gain_outside_table2_spreads_the_roll_response_and_hardly_the_others(tmp_path):
    assert main(["montecarlo", str(write(tmp_path, ROLL_P)), "--out", str(tmp_path / "o"),
                 "--no-progress"]) == 0
    s = summary(tmp_path / "o")
    p = s["parameters"]["ATT_ROLL_P"]
    assert (p["low"], p["high"], p["distribution"], p["sigma"]) == (pytest.approx(0.14), 0.26, "normal", 0.02)
    assert 0.14 <= p["sample_min"] < 0.16 and 0.24 < p["sample_max"] <= 0.26
    roll_final, roll_over = spread(s, "roll", "final_error"), spread(s, "roll", "overshoot_pct")
    assert roll_final > 0.5 and roll_over > 5.0  # degrees, percent
    for other in ("pitch", "yaw", "zdot"):  # coupled through the body's motion only
        assert spread(s, other, "final_error") < 0.02 * roll_final
        assert spread(s, other, "overshoot_pct") < 0.1 * roll_over
    worst = s["channels"]["roll"]["worst"]["final_error"][0]
    assert set(worst["params"]) == {"ATT_ROLL_P"} and worst["params"]["ATT_ROLL_P"] < 0.16


def test_mixed_distributions_do_not_depend_on_the_split():
    sampled = (sampling.Sampled("ATT_ROLL_P", "normal", 0.2, 0.04, 0.16, 0.24, truncate=2.0),
               sampling.table2("SIM_MASS"),
               sampling.Sampled("SIM_IXX", "uniform", 0.025, 0.005, 0.02, 0.03))
    n = 2 * sampling.BLOCK + 5
    whole = sampling.draw_sampled(4, sampled, 0, n)
    cuts = [0, 3, sampling.BLOCK - 1, sampling.BLOCK + 7, n]
    parts = np.concatenate([sampling.draw_sampled(4, sampled, a, b) for a, b in zip(cuts, cuts[1:])])
    assert np.array_equal(whole, parts)
    assert whole[:, 0].min() >= 0.16 and whole[:, 0].max() <= 0.24  # truncated at 2σ
    assert 0.86 < whole[:, 0].std() / 0.02 < 0.90  # σ = 0.02 truncated at ±2σ: 0.88σ
    assert whole[:, 2].min() >= 0.02 and whole[:, 2].max() < 0.03


TIMELINE = """
samples = 40
seed = 8
[scenario]
name = "busy"
duration = 3.0
[[scenario.setpoint]]
t = 0.0
roll_deg = -10.0
pitch_deg = 5.0
zdot = 1.0
[[scenario.setpoint]]
t = 1.0
ATT_PITCH_P = 0.3
yaw_deg = 15.0
[[scenario.setpoint]]
t = 1.5
x = 0.0
y = 0.0
[[scenario.setpoint]]
t = 2.0
thrust = 0.55
[sample.ATT_ROLL_P]
distribution = "uniform"
low = 0.15
high = 0.3
[sample.SIM_MASS]
distribution = "table2"
[sample.SIM_MOT_DELAY]
distribution = "uniform"
low = 0.0
high = 0.03
"""


def test_each_sample_flies_the_timeline_as_the_scenario_runner_does(tmp_path):
    s = study.load(write(tmp_path, TIMELINE))
    assert s.channels() == ("roll", "pitch", "yaw", "zdot")
    part = batch.fly_chunk(s, 0, s.samples)
    assert sorted(set(np.round(part["params"][:, 2] / 0.01))) == [0.0, 1.0, 2.0, 3.0]  # delays
    for i in range(0, s.samples, 3):
        config = s.scenario.config
        for name, value in zip(s.names, part["params"][i]):
            config = config.replace_param(name, float(value))
        ref = runner.run(dataclasses.replace(s.scenario, config=config))
        assert part["status"][i] == 0 and ref.status == "ok"
        for c, name in enumerate(s.channels()):
            want = ref.metrics["channels"][name]
            got = dict(zip(batch.METRICS, part["metrics"][i, c]))
            assert got["peak"] == pytest.approx(want["peak"], rel=1e-12, abs=1e-12)
            assert got["t_peak_s"] == want["t_peak_s"]
            settle = want["settling_time_s"]
            assert math.isnan(got["settling_time_s"]) if settle is None else got["settling_time_s"] == settle
            assert got["final_error"] == pytest.approx(want["final"] - want["command"], rel=1e-9,
                                                       abs=1e-12)
    # The windows end where the timeline hands a channel to another source.
    windows = s.plan().windows
    assert [(windows[c].k0, windows[c].k1) for c in s.channels()] == [(0, 150), (0, 150), (100, 300),
                                                                      (0, 200)]


WINDY = """
samples = 24
seed = 2
[scenario]
name = "windy"
airframe = "realistic"
integrator = "rk4"
duration = 2.0
[[scenario.setpoint]]
t = 0.0
pitch_deg = 10.0
zdot = 1.0
SIM_SENSORS = 0
SIM_WIND_TC = 0.1
[sample.SIM_WIND_SPD]
distribution = "uniform"
low = 2.0
high = 10.0
[sample.SIM_WIND_DIR]
distribution = "uniform"
low = 0.0
high = 360.0
[sample.SIM_DRAG_LIN_Z]
distribution = "uniform"
low = 0.05
high = 0.5
"""


def test_a_study_samples_the_auxiliary_records_parameters(tmp_path):
    """Wind direction and drag live in the auxiliary record: sampled with the wind speed, each
    sample flies as the scenario runner flies that vehicle (the descent, pitched 10°, feels the
    air through the tilted body-z drag), so the ż response spreads; the same seed gives the same
    samples in any split, another seed others."""
    s = study.load(write(tmp_path, WINDY))
    part = batch.fly_chunk(s, 0, s.samples)
    zdot = s.channels().index("zdot")
    for i in range(0, s.samples, 6):
        config = s.scenario.config
        for name, value in zip(s.names, part["params"][i]):
            config = config.replace_param(name, float(value))
        want = runner.run(dataclasses.replace(s.scenario, config=config)).metrics["channels"]["zdot"]
        got = dict(zip(batch.METRICS, part["metrics"][i, zdot]))
        assert got["peak"] == pytest.approx(want["peak"], rel=1e-9)
        assert got["final_error"] == pytest.approx(want["final"] - want["command"], rel=1e-6, abs=1e-12)
    peaks = part["metrics"][:, zdot, batch.METRICS.index("peak")]
    assert peaks.max() - peaks.min() > 0.01  # m/s
    halves = [batch.fly_chunk(s, 0, 10), batch.fly_chunk(s, 10, s.samples)]
    assert np.array_equal(np.concatenate([h["metrics"] for h in halves]), part["metrics"], equal_nan=True)
    other = batch.fly_chunk(dataclasses.replace(s, seed=3), 0, s.samples)
    assert not np.array_equal(other["metrics"], part["metrics"], equal_nan=True)


def test_a_study_on_two_workers_gives_the_local_summary_bit_for_bit(tmp_path):
    pytest.importorskip("distributed")
    path = write(tmp_path, TIMELINE.replace("samples = 40", "samples = 900"))
    common = ["montecarlo", str(path), "--no-progress", "--save-samples"]
    assert main(common + ["--out", str(tmp_path / "local")]) == 0
    assert main(common + ["--out", str(tmp_path / "cluster"), "--workers", "2", "--chunk", "250"]) == 0
    assert summary(tmp_path / "local") == summary(tmp_path / "cluster")
    local, cluster = np.load(tmp_path / "local" / "samples.npz"), np.load(tmp_path / "cluster" / "samples.npz")
    assert np.array_equal(local["metrics"], cluster["metrics"], equal_nan=True)
    assert list(local["param_names"]) == ["ATT_ROLL_P", "SIM_MASS", "SIM_MOT_DELAY"]


def test_flags_override_the_file_and_the_example_runs(tmp_path):
    out = tmp_path / "o"
    assert main(["montecarlo", str(EXAMPLES / "montecarlo-gains.toml"), "--samples", "200",
                 "--seed", "4", "--integrator", "rk4", "--out", str(out), "--no-progress"]) == 0
    s = summary(out)
    assert (s["samples"], s["seed"], s["integrator"], s["scenario"]) == (200, 4, "rk4", "paper")
    assert list(s["parameters"]) == ["ATT_ROLL_P", "ATT_ROLL_D", "SIM_MASS"]
    assert s["parameters"]["SIM_MASS"]["low"] == pytest.approx(1.125)
    assert s["channels"]["yaw"]["window_s"] == [0.0, 2.0]
    assert (out / "histogram.png").stat().st_size > 10_000


def test_distribution_flag_is_only_for_paper(tmp_path, capsys):
    path = write(tmp_path, ROLL_P)
    assert main(["montecarlo", str(path), "--distribution", "normal", "--out", str(tmp_path)]) == 2
    assert "--distribution: only for `paper`" in capsys.readouterr().err
    assert main(["montecarlo", "papper", "--out", str(tmp_path)]) == 2
    assert "neither `paper` nor a study file" in capsys.readouterr().err


HEAD = 'scenario = "paper"\n'


@pytest.mark.parametrize("text,message", [
    ('[sample.ATT_ROLL_PP]\ndistribution = "table2"\n',
     r"sample\.ATT_ROLL_PP: unknown parameter \(did you mean ATT_ROLL_P\?\)"),
    ('[sample.ATT_ROLL_P]\ndistribution = "uniform"\nlow = 0.3\nhigh = 0.2\n',
     r"sample\.ATT_ROLL_P\.high: 0.2 must be above low"),
    ('[sample.ATT_ROLL_P]\ndistribution = "uniform"\nlow = -0.1\nhigh = 0.2\n',
     r"sample\.ATT_ROLL_P\.low = -0.1 cannot be flown: ATT_ROLL_P: -0.1 is out of range"),
    ('[sample.ATT_ROLL_P]\ndistribution = "normal"\nmean = 0.05\nsigma = 0.02\n',
     r"sample\.ATT_ROLL_P\.sigma: mean − 3σ = -0.01 cannot be flown"),
    ('[sample.ATT_ROLL_P]\ndistribution = "normal"\nmean = 0.2\nsigma = 0\n',
     r"sample\.ATT_ROLL_P\.sigma: must be > 0"),
    ('[sample.ATT_ROLL_P]\ndistribution = "normal"\nmean = 0.2\n', r"sample\.ATT_ROLL_P\.sigma: missing"),
    ('[sample.ATT_ROLL_P]\ndistribution = "uniform"\nlow = 0.1\nhigh = 0.2\nsigma = 1\n',
     r"sample\.ATT_ROLL_P\.sigma: unknown key for a uniform distribution"),
    ('[sample.ATT_ROLL_P]\ndistribution = "gauss"\n', r"sample\.ATT_ROLL_P\.distribution: expected"),
    ('[sample.ATT_ROLL_P]\ndistribution = "table2"\n',
     r"sample\.ATT_ROLL_P\.distribution: ATT_ROLL_P has no declared uncertainty"),
    ('[sample.MPC_LAND_SPEED]\ndistribution = "uniform"\nlow = 0.5\nhigh = 1\n',
     r"sample\.MPC_LAND_SPEED: the autopilot's parameter"),
    ('[sample.SIM_OMEGA_LIM]\ndistribution = "uniform"\nlow = 0\nhigh = 1\n',
     r"sample\.SIM_OMEGA_LIM: a switch"),
    ('[sample.sim_mass]\ndistribution = "table2"\n[sample.SIM_MASS]\ndistribution = "table2"\n',
     r"sample\.SIM_MASS: SIM_MASS is sampled twice"),
    ("samples = 0\n[sample.SIM_MASS]\ndistribution = 'table2'\n", r"samples: expected a whole number ≥ 1"),
    ("dt = 0.01\n", r"dt: unknown key \(a study file has"),
    ("integrator = 'rk45'\n[sample.SIM_MASS]\ndistribution = 'table2'\n", r"integrator: expected one of"),
    ("", r"sample: expected one \[sample.NAME\] table"),
])
def test_bad_study_files_are_refused_naming_the_key(tmp_path, text, message):
    with pytest.raises(ConfigError, match=message):
        study.load(write(tmp_path, HEAD + text))


def test_scenario_references_are_checked(tmp_path):
    with pytest.raises(ConfigError, match=r"scenario: 'nowhere.toml' is neither built in"):
        study.load(write(tmp_path, 'scenario = "nowhere.toml"\n[sample.SIM_MASS]\ndistribution = "table2"\n'))
    with pytest.raises(ConfigError, match=r"sample\.ATT_ROLL_P: the scenario's timeline also sets it "
                                          r"\(setpoint\[1\]\)"):
        study.load(write(tmp_path, TIMELINE.replace("ATT_PITCH_P", "ATT_ROLL_P")))
    with pytest.raises(ConfigError, match=r"scenario: its timeline commands none of"):
        study.load(write(tmp_path, '[scenario]\n[[scenario.setpoint]]\nt = 0\nx = 1\n'
                                   '[sample.SIM_MASS]\ndistribution = "table2"\n'))
    with pytest.raises(ConfigError, match=r"sample\.SIM_MOT_DELAY\.high = 0.04 cannot be flown: "
                                          r"SIM_MOT_DELAY: .* at most 6 steps"):
        study.load(write(tmp_path, '[scenario]\ndt = 0.005\n[[scenario.setpoint]]\nt = 0\nzdot = 1\n'
                                   '[sample.SIM_MOT_DELAY]\ndistribution = "uniform"\nlow = 0\n'
                                   'high = 0.04\n'))
    # A scenario file is found next to the study file, whatever the working directory.
    (tmp_path / "sub").mkdir()
    write(tmp_path / "sub", '[[setpoint]]\nt = 0.5\nroll_deg = 5\n', "step.toml")
    s = study.load(write(tmp_path / "sub", 'scenario = "step.toml"\n[sample.SIM_IXX]\n'
                                           'distribution = "table2"\n'))
    assert s.channels() == ("roll",) and s.plan().windows["roll"].k0 == 50
    params, status, metrics = run_study(dataclasses.replace(s, samples=50))
    assert metrics.shape == (50, 1, len(batch.METRICS)) and params.shape == (50, 1)
