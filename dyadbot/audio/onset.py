"""Onset strength (librosa's spectral flux) max-pooled onto the 30 fps grid."""

from __future__ import annotations

import numpy as np

from dyadbot.audio.framing import frame_index
from dyadbot.audio.spectral import mel_project


def onset_features(y: np.ndarray, sr: int, n_frames: int, fps: float, n_fft: int = 512,
                   hop: int = 160, n_mels: int = 40) -> np.ndarray:
    """(T, 1) float32 onset strength.

    librosa.onset.onset_strength runs on a fine grid (hop / sr, 10 ms at 16 kHz) over a dB
    mel spectrum without clip-relative clipping; each fine value goes to the 30 fps frame
    whose centre is nearest, and a frame keeps the maximum it receives, so a click's peak
    survives the downsampling and lands on the frame nearest the click.
    """
    import librosa

    y = np.asarray(y, dtype=np.float32)
    n_samples = y.size
    if y.size < n_fft:  # librosa wants at least one full window
        y = np.pad(y, (0, n_fft - y.size))
    power = np.abs(librosa.stft(y, n_fft=n_fft, hop_length=hop, center=True)) ** 2
    mel = mel_project(power, sr, n_fft, n_mels, 0.0, sr / 2.0)
    db = librosa.power_to_db(mel, ref=1.0, amin=1e-10, top_db=None)
    env = librosa.onset.onset_strength(S=db, sr=sr, hop_length=hop, n_fft=n_fft, center=True)
    out = np.zeros(n_frames, dtype=np.float32)
    keep = np.arange(env.size) * hop <= n_samples  # none from the padding
    if n_frames and keep.any():
        idx = np.clip(frame_index(np.flatnonzero(keep) * (hop / sr), fps), 0, n_frames - 1)
        np.maximum.at(out, idx, env[keep].astype(np.float32))
    return out[:, None]
