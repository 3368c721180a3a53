"""BEAT2 .npz: SMPL-X poses (T,165), expressions (T,100), trans, betas, mocap_frame_rate.

BEAT2 is already in dyadbot's layout and world frame (y up), so nothing is reordered.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import numpy as np

from dyadbot import smplx_layout as L
from dyadbot.errors import MotionFormatError
from dyadbot.importers import common as c
from dyadbot.motion import DyadMotion
from dyadbot.npz import read_npz

KEYS = ("poses", "expressions", "trans", "betas", "mocap_frame_rate")


def read(path: str | Path, fps: float | None = None) -> DyadMotion:
    """Read a BEAT2 clip."""
    return from_arrays(read_npz(path, MotionFormatError), Path(path), fps)


def from_arrays(data: Mapping[str, np.ndarray], path: Path, fps: float | None = None) -> DyadMotion:
    """Build the motion from an already-read BEAT2 archive."""
    where = str(path)
    missing = [k for k in KEYS if k not in data]
    if missing:
        raise MotionFormatError(
            f"{where}: not a BEAT2 file (missing {', '.join(missing)}); BEAT2 clips hold {', '.join(KEYS)}"
        )
    poses = c.per_frame(data["poses"], "poses", where, L.POSE_DIM)
    T = poses.shape[0]
    expressions = c.numbers(data["expressions"], "expressions", where)
    if expressions.ndim != 2 or expressions.shape[0] != T or expressions.shape[1] not in L.EXPRESSION_SIZES:
        raise MotionFormatError(
            f"{where}: 'expressions' has shape {expressions.shape}; expected ({T}, E) with E in {L.EXPRESSION_SIZES}"
        )
    trans = c.per_frame(data["trans"], "trans", where, 3, T)
    betas = c.shape_vector(data["betas"], "betas", where)
    stored = c.frame_rate(data["mocap_frame_rate"], "mocap_frame_rate", where)
    return DyadMotion.single(c.choose_fps(stored, fps, where), poses, expressions, trans, betas,
                             name=path.stem, source=f"beat2:{path.name}")
