"""comparison.json, comparison.png and the Markdown report (docs/comparison.md), all from one run.

Every number of the report comes from comparison.json; every sentence that says which controller
does better says by how much. tests/test_compare.py regenerates the report with a small sample
count: everything outside its Monte-Carlo section must be identical to the committed one, and that
section identical once its numbers are masked (they depend on the sample count).
"""

from __future__ import annotations

import math
import re
from pathlib import Path
from typing import Any

import numpy as np

from quadsitl.compare import metrics, montecarlo, study
from quadsitl.compare.study import CONDITIONS, CONTROLLERS, Flight
from quadsitl.core.params import Config

MC_HEADING = "## The paper's scenario over Table 2's uncertainties (Monte-Carlo)"
LABEL = {"pid": "PID", "geometric": "geometric"}


def fly_all(seed: int = 0) -> list[Flight]:
    return [study.fly(case, condition, seed) for condition in CONDITIONS
            for case in study.cases(condition)]


def _gains(config: Config) -> dict[str, Any]:
    g, p = config.gains, config.plant
    inertia = {"roll": p.ixx_kgm2, "pitch": p.iyy_kgm2, "yaw": p.izz_kgm2}
    pid = {"roll": (g.roll_p, g.roll_d), "pitch": (g.pitch_p, g.pitch_d), "yaw": (g.yaw_p, g.yaw_d)}
    out: dict[str, Any] = {}
    for axis, i in inertia.items():
        for name, (kp, kd) in (("pid", pid[axis]), ("geometric", (g.geo_kr, g.geo_kw))):
            # Small angles, one axis: I·ë = −kp·e − kd·ė.
            out.setdefault(axis, {})[name] = {
                "kp": kp, "kd": kd, "inertia": i, "natural_frequency_rad_s": math.sqrt(kp / i),
                "damping_ratio": kd / (2.0 * math.sqrt(kp * i)),
            }
    return out


def document(flights: list[Flight], samples: int, seed: int) -> dict[str, Any]:
    """comparison.json."""
    return {
        "controllers": {name: {"ATT_CTRL": v} for name, v in CONTROLLERS.items()},
        "dt": study.DT, "integrator": study.INTEGRATOR,
        "conditions": study.CONDITION_TEXT,
        "small_angle": _gains(study.configs_of("ideal")[0]),
        "definitions": metrics.DEFINITIONS,
        "cases": [metrics.measure(f) for f in flights],
        "montecarlo": montecarlo.run(samples, seed),
    }


# --- the figure ---------------------------------------------------------------------------------
_STILL = ("ideal", "realistic")
_PANELS = (("roll_90", "phi", "roll 90° step: φ (deg)", _STILL),
           ("pitch_60", "theta", "pitch 60° step: θ (deg)", _STILL),
           ("yaw_90", "psi", "yaw 90° step: ψ (deg)", _STILL),
           ("paper", "theta", "paper's steps: θ (deg)", _STILL),
           ("flip", None, "flip: attitude error (deg)", _STILL),
           ("sine", None, "sine: attitude error (deg)", _STILL),
           ("hold", "position", "position hold: distance from it (m)", ("gust", "sensors")),
           ("roll_30", "phi", "roll 30° step: φ (deg)", ("gust", "sensors")),
           ("sine", None, "sine: attitude error (deg)", ("gust", "sensors")))
_STYLES = {"ideal": "-", "realistic": "--", "gust": "-", "sensors": ":"}


def _panel_values(y: np.ndarray, col: str | None) -> np.ndarray:
    if col is None:
        return metrics.attitude_error_deg(y)
    if col == "position":
        return np.hypot(y[:, study.COLUMN["x"]], y[:, study.COLUMN["y"]])
    return np.degrees(y[:, study.COLUMN[col]])


