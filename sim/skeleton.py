"""Stick-figure joint positions of SMPL-X motion, without a body model.

Forward kinematics over the canonical skeleton (`dyadbot.smplx_layout.CANONICAL_OFFSETS`,
`PARENTS`), vectorised over frames with scipy's Rotation. People are placed like the
robots: person 0 at x = -PEOPLE_SPACING/2 facing +x, person 1 at +PEOPLE_SPACING/2 facing
-x, both standing on z = 0 (MuJoCo world: z up). Each person's heading at the first frame
is removed, so whatever way a dataset's subject faced, the two face each other.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from dyadbot import smplx_layout as L
from dyadbot.motion import DyadMotion

PEOPLE_SPACING = 1.1  # m between the two pelvises

# SMPL-X body frame (x left, y up, z forward) → world of a person facing +x (x fwd, y left, z up)
_BODY_TO_WORLD = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])


def forward_kinematics(poses: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(T, 165) axis-angles → joint positions (T, 55, 3) and global rotations (T, 55, 3, 3).

    Body frame, the root joint at its canonical offset (pelvis height above the feet).
    """
    T = poses.shape[0]
    rotvecs = np.array(L.as_joint_rotvecs(poses), dtype=np.float64).reshape(-1, 3)  # writable copy
    local = Rotation.from_rotvec(rotvecs).as_matrix()
    local = local.reshape(T, L.N_JOINTS, 3, 3)
    rot = np.empty_like(local)
    pos = np.empty((T, L.N_JOINTS, 3))
    for j, p in enumerate(L.PARENTS):  # parents always come before their children
        if p < 0:
            rot[:, j] = local[:, j]
            pos[:, j] = L.CANONICAL_OFFSETS[j]
        else:
            rot[:, j] = rot[:, p] @ local[:, j]
            pos[:, j] = pos[:, p] + rot[:, p] @ L.CANONICAL_OFFSETS[j]
    return pos, rot


def _heading_removal(root_rot: np.ndarray) -> np.ndarray:
    """Rotation about the body's up axis (y) that turns the first frame's facing to +z."""
    f = root_rot[:, 2]
    yaw = np.arctan2(f[0], f[2])
    return Rotation.from_rotvec([0.0, -yaw, 0.0]).as_matrix()


def seat_transform(seat: int) -> tuple[np.ndarray, np.ndarray]:
    """(R, t) taking a seated person's body-frame points to the MuJoCo world."""
    yaw = 0.0 if seat == 0 else np.pi
    rz = Rotation.from_rotvec([0.0, 0.0, yaw]).as_matrix()
    x = -PEOPLE_SPACING / 2 if seat == 0 else PEOPLE_SPACING / 2
    return rz @ _BODY_TO_WORLD, np.array([x, 0.0, 0.0])


def world_joints(motion: DyadMotion) -> tuple[np.ndarray, np.ndarray]:
    """Joint positions (P, T, 55, 3) and rotations (P, T, 55, 3, 3) in the people scene."""
    P, T = motion.n_people, motion.n_frames
    pos = np.empty((P, T, L.N_JOINTS, 3))
    rot = np.empty((P, T, L.N_JOINTS, 3, 3))
    for p in range(P):
        jp, jr = forward_kinematics(motion.poses[p])
        heading = _heading_removal(jr[0, 0])
        jp = jp + (motion.trans[p] - motion.trans[p, 0])[:, None, :]
        R, t = seat_transform(p if P == 2 else 0)
        A = R @ heading
        pos[p] = jp @ A.T + t
        rot[p] = A @ jr
    return pos, rot


# Bones drawn as capsules: (child joint index, radius in metres). Eyes and jaw are left out;
# the head is drawn as a sphere.
_FINGER_JOINTS = set(L.HANDS)
BONES: tuple[tuple[int, float], ...] = tuple(
    (j, 0.006 if j in _FINGER_JOINTS else 0.022)
    for j in range(1, L.N_JOINTS)
    if j not in L.EYES and j not in L.JAW
)
HEAD = L.joint_index("head")
HEAD_CENTRE = np.array([0.0, 0.09, 0.02])  # head sphere centre in the head joint's frame
HEAD_RADIUS = 0.095

# Colours of the people (RGB in 0..1): person 0 orange, person 1 blue; a listener is drawn
# paler than a speaker (the video and the web viewer draw them alike).
PERSON_RGB = (np.array([0.93, 0.55, 0.25]), np.array([0.30, 0.58, 0.90]))


def person_rgb(person: int, n_people: int, speaking: bool) -> np.ndarray:
    """The colour person `person` of `n_people` is drawn in: full while speaking, paler
    while listening. One person alone gets person 0's colour."""
    rgb = PERSON_RGB[person if n_people == 2 else 0].copy()
    return rgb if speaking else 0.55 * rgb + 0.25
