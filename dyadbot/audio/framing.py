"""The 30 fps frame grid shared with motion: frame i is centred at time i / fps."""

from __future__ import annotations

from functools import lru_cache

import numpy as np
import scipy.fft
import scipy.signal

_CHUNK = 2048  # frames per FFT batch, bounds memory on long recordings


def frame_count(n_samples: int, sr: int, fps: float = 30.0) -> int:
    """round(duration * fps), halves rounded up; duration = n_samples / sr."""
    return int(np.floor(n_samples / sr * fps + 0.5))


def frame_times(n_frames: int, fps: float = 30.0) -> np.ndarray:
    """Centre time in seconds of each frame: i / fps."""
    return np.arange(n_frames, dtype=np.float64) / fps


def frame_index(times: np.ndarray, fps: float = 30.0) -> np.ndarray:
    """Index of the frame whose centre is nearest each time (halves up), not clipped."""
    return np.floor(np.asarray(times, dtype=np.float64) * fps + 0.5).astype(np.int64)


@lru_cache(maxsize=8)
def _window(n_fft: int) -> np.ndarray:
    return scipy.signal.get_window("hann", n_fft, fftbins=True).astype(np.float32)


def power_spectrogram(y: np.ndarray, sr: int, n_frames: int, fps: float,
                      n_fft: int) -> np.ndarray:
    """|STFT|^2, shape (n_frames, n_fft // 2 + 1), Hann window centred on each frame time.

    Frame i's window spans sample round(i * sr / fps) ± n_fft / 2; the signal is
    zero-padded beyond its ends. Centres need not be a whole number of samples apart
    (16000 / 30 is not), which a fixed-hop STFT cannot do.
    """
    y = np.asarray(y, dtype=np.float32)
    half = n_fft // 2
    centres = np.round(np.arange(n_frames) * (sr / fps)).astype(np.int64)
    need = int(centres[-1]) + n_fft if n_frames else 0
    padded = np.zeros(max(need, y.size + half) + 1, dtype=np.float32)
    padded[half:half + y.size] = y
    offsets = np.arange(n_fft, dtype=np.int64)
    win = _window(n_fft)
    workers = -1 if n_frames >= 512 else 1  # threads only pay off on long inputs
    out = np.empty((n_frames, n_fft // 2 + 1), dtype=np.float32)
    for s in range(0, n_frames, _CHUNK):
        frames = padded[centres[s:s + _CHUNK, None] + offsets[None, :]] * win
        spec = scipy.fft.rfft(frames, axis=1, workers=workers)
        out[s:s + _CHUNK] = spec.real ** 2 + spec.imag ** 2
    return out
