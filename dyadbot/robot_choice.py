"""Which robot.toml decides a trajectory's limits.

Only the installed robots (shipped in dyadbot/robots/, or the user's config folder), found by
the name each track carries, or the robots the user names on the command line
(`--robots NAME_OR_PATH`). Never a data file: a trajectory carries robot *names* only
(`RobotTrack` refuses anything else), and a name never leads to a path. When robots are
given, each must have the track's name and joints, else one line refuses the trajectory.
"""

from __future__ import annotations

from collections.abc import Sequence

from dyadbot.errors import TrajectoryFormatError
from dyadbot.robot import RobotDescription, installed_robot


def robots_for(traj, given: Sequence[RobotDescription] | None = None) -> list[RobotDescription]:
    """The robot of each track of `traj`, in seat order (see the module docstring)."""
    names = traj.robots
    if given is None:
        robots = [installed_robot(name) for name in names]
    else:
        robots = list(given)
        if len(robots) != len(names):
            raise TrajectoryFormatError(
                f"the trajectory has {len(names)} robot track(s) ({', '.join(names)}) but --robots "
                f"gives {len(robots)} ({', '.join(r.name for r in robots)}); give one robot per track")
        for i, (name, robot) in enumerate(zip(names, robots, strict=True)):
            if robot.name != name:
                raise TrajectoryFormatError(
                    f"trajectory track {i} is for robot {name!r}, but --robots gives {robot.name!r} "
                    f"({robot.path}); give the robot it was made for, or retarget the motion for "
                    f"{robot.name}")
    for i, (track, robot) in enumerate(zip(traj.tracks, robots, strict=True)):
        want, have = set(robot.joint_names), set(track.joints)
        if want != have:
            parts = [f"missing {', '.join(sorted(want - have))}" if want - have else "",
                     f"unexpected {', '.join(sorted(have - want))}" if have - want else ""]
            raise TrajectoryFormatError(
                f"trajectory track {i} ({track.robot}): joint names do not match {robot.path or robot.name} "
                f"({'; '.join(p for p in parts if p)}); it was made for another robot — retarget the motion "
                f"for robot {robot.name!r}")
    return robots
