"""Smoothing and resampling of joint signals (scipy, vectorised over frames and joints)."""

from __future__ import annotations

import numpy as np
from scipy.interpolate import make_interp_spline
from scipy.signal import butter, sosfiltfilt


def smooth(x: np.ndarray, fps: float, cutoff_hz: float) -> np.ndarray:
    """Zero-phase 2nd-order Butterworth low-pass along axis 0; identity when it cannot apply."""
    if cutoff_hz <= 0 or cutoff_hz >= 0.45 * fps or x.shape[0] < 4:
        return x.copy()
    sos = butter(2, cutoff_hz, btype="low", fs=fps, output="sos")
    padlen = min(3 * (2 * len(sos) + 1), x.shape[0] - 1)
    return sosfiltfilt(sos, x, axis=0, padlen=padlen)


def n_output_frames(n_frames: int, fps: float, rate: float) -> int:
    """Samples at `rate` Hz covering the same duration as n_frames at `fps` (duration × rate)."""
    return max(2, int(round(n_frames / fps * rate)))


def resample(x: np.ndarray, fps: float, rate: float) -> np.ndarray:
    """Cubic-spline resampling of (T, J) at fps to (round(T/fps·rate), J) at rate.

    Output sample i is at time i / rate; times past the last input frame hold its value.
    """
    T = x.shape[0]
    n = n_output_frames(T, fps, rate)
    t_in = np.arange(T) / fps
    t_out = np.minimum(np.arange(n) / rate, t_in[-1])
    if np.isclose(fps, rate) and n == T:
        return x.copy()
    k = min(3, T - 1)
    return make_interp_spline(t_in, x, k=k, axis=0)(t_out)
