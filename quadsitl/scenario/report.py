"""Write an offline run to disk (trajectory.csv, metrics.json, figure.png, recording.rrd) and
format the Table 4 comparison."""

from __future__ import annotations

import json
from pathlib import Path

from quadsitl.core.record import STATE_NAMES
from quadsitl.scenario.paper_values import PAPER_TABLE4
from quadsitl.scenario.result import RunResult


def write_csv(result: RunResult, path: Path) -> None:
    """t plus the 12 states, full float precision (repr), then the commands and inputs."""
    extra = ("phi_cmd", "theta_cmd", "psi_cmd", "zdot_cmd", "thrust_n", "m1_nm", "m2_nm", "m3_nm",
             "omega1", "omega2", "omega3", "omega4")
    with path.open("w") as f:
        f.write(",".join(("t",) + STATE_NAMES + extra) + "\n")
        for k in range(len(result.t)):
            values = ([result.t[k]] + list(result.state[k]) + list(result.commands[k])
                      + list(result.inputs[k]) + list(result.rotor_speeds[k]))
            f.write(",".join(repr(float(v)) for v in values) + "\n")


def metrics_document(result: RunResult) -> dict:
    doc = dict(result.metrics)
    if result.name == "paper":
        doc["paper_table4"] = PAPER_TABLE4
    return doc


def _fmt(v, nd=2) -> str:
    if v is None:
        return "—"
    if isinstance(v, list):
        return "–".join(f"{x:g}" for x in v)
    return f"{v:.{nd}f}"


def table4(result: RunResult) -> str:
    """Table 4 side by side with the paper's values (paper values only for the `paper` scenario)."""
    paper = PAPER_TABLE4 if result.name == "paper" else {}
    rows = [("channel", "command", "peak", "t_peak s", "overshoot %", "settling s", "final")]
    for name, m in result.metrics["channels"].items():
        rows.append((f"{name} ({m['unit']})", _fmt(m["command"], 1), _fmt(m["peak"]),
                     _fmt(m["t_peak_s"]), _fmt(m["overshoot_pct"], 1), _fmt(m["settling_time_s"]),
                     _fmt(m["final"])))
        if name in paper:
            p = paper[name]
            rows.append(("  paper", "", _fmt(p.get("peak")) if p.get("peak") else "no overshoot",
                         _fmt(p.get("t_peak_s")), _fmt(p["overshoot_pct"], 0),
                         f"≈{p['settling_time_s']:g}", _fmt(p["final"])))
    pos = result.metrics["final_position_m"]
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
    lines = ["  ".join(c.ljust(w) for c, w in zip(r, widths)).rstrip() for r in rows]
    lines.insert(1, "  ".join("-" * w for w in widths))
    t_end = result.t[-1]
    line = f"position at t = {t_end:g} s: X = {pos['x']:.3f} m, Y = {pos['y']:.3f} m, Z = {pos['z']:.3f} m"
    if "final_position_m" in paper:
        line += f"   (paper: X ≈ {paper['final_position_m']['x']} m, Y ≈ {paper['final_position_m']['y']} m)"
    lines.append(line)
    lines.append(f"status: {result.status}   integrator: {result.integrator}   dt = {result.dt:g} s")
    return "\n".join(lines)


def write_outputs(result: RunResult, out: Path, figure: bool = True, recording: bool = True) -> list[Path]:
    out.mkdir(parents=True, exist_ok=True)
    written = [out / "trajectory.csv", out / "metrics.json"]
    write_csv(result, written[0])
    written[1].write_text(json.dumps(metrics_document(result), indent=2) + "\n")
    if figure:
        from quadsitl.viz.figure import write_figure

        written.append(out / "figure.png")
        write_figure(result, written[-1])
    if recording:
        from quadsitl.viz.rerun_log import write_recording

        written.append(out / "recording.rrd")
        write_recording(result, written[-1])
    return written
