"""Small synthetic dyadic clips for tests and benchmarks (not a training corpus).

Two people alternate turns; each person's motion is their rest pose plus smooth random
oscillation of the body, hand and face joints (larger while speaking), and while speaking
their audio channel is a harmonic tone under a syllable envelope that also opens the jaw, so
a face regressor has a real audio → jaw relation to learn.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from dyadbot import smplx_layout as L
from dyadbot.audio import extract_features
from dyadbot.motion import DyadMotion
from dyadbot.smplx_layout import rest_pose
from dyadbot.training.sources import Clip

SR = 16000


def _smooth(rng: np.random.Generator, t: np.ndarray, n: int, amp: float,
            latent: int = 3) -> np.ndarray:
    """(T, n) smooth motion: `latent` random oscillators mixed into n columns by a fixed
    matrix (the same for every clip, like the synergies of real motion)."""
    mix = np.random.default_rng(n).normal(0, 1 / np.sqrt(latent), (latent, n))
    f = rng.uniform(0.3, 1.2, latent)
    ph = rng.uniform(0, 2 * np.pi, latent)
    return amp * np.sin(2 * np.pi * f[None] * t[:, None] + ph[None]) @ mix


def toy_motion(seconds: float = 8.0, seed: int = 0, fps: float = 30.0,
               n_expr: int = 10) -> tuple[DyadMotion, np.ndarray]:
    """A two-person DyadMotion and its (2, N) stereo audio at 16 kHz."""
    rng = np.random.default_rng(seed)
    n = int(round(seconds * fps))
    t = np.arange(n) / fps
    turn = rng.uniform(1.5, 2.5)
    speaker = (np.floor(t / turn).astype(int) + int(rng.integers(0, 2))) % 2
    speaking = np.stack([speaker == 0, speaker == 1])
    ts = np.arange(int(round(seconds * SR))) / SR
    audio = rng.normal(0, 1e-3, (2, ts.size))
    poses = np.tile(rest_pose(), (2, n, 1))
    expr = np.zeros((2, n, n_expr))
    for p in range(2):
        gain = np.where(speaking[p], 1.0, 0.3)[:, None]
        for joints, amp in ((L.UPPER_BODY, 0.25), (L.HANDS, 0.3)):
            cols = L.pose_columns(joints)
            poses[p][:, cols] += gain * _smooth(rng, t, cols.size, amp)
        syll = 2 * np.pi * rng.uniform(3.5, 5.0)
        talk_a = speaking[p][np.minimum((ts * fps).astype(int), n - 1)]
        env_a = np.clip(np.sin(syll * ts), 0, None) * talk_a
        f0 = rng.uniform(110, 220)
        audio[p] += 0.3 * env_a * sum(np.sin(2 * np.pi * k * f0 * ts) / k for k in (1, 2, 3))
        env_f = np.clip(np.sin(syll * t), 0, None) * speaking[p]
        poses[p, :, L.pose_columns(L.JAW)[0]] = 0.25 * env_f
        mouth = np.random.default_rng(7).normal(0, 0.5, n_expr)  # how speech moves the face
        mouth[0] = 1.0
        expr[p] = _smooth(rng, t, n_expr, 0.1) * gain + env_f[:, None] * mouth[None]
    motion = DyadMotion(fps, poses, expr, np.zeros((2, n, 3)), np.zeros((2, 10)), speaking,
                        (f"toy{seed % 3}a", f"toy{seed % 3}b"), f"toy clip {seed}")
    return motion, audio.astype(np.float32)


def toy_clips(n: int = 4, seconds: float = 8.0, seed: int = 0, audio: bool = True) -> list[Clip]:
    """`n` toy clips in memory, with per-person audio features when `audio`."""
    out = []
    for k in range(n):
        motion, wav = toy_motion(seconds, seed + k)
        feats = tuple(extract_features(wav[p], SR) for p in range(2)) if audio else None
        out.append(Clip(f"clip{k:03d}", motion, feats))
    return out


def write_toy_corpus(root: Path, n: int = 4, seconds: float = 8.0, seed: int = 0) -> Path:
    """A corpus folder laid out like the synthetic corpus (motion.npz, stereo audio.wav and
    words.json with no words)."""
    import json

    import soundfile as sf

    root = Path(root)
    for k in range(n):
        motion, wav = toy_motion(seconds, seed + k)
        d = root / f"clip{k:03d}"
        d.mkdir(parents=True, exist_ok=True)
        motion.save(d / "motion.npz")
        sf.write(d / "audio.wav", wav.T, SR)
        (d / "words.json").write_text(json.dumps({"names": list(motion.names), "words": [[], []]}))
    return root
