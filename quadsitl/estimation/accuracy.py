"""How far the estimate is from the truth: the errors an offline run reports (metrics.json's
"estimation") and the consistency tests use."""

from __future__ import annotations

import numpy as np

from quadsitl.core.attitude import quat_from_euler


def attitude_error_rad(euler_true: np.ndarray, q_est: np.ndarray) -> np.ndarray:
    """The angle of the rotation between the true attitude (rows of φ, θ, ψ) and the estimated one
    (rows of [w, x, y, z]), rad."""
    out = np.empty(len(euler_true))
    for k, ((phi, theta, psi), qe) in enumerate(zip(euler_true, q_est)):
        qt = quat_from_euler(phi, theta, psi)
        dot = abs(float(np.dot(qt, qe)))
        out[k] = 2.0 * np.arccos(min(1.0, dot))
    return out


def rms(x: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.square(x))))


def summary(state: np.ndarray, estimate: np.ndarray, q_est: np.ndarray) -> dict[str, float]:
    """RMS errors over a run: state and estimate (K × 12, the twelve states), q_est (K × 4)."""
    return {
        "attitude_rms_deg": float(np.degrees(rms(attitude_error_rad(state[:, 6:9], q_est)))),
        "horizontal_position_rms_m": rms(np.hypot(*(state[:, :2] - estimate[:, :2]).T)),
        "vertical_position_rms_m": rms(state[:, 2] - estimate[:, 2]),
        "velocity_rms_m_s": rms(np.linalg.norm(state[:, 3:6] - estimate[:, 3:6], axis=1)),
    }
