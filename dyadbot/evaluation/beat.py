"""Beat Consistency (BEAT / TalkSHOW): do the arms' speed minima fall on the audio onsets?

    BC = mean over audio onsets a of exp(−d(a)² / (2σ²)),  σ = 0.1 s,

where d(a) is the time from onset a to the nearest motion beat. Audio onsets come from
`librosa.onset.onset_detect` on the speaker's own channel (10 ms hop) and are kept only
inside that person's turns; motion beats are the local minima of the mean angular speed of
both arms (shoulders, elbows, wrists: `features.arm_speed`) whose prominence is at least
5 % of the clip's 5–95 % speed range (so rounding jitter does not count as a beat).
BC is 0 when the motion has no beat at all and NaN when there is no onset.

Know its limit (DESIGN.md): jittery motion has a speed minimum everywhere and scores high,
and on real data it barely separates aligned from shifted motion.
"""

from __future__ import annotations

import numpy as np
from scipy.signal import find_peaks

SIGMA = 0.1  # seconds
ONSET_HOP = 160  # samples: 10 ms at 16 kHz
MIN_PROMINENCE = 0.05  # of the clip's 5–95 % arm-speed range
MIN_SPEED = 1e-6  # rad/s: a still pose's speed is rounding noise below this


def audio_onsets(y: np.ndarray, sr: int) -> np.ndarray:
    """Onset times (s) of one channel."""
    import librosa

    y = np.asarray(y, dtype=np.float32)
    if y.size < 2048 or not np.any(y):
        return np.zeros(0)
    return np.asarray(librosa.onset.onset_detect(y=y, sr=sr, hop_length=ONSET_HOP, units="time"))


def motion_beats(speed: np.ndarray, fps: float) -> np.ndarray:
    """Times (s) of the prominent local minima of a (T,) speed curve."""
    speed = np.asarray(speed, dtype=np.float64)
    if speed.size < 3:
        return np.zeros(0)
    lo, hi = np.percentile(speed, [5, 95])
    prominence = max(MIN_PROMINENCE * (hi - lo), MIN_SPEED)
    idx, _ = find_peaks(-speed, prominence=prominence)
    return idx / fps


def beat_distances(onsets: np.ndarray, beats: np.ndarray) -> np.ndarray:
    """For each onset, the time to the nearest beat (inf when there is no beat)."""
    onsets, beats = np.asarray(onsets, float), np.sort(np.asarray(beats, float))
    if beats.size == 0:
        return np.full(onsets.shape, np.inf)
    i = np.clip(np.searchsorted(beats, onsets), 1, max(1, beats.size - 1))
    left, right = beats[np.maximum(i - 1, 0)], beats[np.minimum(i, beats.size - 1)]
    return np.minimum(np.abs(onsets - left), np.abs(onsets - right))


def beat_consistency(onsets: np.ndarray, beats: np.ndarray, sigma: float = SIGMA) -> float:
    d = beat_distances(onsets, beats)
    return bc_of_distances(d, sigma)


def bc_of_distances(d: np.ndarray, sigma: float = SIGMA) -> float:
    """BC from pooled onset-to-beat distances."""
    d = np.asarray(d, dtype=np.float64)
    if d.size == 0:
        return float("nan")
    return float(np.mean(np.exp(-np.square(d) / (2 * sigma ** 2))))
