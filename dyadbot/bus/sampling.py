"""From a Trajectory to per-tick targets for one robot (joint order of its robot.toml)."""

from __future__ import annotations

import numpy as np

from dyadbot.bus.errors import TrajectoryMismatchError
from dyadbot.robot import RobotDescription
from dyadbot.trajectory import Trajectory


def track_positions(traj: Trajectory, robot: RobotDescription, seat: int | None = None) -> np.ndarray:
    """The robot's track (the one at `seat`, else the one of its name) as (frames, joints) in
    robot.toml order; refuses another robot's track."""
    if robot.name not in traj.robots or (seat is not None and traj.robots[seat] != robot.name):
        raise TrajectoryMismatchError(
            f"the trajectory has no track for robot {robot.name!r} (it has {', '.join(traj.robots)}); "
            f"retarget the motion for {robot.name} or choose the matching --port names"
        )
    track = traj.tracks[seat] if seat is not None else traj.track(robot.name)
    want, have = set(robot.joint_names), set(track.joints)
    if want != have:
        missing, extra = sorted(want - have), sorted(have - want)
        detail = "; ".join(p for p in (f"missing {', '.join(missing)}" if missing else "",
                                       f"unknown {', '.join(extra)}" if extra else "") if p)
        raise TrajectoryMismatchError(
            f"the trajectory's {robot.name!r} track does not match robot.toml's joints ({detail}); it "
            f"was made for another robot — retarget the motion for this robot ({robot.path})"
        )
    return np.column_stack([track.column(j) for j in robot.joint_names])


def ticks_from_track(times: np.ndarray, positions: np.ndarray, dt: float) -> np.ndarray:
    """Linear interpolation of (frames, joints) samples at times → one row per control tick."""
    t = np.asarray(times, dtype=float) - float(times[0])
    n = int(np.floor(t[-1] / dt + 1e-9)) + 1
    tick_t = np.arange(n) * dt
    return np.column_stack([np.interp(tick_t, t, positions[:, j]) for j in range(positions.shape[1])])
