"""Reachy Mini's head and body through Pollen Robotics' own kinematics (`reachy_mini`).

Targets, all relative to the robot's turning body so that each has a plain box limit
(robot.toml's `[[kinematics.targets]]`):

    head_x, head_y, head_z    m    the head's offset from its init pose, in the body's frame
                                   (x forward, y left, z up)
    head_roll, head_pitch,    rad  the head's orientation relative to the body, the vendor's
    head_yaw                       extrinsic x-y-z angles (R = Rz(yaw)·Ry(pitch)·Rx(roll));
                                   head_yaw is the head's yaw relative to the body (the
                                   vendor's safe limit for it is 65°)
    body_yaw                  rad  the body's turn on its base (vendor limit 160°)

Servos driven, in order: yaw_body, stewart_1 … stewart_6 (the MJCF's joint names).

The vendor's `AnalyticalKinematics` (Rust, analytical inverse, Newton forward) works in the
base's world frame; the head pose it takes is `Rz(body_yaw) · T(relative targets)`. Its
inverse is used with the body yaw given (no automatic body yaw), so nothing moves the body
behind robot.toml's limits. Its forward kinematics is iterative and path dependent: a fresh
solve far from its warm start can land on a flipped pose, so `forward` resets the warm start
to the init pose and follows the servo angles in steps of at most FK_STEP.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.spatial.transform import Rotation

from dyadbot.errors import KinematicsError
from dyadbot.kinematics.stage import KinematicsStage

FK_STEP = 0.05  # rad: largest servo step between two forward solves
FK_ITERATIONS = 8  # Newton iterations per solve: ~3e-5 rad on a 100 Hz path (the vendor's 3 lag ~7e-4)


class ReachyMiniHead(KinematicsStage):
    name = "reachy-mini-head"
    targets = ("head_x", "head_y", "head_z", "head_roll", "head_pitch", "head_yaw", "body_yaw")
    units = ("m", "m", "m", "rad", "rad", "rad", "rad")
    joints = ("yaw_body", "stewart_1", "stewart_2", "stewart_3", "stewart_4", "stewart_5", "stewart_6")

    def __init__(self) -> None:
        try:
            from reachy_mini.kinematics import AnalyticalKinematics
        except ModuleNotFoundError:
            raise  # the robot loader turns this into the install hint
        except Exception as e:  # noqa: BLE001 - e.g. PyGObject or GStreamer typelibs missing
            raise KinematicsError(
                f"[kinematics]: stage {self.name!r} cannot import reachy_mini.kinematics "
                f"({type(e).__name__}: {' '.join(str(e).split())}); install the system packages "
                "docs/reachy-mini.md lists (libcairo2-dev libgirepository1.0-dev gir1.2-gstreamer-1.0 "
                "gir1.2-gst-plugins-base-1.0), then `pip install 'dyadbot[reachy]'` again") from None
        self._kin = AnalyticalKinematics(automatic_body_yaw=False)
        self._home = np.eye(4)
        self._home[2, 3] = self._kin.head_z_offset  # the Rust solver's frame of the init pose
        self._home_joints = self._solve_row(np.eye(4), 0.0)

    # --- inverse ---------------------------------------------------------------------------
    def solve(self, x: np.ndarray) -> np.ndarray:
        x = np.atleast_2d(np.asarray(x, dtype=float))
        poses = world_poses(x)
        out = np.empty((len(x), len(self.joints)))
        for i, pose in enumerate(poses):
            out[i] = self._solve_row(pose, x[i, 6])
        return out

    def _solve_row(self, pose: np.ndarray, body_yaw: float) -> np.ndarray:
        if not np.isfinite(pose).all() or not math.isfinite(body_yaw):
            return np.full(len(self.joints), np.nan)
        return np.asarray(self._kin.ik(pose, body_yaw=float(body_yaw)), dtype=float)

    # --- forward ---------------------------------------------------------------------------
    def forward(self, q: np.ndarray) -> np.ndarray:
        q = np.atleast_2d(np.asarray(q, dtype=float))
        self._kin.kin.reset_forward_kinematics(self._home.tolist())
        prev = self._home_joints
        out = self._follow_rows(q, prev)
        self._path_end = q[-1].copy()
        return out

    def follow(self, q: np.ndarray) -> np.ndarray:
        """Forward kinematics of the next rows of the path this stage object last solved
        (`forward`, then `follow` any number of times), from the warm start where that path
        ended: a stream followed a row at a time (~0.6 ms a row here, where a fresh `forward`
        from rest costs ~8 ms). Give each stream a stage object of its own."""
        q = np.atleast_2d(np.asarray(q, dtype=float))
        prev = getattr(self, "_path_end", None)
        if prev is None:
            return self.forward(q)
        out = self._follow_rows(q, prev)
        self._path_end = q[-1].copy()
        return out

    def _follow_rows(self, q: np.ndarray, prev: np.ndarray) -> np.ndarray:
        poses = np.empty((len(q), 4, 4))
        for i, row in enumerate(q):
            steps = max(1, int(np.ceil(np.max(np.abs(row - prev)) / FK_STEP)))
            for s in range(1, steps + 1):
                pose = self._kin.fk(prev + (row - prev) * (s / steps), no_iterations=FK_ITERATIONS)
            poses[i], prev = pose, row
        return relative_targets(poses, q[:, 0])


def world_poses(x: np.ndarray) -> np.ndarray:
    """(N, 7) targets → (N, 4, 4) head poses in the base's frame, as the vendor takes them."""
    rel = np.zeros((len(x), 4, 4))
    rel[:, :3, :3] = Rotation.from_euler("xyz", x[:, 3:6]).as_matrix()
    rel[:, :3, 3] = x[:, 0:3]
    rel[:, 3, 3] = 1.0
    body = np.zeros_like(rel)
    body[:, :3, :3] = Rotation.from_euler("z", x[:, 6:7]).as_matrix()
    body[:, 3, 3] = 1.0
    return body @ rel


def relative_targets(poses: np.ndarray, body_yaw: np.ndarray) -> np.ndarray:
    """(N, 4, 4) head poses in the base's frame and the body yaw → (N, 7) targets."""
    unturn = Rotation.from_euler("z", -np.asarray(body_yaw, dtype=float).reshape(-1, 1))
    rot = unturn * Rotation.from_matrix(poses[:, :3, :3])
    out = np.empty((len(poses), 7))
    out[:, 0:3] = unturn.apply(poses[:, :3, 3])
    out[:, 3:6] = rot.as_euler("xyz")
    out[:, 6] = body_yaw
    return out
