"""Per-frame motion signals the metrics read: pose vectors, speeds, nod signal, arm elevation.

Every joint group comes from `dyadbot.smplx_layout` (by name or named tuple). numpy + scipy
only; the FGD extractor's training (`dyadbot.training.fgd`) reads the same `gesture_features`.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from dyadbot import smplx_layout as L
from dyadbot.modelformat.parts import part_features

# the gesture: upper body and both hands (what FGD and the raw-pose Fréchet distances see)
GESTURE_JOINTS = L.UPPER_BODY + L.HANDS
GESTURE_6D_DIM = 6 * len(GESTURE_JOINTS)
BODY_6D_DIM = 6 * len(L.UPPER_BODY)  # the first columns of gesture_features
# the arms, whose speed minima are Beat Consistency's motion beats
ARM_JOINTS = tuple(L.joint_index(f"{side}_{j}") for side in ("left", "right")
                   for j in ("shoulder", "elbow", "wrist"))
# head and neck share a nod (0.65 / 0.35 in the corpus); their pitch is the nod signal
NOD_JOINTS = (L.joint_index("neck"), L.joint_index("head"))
FACE_EXPR = 10  # expression coefficients compared by the face metrics (the models' n_expr)


def gesture_features(poses: np.ndarray) -> np.ndarray:
    """(T,165) → (T,258) float32 6D rotations (the rotation matrix's first two columns) of the
    upper body (first 78 values) then the hands: continuous, unlike axis-angles. The FGD
    extractor's input, and the "raw pose" of FD pose, Var and CCC body."""
    poses = np.asarray(poses)
    return np.concatenate([part_features(poses, None, "body", FACE_EXPR),
                           part_features(poses, None, "hands", FACE_EXPR)], axis=1)


def angular_velocity(poses: np.ndarray, joints: tuple[int, ...], fps: float) -> np.ndarray:
    """(T,165) → (T−1, 3·len(joints)): each joint's local rotation from frame t−1 to t as an
    axis-angle (R(t−1)ᵀR(t), in the joint's frame) times fps, rad/s. Unlike differences of
    axis-angles it does not jump where a rotation passes π (the axis flips there)."""
    poses = np.asarray(poses, dtype=np.float64)
    T, J = poses.shape[0], len(joints)
    if T < 2:
        return np.zeros((0, 3 * J))
    r = Rotation.from_rotvec(poses[:, L.pose_columns(joints)].reshape(-1, 3))
    r = r.as_matrix().reshape(T, J, 3, 3)
    rel = np.einsum("tjba,tjbc->tjac", r[:-1], r[1:]).reshape(-1, 3, 3)
    return Rotation.from_matrix(rel).as_rotvec().reshape(T - 1, 3 * J) * fps


def angular_speed(poses: np.ndarray, joints: tuple[int, ...], fps: float) -> np.ndarray:
    """(T,165) → (T,) mean over `joints` of each local rotation's angular speed (rad/s).

    The speed at frame t is the angle of R(t−1)ᵀR(t) times fps (frame 0 repeats frame 1)."""
    poses = np.asarray(poses, dtype=np.float64)
    T = poses.shape[0]
    if T < 2:
        return np.zeros(T)
    rv = poses[:, L.pose_columns(joints)].reshape(T, len(joints), 3)
    r = Rotation.from_rotvec(rv.reshape(-1, 3)).as_matrix().reshape(T, len(joints), 3, 3)
    rel = np.einsum("tjba,tjbc->tjac", r[:-1], r[1:])
    cos = np.clip((np.trace(rel, axis1=2, axis2=3) - 1) / 2, -1.0, 1.0)
    speed = np.arccos(cos).mean(axis=1) * fps
    return np.concatenate([speed[:1], speed])


def motion_energy(poses: np.ndarray, fps: float) -> np.ndarray:
    """(T,) mean angular speed of the upper body (head, neck, spine, arms), rad/s: the
    signal the speaker–listener time-lagged cross-correlation compares."""
    return angular_speed(poses, L.UPPER_BODY, fps)


def arm_speed(poses: np.ndarray, fps: float) -> np.ndarray:
    return angular_speed(poses, ARM_JOINTS, fps)


def nod_signal(poses: np.ndarray) -> np.ndarray:
    """(T,) head-down pitch: the x components (SMPL-X: +x tilts the face down) of the neck
    and head axis-angles, summed. Small-angle reading: exact for pure pitch."""
    poses = np.asarray(poses, dtype=np.float64)
    cols = L.pose_columns(NOD_JOINTS).reshape(len(NOD_JOINTS), 3)[:, 0]
    return poses[:, cols].sum(axis=1)


def face_vector(poses: np.ndarray, expressions: np.ndarray, n_expr: int = FACE_EXPR) -> np.ndarray:
    """(T, 3 + n_expr): the jaw axis-angle then the first n_expr expression coefficients
    (zeros where a motion has fewer)."""
    poses = np.asarray(poses, dtype=np.float64)
    expr = np.zeros((poses.shape[0], n_expr))
    e = np.asarray(expressions, dtype=np.float64)[:, :n_expr]
    expr[:, : e.shape[1]] = e
    return np.concatenate([poses[:, L.pose_columns(L.JAW)], expr], axis=1)


def _global_rotations(poses: np.ndarray, joint: int) -> np.ndarray:
    """(T,3,3) rotation of `joint`'s frame in the body frame (root first down the chain)."""
    chain = [joint]
    while L.PARENTS[chain[-1]] >= 0:
        chain.append(L.PARENTS[chain[-1]])
    T = poses.shape[0]
    out = np.broadcast_to(np.eye(3), (T, 3, 3)).copy()
    for j in reversed(chain):
        local = Rotation.from_rotvec(poses[:, L.pose_columns([j])]).as_matrix()
        out = out @ local
    return out


def arm_elevation(poses: np.ndarray) -> np.ndarray:
    """(T,) mean over both arms of the upper arm's angle from hanging straight down (rad).

    The upper arm is the shoulder → elbow bone of the canonical skeleton
    (`smplx_layout.CANONICAL_OFFSETS`) rotated by the shoulder's global rotation; 0 = arm
    hanging down, π/2 = arm horizontal (forward or sideways)."""
    poses = np.asarray(poses, dtype=np.float64)
    down = -L.UP
    angles = []
    for side in ("left", "right"):
        shoulder, elbow = L.joint_index(f"{side}_shoulder"), L.joint_index(f"{side}_elbow")
        bone = L.CANONICAL_OFFSETS[elbow] / np.linalg.norm(L.CANONICAL_OFFSETS[elbow])
        d = _global_rotations(poses, shoulder) @ bone
        angles.append(np.arccos(np.clip(d @ down, -1.0, 1.0)))
    return np.mean(angles, axis=0)
