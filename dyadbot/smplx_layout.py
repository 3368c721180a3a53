"""The SMPL-X joint layout: the single source of truth for joint names, parents and slices.

Never write joint index lists anywhere else: use `joint_index`, the named index tuples or
`pose_columns` from this module.

Coordinate convention of SMPL-X (and of every rotation dyadbot reads from motion files):
y is up, +z is the direction the person faces, +x is the person's own left. In the zero pose
(all axis-angles zero) the body stands in a T-pose with the arms straight out to the sides;
each joint's local rotation is expressed in its parent's frame, and in the zero pose every
joint frame is aligned with the body frame.
"""

from __future__ import annotations

import numpy as np

from dyadbot.errors import InputError

_FINGERS = ("index", "middle", "pinky", "ring", "thumb")


def _hand(side: str) -> list[str]:
    return [f"{side}_{finger}{k}" for finger in _FINGERS for k in (1, 2, 3)]


JOINT_NAMES: tuple[str, ...] = (
    "pelvis", "left_hip", "right_hip", "spine1", "left_knee", "right_knee", "spine2",
    "left_ankle", "right_ankle", "spine3", "left_foot", "right_foot", "neck",
    "left_collar", "right_collar", "head", "left_shoulder", "right_shoulder",
    "left_elbow", "right_elbow", "left_wrist", "right_wrist",
    "jaw", "left_eye", "right_eye",
    *_hand("left"), *_hand("right"),
)  # fmt: skip

N_JOINTS = 55
POSE_DIM = 3 * N_JOINTS  # 165 axis-angle values per frame
EXPRESSION_SIZES = (10, 50, 100)

_INDEX = {name: i for i, name in enumerate(JOINT_NAMES)}


def joint_index(name: str) -> int:
    """Index of a joint by name, with an error that lists the valid names."""
    try:
        return _INDEX[name]
    except KeyError:
        raise InputError(
            f"unknown SMPL-X joint {name!r}; valid names are: {', '.join(JOINT_NAMES)}"
        ) from None


def _finger_parents(wrist: int, first: int) -> list[int]:
    parents = []
    for f in range(5):
        base = first + 3 * f
        parents += [wrist, base, base + 1]
    return parents


PARENTS: tuple[int, ...] = (
    -1, 0, 0, 0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 9, 9, 12, 13, 14, 16, 17, 18, 19,
    15, 15, 15,
    *_finger_parents(20, 25), *_finger_parents(21, 40),
)  # fmt: skip

# Named joint groups (indices into JOINT_NAMES).
GLOBAL = (0,)
BODY = tuple(range(1, 22))
LOWER_BODY = tuple(joint_index(n) for n in (
    "left_hip", "right_hip", "left_knee", "right_knee",
    "left_ankle", "right_ankle", "left_foot", "right_foot"))  # fmt: skip
UPPER_BODY = tuple(i for i in BODY if i not in LOWER_BODY)
JAW = (22,)
EYES = (23, 24)
FACE = JAW + EYES
LEFT_HAND = tuple(range(25, 40))
RIGHT_HAND = tuple(range(40, 55))
HANDS = LEFT_HAND + RIGHT_HAND

# SMPL-H (AMASS) has 52 joints: the 22 of the body followed by both hands, no jaw or eyes.
SMPLH_TO_SMPLX: tuple[int, ...] = GLOBAL + BODY + HANDS
SMPLH_POSE_DIM = 3 * len(SMPLH_TO_SMPLX)  # 156

# Body-frame directions (see the module docstring).
UP = np.array([0.0, 1.0, 0.0])
FORWARD = np.array([0.0, 0.0, 1.0])
LEFT = np.array([1.0, 0.0, 0.0])

# Expression cues: named directions in the expression space (FLAME-style coefficients), so
# that "smile" means the same thing to retargeting rules, the corpus and the tests.
# These follow the usual reading of the first FLAME components; they are approximate.
EXPRESSION_CUES: dict[str, dict[int, float]] = {
    "smile": {1: 1.0},
    "mouth_open": {0: 1.0},
    "brow_raise": {2: 1.0},
}


def pose_columns(joints: tuple[int, ...] | list[int]) -> np.ndarray:
    """Columns of a (…,165) pose vector that hold the given joints' axis-angles."""
    idx = np.asarray(joints, dtype=int)
    return (3 * idx[:, None] + np.arange(3)[None, :]).reshape(-1)


