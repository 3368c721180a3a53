"""Helpers shared by the command modules: argument checks, the MuJoCo check and rendering."""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

from dyadbot.atomic import check_writable
from dyadbot.errors import InputError
from dyadbot.robot import RobotDescription, load_robot


def number(value, flag: str, lo: float = -math.inf, hi: float = math.inf) -> float:
    """A command-line number: finite and within [lo, hi], else one line (InputError)."""
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise InputError(f"{flag} must be a number, got {value!r}") from None
    if not math.isfinite(x):
        raise InputError(f"{flag} must be a finite number, got {value!r}")
    if not lo <= x <= hi:
        raise InputError(f"{flag} {x:g} is outside {lo:g}..{hi:g}")
    return x


def whole_number(value, flag: str) -> int:
    """A command-line whole number, else one line (InputError)."""
    try:
        return int(value)
    except (TypeError, ValueError):
        raise InputError(f"{flag} must be a whole number, got {value!r}") from None


MAX_VIDEO_FPS = 120.0
# the video views of `sim.render` (VIEWS, DEFAULT_VIEW), named here so that building the
# parser does not import MuJoCo; a test keeps the two in step
VIDEO_VIEWS = ("side", "front", "both")
DEFAULT_VIDEO_VIEW = "both"


def command(sub, name: str, help: str, example: str, func) -> argparse.ArgumentParser:
    """Add a sub-command whose --help ends with an example; `func(args) -> int` runs it."""
    p = sub.add_parser(name, help=help, description=help, epilog=f"Example:\n  {example}",
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    p.set_defaults(func=func)
    return p


def robots_arg(spec: str) -> list[RobotDescription]:
    """`--robots A[,B]`: each an installed robot's name or a path to a robot.toml or its folder,
    loaded (and checked) once; later steps take these descriptions as they are."""
    names = [s.strip() for s in spec.split(",") if s.strip()]
    if not 1 <= len(names) <= 2:
        raise InputError(f"--robots takes one or two robot names or paths separated by a comma, "
                         f"got {spec!r}")
    return [load_robot(n) for n in names]


def robots_option(spec: str | None) -> list[RobotDescription] | None:
    """`--robots` of a command that reads a trajectory: None (use the installed robots its
    tracks name) or the robots the user names (docs/robot-description.md, trust rule)."""
    return robots_arg(spec) if spec else None


def trajectory_robots_arg(p) -> None:
    """`--robots` of a command that reads a trajectory (also used by `play`)."""
    p.add_argument("--robots", metavar="NAME_OR_PATH[,NAME_OR_PATH]",
                   help="robots for the trajectory's tracks, matched by robot name: installed "
                        "names or paths to a robot.toml or its folder (tracks not given use the "
                        "installed robot of their name; a trajectory never chooses a robot.toml)")


def video_view_arg(p) -> None:
    """`--view` of a command that writes a video (docs/simulation.md, "Cameras and views")."""
    p.add_argument("--view", choices=VIDEO_VIEWS, default=DEFAULT_VIDEO_VIEW,
                   help="cameras of the robots in the video: side (both robots side-on), front "
                        "(each robot from its partner's place, side by side) or both (the side "
                        f"view beside the two fronts; default {DEFAULT_VIDEO_VIEW})")


def output_path(path: str | None, suffixes: tuple[str, ...], what: str) -> Path | None:
    """Validate an output path before any long work starts: suffix, folder, writable."""
    if path is None:
        return None
    p = Path(path)
    if p.suffix.lower() not in suffixes:
        raise InputError(f"{what} {p}: use a file name ending in {' or '.join(suffixes)}")
    return check_writable(p, what)


def output_dir(path: str, what: str) -> Path:
    """Validate an output folder before any long work starts (it may not exist yet)."""
    return check_writable(path, what, folder=True)


def rate_arg(value: str) -> float:
    try:
        rate = float(value)
    except ValueError:
        raise InputError(f"--rate must be a number of Hz, got {value!r}") from None
    if not 1.0 <= rate <= 1000.0:
        raise InputError(f"--rate {rate:g} Hz is outside 1..1000 Hz")
    return rate


def video_fps_arg(value: float) -> float:
    if not 1.0 <= float(value) <= MAX_VIDEO_FPS:
        raise InputError(f"--video-fps {value:g} is outside 1..{MAX_VIDEO_FPS:g} frames per second")
    return float(value)


def size_arg(value: str) -> tuple[int, int]:
    try:
        w, h = (int(v) for v in value.lower().split("x"))
    except ValueError:
        raise InputError(f"--size must look like 640x360, got {value!r}") from None
    if not (64 <= w <= 3840 and 64 <= h <= 2160):
        raise InputError(f"--size {w}x{h} is outside 64x64..3840x2160")
    return w, h


def load_trajectory(path: str):
    from dyadbot.trajectory import Trajectory

    return Trajectory.load(path)


def robots_of(traj, robots: list[RobotDescription] | None = None) -> list[RobotDescription]:
    """The robot of each track: `robots` (named by the user) matched to the tracks, else the
    installed robot of each track's name — never a path from the file (`robot_choice`)."""
    from dyadbot.robot_choice import robots_for

    return robots_for(traj, robots)


def run_check(traj, as_json: bool, report_path: Path | None, robots=None):
    from dyadbot.atomic import atomic_output
    from sim.check import check_trajectory

    report = check_trajectory(traj, robots_of(traj, robots))
    if as_json:
        print(json.dumps(report.to_json(), indent=2))
    else:
        print(report.format_table())
    if report_path:
        with atomic_output(report_path) as tmp:
            tmp.write_text(json.dumps(report.to_json(), indent=2))
    return report


def render_outputs(traj, video: Path | None, plot: Path | None, motion=None, fps=30.0,
            size=(640, 360), progress=True, audio=None, robots=None,
            view: str = DEFAULT_VIDEO_VIEW) -> None:
    if video or plot:
        robots = robots_of(traj, robots)
    if video:
        from sim.render import render_video

        render_video(traj, video, robots=robots, motion=motion, fps=fps, size=size,
                     progress=progress, audio=audio, view=view)
        print(f"wrote {video}")
    if plot:
        from sim.plot import plot_trajectory

        plot_trajectory(traj, plot, robots=robots)
        print(f"wrote {plot}")
