"""Monte-Carlo: reproducible sampling, batch metrics equal to the reference, split invariance."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from quadsitl.core import record as rec
from quadsitl.core.fleet import Fleet
from quadsitl.core.params import paper
from quadsitl.montecarlo import batch, sampling
from quadsitl.montecarlo.cli import simulate


@pytest.mark.parametrize("distribution", ["uniform", "normal"])
def test_samples_do_not_depend_on_the_split(distribution):
    n = 3 * sampling.BLOCK + 17
    whole = sampling.draw(7, 0, n, distribution)
    cuts = [0, 5, 999, sampling.BLOCK, sampling.BLOCK + 1, 2 * sampling.BLOCK + 3, n]
    parts = np.concatenate([sampling.draw(7, a, b, distribution) for a, b in zip(cuts, cuts[1:])])
    assert np.array_equal(whole, parts)
    assert not np.array_equal(whole, sampling.draw(8, 0, n, distribution))


@pytest.mark.parametrize("distribution", ["uniform", "normal"])
def test_samples_stay_in_table2_ranges(distribution):
    values = sampling.draw(3, 0, 50_000, distribution)
    r = sampling.ranges()
    for j, name in enumerate(sampling.UNCERTAIN):
        nominal, lo, hi = r[name]
        assert lo <= values[:, j].min() and values[:, j].max() <= hi
        assert abs(values[:, j].mean() - nominal) < 0.02 * (hi - lo)
    assert r["SIM_MASS"] == pytest.approx((1.25, 1.125, 1.375))
    assert r["SIM_IZZ"] == pytest.approx((0.0468, 0.0368, 0.0568))
    if distribution == "normal":  # σ = half-range / 3 (a little less after truncation)
        sd = values[:, 0].std() / (r["SIM_MASS"][2] - r["SIM_MASS"][0])
        assert 0.30 < sd < 0.34


def _reference(params_row, integrator="euler"):
    """One sample flown through Fleet with a Config carrying its parameters, whole trajectory kept."""
    config = paper()
    for name, value in zip(sampling.UNCERTAIN, params_row):
        config = config.replace_param(name, float(value))
    fleet = Fleet(config, dt=batch.DT, integrator=integrator)
    fleet.reset(0, batch.INITIAL_STATE, armed=True)
    w = fleet.ws[0]
    w[rec.C_PHI] = math.radians(-10.0)
    w[rec.C_THETA] = math.radians(10.0)
    w[rec.C_PSI] = math.radians(10.0)
    w[rec.C_ZDOT] = 1.0
    cols = [rec.PHI, rec.THETA, rec.PSI, rec.VZ]
    out = fleet.record(batch.N_STEPS, cols)[:, 0, :]
    return out, fleet.ws[0].copy()


def test_rows_match_fleet_reset():
    params = sampling.draw(11, 0, 4)
    ws = batch.build_rows(params, batch.template_row())
    for i in range(4):
        config = paper()
        for name, value in zip(sampling.UNCERTAIN, params[i]):
            config = config.replace_param(name, float(value))
        fleet = Fleet(config, dt=batch.DT)
        fleet.reset(0, batch.INITIAL_STATE, armed=True)
        ref = fleet.ws[0]
        ref[rec.C_PHI : rec.C_PSI + 1] = np.radians([-10.0, 10.0, 10.0])
        ref[rec.C_ZDOT] = 1.0
        assert np.array_equal(ws[i], ref)


@pytest.mark.parametrize("integrator", ["euler", "rk4"])
def test_online_metrics_match_the_reference_definitions(integrator):
    metrics_mod = pytest.importorskip("quadsitl.scenario.metrics")
    part = batch.run_chunk(5, 100, 106, "uniform", integrator)
    t = np.arange(batch.N_STEPS + 1) * batch.DT
    for i in range(6):
        traj, _ = _reference(part["params"][i], integrator)
        for c, name in enumerate(batch.CHANNELS):
            y = np.degrees(traj[:, c]) if batch.UNITS[name] == "deg" else traj[:, c]
            ref = metrics_mod.channel_metrics(t, y, batch.COMMANDS[name], batch.UNITS[name])
            got = dict(zip(batch.METRICS, part["metrics"][i, c]))
            assert got["peak"] == pytest.approx(ref["peak"], rel=1e-12, abs=1e-12)
            assert got["t_peak_s"] == ref["t_peak_s"]
            assert got["overshoot_pct"] == pytest.approx(ref["overshoot_pct"], rel=1e-9, abs=1e-9)
            if ref["settling_time_s"] is None:
                assert math.isnan(got["settling_time_s"])
            else:
                assert got["settling_time_s"] == ref["settling_time_s"]
            assert got["final_error"] == pytest.approx(ref["final"] - batch.COMMANDS[name],
                                                       rel=1e-9, abs=1e-12)


def test_batch_trajectory_is_the_fleet_trajectory():
    # The compiled metric loop steps the same kernel: the final rows are bit-identical.
    params = sampling.draw(2, 0, 3, "normal")
    ws = batch.build_rows(params, batch.template_row())
    acc = np.zeros((3, 4, 4))
    cmd = np.array([batch.COMMANDS[c] for c in batch.CHANNELS])
    k0, k1 = np.zeros(4, dtype=np.int64), np.full(4, batch.N_STEPS)
    batch.fly(ws, np.zeros((3, 0)), batch.DT, 0, 0, batch.N_STEPS, cmd, k0, k1, acc)
    for i in range(3):
        _, final_row = _reference(params[i])
        assert np.array_equal(ws[i], final_row)


def test_results_do_not_depend_on_chunking():
    a = simulate(9, 3000, "normal", chunk=3000)
    b = simulate(9, 3000, "normal", chunk=777)
    for x, y in zip(a, b):
        assert np.array_equal(x, y, equal_nan=True)


def test_dask_local_cluster_gives_the_same_result():
    distributed = pytest.importorskip("distributed")
    local = simulate(4, 2500, "uniform", chunk=2500)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=False,
                                  dashboard_address=None) as cluster:
        with distributed.Client(cluster, timeout="30s") as client:
            remote = simulate(4, 2500, "uniform", chunk=600, client=client)
    for x, y in zip(local, remote):
        assert np.array_equal(x, y, equal_nan=True)


def test_cli_writes_summary_and_histogram(tmp_path):
    from quadsitl.cli import main

    assert main(["montecarlo", "paper", "--samples", "2000", "--seed", "3", "--out",
                 str(tmp_path), "--distribution", "normal", "--save-samples"]) == 0
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["samples"] == 2000 and summary["distribution"] == "normal"
    assert 0.0 <= summary["fraction_diverged"] <= 1.0
    for name in batch.CHANNELS:
        ch = summary["channels"][name]
        p = ch["overshoot_pct"]
        assert p["p0"] <= p["p50"] <= p["p100"]
        assert len(ch["worst"]["overshoot_pct"]) == 5
        assert set(ch["worst"]["overshoot_pct"][0]["params"]) == set(sampling.UNCERTAIN)
    # The nominal vehicle overshoots ≈ 20 % in yaw (paper Table 4); the spread straddles it.
    yaw = summary["channels"]["yaw"]["overshoot_pct"]
    assert yaw["p0"] < 20.5 and yaw["p100"] > 19.5
    assert (tmp_path / "histogram.png").stat().st_size > 10_000
    data = np.load(tmp_path / "samples.npz")
    assert data["metrics"].shape == (2000, 4, len(batch.METRICS))


def test_cli_rejects_bad_counts(tmp_path, capsys):
    from quadsitl.cli import main

    assert main(["montecarlo", "paper", "--samples", "0", "--out", str(tmp_path)]) == 2


def test_cli_on_a_local_cluster_of_two_processes(tmp_path):
    pytest.importorskip("distributed")
    from quadsitl.cli import main

    local, remote = tmp_path / "local", tmp_path / "cluster"
    common = ["montecarlo", "paper", "--samples", "1500", "--seed", "12", "--save-samples"]
    assert main(common + ["--out", str(local)]) == 0
    assert main(common + ["--out", str(remote), "--workers", "2", "--chunk", "400"]) == 0
    a, b = np.load(local / "samples.npz"), np.load(remote / "samples.npz")
    for key in ("params", "status", "metrics"):
        assert np.array_equal(a[key], b[key], equal_nan=True)


def test_cli_with_a_scheduler_address(tmp_path):
    distributed = pytest.importorskip("distributed")
    from quadsitl.cli import main

    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=False,
                                  dashboard_address=None) as cluster:
        assert main(["montecarlo", "paper", "--samples", "800", "--seed", "2", "--out",
                     str(tmp_path), "--scheduler", cluster.scheduler_address]) == 0
    summary = json.loads((tmp_path / "summary.json").read_text())
    local = simulate(2, 800)
    over = local[2][:, 2, batch.METRICS.index("overshoot_pct")]
    assert summary["channels"]["yaw"]["overshoot_pct"]["p100"] == float(over.max())


def test_small_pages_turns_numpys_huge_pages_off_and_restores_them():
    # The huge-page switch is process-wide: a chunk turns it off while it runs and back after.
    switch = batch._madvise_switch()
    if switch is None:
        pytest.skip("this numpy has no MADV_HUGEPAGE switch")
    prior = switch(True)
    try:
        with batch.small_pages():
            assert switch(False) is False
        assert switch(True) is True
    finally:
        switch(prior)
