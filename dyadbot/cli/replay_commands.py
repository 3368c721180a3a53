"""Sub-commands for recorded motion in simulation: robots, retarget, check, render, replay."""

from __future__ import annotations

import json
import sys

from dyadbot.cli.common import (
    command,
    load_trajectory,
    output_path,
    rate_arg,
    render_outputs,
    robots_arg,
    robots_of,
    robots_option,
    run_check,
    size_arg,
    trajectory_robots_arg,
    video_fps_arg,
    video_view_arg,
)
from dyadbot.cli.hardware import PORT_HELP, finish_on_hardware
from dyadbot.errors import InputError

DEFAULT_ROBOTS = "desk-dxl,desk-sts"


# --- commands ------------------------------------------------------------------------------

def cmd_robots(args) -> int:
    """List every robot that loads; one `broken:` line on stderr per robot.toml that does not.
    Exit 0 when at least one robot loads, else 2 (nothing usable)."""
    from dyadbot.robot_catalog import scan_installed

    catalog = scan_installed()
    robots = catalog.robots
    if args.json:
        print(json.dumps([{
            "name": r.name, "description": r.description, "protocol": r.bus.protocol,
            "servo": r.servo.model, "toml": str(r.path),
            "joints": [{"name": j.name, "id": j.id, "lower": j.lower, "upper": j.upper,
                        "max_velocity": j.max_velocity, "max_acceleration": j.max_acceleration,
                        "rest": j.rest} for j in r.joints],
            "unused_joints": list(r.unused_joints), "passive_joints": list(r.passive_joints),
            "kinematics": None if r.kinematics is None else {
                "stage": r.kinematics.stage_name, "drives": list(r.kinematics.joint_names),
                "targets": [{"name": t.name, "unit": t.unit, "lower": t.lower, "upper": t.upper,
                             "max_velocity": t.max_velocity, "max_acceleration": t.max_acceleration,
                             "rest": t.rest} for t in r.kinematics.targets]},
        } for r in robots], indent=2))
    else:
        for r in robots:
            print(f"{r.name}: {r.description}")
            print(f"  bus {r.bus.protocol} @ {r.bus.baudrate} baud, servo {r.servo.model}; {r.path}")
            print(f"  {'joint':22s} {'id':>3s} {'lower':>7s} {'upper':>7s} {'v max':>6s} {'a max':>6s}  (rad, rad/s, rad/s²)")
            for j in r.joints:
                print(f"  {j.name:22s} {j.id:3d} {j.lower:7.2f} {j.upper:7.2f} {j.max_velocity:6.1f} {j.max_acceleration:6.0f}")
            if r.kinematics:
                k = r.kinematics
                print(f"  kinematics stage {k.stage_name} drives {', '.join(k.joint_names)} from:")
                for t in k.targets:
                    print(f"    {t.name:20s} {t.lower:7.3f} {t.upper:7.3f} {t.unit:3s}  v max {t.max_velocity:g}"
                          f" {t.unit}/s, a max {t.max_acceleration:g} {t.unit}/s²")
            if r.passive_joints:
                print(f"  passive (not driven): {', '.join(r.passive_joints)}")
            if r.unused_joints:
                print(f"  unused (held still): {', '.join(r.unused_joints)}")
    for b in catalog.broken:
        print(f"broken: {b.line()}", file=sys.stderr)
    if not robots:
        raise InputError("no robot description loads" + ("; fix the robot.toml files named above"
                                                          if catalog.broken else ""))
    return 0


def _retarget(args, robots=None):
    """Load the motion and retarget it onto `robots` (default: `--robots`, loaded here).
    Returns the motion the robots perform, the trajectory, its summaries and the robots used,
    which later steps take as they are instead of loading them again by name."""
    from dyadbot.importers import load_motion
    from retarget import retarget_motion

    robots = robots_arg(args.robots) if robots is None else robots
    motion = load_motion(args.motion, fps=args.fps)
    if motion.n_people == 1 and not args.mirror and len(robots) == 2:
        robots = robots[:1]
        print(f"{args.motion}: one person; driving {robots[0].name} only (use --mirror to drive both)",
              file=sys.stderr)
    traj, summaries = retarget_motion(motion, robots, rate=rate_arg(args.rate), mirror=args.mirror)
    if args.mirror:  # what the robots perform: the person and their mirror image
        from dyadbot.mirror import mirror_motion
        from dyadbot.motion import DyadMotion

        motion = DyadMotion.stack([motion, mirror_motion(motion)], source=motion.source)
    return motion, traj, summaries, robots


def cmd_retarget(args) -> int:
    out = output_path(args.output, (".npz",), "trajectory")
    csv_out = output_path(args.csv, (".csv",), "CSV")
    _, traj, summaries, _ = _retarget(args)
    traj.save(out)
    if csv_out:
        traj.to_csv(csv_out)
    if args.json:
        print(json.dumps([s.to_dict() for s in summaries], indent=2))
    else:
        for s in summaries:
            print(s.format())
        print(f"wrote {out} ({traj.n_frames} samples at {traj.fps:g} Hz, {traj.duration:.2f} s)")
    return 0


def cmd_check(args) -> int:
    report_path = output_path(args.report, (".json",), "report")
    robots = robots_option(args.robots)
    report = run_check(load_trajectory(args.trajectory), args.json, report_path, robots)
    return 0 if report.passed else 1


