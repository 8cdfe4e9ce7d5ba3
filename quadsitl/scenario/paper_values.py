"""What the paper reports for its section-4 scenario (Table 4 and the text around Figure 1).

These are read off plots by the paper's authors ("approximate"); they are printed beside ours and
never used to tune anything.
"""

PAPER_TABLE4 = {
    "roll": {"unit": "deg", "command": -10.0, "peak": None, "overshoot_pct": 0.0,
             "settling_time_s": 1.5, "final": -9.7,
             "text": "no overshoot; ≈ −9.7° at t = 2 s"},
    "pitch": {"unit": "deg", "command": 10.0, "peak": 11.0, "t_peak_s": [0.5, 0.6],
              "overshoot_pct": 10.0, "settling_time_s": 1.2, "final": 10.2,
              "text": "≈ 11° (≈ 10 %) near 0.5–0.6 s; ≈ 10.2° by 1.2 s"},
    "yaw": {"unit": "deg", "command": 10.0, "peak": 12.0, "t_peak_s": [0.4, 0.5],
            "overshoot_pct": 20.0, "settling_time_s": 1.5, "final": 10.0,
            "text": "≈ 12° (≈ 20 %) near 0.4–0.5 s; ≈ 10° by 1.5 s"},
    "zdot": {"unit": "m/s", "command": 1.0, "peak": 1.15, "t_peak_s": 0.5,
             "overshoot_pct": 15.0, "settling_time_s": 1.5, "final": [1.0, 1.05],
             "text": "≈ 1.15 m/s (≈ 15 %) near 0.5 s; settles at 1.0–1.05 m/s"},
    "final_position_m": {"x": -2.7, "y": -2.2},
}
