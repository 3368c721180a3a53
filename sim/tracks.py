"""Pair a trajectory's tracks with robot descriptions, columns in robot.toml joint order, and
sample them at any time (`interpolate`)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from dyadbot.errors import TrajectoryFormatError
from dyadbot.robot import RobotDescription
from dyadbot.robot_choice import robots_for
from dyadbot.trajectory import Trajectory
from sim.scene import MAX_SEATS


@dataclass(frozen=True, eq=False)
class MatchedTrack:
    """One seat's robot and its commanded positions, (N, J) in robot.toml joint order."""

    robot: RobotDescription
    positions: np.ndarray


def match_tracks(traj: Trajectory, robots: list[RobotDescription] | None = None) -> list[MatchedTrack]:
    """Robot descriptions for the tracks and their columns: `robots` in seat order, or by
    default the installed robot of each track's name (`dyadbot.robot_choice.robots_for`).

    A track whose joint names are not exactly its robot's joints raises
    `TrajectoryFormatError` with one line naming the missing and unexpected joints.
    """
    if len(traj.tracks) > MAX_SEATS:
        raise TrajectoryFormatError(
            f"trajectory has {len(traj.tracks)} robot tracks; the simulation seats at most {MAX_SEATS}"
        )
    if robots is None:
        robots = robots_for(traj)
    robots = list(robots)
    if len(robots) != len(traj.tracks):
        raise TrajectoryFormatError(
            f"trajectory has {len(traj.tracks)} robot track(s) but {len(robots)} robot(s) were given; "
            "give one robot per track, in seat order"
        )
    out = []
    for i, (tr, robot) in enumerate(zip(traj.tracks, robots, strict=True)):
        want, have = robot.joint_names, tr.joints
        missing = [j for j in want if j not in have]
        extra = [j for j in have if j not in want]
        if missing or extra:
            parts = ([f"missing {', '.join(missing)}"] if missing else []) + (
                [f"unexpected {', '.join(extra)}"] if extra else [])
            where = robot.path or robot.name
            raise TrajectoryFormatError(
                f"trajectory track {i} ({tr.robot}): joint names do not match {where} "
                f"({'; '.join(parts)}); retarget the motion for robot {robot.name!r}"
            )
        cols = [have.index(j) for j in want]
        out.append(MatchedTrack(robot, np.ascontiguousarray(tr.positions[:, cols])))
    return out


def interpolate(times: np.ndarray, q: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Linear interpolation of every column of q (N, J) at times t (held at the ends).

    The video (`sim.render`) and the web viewer (`dyadbot.view`) pose the robots with it."""
    idx = np.clip(np.searchsorted(times, t, side="right") - 1, 0, len(times) - 2)
    span = times[idx + 1] - times[idx]
    w = np.clip((t - times[idx]) / span, 0.0, 1.0)[:, None]
    return q[idx] * (1 - w) + q[idx + 1] * w