def as_joint_rotvecs(poses: np.ndarray) -> np.ndarray:
    """View a (…,165) pose array as (…,55,3) axis-angles."""
    return poses.reshape(*poses.shape[:-1], N_JOINTS, 3)


def chain_between(ancestor: str, joint: str) -> tuple[int, ...]:
    """Joints from just below `ancestor` down to `joint` (inclusive), root-first."""
    a, j = joint_index(ancestor), joint_index(joint)
    chain = []
    while j != a:
        if j < 0:
            raise InputError(f"SMPL-X joint {joint!r} is not below {ancestor!r}")
        chain.append(j)
        j = PARENTS[j]
    return tuple(reversed(chain))


# A canonical skeleton for drawing stick figures without a body model: each joint's offset
# from its parent in the zero pose, in metres (body frame). Hand-authored approximations of an
# average adult, not a fitted SMPL-X skeleton; only used for visualisation.
def _canonical_offsets() -> np.ndarray:
    o = {
        "pelvis": (0, 0.95, 0), "left_hip": (0.06, -0.09, 0), "right_hip": (-0.06, -0.09, 0),
        "spine1": (0, 0.11, -0.02), "left_knee": (0.04, -0.38, 0), "right_knee": (-0.04, -0.38, 0),
        "spine2": (0, 0.13, 0), "left_ankle": (-0.01, -0.40, -0.04),
        "right_ankle": (0.01, -0.40, -0.04), "spine3": (0, 0.05, 0.02),
        "left_foot": (0.02, -0.06, 0.12), "right_foot": (-0.02, -0.06, 0.12),
        "neck": (0, 0.21, -0.03), "left_collar": (0.07, 0.12, 0), "right_collar": (-0.07, 0.12, 0),
        "head": (0, 0.09, 0.05), "left_shoulder": (0.11, 0.03, -0.01),
        "right_shoulder": (-0.11, 0.03, -0.01), "left_elbow": (0.26, 0, 0),
        "right_elbow": (-0.26, 0, 0), "left_wrist": (0.25, 0, 0), "right_wrist": (-0.25, 0, 0),
        "jaw": (0, -0.03, 0.03), "left_eye": (0.03, 0.04, 0.08), "right_eye": (-0.03, 0.04, 0.08),
    }
    finger_first = {"index": (0.09, 0, 0.03), "middle": (0.095, 0, 0.01), "pinky": (0.075, 0, -0.035),
                    "ring": (0.09, 0, -0.012), "thumb": (0.025, -0.015, 0.03)}
    for side, sx in (("left", 1.0), ("right", -1.0)):
        for finger, first in finger_first.items():
            o[f"{side}_{finger}1"] = (sx * first[0], first[1], first[2])
            step = (0.03, 0, 0.02) if finger == "thumb" else (0.03, 0, 0)
            o[f"{side}_{finger}2"] = (sx * step[0], step[1], step[2])
            o[f"{side}_{finger}3"] = (sx * step[0] * 0.8, step[1], step[2] * 0.8)
    out = np.array([o[n] for n in JOINT_NAMES], dtype=float)
    out.setflags(write=False)
    return out


CANONICAL_OFFSETS = _canonical_offsets()

# The rest posture: median axis-angles of the real BEAT2 talker in ../shared/data
# (2_scott_0_1_1, numpy.median over all frames); only these figures carry over, not the data.
REST_ROTVECS = {
    "pelvis": (-0.301, 0.0, 0.0),
    "spine1": (0.255, 0.047, 0.002), "spine2": (0.108, -0.053, -0.005),
    "spine3": (0.098, -0.017, 0.054), "neck": (0.158, -0.068, 0.013),
    "head": (-0.044, -0.078, 0.074), "left_collar": (0.051, -0.177, -0.253),
    "left_shoulder": (0.025, -0.267, -0.912), "left_elbow": (0.275, -0.675, 0.117),
    "right_collar": (0.051, 0.177, 0.253), "right_shoulder": (0.072, 0.239, 0.919),
    "right_elbow": (-0.072, 1.159, -0.336),
}


def rest_pose() -> np.ndarray:
    """One (165,) pose: seated, arms down, elbows bent, looking ahead at the partner."""
    pose = np.zeros(POSE_DIM)
    for name, rv in REST_ROTVECS.items():
        pose[pose_columns([joint_index(name)])] = rv
    return pose


assert len(JOINT_NAMES) == N_JOINTS and len(PARENTS) == N_JOINTS
