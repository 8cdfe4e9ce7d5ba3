"""The paper's Figure 1 as a PNG: roll, pitch, yaw (top row) and X, Y, ż (bottom row) of one run.

Each response is drawn solid against its command dashed; for the `paper` scenario the values the
paper reports (section 5, read off its Figure 1) are marked so the two can be compared by eye.
"""

from __future__ import annotations

import math
import os
from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # files only: no display needed, and no GUI toolkit imported
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from quadsitl.scenario.result import RunResult  # noqa: E402

PAPER_LABEL = "paper (read from Fig. 1)"

# panel → (t s, value in display units) the paper reports (section 5 text and Table 4)
PAPER_MARKS: dict[str, list[tuple[float, float]]] = {
    "roll": [(2.0, -9.7)],
    "pitch": [(0.55, 11.0)],
    "yaw": [(0.45, 12.0)],
    "x": [(2.0, -2.7)],
    "y": [(2.0, -2.2)],
    "zdot": [(0.5, 1.15)],
}

# (key, title, y label, state column, command column or None, scale)
PANELS = (
    ("roll", "roll φ", "φ (deg)", 6, 0, math.degrees(1.0)),
    ("pitch", "pitch θ", "θ (deg)", 7, 1, math.degrees(1.0)),
    ("yaw", "yaw ψ", "ψ (deg)", 8, 2, math.degrees(1.0)),
    ("x", "X position (north)", "X (m)", 0, None, 1.0),
    ("y", "Y position (east)", "Y (m)", 1, None, 1.0),
    ("zdot", "vertical velocity ż (+ down)", "ż (m/s)", 5, 3, 1.0),
)

SIZE_IN = (12.0, 6.5)
DPI = 100


def write_figure(result: RunResult, path: str | os.PathLike, paper_marks: bool = True) -> Path:
    """Draw Figure 1's six panels of `result` into a PNG at path (SIZE_IN at DPI); returns the path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    t = np.asarray(result.t, dtype=float)
    mark = paper_marks and result.name == "paper"
    fig, axes = plt.subplots(2, 3, figsize=SIZE_IN, dpi=DPI, sharex=True)
    try:
        for ax, (key, title, ylabel, scol, ccol, scale) in zip(axes.ravel(), PANELS):
            ax.plot(t, result.state[:, scol] * scale, color="tab:blue", lw=1.8, label="response")
            if result.estimate is not None:  # the filter's estimate beside the truth
                ax.plot(t, result.estimate[:, scol] * scale, color="tab:orange", lw=1.2, ls=":",
                        label="estimate (EKF)")
            if ccol is not None:
                ax.plot(t, result.commands[:, ccol] * scale, color="k", lw=1.2, ls="--",
                        label="command")
            if mark:
                pts = np.array(PAPER_MARKS[key])
                ax.plot(pts[:, 0], pts[:, 1], ls="none", marker="o", ms=8, mfc="none",
                        mec="tab:red", mew=1.8, label=PAPER_LABEL)
            ax.set_title(title)
            ax.set_ylabel(ylabel)
            ax.grid(True, alpha=0.3)
            ax.legend(loc="best", fontsize=8)
        for ax in axes[1]:
            ax.set_xlabel("time t (s)")
        status = "" if result.status == "ok" else f" — {result.status}"
        est = result.metrics.get("estimation")
        if est:
            status += (f"\nestimation error (RMS): attitude {est['attitude_rms_deg']:.2f}°, horizontal "
                       f"{est['horizontal_position_rms_m']:.2f} m, velocity {est['velocity_rms_m_s']:.3f} m/s")
        fig.suptitle(f"scenario {result.name}: closed-loop response (dt = {result.dt} s, "
                     f"{result.integrator}, airframe {result.airframe}){status}")
        fig.tight_layout()
        fig.savefig(path, dpi=DPI)
    finally:
        plt.close(fig)
    return path
