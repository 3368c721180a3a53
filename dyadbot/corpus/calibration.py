"""Motion figures measured on the real BEAT2 clip, and the measurement that produced them.

Only figures carry over into the corpus rules, never the data. `measure_motion` computes
them from any (T, 165) pose array, so the same numbers can be read off the synthetic
corpus and compared with BEAT2 (docs/corpus.md lists both).

Measured on ../shared/data/beat2_scott/2_scott_0_1_1.npz (1906 frames at 30 fps, a
standing, lively speaker) with `measure_motion(poses, 30)`; see `BEAT2` below.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np
from scipy.signal import find_peaks
from scipy.spatial.transform import Rotation

from dyadbot import smplx_layout as L


@dataclass(frozen=True)
class MotionFigures:
    """Summary figures of one person's motion (angles in radians, speeds in m/s)."""

    shoulder_dev_p95: float  # angle of shoulder rotation away from its median, 95th pct
    elbow_dev_p95: float
    wrist_dev_p95: float
    head_pitch_std: float  # head orientation relative to the pelvis, std of pitch
    head_yaw_std: float
    head_roll_std: float
    head_pitch_peaks_per_s: float  # local maxima of head pitch with prominence > 3 degrees
    wrist_speed_p50: float  # canonical-skeleton wrist speed, both hands pooled
    wrist_speed_p99: float
    hands_moving_fraction: float  # frames with a wrist faster than 0.15 m/s (either hand)
    wrist_peaks_per_s: float  # wrist-speed peaks > 0.3 m/s, 0.3 s apart, per hand per s
    jaw_open_p95: float  # jaw rotation about x
    finger_curl: tuple[float, float, float]  # median curl (about z) of finger joints 1, 2, 3

    def to_dict(self) -> dict:
        return {k: (list(v) if isinstance(v, tuple) else v) for k, v in asdict(self).items()}


# Figures of BEAT2 2_scott_0_1_1 (measure_motion on the whole clip, numbers rounded).
BEAT2 = MotionFigures(
    shoulder_dev_p95=0.44, elbow_dev_p95=1.06, wrist_dev_p95=0.89,
    head_pitch_std=0.112, head_yaw_std=0.141, head_roll_std=0.151,
    head_pitch_peaks_per_s=0.68, wrist_speed_p50=0.44, wrist_speed_p99=2.0,
    hands_moving_fraction=0.95, wrist_peaks_per_s=1.62, jaw_open_p95=0.041,
    finger_curl=(0.377, 0.27, 0.061),
)
# Other BEAT2 figures the rules use: the rest posture is dyadbot.smplx_layout.REST_ROTVECS
# (per-joint medians of the same clip); FLAME expression component 1 (the "smile" cue)
# spans 0.56 between its 5th and 95th percentiles, so a full smile adds about 0.6.
SMILE_SPAN = 0.56


def global_rotations(poses: np.ndarray, upto: int = L.N_JOINTS) -> np.ndarray:
    """(T, 165) → global rotation matrices (T, upto, 3, 3) of the first `upto` joints."""
    T = poses.shape[0]
    local = Rotation.from_rotvec(np.array(poses, dtype=np.float64).reshape(-1, 3)).as_matrix()
    local = local.reshape(T, L.N_JOINTS, 3, 3)
    rot = np.empty((T, upto, 3, 3))
    for j in range(upto):  # a loop over joints (parents first), vectorised over frames
        p = L.PARENTS[j]
        rot[:, j] = local[:, j] if p < 0 else rot[:, p] @ local[:, j]
    return rot


def joint_positions(poses: np.ndarray) -> np.ndarray:
    """(T, 165) → body-frame joint positions (T, 22, 3) of the body joints, canonical skeleton."""
    rot = global_rotations(poses, 22)
    pos = np.empty((poses.shape[0], 22, 3))
    for j in range(22):
        p = L.PARENTS[j]
        pos[:, j] = L.CANONICAL_OFFSETS[j] if p < 0 else pos[:, p] + rot[:, p] @ L.CANONICAL_OFFSETS[j]
    return pos


def head_angles(poses: np.ndarray) -> np.ndarray:
    """(T, 3) pitch (down +), yaw (to the person's left +), roll of the head relative to the pelvis."""
    rot = global_rotations(poses, L.joint_index("head") + 1)
    rel = np.einsum("tji,tjk->tik", rot[:, 0], rot[:, L.joint_index("head")])
    fwd, up = rel[:, :, 2], rel[:, :, 1]
    pitch = -np.arcsin(np.clip(fwd[:, 1], -1, 1))
    yaw = np.arctan2(fwd[:, 0], fwd[:, 2])
    roll = np.arctan2(-up[:, 0], up[:, 1])
    return np.stack([pitch, yaw, roll], axis=1)


def _deviation(rv: np.ndarray) -> np.ndarray:
    r = Rotation.from_rotvec(rv)
    return (r * Rotation.from_rotvec(np.median(rv, axis=0)).inv()).magnitude()


def measure_motion(poses: np.ndarray, fps: float) -> MotionFigures:
    """The figures of `MotionFigures` for one person's (T, 165) poses."""
    poses = np.array(poses, dtype=np.float64)  # a writable copy (scipy needs one)
    T = poses.shape[0]
    rv = L.as_joint_rotvecs(poses)

    def dev95(*names: str) -> float:
        return float(np.mean([np.percentile(_deviation(rv[:, L.joint_index(n)]), 95) for n in names]))

    angles = head_angles(poses)
    peaks, _ = find_peaks(angles[:, 0], prominence=np.radians(3))
    pos = joint_positions(poses)
    speeds = np.stack([np.linalg.norm(np.diff(pos[:, L.joint_index(f"{s}_wrist")], axis=0), axis=1) * fps
                       for s in ("left", "right")])
    n_peaks = sum(find_peaks(v, height=0.3, distance=max(1, int(0.3 * fps)))[0].size for v in speeds)
    curl = []
    for level in range(3):
        zs = []
        for side, sign in (("left", -1.0), ("right", 1.0)):
            for finger in ("index", "middle", "pinky", "ring"):
                zs.append(sign * np.median(rv[:, L.joint_index(f"{side}_{finger}{level + 1}"), 2]))
        curl.append(round(float(np.mean(zs)), 3))
    seconds = T / fps
    return MotionFigures(
        shoulder_dev_p95=dev95("left_shoulder", "right_shoulder"),
        elbow_dev_p95=dev95("left_elbow", "right_elbow"),
        wrist_dev_p95=dev95("left_wrist", "right_wrist"),
        head_pitch_std=float(angles[:, 0].std()), head_yaw_std=float(angles[:, 1].std()),
        head_roll_std=float(angles[:, 2].std()),
        head_pitch_peaks_per_s=peaks.size / seconds,
        wrist_speed_p50=float(np.median(speeds)), wrist_speed_p99=float(np.percentile(speeds, 99)),
        hands_moving_fraction=float((speeds.max(axis=0) > 0.15).mean()),
        wrist_peaks_per_s=n_peaks / 2 / seconds,
        jaw_open_p95=float(np.percentile(rv[:, L.joint_index("jaw"), 0], 95)),
        finger_curl=tuple(curl),
    )
