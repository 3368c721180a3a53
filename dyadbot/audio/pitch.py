"""log-F0 and voicing on the 30 fps grid from Praat's autocorrelation tracker (parselmouth)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Pitch:
    """Per-frame pitch, each (T, 1) float32."""

    log_f0: np.ndarray  # natural log of F0 in Hz; unvoiced frames interpolated (see below)
    voiced: np.ndarray  # 1.0 where Praat finds voicing at the frame time, else 0.0


def pitch_features(y: np.ndarray, sr: int, frame_t: np.ndarray, floor: float = 75.0,
                   ceiling: float = 600.0, step: float = 0.01) -> Pitch:
    """Track F0 every `step` s with Praat's AC method, then sample it at `frame_t`.

    Voicing is taken from the nearest Praat frame. log-F0 is interpolated linearly between
    voiced Praat frames and held flat before the first and after the last one, so it is
    continuous (no zeros for a network to learn); a clip with no voiced frame at all gets
    log(sqrt(floor * ceiling)) throughout.
    """
    times, f0 = _track(y, sr, floor, ceiling, step)
    n = frame_t.size
    voiced_src = f0 > 0
    if times.size == 0 or not voiced_src.any():
        fill = np.full((n, 1), np.log(np.sqrt(floor * ceiling)), dtype=np.float32)
        return Pitch(fill, np.zeros((n, 1), dtype=np.float32))
    nearest = np.clip(np.rint((frame_t - times[0]) / step).astype(np.int64), 0, times.size - 1)
    voiced = voiced_src[nearest].astype(np.float32)
    log_f0 = np.interp(frame_t, times[voiced_src], np.log(f0[voiced_src]))
    return Pitch(log_f0.astype(np.float32)[:, None], voiced[:, None])


def _track(y: np.ndarray, sr: int, floor: float, ceiling: float,
           step: float) -> tuple[np.ndarray, np.ndarray]:
    """Praat frame times and F0 (0 = unvoiced); empty when the clip is too short to track."""
    import parselmouth

    sound = parselmouth.Sound(np.asarray(y, dtype=np.float64), sampling_frequency=float(sr))
    try:
        track = sound.to_pitch_ac(time_step=step, pitch_floor=floor, pitch_ceiling=ceiling)
    except parselmouth.PraatError:  # shorter than one analysis window
        return np.zeros(0), np.zeros(0)
    return np.asarray(track.xs(), dtype=np.float64), track.selected_array["frequency"]
