"""The paper's section-4 scenario: exact equations, reproduction of Figure 1 / Table 4, determinism."""

import math

import numpy as np
import pytest

from quadsitl.scenario import definition, runner
from reference_paper import paper_reference


@pytest.fixture(scope="module")
def paper_run():
    return runner.run(definition.paper())


def test_trajectory_is_the_paper_equations_bit_for_bit(paper_run):
    ref = np.array(paper_reference())
    assert paper_run.state.shape == ref.shape == (201, 12)
    assert np.array_equal(paper_run.state, ref), np.abs(paper_run.state - ref).max()


def test_reference_comparison_can_fail():
    # A changed gain must change the trajectory: the equality above is not vacuous.
    ref = np.array(paper_reference(gains=((0.21, 0, 0.15), (0.2, 0, 0.15), (0.8, 0, 0.3), (10, 0.2, 0))))
    run = runner.run(definition.paper())
    assert not np.array_equal(run.state, ref)


def test_reproduces_the_papers_figure_1(paper_run):
    m = paper_run.metrics["channels"]
    t = paper_run.t
    deg = np.degrees(paper_run.state[:, 6:9])
    # Roll ≈ −9.7° at 2 s, never past the command.
    assert m["roll"]["final"] == pytest.approx(-9.7, abs=0.1)
    assert deg[:, 0].min() > -10.0
    # Pitch peak ≈ 11° near 0.5–0.6 s, ≈ 10.2° by 1.2 s.
    assert m["pitch"]["peak"] == pytest.approx(11.0, abs=0.2)
    assert 0.5 <= m["pitch"]["t_peak_s"] <= 0.6
    assert deg[t.searchsorted(1.2), 1] == pytest.approx(10.2, abs=0.4)
    # Yaw peak ≈ 12° near 0.4–0.5 s, ≈ 10° by 1.5 s.
    assert m["yaw"]["peak"] == pytest.approx(12.0, abs=0.2)
    assert 0.4 <= m["yaw"]["t_peak_s"] <= 0.5
    assert deg[t.searchsorted(1.5), 2] == pytest.approx(10.0, abs=0.1)
    # X ≈ −2.7 m and Y ≈ −2.2 m at 2 s.
    assert paper_run.state[-1, 0] == pytest.approx(-2.7, abs=0.05)
    assert paper_run.state[-1, 1] == pytest.approx(-2.2, abs=0.05)
    # ż settles near 1.0–1.05 m/s.
    assert 1.0 <= m["zdot"]["final"] <= 1.05


def test_same_inputs_give_bit_identical_trajectories():
    a = runner.run(definition.paper())
    b = runner.run(definition.paper())
    assert np.array_equal(a.state, b.state)
    assert np.array_equal(a.inputs, b.inputs)


def test_first_step_matches_hand_computation(paper_run):
    # Step 0 from hover with e_{-1} = 0: the derivative terms of pitch and yaw kick by KD·e/dt.
    e = math.radians(10.0)
    T, M1, M2, M3 = paper_run.inputs[0]
    assert T == pytest.approx(1.25 * 9.81 - (10.0 * 1.0 + 0.2 * 1.0 * 0.01))
    assert M1 == pytest.approx(0.2 * -e)
    assert M2 == pytest.approx(0.2 * e + 0.15 * e / 0.01)
    assert M3 == pytest.approx(0.8 * e + 0.3 * e / 0.01)
