"""Minimum-jerk moves, used to start (present pose → first frame) and to ease to rest."""

from __future__ import annotations

import math

import numpy as np

PEAK_VELOCITY = 1.875  # max of ds/dτ for s = 10τ³ − 15τ⁴ + 6τ⁵
PEAK_ACCELERATION = 10 / math.sqrt(3)  # max of d²s/dτ² ≈ 5.7735


def min_jerk_duration(q0, q1, vmax, amax, fraction: float = 0.5, minimum: float = 0.3) -> float:
    """Shortest duration whose peak speed and acceleration stay within `fraction` of the caps."""
    d = np.abs(np.asarray(q1, dtype=float) - np.asarray(q0, dtype=float))
    t_v = PEAK_VELOCITY * d / (fraction * np.asarray(vmax, dtype=float))
    t_a = np.sqrt(PEAK_ACCELERATION * d / (fraction * np.asarray(amax, dtype=float)))
    return float(max(minimum, t_v.max(initial=0.0), t_a.max(initial=0.0)))


def min_jerk(q0, q1, duration: float, times) -> np.ndarray:
    """Positions (len(times), J) of the minimum-jerk move q0 → q1 over `duration` seconds."""
    tau = np.clip(np.asarray(times, dtype=float) / max(duration, 1e-9), 0.0, 1.0)[:, None]
    s = tau ** 3 * (10 - 15 * tau + 6 * tau ** 2)
    q0 = np.asarray(q0, dtype=float)[None, :]
    return q0 + (np.asarray(q1, dtype=float)[None, :] - q0) * s
