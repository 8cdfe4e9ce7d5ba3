"""The estimator that is the truth: the controller sees the state itself, as the paper assumes
("all twelve states are measured"). A filter replaces this stage: it takes the sensors' readings and
its own memory, and returns the state the controller and the autopilot act on."""

from __future__ import annotations

from numba import njit


@njit(cache=True, inline="always")
def estimate(x):
    """The state the controller acts on: here, the true state x."""
    return x
