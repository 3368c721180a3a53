"""One person's converted recording: the material clips are cut from.

Every dataset reader produces `PersonTrack`s (SMPL-X poses at 30 fps, a per-frame validity
mask, 16 kHz audio as 16-bit samples, timed words and voice-activity runs); `assemble` cuts
clips from one or two of them. Seamless keeps half pairs on disk in this form until the
partner turns up (`save` / `load`, both without pickles).
"""

from __future__ import annotations

import json
import zipfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from dyadbot import smplx_layout as L
from dyadbot.array_headers import read_npy_header
from dyadbot.audio import Word
from dyadbot.data.errors import CorruptInput
from dyadbot.data.spec import FPS, SR
from dyadbot.npz import read_npz, write_npz


def samples_for(frames: int) -> int:
    """Audio samples (16 kHz) that cover `frames` motion frames (30 fps)."""
    return int(round(frames * SR / FPS))


def to_pcm16(audio: np.ndarray) -> np.ndarray:
    """Float samples in [-1, 1] as 16-bit integers (quantised once, so every later step is exact)."""
    return np.round(np.clip(np.asarray(audio, np.float64), -1.0, 1.0) * 32767.0).astype(np.int16)


def fit_length(audio: np.ndarray, n: int) -> np.ndarray:
    """`audio` cut or zero-padded to `n` samples."""
    return audio[:n] if audio.shape[0] >= n else np.pad(audio, (0, n - audio.shape[0]))


@dataclass(frozen=True, eq=False)
class PersonTrack:
    """One person: everything a clip needs, on the clip grid (30 fps, 16 kHz)."""

    name: str
    poses: np.ndarray  # (T, 165) axis-angle in dyadbot.smplx_layout order
    expressions: np.ndarray  # (T, E)
    betas: np.ndarray  # (B,)
    valid: np.ndarray  # (T,) bool: frames usable after gap bridging
    audio: np.ndarray  # (samples_for(T),) int16
    words: tuple[Word, ...] = ()
    voice: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))  # (K, 2) seconds of voice
    figures: dict = field(default_factory=dict)  # per-person counts for the ledger (bridged frames, ...)
    tags: dict = field(default_factory=dict)  # facts for clip.json (e.g. Seamless label and split)

    def __post_init__(self) -> None:
        T = self.poses.shape[0]
        if self.poses.shape != (T, L.POSE_DIM) or self.valid.shape != (T,):
            raise CorruptInput(f"{self.name}: poses {self.poses.shape} and validity {self.valid.shape} "
                               f"do not fit (T, {L.POSE_DIM}) and (T,)")
        if self.audio.shape != (samples_for(T),) or self.audio.dtype != np.int16:
            raise CorruptInput(f"{self.name}: audio has {self.audio.shape} {self.audio.dtype} samples; "
                               f"expected ({samples_for(T)},) int16")

    @property
    def n_frames(self) -> int:
        return self.poses.shape[0]

    @property
    def seconds(self) -> float:
        return self.n_frames / FPS

    def trimmed(self, frames: int) -> PersonTrack:
        """The first `frames` frames (and their audio, words and voice)."""
        end = frames / FPS
        return PersonTrack(self.name, self.poses[:frames], self.expressions[:frames], self.betas,
                           self.valid[:frames], self.audio[:samples_for(frames)],
                           tuple(w for w in self.words if w.start < end),
                           self.voice[self.voice[:, 0] < end] if len(self.voice) else self.voice,
                           self.figures, self.tags)


def save(track: PersonTrack, path: Path) -> None:
    """Write a track as a plain .npz (atomically; no pickles)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    write_npz(path, {
        "name": np.array(track.name), "poses": track.poses.astype(np.float32),
        "expressions": track.expressions.astype(np.float32), "betas": track.betas.astype(np.float32),
        "valid": track.valid.astype(bool), "audio": track.audio,
        "word_text": np.array([w.text for w in track.words], dtype=str),
        "word_times": np.array([[w.start, w.end] for w in track.words], dtype=np.float64).reshape(-1, 2),
        "voice": np.asarray(track.voice, np.float64).reshape(-1, 2),
        "figures": np.array(json.dumps(track.figures, sort_keys=True)),
        "tags": np.array(json.dumps(track.tags, sort_keys=True)),
    })


def saved_frames(path: Path) -> int:
    """The frame count of a saved track, from one npy header (nothing else is read)."""
    try:
        with zipfile.ZipFile(path) as zf, zf.open("valid.npy") as f:
            shape, _ = read_npy_header(f, str(path), CorruptInput)
    except (OSError, KeyError, zipfile.BadZipFile) as e:
        raise CorruptInput(f"{path}: not a pending person file ({type(e).__name__}); delete it") from None
    return int(shape[0]) if shape else 0


def load(path: Path) -> PersonTrack:
    """Read a track written by `save`."""
    z = read_npz(path, CorruptInput)
    try:
        words = tuple(Word(str(t), float(a), float(b))
                      for t, (a, b) in zip(z["word_text"].tolist(), z["word_times"], strict=True))
        return PersonTrack(str(z["name"]), z["poses"].astype(np.float64), z["expressions"].astype(np.float64),
                           z["betas"].astype(np.float64), z["valid"].astype(bool), z["audio"], words,
                           z["voice"], json.loads(str(z["figures"])), json.loads(str(z["tags"])))
    except (KeyError, ValueError, TypeError) as e:
        raise CorruptInput(f"{path}: not a pending person file ({type(e).__name__}: {e}); delete it") from None
