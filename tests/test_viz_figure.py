"""The Figure 1 PNG: size, six non-empty panels, the paper's marks only for the paper scenario."""

import dataclasses

import numpy as np
import pytest

from quadsitl.scenario.definition import paper
from quadsitl.scenario.runner import run
from quadsitl.viz.figure import DPI, SIZE_IN, write_figure

matplotlib_image = pytest.importorskip("matplotlib.image")


@pytest.fixture(scope="module")
def paper_result():
    return run(paper())


def _panels(img):
    """The six panel interiors, found from the figure's grid (2 rows × 3 columns)."""
    h, w = img.shape[:2]
    out = []
    for r in range(2):
        for c in range(3):
            y0, y1 = int(h * (0.12 + 0.45 * r)), int(h * (0.12 + 0.45 * r + 0.30))
            x0, x1 = int(w * (0.08 + 0.33 * c)), int(w * (0.08 + 0.33 * c + 0.22))
            out.append(img[y0:y1, x0:x1, :3])
    return out


def test_png_has_the_size_and_six_non_empty_panels(paper_result, tmp_path):
    path = write_figure(paper_result, tmp_path / "figure.png")
    img = matplotlib_image.imread(path)
    assert img.shape[:2] == (round(SIZE_IN[1] * DPI), round(SIZE_IN[0] * DPI))
    for k, panel in enumerate(_panels(img)):
        assert panel.std() > 0.02, f"panel {k} looks empty"
        # Some pixels are the response's blue: the line is drawn in every panel.
        blue = (panel[..., 2] > 0.6) & (panel[..., 0] < 0.3)
        assert blue.sum() > 50, f"panel {k} has no response line"


def test_paper_marks_only_for_the_paper_scenario(paper_result, tmp_path):
    marked = matplotlib_image.imread(write_figure(paper_result, tmp_path / "a.png"))
    unmarked = matplotlib_image.imread(write_figure(paper_result, tmp_path / "b.png",
                                                    paper_marks=False))
    other = dataclasses.replace(paper_result, name="other")
    other_img = matplotlib_image.imread(write_figure(other, tmp_path / "c.png"))

    def red(img):
        return int(((img[..., 0] > 0.7) & (img[..., 1] < 0.35) & (img[..., 2] < 0.35)).sum())

    assert red(marked) > 200  # the six red circles and their legend entries
    assert red(unmarked) == 0
    assert red(other_img) == 0
    assert not np.array_equal(marked, unmarked)
