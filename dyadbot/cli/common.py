"""Helpers shared by the command modules: argument checks, the MuJoCo check and rendering."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from dyadbot.errors import InputError
from dyadbot.robot import RobotDescription, load_robot


def command(sub, name: str, help: str, example: str, func) -> argparse.ArgumentParser:
    """Add a sub-command whose --help ends with an example; `func(args) -> int` runs it."""
    p = sub.add_parser(name, help=help, description=help, epilog=f"Example:\n  {example}",
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    p.set_defaults(func=func)
    return p


def robots_arg(spec: str) -> list[RobotDescription]:
    names = [s.strip() for s in spec.split(",") if s.strip()]
    if not 1 <= len(names) <= 2:
        raise InputError(f"--robots takes one or two robot names separated by a comma, got {spec!r}")
    return [load_robot(n) for n in names]


def output_path(path: str | None, suffixes: tuple[str, ...], what: str) -> Path | None:
    """Validate an output path before any long work starts."""
    if path is None:
        return None
    p = Path(path)
    if p.suffix.lower() not in suffixes:
        raise InputError(f"{what} {p}: use a file name ending in {' or '.join(suffixes)}")
    if not (p.parent if str(p.parent) else Path(".")).is_dir():
        raise InputError(f"{what} {p}: folder {p.parent} does not exist; create it first")
    if p.is_dir():
        raise InputError(f"{what} {p} is a folder; give a file name")
    return p


def rate_arg(value: str) -> float:
    try:
        rate = float(value)
    except ValueError:
        raise InputError(f"--rate must be a number of Hz, got {value!r}") from None
    if not 1.0 <= rate <= 1000.0:
        raise InputError(f"--rate {rate:g} Hz is outside 1..1000 Hz")
    return rate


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


def robots_of(traj) -> list[RobotDescription]:
    return [load_robot(r) for r in traj.robots]


def run_check(traj, as_json: bool, report_path: Path | None):
    from dyadbot.atomic import atomic_output
    from sim.check import check_trajectory

    report = check_trajectory(traj, robots_of(traj))
    if as_json:
        print(json.dumps(report.to_json(), indent=2))
    else:
        print(report.format_table())
    if report_path:
        with atomic_output(report_path) as tmp:
            tmp.write_text(json.dumps(report.to_json(), indent=2))
    return report


def render_outputs(traj, video: Path | None, plot: Path | None, motion=None, fps=30.0,
            size=(640, 360), progress=True, audio=None) -> None:
    if video:
        from sim.render import render_video

        render_video(traj, video, robots=robots_of(traj), motion=motion, fps=fps, size=size,
                     progress=progress, audio=audio)
        print(f"wrote {video}")
    if plot:
        from sim.plot import plot_trajectory

        plot_trajectory(traj, plot, robots=robots_of(traj))
        print(f"wrote {plot}")


def finish_on_hardware(traj, report, args) -> int:
    """After a check: stream to the `--port`s if any (only when the check passed, or with
    --force), and return the command's exit code (0 pass, 1 check failed)."""
    if getattr(args, "port", None):
        if not report.passed and not getattr(args, "force", False):
            raise InputError("the MuJoCo check failed (see above); refusing to drive hardware. "
                             "Fix the motion or pass --force if you are sure")
        from dyadbot.cli.bus_commands import play_on_ports

        return play_on_ports(traj, args.port, args)
    return 0 if report.passed else 1
