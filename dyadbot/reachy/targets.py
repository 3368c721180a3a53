"""dyadbot's Reachy Mini targets ↔ what the daemon takes and reports.

dyadbot holds a Reachy Mini as robot.toml's servo angles; its kinematics stage
(`reachy-mini-head`) turns the head and body servos into seven task-space targets relative
to the turning body (head x/y/z, roll/pitch/yaw, body yaw) and back. The daemon takes the
head as a 4×4 pose in the base's frame (identity = the init pose; the stage's
`world_poses`), the body yaw, and the antennas as [right, left] with the SDK's sign, which is
minus the MJCF's (docs/reachy-mini.md).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from dyadbot.kinematics.reachy_mini import ReachyMiniHead, relative_targets, world_poses
from dyadbot.reachy.daemon_client import DaemonState
from dyadbot.reachy.errors import DaemonError
from dyadbot.robot import RobotDescription

ANTENNAS = ("right_antenna", "left_antenna")  # the daemon's order


@dataclass(frozen=True)
class ReachyLayout:
    """Where a Reachy Mini's stage joints and antennas sit in robot.toml's joint order."""

    robot: RobotDescription
    driven: tuple[int, ...]  # columns of the stage's joints (yaw_body, stewart_1..6)
    antennas: tuple[int, ...]  # columns of right_antenna, left_antenna

    @classmethod
    def of(cls, robot: RobotDescription, key: str) -> ReachyLayout:
        """The layout of `robot`; one line when it is not a robot a daemon can drive."""
        kin = robot.kinematics
        names = robot.joint_names
        if kin is None or kin.stage_name != ReachyMiniHead.name or any(a not in names for a in ANTENNAS):
            raise DaemonError(f"{key} is not a Reachy Mini (a robot whose [kinematics] stage is "
                              f"{ReachyMiniHead.name!r}, with joints {', '.join(ANTENNAS)}); only a Reachy Mini "
                              "is driven through a daemon — give this robot a serial port instead")
        extra = sorted(set(names) - set(kin.joint_names) - set(ANTENNAS))
        if extra:
            raise DaemonError(f"{key} has joints the daemon cannot drive ({', '.join(extra)}); a robot driven "
                              "through a daemon has only the stage's joints and the two antennas")
        return cls(robot, tuple(names.index(n) for n in kin.joint_names),
                   tuple(names.index(n) for n in ANTENNAS))

    @property
    def rest(self) -> tuple[np.ndarray, np.ndarray]:
        """(targets, antennas) at rest: the stage's target rests and the antennas' rests."""
        return self.robot.kinematics.array("rest"), np.array([self.robot.joints[i].rest for i in self.antennas])

    def antenna_limits(self) -> dict[str, np.ndarray]:
        js = [self.robot.joints[i] for i in self.antennas]
        return {"lower": np.array([j.lower for j in js]), "upper": np.array([j.upper for j in js]),
                "vmax": np.array([j.max_velocity for j in js]), "amax": np.array([j.max_acceleration for j in js])}

    def split(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(N, J) servo angles in robot.toml order → (N, 7) targets (forward kinematics, the
        rows read as one path) and (N, 2) antennas."""
        q = np.atleast_2d(np.asarray(q, dtype=float))
        return self.robot.kinematics.stage.forward(q[:, list(self.driven)]), q[:, list(self.antennas)]

    def joints(self, head_joints: np.ndarray, antennas: np.ndarray) -> np.ndarray:
        """The stage's joints (7,) and antennas (2,) → one row of robot.toml's servo angles."""
        row = np.zeros(len(self.robot.joints))
        row[list(self.driven)] = head_joints
        row[list(self.antennas)] = antennas
        return row


def daemon_target(x: np.ndarray, antennas: np.ndarray) -> dict:
    """A `set_full_target` message for targets `x` (7,) and antennas (2,), MJCF sign."""
    head = world_poses(np.asarray(x, dtype=float)[None])[0]
    return {"type": "set_full_target", "head": [float(v) for v in head.reshape(16)],
            "antennas": [float(-a) for a in antennas], "body_yaw": float(x[6])}


def head_pose(x: np.ndarray) -> np.ndarray:
    """Targets (7,) → the daemon's 4×4 head pose."""
    return world_poses(np.asarray(x, dtype=float)[None])[0]


def from_state(state: DaemonState) -> tuple[np.ndarray, np.ndarray]:
    """The daemon's state → dyadbot's targets (7,) and antennas (2,), MJCF sign."""
    x = relative_targets(state.head_pose[None], np.array([state.body_yaw]))[0]
    return x, -np.asarray(state.antennas, dtype=float)
