"""Small valid motion files in the importers' formats (BEAT2 npz, SHOW pickle), made by the
tests. One seeded generator feeds them all, so the files are the same from run to run."""

from __future__ import annotations

import pickle
from pathlib import Path

import numpy as np

T = 6
RNG = np.random.default_rng(7)


def rand(*shape: int) -> np.ndarray:
    """Uniform noise in [-0.5, 0.5) of the given shape."""
    return RNG.uniform(-0.5, 0.5, size=shape)


def write_beat2(path: Path, **override) -> Path:
    data = dict(poses=rand(T, 165).astype(np.float32), expressions=rand(T, 100), trans=rand(T, 3),
                betas=rand(300).astype(np.float32), mocap_frame_rate=np.int32(30),
                model=np.array("smplx2020"), gender=np.array("neutral"))
    data.update(override)
    np.savez(path, **data)
    return path


def show_clip(**override) -> dict:
    clip = dict(global_orient=np.tile([np.pi, 0.0, 0.0], (T, 1)), body_pose_axis=rand(T, 21, 3),
                jaw_pose=rand(T, 3), leye_pose=rand(T, 3), reye_pose=rand(T, 3),
                expression=rand(T, 100), transl=rand(T, 3), betas=rand(300),
                left_hand_pose=rand(T, 12), right_hand_pose=rand(T, 12), batch_size=T,
                width=1280, height=720, pose_embedding=rand(T, 32))
    clip.update(override)
    return clip


def write_pickle(path: Path, obj: object) -> Path:
    path.write_bytes(pickle.dumps(obj))
    return path
