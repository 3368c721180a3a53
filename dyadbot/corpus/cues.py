"""Audio cues the rules react to, found in one person's own channel at 30 fps.

Every detector works on the 30 fps features of `dyadbot.audio` (log-F0 + voicing from
Praat's tracker, energy, onset strength) and a boolean mask of the frames to search
(usually the frames of that person's own turns).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np
from scipy.signal import find_peaks


@dataclass(frozen=True)
class CueParams:
    """Thresholds of the cue detectors."""

    low_pitch_percentile: float = 26.0  # Ward & Tsukahara (2000): below the 26th percentile
    low_pitch_min: float = 0.110  # ... for at least 110 ms
    low_pitch_after: float = 0.7  # ... after at least 700 ms of the utterance
    accent_prominence: float = 0.08  # ln-Hz (about 1.4 semitones) for a pitch accent
    accent_distance: float = 0.35  # s between pitch accents
    rise: float = 0.15  # ln-Hz (about 2.6 semitones) gained within rise_window ...
    rise_window: float = 0.3  # ... seconds: a pitch rise
    rise_distance: float = 1.0  # s between pitch rises
    stroke_percentile: float = 60.0  # onset strength above this percentile of the speech frames

    def to_dict(self) -> dict:
        return asdict(self)


def runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """(start, end) index pairs (end exclusive) of the True runs of a boolean array."""
    m = np.concatenate([[False], np.asarray(mask, bool), [False]])
    d = np.diff(m.astype(np.int8))
    return list(zip(np.flatnonzero(d == 1).tolist(), np.flatnonzero(d == -1).tolist(), strict=True))


def low_pitch_regions(log_f0: np.ndarray, voiced: np.ndarray, turns: list[tuple[int, int]],
                      fps: float, p: CueParams) -> list[tuple[float, float]]:
    """Ward & Tsukahara's cue: (onset s, duration s) of low-pitch regions late in a turn.

    Low = voiced and below the speaker's `low_pitch_percentile` over all voiced frames of
    their turns in the clip; the region lasts at least `low_pitch_min` and starts at least
    `low_pitch_after` after the turn's first frame.
    """
    in_turn = np.zeros(log_f0.size, bool)
    for a, b in turns:
        in_turn[a:b] = True
    v = voiced.astype(bool) & in_turn
    if v.sum() < 10:
        return []
    thr = np.percentile(log_f0[v], p.low_pitch_percentile)
    out = []
    min_n = int(np.ceil(p.low_pitch_min * fps - 1e-9))
    for a, b in turns:
        low = v[a:b] & (log_f0[a:b] < thr)
        for s, e in runs(low):
            if e - s >= min_n and s >= p.low_pitch_after * fps:
                out.append(((a + s) / fps, (e - s) / fps))
    return out


def _masked(x: np.ndarray, keep: np.ndarray) -> np.ndarray:
    y = np.asarray(x, dtype=np.float64).copy()
    floor = y[keep].min() if keep.any() else 0.0
    y[~keep] = floor
    return y


def pitch_accents(log_f0: np.ndarray, voiced: np.ndarray, mask: np.ndarray, fps: float,
                  p: CueParams) -> np.ndarray:
    """Frames of pitch peaks (prominence >= accent_prominence) in voiced, masked frames."""
    keep = voiced.astype(bool) & mask
    if keep.sum() < 3:
        return np.zeros(0, int)
    peaks, _ = find_peaks(_masked(log_f0, keep), prominence=p.accent_prominence,
                          distance=max(1, int(round(p.accent_distance * fps))))
    return peaks[keep[peaks]]


def pitch_rises(log_f0: np.ndarray, voiced: np.ndarray, mask: np.ndarray, fps: float,
                p: CueParams) -> np.ndarray:
    """Frames where a rise of `rise` ln-Hz within `rise_window` completes (voiced both ends)."""
    w = max(1, int(round(p.rise_window * fps)))
    keep = voiced.astype(bool) & mask
    n = log_f0.size
    if n <= w:
        return np.zeros(0, int)
    gain = log_f0[w:] - log_f0[:-w]
    ok = (gain >= p.rise) & keep[w:] & keep[:-w]
    out, last = [], -np.inf
    for s, _ in runs(ok):
        end = s + w  # the frame where the higher pitch is reached
        if end - last >= p.rise_distance * fps:
            out.append(end)
            last = end
    return np.asarray(out, dtype=int)


def stroke_candidates(onset: np.ndarray, mask: np.ndarray, fps: float, min_interval: float,
                      p: CueParams) -> np.ndarray:
    """Frames of onset-strength peaks in masked frames: stressed syllables and speech onsets."""
    if mask.sum() < 3:
        return np.zeros(0, int)
    x = _masked(onset, mask)
    height = np.percentile(onset[mask], p.stroke_percentile)
    peaks, _ = find_peaks(x, height=height, distance=max(1, int(round(min_interval * fps))))
    return peaks[mask[peaks]]


def loudness(energy: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """Energy mapped to 0 (the channel's silence) .. 1 (its loud speech, 95th percentile)."""
    floor = np.percentile(energy, 5)
    hi = np.percentile(energy[mask], 95) if mask.any() else energy.max()
    return np.clip((energy - floor) / max(hi - floor, 1e-6), 0.0, 1.2)
