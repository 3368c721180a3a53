"""Frame features at the motion frame rate: the `AudioFeatures` bundle and how to compute it."""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import asdict, dataclass, fields

import numpy as np

from dyadbot.audio.errors import AudioError
from dyadbot.audio.framing import frame_count, frame_times
from dyadbot.audio.io import Channel, load_audio, resample
from dyadbot.audio.onset import onset_features
from dyadbot.audio.pitch import pitch_features
from dyadbot.audio.spectral import spectral_features
from dyadbot.audio.text import TEXT_DIMS, Embedder, text_frames
from dyadbot.audio.transcript import Word, read_words

FEATURE_NAMES = ("mel", "mfcc", "energy", "log_f0", "voiced", "onset", "text", "text_mask")


@dataclass(frozen=True)
class FeatureConfig:
    """Every setting that changes the features; stored with a model so run time matches."""

    sr: int = 16000
    fps: float = 30.0
    n_fft: int = 1024  # 64 ms Hann window centred on each frame
    n_mels: int = 80
    fmin: float = 0.0
    fmax: float = 8000.0
    n_mfcc: int = 13
    f0_floor: float = 75.0
    f0_ceiling: float = 600.0
    f0_step: float = 0.01
    onset_n_fft: int = 512
    onset_hop: int = 160
    onset_n_mels: int = 40
    text_dim: int = 256

    def __post_init__(self) -> None:
        if self.sr <= 0 or self.fps <= 0 or self.n_fft < 16 or self.n_mels < 1:
            raise AudioError(f"feature config {self} has a non-positive rate or size")
        if not 0 <= self.fmin < self.fmax <= self.sr / 2:
            raise AudioError(f"feature config: need 0 <= fmin < fmax <= sr/2, got "
                             f"fmin={self.fmin}, fmax={self.fmax}, sr={self.sr}")
        if not 1 <= self.n_mfcc <= self.n_mels:
            raise AudioError(f"feature config: n_mfcc={self.n_mfcc} must be in 1..n_mels")
        if not 0 < self.f0_floor < self.f0_ceiling or self.f0_step <= 0:
            raise AudioError("feature config: need 0 < f0_floor < f0_ceiling and f0_step > 0")
        if self.text_dim not in TEXT_DIMS:
            raise AudioError(f"feature config: text_dim={self.text_dim}; use one of {TEXT_DIMS}")

    def to_dict(self) -> dict:
        """Plain JSON-ready dict."""
        return asdict(self)

    @classmethod
    def from_dict(cls, data: dict) -> FeatureConfig:
        """Inverse of `to_dict`; unknown keys are an error."""
        known = {f.name for f in fields(cls)}
        extra = set(data) - known
        if extra:
            raise AudioError(f"feature config has unknown keys {sorted(extra)}")
        return cls(**data)

    def widths(self) -> dict[str, int]:
        """Columns per feature, in stacking order."""
        return {"mel": self.n_mels, "mfcc": self.n_mfcc, "energy": 1, "log_f0": 1,
                "voiced": 1, "onset": 1, "text": self.text_dim, "text_mask": 1}


