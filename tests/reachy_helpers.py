"""What the Reachy Mini tests share: the skip when the `reachy` extra is absent, the robot,
and trajectories built from its kinematics stage."""

from __future__ import annotations

import importlib.util
import sys

import numpy as np
import pytest

EXTRA_MISSING = ("reachy-mini needs `pip install 'dyadbot[reachy]'` (Python >= 3.11 and the system "
                 "packages in docs/reachy-mini.md); the extra is not installed, so this is skipped")
HAVE_REACHY = sys.version_info >= (3, 11) and importlib.util.find_spec("reachy_mini") is not None

needs_reachy = pytest.mark.skipif(not HAVE_REACHY, reason=EXTRA_MISSING)


def reachy():
    from dyadbot.robot import load_robot

    return load_robot("reachy-mini")


def targets_array(robot, **values) -> np.ndarray:
    """One target vector: the stage's rest with the named targets replaced."""
    x = robot.kinematics.array("rest")
    for name, v in values.items():
        x[robot.kinematics.target_names.index(name)] = v
    return x


def joints_from_targets(robot, x: np.ndarray) -> np.ndarray:
    """(N, J) servo angles in robot.toml order for (N, K) allowed targets; antennas at rest."""
    kin = robot.kinematics
    q = np.tile([j.rest for j in robot.joints], (len(x), 1))
    cols = [robot.joint_names.index(n) for n in kin.joint_names]
    q[:, cols] = kin.workspace.project(x).joints
    return q


def nodding_trajectory(robot, seconds: float = 2.0, fps: float = 100.0):
    """A smooth head motion well inside every limit: nod, turn, tilt, a lean; antennas sway."""
    from dyadbot.trajectory import RobotTrack, Trajectory

    t = np.arange(int(seconds * fps)) / fps
    x = np.tile(robot.kinematics.array("rest"), (len(t), 1))
    names = robot.kinematics.target_names
    wave = np.sin(2 * np.pi * 0.5 * t) * np.minimum(1.0, t)  # eases in from rest
    for name, amp in (("head_pitch", 0.25), ("head_yaw", 0.5), ("head_roll", 0.15),
                      ("head_x", 0.008), ("head_z", -0.006), ("body_yaw", 0.3)):
        x[:, names.index(name)] += amp * wave
    q = joints_from_targets(robot, x)
    for name, sign in (("right_antenna", 1), ("left_antenna", -1)):
        q[:, robot.joint_names.index(name)] += sign * 0.3 * wave
    return Trajectory(fps, (RobotTrack(robot.name, robot.joint_names, q),)), x
