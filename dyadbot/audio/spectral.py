"""Spectral features on the 30 fps grid: log-mel, MFCC and energy (StyleTTS log-norm)."""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np
import scipy.sparse

from dyadbot.audio.framing import power_spectrogram

MEL_FLOOR = 1e-5  # added before the log, as StyleTTS does


@dataclass(frozen=True)
class Spectral:
    """Per-frame spectral features, each (T, D) float32."""

    log_mel: np.ndarray  # (T, n_mels) natural log of the power mel spectrum + MEL_FLOOR
    mfcc: np.ndarray  # (T, n_mfcc) DCT-II of the dB power mel spectrum
    energy: np.ndarray  # (T, 1) log of the L2 norm over bands of the linear mel spectrum


@lru_cache(maxsize=8)
def mel_filterbank(sr: int, n_fft: int, n_mels: int, fmin: float, fmax: float) -> np.ndarray:
    """librosa's Slaney-normalised mel filterbank, (n_mels, n_fft // 2 + 1)."""
    import librosa

    return librosa.filters.mel(sr=sr, n_fft=n_fft, n_mels=n_mels, fmin=fmin,
                               fmax=fmax).astype(np.float32)


@lru_cache(maxsize=8)
def _sparse_filterbank(sr: int, n_fft: int, n_mels: int, fmin: float, fmax: float):
    return scipy.sparse.csr_matrix(mel_filterbank(sr, n_fft, n_mels, fmin, fmax))


def mel_project(power: np.ndarray, sr: int, n_fft: int, n_mels: int, fmin: float,
                fmax: float) -> np.ndarray:
    """(F, N) power spectrum → (n_mels, N) mel spectrum, float32, the same bytes whatever
    the BLAS thread count.

    A dense float32 product goes through BLAS, whose result depends on how many threads
    split it (OpenBLAS: up to 1e-6 apart between one and two threads), and the corpus's
    motion follows these features, so its bytes did too. The filterbank is 98 % zeros; a
    sparse product sums each band's few bins in one fixed order, and is as fast.
    """
    fb = _sparse_filterbank(int(sr), int(n_fft), int(n_mels), float(fmin), float(fmax))
    return np.asarray(fb @ np.asarray(power, dtype=np.float32), dtype=np.float32)


def spectral_features(y: np.ndarray, sr: int, n_frames: int, fps: float, n_fft: int,
                      n_mels: int, n_mfcc: int, fmin: float, fmax: float) -> Spectral:
    """Mel, MFCC and energy on frames centred at i / fps."""
    import librosa

    power = power_spectrogram(y, sr, n_frames, fps, n_fft)
    mel = mel_project(power.T, sr, n_fft, n_mels, fmin, fmax).T  # (T, M)
    log_mel = np.log(mel + MEL_FLOOR)
    # top_db=None: no clip-relative clipping, so a frame's value depends only on its window
    db = librosa.power_to_db(mel.T, ref=1.0, amin=1e-10, top_db=None)
    mfcc = librosa.feature.mfcc(S=db, n_mfcc=n_mfcc).T
    energy = np.log(np.linalg.norm(np.exp(log_mel), axis=1, keepdims=True))
    return Spectral(log_mel.astype(np.float32), np.ascontiguousarray(mfcc, dtype=np.float32),
                    energy.astype(np.float32))
