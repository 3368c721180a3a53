"""Left/right mirroring of SMPL-X motion (the reflection x -> -x of the person's own frame).

Reflecting a rotation R by M = diag(-1, 1, 1) gives M R M, whose axis-angle is (x, -y, -z)
of the original; the left_* and right_* joints trade places. Translation mirrors x. Mirroring
twice is the identity. Expressions are kept: FLAME coefficients cannot be mirrored without
the face model, and most of them are nearly symmetric.
"""

from __future__ import annotations

import numpy as np

from dyadbot import smplx_layout as L
from dyadbot.motion import DyadMotion


def _partner(name: str) -> str:
    for a, b in (("left_", "right_"), ("right_", "left_")):
        if name.startswith(a):
            return b + name[len(a):]
    return name


# Joint j of the mirrored pose comes from joint _SWAP[j] of the original.
_SWAP = np.array([L.joint_index(_partner(n)) for n in L.JOINT_NAMES])
_FLIP = np.array([1.0, -1.0, -1.0])


def mirror_poses(poses: np.ndarray) -> np.ndarray:
    """Mirror (…, 165) SMPL-X axis-angle poses left to right."""
    rotvecs = L.as_joint_rotvecs(np.asarray(poses, dtype=np.float64))
    return (rotvecs[..., _SWAP, :] * _FLIP).reshape(*rotvecs.shape[:-2], L.POSE_DIM)


def mirror_trans(trans: np.ndarray) -> np.ndarray:
    """Mirror (…, 3) root translations (x negated)."""
    return np.asarray(trans, dtype=np.float64) * np.array([-1.0, 1.0, 1.0])


def mirror_motion(motion: DyadMotion) -> DyadMotion:
    """The whole motion mirrored left to right (poses and translation)."""
    m = motion
    return DyadMotion(m.fps, mirror_poses(m.poses), m.expressions, mirror_trans(m.trans), m.betas,
                      m.speaking, m.names, m.source)