def write_figure(flights: list[Flight], path: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    by = {(f.case.name, f.condition): f for f in flights}
    fig, axes = plt.subplots(3, 3, figsize=(14, 11), constrained_layout=True)
    for ax, (name, col, title, conditions) in zip(axes.flat, _PANELS):
        for condition in conditions:
            f = by[(name, condition)]
            for i, (ctrl, color) in enumerate(zip(CONTROLLERS, ("tab:blue", "tab:red"))):
                ax.plot(f.t, _panel_values(f.out[:, i], col), _STYLES[condition], color=color,
                        lw=1.2, label=f"{LABEL[ctrl]}, {condition}")
        ax.set_title(title, fontsize=10)
        ax.set_xlabel("t (s)")
        ax.grid(alpha=0.3)
    axes.flat[0].legend(fontsize=8)
    axes.flat[6].legend(fontsize=8)
    fig.suptitle("The paper's PID and the geometric controller, quaternion body, dt = 0.01 s")
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


# --- the Markdown report ------------------------------------------------------------------------
def _n(x: float | None, nd: int = 2) -> str:
    if x is None:
        return "—"
    if abs(x) >= 1e4:
        return f"{x:.3g}"
    return f"{x:.{nd}f}"


def _row(*cells: str) -> str:
    return "| " + " | ".join(cells) + " |"


def _case_label(entry: dict[str, Any]) -> str:
    return entry["title"]


def _step_channel(m: dict[str, Any]) -> dict[str, Any] | None:
    chans = m.get("channels") or {}
    return next(iter(chans.values())) if len(chans) == 1 else None


def _results_table(entries: list[dict[str, Any]]) -> list[str]:
    lines = ["| case | controller | outcome | settling ±1° (s) | overshoot (%) | rise 10–90 % (s) | "
             "steady error (deg) | final error (deg) | max error (deg) | RMS error (deg) | peak rate (°/s) | effort | "
             "altitude change (m) | rotor at a limit (s) | position error max / final (m) |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for e in entries:
        if e["refused"] is not None:
            lines.append(f"| {_case_label(e)} | both | refused by the setpoint decoding: "
                         f"\"{e['refused']}\" | | | | | | | | | | | | |")
            continue
        for ctrl, m in e["controllers"].items():
            ch = _step_channel(m) or {}
            lines.append(_row(
                _case_label(e), LABEL[ctrl], m["outcome"], _n(m["settling_time_s"]),
                _n(ch.get("overshoot_pct"), 1), _n(ch.get("rise_time_s")),
                _n(ch.get("steady_error"), 3), _n(m["final_error_deg"], 3), _n(m["max_error_deg"], 1),
                _n(m.get("rms_error_deg")), _n(m["peak_rate_dps"], 0), _n(m["effort"], 0),
                _n(m["altitude_change_m"]), _n(m["rotor_limit_s"]), _position(m)))
    return lines


def _position(m: dict[str, Any]) -> str:
    if "max_position_error_m" not in m:
        return "—"
    return f"{_n(m['max_position_error_m'])} / {_n(m['final_position_error_m'])}"


def _paper_table(entry: dict[str, Any]) -> list[str]:
    lines = ["| channel | command | controller | peak | overshoot (%) | rise 10–90 % (s) | "
             "settling (s) | at 2 s minus command |", "|---|---|---|---|---|---|---|---|"]
    for name in entry["controllers"]["pid"]["channels"]:
        for ctrl, m in entry["controllers"].items():
            ch = m["channels"][name]
            lines.append(_row(f"{name} ({ch['unit']})", f"{ch['command']:g}", LABEL[ctrl],
                              _n(ch["peak"], 3), _n(ch["overshoot_pct"], 1), _n(ch["rise_time_s"]),
                              _n(ch["settling_time_s"]), _n(ch["steady_error"], 3)))
    return lines


def _less(a: float, b: float, unit: str, what: str, nd: int = 2) -> tuple[str, int]:
    """'<what>: PID a, geometric b unit: <winner> lower by |a − b| (p %)', and the winner (0 PID,
    1 geometric, 2 equal as shown) — lower is better."""
    u = f" {unit}" if unit else ""
    if _n(a, nd) == _n(b, nd):
        return f"{what}: {_n(a, nd)}{u} both", 2
    win = 0 if a < b else 1
    lo, hi = min(a, b), max(a, b)
    pct = f" ({100.0 * (hi - lo) / hi:.0f} %)" if hi > 0 else ""
    return (f"{what}: PID {_n(a, nd)}, geometric {_n(b, nd)}{u}: {LABEL[list(CONTROLLERS)[win]]} "
            f"lower by {_n(hi - lo, nd)}{u}{pct}"), win


_COMPARED = (("settling_time_s", "s", "settling ±1°", 2), ("max_error_deg", "deg", "largest error", 1),
             ("rms_error_deg", "deg", "RMS error", 2), ("effort", "", "effort", 0),
             ("peak_rate_dps", "°/s", "peak rate", 0), ("altitude_change_m", "m", "altitude change", 1),
             ("max_position_error_m", "m", "largest position error", 2))
_TALLIED = ("settling_time_s", "effort", "peak_rate_dps")


def _wins(entries: list[dict[str, Any]]) -> list[str]:
    lines = []
    tally = {key: [0, 0, 0] for key in _TALLIED}
    for e in entries:
        if e["refused"] is not None:
            continue
        a, b = e["controllers"]["pid"], e["controllers"]["geometric"]
        parts = []
        for key, unit, what, nd in _COMPARED:
            if key == "max_error_deg" and e["kind"] == "track" or key not in a:
                continue  # tracking: the RMS error, not the largest; a metric of other kinds
            if a.get(key) is None or b.get(key) is None:
                parts.append(f"{what}: PID {_n(a.get(key))}, geometric {_n(b.get(key))} {unit} "
                             f"({a['outcome']} / {b['outcome']})")
                continue
            text, win = _less(a[key], b[key], unit, what, nd)
            parts.append(text)
            if key in tally:
                tally[key][win] += 1
        lines.append(f"- **{_case_label(e)}** — " + "; ".join(parts) + ".")
    n = sum(1 for e in entries if e["refused"] is None)
    t = tally
    lines += ["", (
        f"Lower is better in every line; equal means equal to the digits shown. Of these {n} cases: "
        f"settling ±1° (the {sum(t['settling_time_s'])} where both settle) PID lower in "
        f"{t['settling_time_s'][0]}, geometric in {t['settling_time_s'][1]}, equal in "
        f"{t['settling_time_s'][2]}; effort PID lower in {t['effort'][0]}, geometric in "
        f"{t['effort'][1]}, equal in {t['effort'][2]}; peak rate PID lower in "
        f"{t['peak_rate_dps'][0]}, geometric in {t['peak_rate_dps'][1]}, equal in "
        f"{t['peak_rate_dps'][2]}.")]
    return lines


def _extremes(entries: list[dict[str, Any]], key: str, unit: str, nd: int) -> str:
    """'n cases, PID lower in k (by the most, p %: case, …); geometric lower in …' over the cases
    where both have a value; p is the difference over the larger of the two."""
    pairs = [(e, e["controllers"]["pid"][key], e["controllers"]["geometric"][key]) for e in entries
             if e["refused"] is None and e["controllers"]["pid"][key] is not None
             and e["controllers"]["geometric"][key] is not None]
    out = []
    for name, sign in (("PID", 1.0), ("geometric", -1.0)):
        won = [(sign * (b - a) / max(abs(a), abs(b)), e, a, b) for e, a, b in pairs
               if _n(a, nd) != _n(b, nd) and sign * (b - a) > 0]
        if not won:
            out.append(f"{name} lower in none")
            continue
        d, e, a, b = max(won, key=lambda w: w[0])
        u = f" {unit}" if unit else ""
        out.append(f"{name} lower in {len(won)} (by the most, {100.0 * d:.0f} %: "
                   f"{_case_label(e)}, PID {_n(a, nd)}{u}, geometric {_n(b, nd)}{u})")
    return f"{len(pairs)} cases, " + "; ".join(out)


def _in_short(doc: dict[str, Any]) -> list[str]:
    lines = []
    for condition in CONDITIONS:
        entries = [e for e in doc["cases"] if e["condition"] == condition]
        lines.append(f"- `{condition}`: settling ±1° over "
                     f"{_extremes(entries, 'settling_time_s', 's', 2)}. Effort over "
                     f"{_extremes(entries, 'effort', '', 0)}. Largest attitude error over "
                     f"{_extremes(entries, 'max_error_deg', 'deg', 1)}.")
    return lines


def _mc_table(mc: dict[str, Any]) -> list[str]:
    lines = ["| channel | controller | overshoot p5 / p50 / p95 (%) | settling ±5 % p50 / p95 (s) | "
             "not settled | final error p5 / p50 / p95 |", "|---|---|---|---|---|---|"]
    for name in mc["pid"]["channels"]:
        for ctrl in CONTROLLERS:
            ch = mc[ctrl]["channels"][name]
            o, s, f = ch["overshoot_pct"], ch["settling_time_s"], ch["final_error"]
            lines.append(_row(
                f"{name} ({ch['unit']}, command {ch['command']:g})", LABEL[ctrl],
                f"{_n(o['p5'], 1)} / {_n(o['p50'], 1)} / {_n(o['p95'], 1)}",
                f"{_n(s['p50'])} / {_n(s['p95'])}", f"{100.0 * ch['fraction_not_settled']:.1f} %",
                f"{_n(f['p5'], 3)} / {_n(f['p50'], 3)} / {_n(f['p95'], 3)}"))
    return lines


def _entry(doc: dict[str, Any], name: str, condition: str = "ideal") -> dict[str, Any]:
    return next(e for e in doc["cases"] if e["name"] == name and e["condition"] == condition)


def _unfair(doc: dict[str, Any]) -> list[str]:
    sa = doc["small_angle"]
    yaw_p, yaw_g = sa["yaw"]["pid"], sa["yaw"]["geometric"]
    roll_p = sa["roll"]["pid"]
    p10 = _entry(doc, "pitch_10")["controllers"]
    flip = _entry(doc, "flip")["controllers"]
    r60 = _entry(doc, "roll_60", "realistic")["controllers"]
    i60 = _entry(doc, "roll_60")["controllers"]
    i90 = _entry(doc, "roll_90")["controllers"]
    kick = sa["pitch"]["pid"]["kd"] * math.radians(10.0) / doc["dt"]
    sine = _entry(doc, "sine")["controllers"]
    sine_bw = 2.0 * math.pi * study.SINE[0][1]
    return [
        f"- **Yaw gains.** The theorem's gains are two scalars for all three axes; matched to the "
        f"roll and pitch PD (k_R = {roll_p['kp']:g}, k_Ω = {roll_p['kd']:g}), they give yaw "
        f"(Izz = {yaw_g['inertia']:g} kg·m²) a natural frequency of "
        f"{yaw_g['natural_frequency_rad_s']:.2f} rad/s against the PID yaw's "
        f"{yaw_p['natural_frequency_rad_s']:.2f} rad/s (Table 3's KP = {yaw_p['kp']:g}, "
        f"KD = {yaw_p['kd']:g}), at the same damping ratio ({yaw_g['damping_ratio']:.2f} and "
        f"{yaw_p['damping_ratio']:.2f}). The yaw steps' settling times measure this gain choice, "
        "not the laws.",
        f"- **The paper's derivative on Δe/dt.** Its pitch and yaw laws differentiate the tracking "
        f"error, so a step gives one tick of KD·Δe/dt ({kick:.2f} N·m for a 10° pitch step); the "
        f"geometric law damps the rate error e_Ω and has no such kick. This is most of the PID's "
        f"peak rate and effort in the pitch and yaw steps (pitch 10°: peak rate "
        f"{p10['pid']['peak_rate_dps']:.0f} against {p10['geometric']['peak_rate_dps']:.0f} °/s; "
        f"effort {_n(p10['pid']['effort'], 0)} against {_n(p10['geometric']['effort'], 0)}), and "
        "its overshoot there. The roll law (derivative on −p) has none, so the roll steps compare "
        "the laws' nonlinearity alone: the PID's moment is KP·e, the geometric one k_R·sin e "
        f"(at a 90° error {roll_p['kp'] * math.pi / 2:.2f} against {roll_p['kp']:.2f} N·m).",
        "- **Euler angles at large angles.** The PID applies Euler-angle errors as body moments, "
        "its small-angle design: exact while the Euler rates and the body rates coincide (from "
        "level, about one axis), which the single-axis steps stay close to. The sinusoid leaves "
        f"it (RMS error PID {sine['pid']['rms_error_deg']:.2f}°, geometric "
        f"{sine['geometric']['rms_error_deg']:.2f}°; the roll reference's {sine_bw:.2f} rad/s is "
        f"above both roll loops' natural frequency, {roll_p['natural_frequency_rad_s']:.2f} "
        "rad/s).",
        f"- **The flip.** On the quaternion body a rate setpoint moves the PID's reference as a "
        f"quaternion and its law acts on the error quaternion (control/quat_rates.py), with the "
        f"paper's gains per body axis; the geometric law moves its reference the same way. The "
        f"flip thus compares two attitude laws valid at every attitude (peak rate "
        f"{flip['pid']['peak_rate_dps']:.0f} against {flip['geometric']['peak_rate_dps']:.0f} °/s "
        f"for a 180 °/s reference; largest error {flip['pid']['max_error_deg']:.1f}° against "
        f"{flip['geometric']['max_error_deg']:.1f}°), not the paper's Euler-angle laws, which a "
        "reference through ±90° of pitch or ±180° of roll would leave.",
        "- **No angular-acceleration feed-forward.** MAVLink's setpoints carry attitude and rates, "
        "not Ω̇_d, so the geometric law runs with Ω̇_d = 0 (the PID has no such term either): the "
        "sinusoid compares both without it, and how much of its error the term would remove is "
        "not measured here.",
        "- **Thrust.** Both share the paper's ż loop and apply its thrust along body z without "
        "dividing by the tilt, so at large tilt both lose altitude (roll 90° held for 6 s, "
        f"`ideal`: {i90['pid']['altitude_change_m']:.1f} m PID, "
        f"{i90['geometric']['altitude_change_m']:.1f} m geometric): the same law for both.",
        f"- **Actuators.** `ideal` lets the mixer's Ω² be anything, the setting of both designs "
        f"(negative squares are reported, and counted in the effort, as 0): from 60° on its "
        f"rotor speeds leave [0, Ω_max] (roll 60°: for {i60['pid']['rotor_limit_s']:.2f} s of 6 s "
        f"with the PID, {i60['geometric']['rotor_limit_s']:.2f} s with the geometric controller), "
        f"which a real motor cannot follow. Under `realistic` neither controller reserves rotor "
        f"speed for the moments, so once the ż loop saturates the rotors both miss large steps "
        f"alike (roll 60°: some rotor at its limit for {r60['pid']['rotor_limit_s']:.2f} s and "
        f"{r60['geometric']['rotor_limit_s']:.2f} s, steady error "
        f"{r60['pid']['channels']['roll']['steady_error']:.2f}° and "
        f"{r60['geometric']['channels']['roll']['steady_error']:.2f}°).",
        *_air_and_noise(doc),
        "- **Nothing was tuned to this study.** The PID's gains are Table 3's; the geometric "
        "gains are fixed by the small-angle match above, before any case was flown.",
    ]


def _air_and_noise(doc: dict[str, Any]) -> list[str]:
    """The bullets of the gust and the sensor noise."""
    g_hold = _entry(doc, "hold", "gust")["controllers"]
    g_r30 = _entry(doc, "roll_30", "gust")["controllers"]
    i_r30 = _entry(doc, "roll_30")["controllers"]
    s_hold = _entry(doc, "hold", "sensors")["controllers"]
    s_r10 = _entry(doc, "roll_10", "sensors")["controllers"]
    i_r10 = _entry(doc, "roll_10")["controllers"]
    s_flip = _entry(doc, "flip", "sensors")["controllers"]
    i_flip = _entry(doc, "flip")["controllers"]
    return [
        "- **The gust acts through the outer loop.** The drag is a force through the centre of "
        "mass: it turns no attitude, so under `gust` an attitude step differs from `ideal` in "
        f"position and altitude alone (roll 30°: largest attitude error "
        f"{g_r30['pid']['max_error_deg']:.1f}° in both conditions, altitude change "
        f"{g_r30['pid']['altitude_change_m']:.2f} m against {i_r30['pid']['altitude_change_m']:.2f} m "
        "with the PID), and what the gust tests is the position hold, through the outer loop both "
        "share. There the PID's pitch derivative on Δe/dt differentiates the outer loop's moving "
        "reference, a feed-forward of its rate which the geometric law, given Ω_d = 0 by "
        "position targets, lacks: largest attitude error PID "
        f"{g_hold['pid']['max_error_deg']:.2f}°, geometric {g_hold['geometric']['max_error_deg']:.2f}°; "
        f"largest position error PID {g_hold['pid']['max_position_error_m']:.2f} m, geometric "
        f"{g_hold['geometric']['max_position_error_m']:.2f} m.",
        "- **Sensor noise.** Under `sensors` both fly on the same filter's estimate of readings "
        "with the same noise. The PID's pitch and yaw derivatives on Δe/dt difference the "
        "estimate's noise every tick, also where they hold zero (as in a roll step), while the "
        "geometric law damps the rate error: effort in the roll "
        f"10° step PID {_n(s_r10['pid']['effort'], 0)}, geometric "
        f"{_n(s_r10['geometric']['effort'], 0)} (`ideal`: {_n(i_r10['pid']['effort'], 0)} and "
        f"{_n(i_r10['geometric']['effort'], 0)}); in the position hold PID "
        f"{_n(s_hold['pid']['effort'], 0)}, geometric {_n(s_hold['geometric']['effort'], 0)}. "
        "On the flip, where both act on the error quaternion, the noise changes little: largest "
        f"error PID {s_flip['pid']['max_error_deg']:.1f}° ({s_flip['pid']['outcome']}; `ideal` "
        f"{i_flip['pid']['max_error_deg']:.1f}°), geometric {s_flip['geometric']['max_error_deg']:.1f}° "
        f"({s_flip['geometric']['outcome']}; `ideal` {i_flip['geometric']['max_error_deg']:.1f}°).",
    ]


def markdown(doc: dict[str, Any], figure_rel: str | None) -> str:
    mc = doc["montecarlo"]
    sa = doc["small_angle"]
    lines = [
        "# The paper's PID beside a geometric controller",
        "",
        "Generated by `quadsitl compare --out docs/comparison --doc docs/comparison.md` from "
        "comparison.json; do not edit by hand. tests/test_compare.py regenerates it with a small "
        "Monte-Carlo: every line outside the Monte-Carlo section must be the same, and that "
        "section the same once its numbers are masked (they depend on the sample count).",
        "",
        "## What is flown",
        "",
        "Two vehicles, identical but for `ATT_CTRL`: 0 the paper's PID (section 3, Table 3), 1 the "
        "geometric controller on SO(3) of Lee, Leok and McClamroch (CDC 2010), "
        "`quadsitl/control/geometric.py`. Both fly the quaternion body (`SIM_BODY` 1, valid at "
        f"every attitude) with the paper's integrator (explicit Euler, dt = {doc['dt']:g} s), are "
        "told the same setpoints as SET_ATTITUDE_TARGET messages decoded by the simulator "
        "(`ATT_THR_MODE` 1: the thrust field is the ż reference of the shared vertical loop), and "
        "start hovering 1000 m up (the paper's case: 5 m), so that no case reaches the ground. "
        "The position hold is a SET_POSITION_TARGET_LOCAL_NED at the start, through the outer "
        "loop both share. Each controller flies in a fleet of its own as vehicle 0, so that under "
        "`realistic`, `gust` and `sensors` both meet the same air and the same sensor noise, "
        "drawn from the run's seed (`--seed`, 0 here; the same seed gives the same report). "
        "`gust` flies only the cases listed in its results.",
        "",
        *(f"- `{name}`: {text}." for name, text in doc["conditions"].items()),
        "",
        "Small-angle dynamics of one axis, I·ë = −KP·e − KD·ė (the geometric law at small angles "
        "is this with KP = k_R, KD = k_Ω):",
        "",
        "| axis | controller | KP (N·m/rad) | KD (N·m·s/rad) | inertia (kg·m²) | natural frequency "
        "(rad/s) | damping ratio |",
        "|---|---|---|---|---|---|---|",
    ]
    for axis, by in sa.items():
        for ctrl, g in by.items():
            lines.append(f"| {axis} | {LABEL[ctrl]} | {g['kp']:g} | {g['kd']:g} | {g['inertia']:g} | "
                         f"{g['natural_frequency_rad_s']:.2f} | {g['damping_ratio']:.2f} |")
    lines += ["", "Definitions (comparison.json repeats them):", ""]
    lines += [f"- {k}: {v}" for k, v in doc["definitions"].items()]
    lines += ["", "## In short", "",
              "Which controller has the lower value, in how many cases, and the case where it is "
              "lower by the largest fraction (PID first; the sections below give every case, and the next "
              "but one says why several of these differences measure the setting rather than the "
              "laws):", ""]
    lines += _in_short(doc)
    for condition in CONDITIONS:
        entries = [e for e in doc["cases"] if e["condition"] == condition]
        lines += ["", f"## Results, `{condition}`", ""]
        lines += _results_table(entries)
        lines += ["", f"The paper's steps, channel by channel (`{condition}`):", ""]
        lines += _paper_table(_entry(doc, "paper", condition))
        lines += ["", f"### Where each wins, `{condition}`", ""]
        lines += _wins(entries)
    lines += ["", "## Where the comparison is not fair", ""]
    lines += _unfair(doc)
    lines += ["", MC_HEADING, "",
              f"`quadsitl montecarlo paper`'s study, {mc['samples']} samples (seed {mc['seed']}, "
              f"{mc['distribution']} over Table 2's ranges of mass, arm length and inertias), once "
              f"per controller, `{mc['condition']}` vehicle; metrics as Table 4's (settling: ±5 % "
              "band).", ""]
    lines += _mc_table(mc)
    lines += ["", "Samples with some channel outside its ±5 % band at 2 s (the Monte-Carlo's "
              f"`fraction_diverged`): PID {100.0 * mc['pid']['fraction_diverged']:.1f} %, geometric "
              f"{100.0 * mc['geometric']['fraction_diverged']:.1f} %; samples the kernel stopped "
              f"(non-finite state): PID {100.0 * mc['pid']['fraction_status_not_ok']:.1f} %, "
              f"geometric {100.0 * mc['geometric']['fraction_status_not_ok']:.1f} %.", ""]
    lines += ["## Not in this comparison", "",
              "The SE(3) form of the geometric controller (`ATT_CTRL` 2, "
              "`quadsitl/control/geometric.py`): it takes its thrust and attitude from the outer "
              "loop's acceleration, so of these cases only the position hold would fly it, and "
              "there the outer loop is the same for all three; tests/test_geometric_se3.py "
              "measures what it changes (the altitude through a tilted acceleration).", ""]
    if figure_rel:
        lines += ["## Figure", "", f"![both controllers]({figure_rel})", ""]
    return "\n".join(lines)


_NUMBER = re.compile(r"-?\d+(\.\d+)?(e[+-]?\d+)?")


def masked(text: str) -> str:
    """The report with the numbers of its Monte-Carlo section replaced by '#': what the check
    compares there."""
    head, sep, tail = text.partition(MC_HEADING)
    mc, nxt, rest = tail.partition("\n## ")
    return head + sep + _NUMBER.sub("#", mc) + nxt + rest
