"""Make joint signals safe for servos: soft clamp, velocity cap, acceleration cap.

All functions work on (N, J) arrays sampled at `rate` Hz, vectorised over frames:

- `soft_clamp` keeps a margin inside each limit, bending smoothly (tanh knee) instead of
  clipping, so a demand past a limit never produces a corner.
- `cap_velocity` returns the midpoint of the smallest upper and largest lower envelope of the
  signal whose per-sample step is at most v_max / rate. Both envelopes are closed-form
  running extrema (cummax / cummin of x ∓ d·n), so no per-frame loop is needed; where the
  signal already respects the cap it is returned unchanged. Zero-phase (offline only).
- `cap_acceleration` applies a centred moving average whose width w is chosen so that the
  bound |Δ²y| ≤ 2·max|Δy| / w is below a_max / rate²; it never raises the velocity or leaves
  the range of its input, and is skipped for joints that already respect the cap.
"""

from __future__ import annotations

import numpy as np
from scipy.ndimage import uniform_filter1d


def soft_clamp(x: np.ndarray, lower: np.ndarray, upper: np.ndarray, margin) -> np.ndarray:
    """Identity inside [lower+margin, upper−margin]; beyond, a tanh knee that never reaches a limit.

    `margin` is one number or one per column."""
    lo, hi = lower + margin, upper - margin
    m = np.maximum(margin, 1e-9)
    y = np.where(x > hi, hi + m * np.tanh((x - hi) / m), x)
    y = np.where(x < lo, lo - m * np.tanh((lo - x) / m), y)
    return np.clip(y, lower, upper)


def _lipschitz_envelopes(x: np.ndarray, d: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Smallest d-Lipschitz signal above x and largest below x (per column)."""
    n = np.arange(x.shape[0], dtype=float)[:, None]
    ramp = d[None, :] * n
    # upper[n] = max_m x[m] − d|n−m| ; lower[n] = min_m x[m] + d|n−m|
    up_fwd = np.maximum.accumulate(x + ramp, axis=0) - ramp
    up_bwd = (np.maximum.accumulate((x - ramp)[::-1], axis=0))[::-1] + ramp
    lo_fwd = np.minimum.accumulate(x - ramp, axis=0) + ramp
    lo_bwd = (np.minimum.accumulate((x + ramp)[::-1], axis=0))[::-1] - ramp
    return np.maximum(up_fwd, up_bwd), np.minimum(lo_fwd, lo_bwd)


def cap_velocity(x: np.ndarray, v_max: np.ndarray, rate: float) -> tuple[np.ndarray, np.ndarray]:
    """Limit |Δx| per sample to v_max / rate. Returns (signal, frames that were changed)."""
    d = np.asarray(v_max, dtype=float) / rate
    y = x.copy()
    fast = np.abs(np.diff(x, axis=0)).max(axis=0, initial=0.0) > d
    if fast.any():  # only joints that break the cap are touched, so the rest stay bit-exact
        upper, lower = _lipschitz_envelopes(x[:, fast], d[fast])
        y[:, fast] = 0.5 * (upper + lower)
    changed = np.abs(y - x) > 1e-12
    return y, changed


def cap_acceleration(x: np.ndarray, a_max: np.ndarray, rate: float) -> tuple[np.ndarray, np.ndarray]:
    """Limit |Δ²x| per sample to a_max / rate². Returns (signal, moving-average width per joint)."""
    a = np.asarray(a_max, dtype=float) / rate**2
    y = x.copy()
    widths = np.ones(x.shape[1], dtype=int)
    if x.shape[0] < 3:
        return y, widths
    acc = np.abs(np.diff(x, n=2, axis=0)).max(axis=0)
    step = np.abs(np.diff(x, axis=0)).max(axis=0)
    for j in np.flatnonzero(acc > a):  # loop over joints, not frames
        w = int(np.ceil(2.0 * step[j] / a[j] * (1 + 1e-9)))
        w += w % 2 == 0  # odd, so the filter is centred
        y[:, j] = uniform_filter1d(x[:, j], size=w, mode="nearest")
        widths[j] = w
    return y, widths
