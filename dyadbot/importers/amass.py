"""AMASS .npz: SMPL-H (T,156) or SMPL-X (T,165) poses, trans, betas, mocap_framerate.

SMPL-H has 52 joints (global, 21 body, 30 hand) and no jaw or eyes: those stay zero.
AMASS worlds are z-up; the root is turned so that y is up (see `world`). AMASS has no face
expressions, so they are zeros (10 coefficients).
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import numpy as np

from dyadbot import smplx_layout as L
from dyadbot.errors import MotionFormatError
from dyadbot.importers import common as c
from dyadbot.importers import world
from dyadbot.motion import DyadMotion
from dyadbot.npz import read_npz

FPS_KEYS = ("mocap_framerate", "mocap_frame_rate")
_SMPLH_COLUMNS = L.pose_columns(L.SMPLH_TO_SMPLX)


def read(path: str | Path, fps: float | None = None) -> DyadMotion:
    """Read an AMASS sequence (SMPL-H or SMPL-X)."""
    return from_arrays(read_npz(path, MotionFormatError), Path(path), fps)


def smplh_to_smplx(poses: np.ndarray) -> np.ndarray:
    """(T,156) SMPL-H poses as (T,165) SMPL-X poses with jaw and eyes at zero."""
    out = np.zeros((poses.shape[0], L.POSE_DIM))
    out[:, _SMPLH_COLUMNS] = poses
    return out


def from_arrays(data: Mapping[str, np.ndarray], path: Path, fps: float | None = None) -> DyadMotion:
    """Build the motion from an already-read AMASS archive."""
    where = str(path)
    if "poses" not in data:
        hint = " (it holds only a body shape; pick a motion file beside it)" if "betas" in data else ""
        raise MotionFormatError(f"{where}: not an AMASS motion file: no 'poses'{hint}")
    raw = c.numbers(data["poses"], "poses", where)
    width = raw.shape[-1] if raw.ndim == 2 else None
    if width == L.SMPLH_POSE_DIM:
        poses = smplh_to_smplx(raw)
    elif width == L.POSE_DIM:
        poses = raw
    else:
        raise MotionFormatError(
            f"{where}: 'poses' has shape {raw.shape}; AMASS poses are (frames, {L.SMPLH_POSE_DIM}) "
            f"for SMPL-H or (frames, {L.POSE_DIM}) for SMPL-X"
        )
    T = poses.shape[0]
    if "trans" not in data:
        raise MotionFormatError(f"{where}: AMASS file has no 'trans'; re-export it with the root translation")
    trans = c.per_frame(data["trans"], "trans", where, 3, T)
    betas = c.shape_vector(data["betas"], "betas", where) if "betas" in data else np.zeros(10)
    key = c.first_present(data, FPS_KEYS)
    if key is None and fps is None:
        raise MotionFormatError(f"{where}: AMASS file has no {' or '.join(FPS_KEYS)}; give the frame rate (fps)")
    stored = None if key is None else c.frame_rate(data[key], key, where)
    poses, trans = world.reorient(poses, trans, world.Z_UP_TO_Y_UP)
    return DyadMotion.single(c.choose_fps(stored, fps, where), poses, np.zeros((T, 10)), trans, betas,
                             name=path.stem, source=f"amass:{path.name}")
