"""Baseline rows: motion that is not generated from the held-out audio.

- **ground truth** — the held-out motion itself. Per-frame comparisons with itself are
  perfect by definition and are left out; its Fréchet distances compare the first half of
  every clip with the second half (the metric's floor for two samples of real motion),
  and its BC, Variation and TLCC are the reference values the rows should come close to.
- **ground truth shifted 3 s** — the held-out motion rolled 3 s later in time (both people):
  real motion whose timing no longer matches the audio (a timing control for every metric).
- **mean pose** — one constant pose (per joint the rotation mean, `scipy` `Rotation.mean`,
  over every frame of every person of `--train-data`) and the mean expression.
- **random training clip** — for each held-out clip a training clip drawn with a fixed seed,
  its frames taken from the start (wrapping around if it is shorter), person p for person p
  (for speaker-only data, the person who talks more in it).
  Its own speaking flags decide which of its frames are speaker or listener motion in the
  distribution metrics (FGD, FD, Var); the aligned metrics use the held-out flags.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from dyadbot import smplx_layout as L
from dyadbot.errors import InputError
from dyadbot.motion import DyadMotion

SHIFT_S = 3.0


@dataclass(frozen=True)
class TrainMotion:
    """The training corpus's motion (what the mean-pose and random-clip rows draw from)."""

    folder: Path
    motions: tuple[DyadMotion, ...]

    @classmethod
    def load(cls, folder: str | Path) -> TrainMotion:
        root = Path(folder)
        if not root.is_dir():
            raise InputError(f"--train-data {root}: no such folder; give the training corpus folder")
        files = sorted(p / "motion.npz" for p in root.iterdir()
                       if p.is_dir() and not p.name.startswith(".") and (p / "motion.npz").is_file())
        motions = []
        for f in files:
            m = DyadMotion.load(f)
            if m.n_people == 2:
                motions.append(m)
        if not motions:
            raise InputError(f"--train-data {root}: no clip folder with a two-person motion.npz; "
                             "give the folder written by `dyadbot corpus synth`")
        return cls(root, tuple(motions))


def mean_pose(train: TrainMotion) -> tuple[np.ndarray, np.ndarray]:
    """(165,) rotation-mean pose and (E,) mean expression over every training frame."""
    poses = np.concatenate([m.poses.reshape(-1, L.POSE_DIM) for m in train.motions])
    step = max(1, len(poses) // 50000)  # the mean of 50k frames is the mean
    poses = poses[::step]
    out = np.zeros(L.POSE_DIM)
    for j in range(L.N_JOINTS):
        cols = L.pose_columns([j])
        out[cols] = Rotation.from_rotvec(poses[:, cols]).mean().as_rotvec()
    E = min(m.expressions.shape[2] for m in train.motions)
    expr = np.concatenate([m.expressions[..., :E].reshape(-1, E) for m in train.motions]).mean(axis=0)
    return out, expr


def constant_motion(like: DyadMotion, pose: np.ndarray, expr: np.ndarray) -> DyadMotion:
    P, T = like.n_people, like.n_frames
    E = expr.shape[0]
    return DyadMotion(like.fps, np.broadcast_to(pose, (P, T, L.POSE_DIM)),
                      np.broadcast_to(expr, (P, T, E)), np.zeros((P, T, 3)), like.betas,
                      like.speaking, like.names, "mean pose")


def random_clip(like: DyadMotion, train: TrainMotion, rng: np.random.Generator) -> DyadMotion:
    """A training clip's first `like.n_frames` frames (wrapping around), same fps required."""
    m = train.motions[int(rng.integers(len(train.motions)))]
    if abs(m.fps - like.fps) > 1e-6:
        raise InputError(f"--train-data {train.folder}: motion at {m.fps:g} fps, the held-out "
                         f"clips are at {like.fps:g} fps")
    idx = np.arange(like.n_frames) % m.n_frames
    out = DyadMotion(m.fps, m.poses[:, idx], m.expressions[:, idx], m.trans[:, idx], m.betas,
                     m.speaking[:, idx], m.names, f"random training clip {m.source}")
    if like.n_people == 1:  # speaker-only data: the one who talks more in the drawn clip
        out = out.person(int(np.argmax(out.speaking.mean(axis=1))))
    return out


def shifted(like: DyadMotion, seconds: float = SHIFT_S) -> DyadMotion:
    """The motion rolled `seconds` later (the end wraps to the start); flags stay put."""
    k = int(round(seconds * like.fps)) % like.n_frames
    r = lambda a: np.roll(a, k, axis=1)  # noqa: E731
    return DyadMotion(like.fps, r(like.poses), r(like.expressions), r(like.trans), like.betas,
                      like.speaking, like.names, f"{like.source} shifted {seconds:g} s")