@dataclass(frozen=True)
class AudioFeatures:
    """Named per-frame features; row i belongs to motion frame i (time i / fps)."""

    mel: np.ndarray  # (T, n_mels) log power mel
    mfcc: np.ndarray  # (T, n_mfcc)
    energy: np.ndarray  # (T, 1) log L2 norm of the linear mel spectrum
    log_f0: np.ndarray  # (T, 1) ln Hz, interpolated through unvoiced frames
    voiced: np.ndarray  # (T, 1) 0/1
    onset: np.ndarray  # (T, 1) onset strength
    text: np.ndarray  # (T, text_dim) word embedding, zeros outside words
    text_mask: np.ndarray  # (T,) bool, True inside a word
    fps: float = 30.0

    def __post_init__(self) -> None:
        n = self.mel.shape[0]
        for name in FEATURE_NAMES:
            arr = getattr(self, name)
            want = 1 if name == "text_mask" else 2
            if arr.ndim != want or arr.shape[0] != n:
                raise ValueError(f"AudioFeatures.{name} has shape {arr.shape}; expected "
                                 f"{'(T,)' if want == 1 else '(T, D)'} with T={n}")

    @property
    def n_frames(self) -> int:
        return int(self.mel.shape[0])

    def layout(self, names: Sequence[str] = FEATURE_NAMES) -> list[tuple[str, int, int]]:
        """(name, first column, end column) of each feature in `stack(names)`."""
        out, col = [], 0
        for name in _check_names(names):
            width = 1 if name == "text_mask" else getattr(self, name).shape[1]
            out.append((name, col, col + width))
            col += width
        return out

    def stack(self, names: Sequence[str] = FEATURE_NAMES) -> np.ndarray:
        """(T, D) float32 matrix of the named features side by side (mask as 0/1)."""
        cols = [(self.text_mask[:, None] if n == "text_mask" else getattr(self, n))
                .astype(np.float32) for n in _check_names(names)]
        return np.concatenate(cols, axis=1) if cols else np.zeros((self.n_frames, 0), np.float32)


def extract_features(samples: np.ndarray, sr: int, words: Sequence[Word] | None = None,
                     config: FeatureConfig | None = None,
                     embedder: Embedder | None = None) -> AudioFeatures:
    """Features of a mono signal: T = round(len(samples) / sr * fps) frames.

    The signal is resampled to `config.sr` first when `sr` differs. `words` (from
    `read_words`) fill the text columns; without them they are zeros and the mask is false.
    """
    cfg = config or FeatureConfig()
    y = np.asarray(samples, dtype=np.float32)
    if y.ndim != 1:
        raise AudioError(f"features need one channel; got samples of shape {y.shape} "
                         "(pick one with load_audio(..., channel=i))")
    if y.size == 0:
        raise AudioError("no samples to extract features from (zero-length audio)")
    if not np.all(np.isfinite(y)):
        raise AudioError("the samples contain NaN or infinite values")
    n = frame_count(y.size, sr, cfg.fps)
    if sr != cfg.sr:
        y = resample(y, sr, cfg.sr)
    spec = spectral_features(y, cfg.sr, n, cfg.fps, cfg.n_fft, cfg.n_mels, cfg.n_mfcc,
                             cfg.fmin, cfg.fmax)
    pitch = pitch_features(y, cfg.sr, frame_times(n, cfg.fps), cfg.f0_floor,
                           cfg.f0_ceiling, cfg.f0_step)
    onset = onset_features(y, cfg.sr, n, cfg.fps, cfg.onset_n_fft, cfg.onset_hop,
                           cfg.onset_n_mels)
    text = text_frames(words, n, cfg.fps, embedder, cfg.text_dim)
    return AudioFeatures(spec.log_mel, spec.mfcc, spec.energy, pitch.log_f0, pitch.voiced,
                         onset, text.embedding, text.mask, cfg.fps)


def features_from_file(audio: str | os.PathLike, transcript: str | os.PathLike | None = None,
                       config: FeatureConfig | None = None, channel: Channel = None,
                       embedder: Embedder | None = None) -> AudioFeatures:
    """Features of one channel of `audio` (default: the channel mix) plus optional words."""
    cfg = config or FeatureConfig()
    if channel == "all":
        raise AudioError("features are per channel; pass channel=i or 'mix', not 'all'")
    y, sr = load_audio(audio, sr=None, channel=channel)  # extract_features resamples
    words = read_words(transcript) if transcript is not None else None
    return extract_features(y, sr, words, cfg, embedder)


def _check_names(names: Sequence[str]) -> Sequence[str]:
    unknown = [n for n in names if n not in FEATURE_NAMES]
    if unknown:
        raise AudioError(f"unknown feature name(s) {unknown}; choose from {FEATURE_NAMES}")
    return names
