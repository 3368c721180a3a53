"""Turn a motion's world frame into dyadbot's: y up, the person facing +z.

Only the root (global orientation and translation) changes; joint rotations are relative to
their parents and need no change. Without a body model the pelvis offset from the model origin
is unknown, so translation is turned about the world origin: absolute placement may shift by
a constant, while the motion itself is exact.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from dyadbot import smplx_layout as L

# AMASS mocap worlds are z-up.
Z_UP_TO_Y_UP = Rotation.from_euler("x", -90.0, degrees=True)
# SHOW/TalkSHOW fits live in camera coordinates: y down, z away from the camera, so a person
# facing the camera has a global orientation near 180 degrees about x.
CAMERA_TO_Y_UP = Rotation.from_euler("x", 180.0, degrees=True)

_ROOT = L.pose_columns(L.GLOBAL)


def reorient(poses: np.ndarray, trans: np.ndarray, turn: Rotation) -> tuple[np.ndarray, np.ndarray]:
    """(T,165) poses and (T,3) translations with the world turned by `turn`."""
    out = np.array(poses, dtype=np.float64, copy=True)
    out[:, _ROOT] = (turn * Rotation.from_rotvec(out[:, _ROOT])).as_rotvec()
    return out, turn.apply(np.array(trans, dtype=np.float64, copy=True))
