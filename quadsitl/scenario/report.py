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
    est = result.metrics.get("estimation")
    if est:
        lines.append(f"estimation error (RMS, the filter against the truth): attitude "
                     f"{est['attitude_rms_deg']:.3f}°, horizontal position "
                     f"{est['horizontal_position_rms_m']:.3f} m, vertical "
                     f"{est['vertical_position_rms_m']:.3f} m, velocity {est['velocity_rms_m_s']:.3f} m/s")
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


_EXPLANATIONS = {
    "roll": (
        "Settling is measured with a ±5 % band (|φ + 10°| ≤ 0.5°); the roll channel is a slow, "
        "over-damped PD loop (KP = 0.2, KD = 0.15 on Ixx = 0.0232: poles ≈ −1.9 and −4.6 s⁻¹), so it "
        "enters the band only at {settling}. The paper's ≈ 1.5 s is read off its plot by eye."
    ),
    "pitch": (
        "Peak, time of peak and overshoot agree. The slow drift from the peak back towards 10° "
        "(no integral action, KI = 0) comes from the coupling of the roll and yaw motion into pitch "
        "(the kinematic term −sin φ·r in dθ/dt and the gyroscopic term (Izz − Ixx)/Iyy·r·p). At 1.2 s "
        "ours is {at12}° against the paper's ≈ 10.2°: our decay is slower than the paper's plot "
        "suggests; both settle within ±5 % at about 1.2 s."
    ),
    "yaw": (
        "Peak, time of peak and overshoot agree. With a ±5 % band the response is settled from "
        "{settling}; the paper's ≈ 1.5 s is where its plot reaches ≈ 10° (ours: {at15}° at 1.5 s)."
    ),
    "zdot": (
        "Not reproduced: ż rises monotonically to {final} m/s at 2 s, without the paper's ≈ 15 % "
        "overshoot. With Table 3's gains the ż loop is first order, m·dż/dt = KP·e + KI·Σe·dt (time "
        "constant m/KP = 0.125 s, damping ratio KP/(2·√(m·KI)) ≈ 10): a step in ż_cmd cannot overshoot. "
        "What lifts ż above 1 m/s is the tilt coupling of section 2.4 (vertical thrust is cos φ·cos θ·T) "
        "that the small integral gain removes only slowly. The paper's curve most likely comes from "
        "other ż gains or another discretisation than its text states; we keep the stated ones and do "
        "not tune towards the figure."
    ),
}


def reproduction_markdown(result: RunResult, figure_rel: str | None) -> str:
    """docs/reproduction.md: ours beside the paper, every difference stated and explained."""
    import numpy as np

    m = result.metrics["channels"]
    deg = np.degrees(result.state[:, 6:9])
    at = lambda t, col: float(deg[int(round(t / result.dt)), col])  # noqa: E731
    fill = {
        "roll": {"settling": f"{m['roll']['settling_time_s']:.2f} s"},
        "pitch": {"at12": f"{at(1.2, 1):.2f}"},
        "yaw": {"settling": f"{m['yaw']['settling_time_s']:.2f} s", "at15": f"{at(1.5, 2):.2f}"},
        "zdot": {"final": f"{m['zdot']['final']:.3f}"},
    }
    pos = result.metrics["final_position_m"]
    lines = [
        "# Reproducing the paper",
        "",
        "Generated by `quadsitl scenario paper --doc docs/reproduction.md`; do not edit by hand.",
        "",
        "The paper's section-4 scenario: hover at (0, 0, −5) m, step commands roll −10°, pitch +10°, "
        "yaw +10°, ż = +1 m/s at t = 0; Table 2 plant, Table 3 gains, explicit Euler, dt = 0.01 s, 2 s. "
        "The trajectory is the section-2.4 equations and the section-3 laws integrated exactly "
        "(tests/test_paper_scenario.py compares it bit for bit with an independent plain-Python "
        "implementation). The paper's values are read from its plots (Table 4 says \"approximate\").",
        "",
        "## Table 4 and Figure 1, side by side",
        "",
        "| channel | command | peak (ours) | peak (paper) | t_peak ours / paper (s) | overshoot ours / paper | "
        "settling ±5 % ours / paper (s) | at 2 s (ours) / paper's final |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for name, ours in m.items():
        p = PAPER_TABLE4[name]
        peak_p = "no overshoot" if p.get("peak") is None else f"≈ {p['peak']:g}"
        tp = p.get("t_peak_s")
        tp = "—" if tp is None else (f"{tp[0]:g}–{tp[1]:g}" if isinstance(tp, list) else f"{tp:g}")
        ovs = "none" if ours["overshoot_pct"] <= 0 else f"{ours['overshoot_pct']:.1f} %"
        settle = "—" if ours["settling_time_s"] is None else f"{ours['settling_time_s']:.2f}"
        lines.append(
            f"| {name} ({ours['unit']}) | {ours['command']:g} | {ours['peak']:.3f} | {peak_p} | "
            f"{ours['t_peak_s']:.2f} / {tp} | {ovs} / ≈ {p['overshoot_pct']:g} % | "
            f"{settle} / ≈ {p['settling_time_s']:g} | {ours['final']:.3f} / {_fmt(p['final'])} |"
        )
    lines += [
        f"| X (m) | — | — | — | — | — | — | {pos['x']:.3f} / ≈ {PAPER_TABLE4['final_position_m']['x']} |",
        f"| Y (m) | — | — | — | — | — | — | {pos['y']:.3f} / ≈ {PAPER_TABLE4['final_position_m']['y']} |",
        "",
        "## Every difference, explained",
        "",
    ]
    for name in m:
        lines.append(f"- **{name}**: " + _EXPLANATIONS[name].format(**fill[name]))
    lines += [
        f"- **X, Y**: {pos['x']:.3f} m and {pos['y']:.3f} m at 2 s, the paper's ≈ −2.7 m and ≈ −2.2 m.",
        "",
        "Settling times follow docs/conventions.md: the last sample time at which the response is outside "
        "±5 % of the command. Overshoot is (peak − command)/command; a negative value (roll) means the "
        "response never reached the command.",
        "",
    ]
    if figure_rel:
        lines += ["## Figure 1, ours", "", f"![the paper scenario]({figure_rel})", "",
                  "Dashed: commands. Markers: the paper's values as read from its Figure 1.", ""]
    return "\n".join(lines)