def cmd_render(args) -> int:
    video = output_path(args.output, (".mp4",), "video")
    plot = output_path(args.plot, (".png",), "plot")
    size = size_arg(args.size)
    fps = video_fps_arg(args.video_fps)
    traj = load_trajectory(args.trajectory)
    robots = robots_of(traj, robots_option(args.robots))
    motion = None
    if args.motion:
        from dyadbot.importers import load_motion

        motion = load_motion(args.motion)
    render_outputs(traj, video, plot, motion, fps=fps, size=size, progress=not args.quiet,
                   robots=robots, view=args.view)
    return 0


def cmd_replay(args) -> int:
    traj_out = output_path(args.output, (".npz",), "trajectory")
    video = output_path(args.video, (".mp4",), "video")
    plot = output_path(args.plot, (".png",), "plot")
    report_path = output_path(args.report, (".json",), "report")
    size = size_arg(args.size)
    robots = robots_arg(args.robots)
    if args.port:  # a wrong port is bad input: say so before any long work
        from dyadbot.cli.hardware import parse_ports, require_port

        for path in parse_ports(args.port, tuple(r.name for r in robots)).values():
            require_port(path)
    motion, traj, summaries, robots = _retarget(args, robots)
    if not args.json:
        for s in summaries:
            print(s.format())
    if traj_out:
        traj.save(traj_out)
        print(f"wrote {traj_out}")
    report = run_check(traj, args.json, report_path, robots)
    render_outputs(traj, video, plot, motion if args.stick_figures else None, size=size,
            progress=not args.quiet, robots=robots, view=args.view)
    return finish_on_hardware(traj, report, args, robots)


# --- registration --------------------------------------------------------------------------

def _motion_args(p) -> None:
    p.add_argument("motion", help="motion file: BEAT2/AMASS .npz, SHOW .pkl, TalkSHOW .npy or dyadbot .npz")
    p.add_argument("--robots", default=DEFAULT_ROBOTS,
                   help=f"robot for person 1[,robot for person 2] (default {DEFAULT_ROBOTS})")
    p.add_argument("--mirror", action="store_true",
                   help="drive both robots from a one-person file (the second mirrors the first)")
    p.add_argument("--rate", default="100", help="control rate of the trajectory in Hz (default 100)")
    p.add_argument("--fps", type=float, default=None, help="frame rate of the motion when the file has none")


def register(sub) -> None:
    p = command(sub, "robots", "List the known robots with their joints and limits (and any "
                "broken robot.toml, one line each on stderr).",
                "dyadbot robots --json", cmd_robots)
    p.add_argument("--json", action="store_true", help="print JSON instead of a table")

    p = command(sub, "retarget", "Map SMPL-X motion onto robot joints (a Trajectory .npz).",
                "dyadbot retarget talk.npz -o talk_traj.npz --csv talk_traj.csv", cmd_retarget)
    _motion_args(p)
    p.add_argument("-o", "--output", required=True, help="trajectory file to write (.npz)")
    p.add_argument("--csv", help="also export the trajectory as CSV")
    p.add_argument("--json", action="store_true", help="print the clamp/cap summary as JSON")

    p = command(sub, "check", "Run a trajectory through the MuJoCo scene and judge it (exit 1 = fail).",
                "dyadbot check talk_traj.npz --json", cmd_check)
    p.add_argument("trajectory", help="trajectory file (.npz)")
    trajectory_robots_arg(p)
    p.add_argument("--json", action="store_true", help="print the report as JSON")
    p.add_argument("--report", help="also write the JSON report to this file")

    p = command(sub, "render", "Render a trajectory to an MP4 video (and optionally a joint plot).",
                "dyadbot render talk_traj.npz -o talk.mp4 --plot talk.png --motion talk.npz", cmd_render)
    p.add_argument("trajectory", help="trajectory file (.npz)")
    trajectory_robots_arg(p)
    p.add_argument("-o", "--output", required=True, help="video file to write (.mp4)")
    p.add_argument("--plot", help="also write a PNG of each joint against its limits")
    p.add_argument("--motion", help="motion file to draw beside the robots as stick figures")
    p.add_argument("--size", default="640x360", help="video size WxH (default 640x360)")
    p.add_argument("--video-fps", type=float, default=30.0, help="video frame rate (default 30)")
    video_view_arg(p)
    p.add_argument("--quiet", action="store_true", help="no progress bar")

    p = command(sub, "replay", "Motion file → retarget → MuJoCo check → optional video (and hardware).",
                "dyadbot replay ../shared/data/beat2_scott/2_scott_0_1_1.npz --mirror --video out.mp4",
                cmd_replay)
    _motion_args(p)
    p.add_argument("-o", "--output", help="also save the trajectory (.npz)")
    p.add_argument("--video", help="render an MP4 of the robots")
    p.add_argument("--plot", help="write a PNG of each joint against its limits")
    p.add_argument("--stick-figures", action="store_true", help="draw the people beside the robots in the video")
    p.add_argument("--size", default="640x360", help="video size WxH (default 640x360)")
    video_view_arg(p)
    p.add_argument("--report", help="write the check report as JSON")
    p.add_argument("--json", action="store_true", help="print the check report as JSON")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--port", action="append", metavar="ROBOT=WHERE",
                   help="stream to hardware after a passing check: " + PORT_HELP)
    p.add_argument("--force", action="store_true", help="drive hardware even when the check fails")
