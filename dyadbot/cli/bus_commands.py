"""Sub-commands for servo hardware: scan, calibrate, play, record, emulate.

Bad input (a port, baud rate, ids, model number, trajectory or calibration that does not
fit) raises an InputError before anything moves: one line, exit code 2. A fault while
running is reported after the robots were stopped and torque went off: exit code 1.
Ctrl-C (or SIGTERM) holds, turns torque off and exits with 130. Every command that opens a
port takes its lock: a port another dyadbot process holds is bad input (exit 2, naming it).
"""

from __future__ import annotations

import signal
import sys
import threading
import time
from pathlib import Path

from dyadbot.cli.common import command, number, trajectory_robots_arg
from dyadbot.cli.hardware import (
    EXIT_FAULT,
    PORT_HELP,
    check_before_hardware,
    parse_ports,
    play_on_ports,
    play_options,
    require_port,
)
from dyadbot.errors import InputError
from dyadbot.servos.registry import protocols

# --- argument helpers ----------------------------------------------------------------------

def _ids(spec: str) -> list[int]:
    """'1-5,9' → [1, 2, 3, 4, 5, 9]."""
    out: list[int] = []
    try:
        for part in spec.split(","):
            part = part.strip()
            if not part:
                continue
            if "-" in part:
                a, b = (int(x) for x in part.split("-", 1))
                out.extend(range(a, b + 1))
            else:
                out.append(int(part))
    except ValueError:
        raise InputError(f"ids must look like 1-12 or 1,2,5; got {spec!r}") from None
    if not out or any(not 0 <= i <= 252 for i in out):
        raise InputError(f"ids must be within 0..252; got {spec!r}")
    return out


def _output_npz(path: str) -> Path:
    p = Path(path)
    if p.suffix.lower() != ".npz":
        raise InputError(f"output {p}: use a file name ending in .npz")
    parent = p.parent if str(p.parent) else Path(".")
    if not parent.is_dir():
        raise InputError(f"output {p}: folder {parent} does not exist; create it first")
    if p.is_dir():
        raise InputError(f"output {p} is a folder; give a file name")
    from dyadbot.atomic import check_writable

    return check_writable(p, "output")  # before the servos are touched, not after the recording


# --- play ------------------------------------------------------------------------------------

def cmd_play(args) -> int:
    from dyadbot.cli.common import robots_option
    from dyadbot.robot_choice import robots_for
    from dyadbot.trajectory import Trajectory

    traj = Trajectory.load(args.trajectory)
    robots = robots_for(traj, robots_option(args.robots))
    if args.dry_run:
        return _dry_run(traj, args, robots)
    ports = parse_ports(args.port, traj.robots)
    if not ports:
        raise InputError("give one --port ROBOT=PATH per robot (e.g. --port desk-dxl=/dev/ttyUSB0), "
                         "or --dry-run to stream to emulated buses")
    for path in ports.values():
        require_port(path)
    if not args.force:
        check_before_hardware(traj, robots)
    return play_on_ports(traj, args.port, play_options(args), robots)


def _dry_run(traj, args, robots) -> int:
    from dyadbot.bus.emulator import BusEmulator
    from dyadbot.seats import seat_keys

    keys = seat_keys(traj.robots)  # the robot of each seat, by its key (dyadbot.seats)
    names = list(parse_ports(args.port, traj.robots)) if args.port else list(keys)
    if not args.force:  # the same check as on hardware
        check_before_hardware(traj, robots)
    by_key = dict(zip(keys, robots, strict=True))
    emulators = [BusEmulator.for_robot(by_key[n]).start() for n in names]
    try:
        specs = [f"{n}={e.path}" for n, e in zip(names, emulators, strict=True)]
        if not args.quiet:
            print("dry run: streaming to emulated buses " + ", ".join(specs), file=sys.stderr)
        return play_on_ports(traj, specs, play_options(args), robots)
    finally:
        for e in emulators:
            e.stop()


# --- scan ------------------------------------------------------------------------------------

def cmd_scan(args) -> int:
    from dyadbot.bus.scan import scan_port

    require_port(args.port, daemon_ok=False)
    tried = protocols() if args.protocol == "all" else (args.protocol,)
    bauds = [int(number(b, "--baud", 1, 10_000_000)) for b in args.baud.split(",")] if args.baud else None
    ids = _ids(args.ids)
    progress = None if args.quiet else (lambda msg: print(f"scanning {msg} ...", file=sys.stderr))
    found = scan_port(args.port, tried, bauds, ids, timeout_ms=args.timeout_ms, progress=progress)
    for f in found:
        print(f.format())
    if not found:
        print(f"no servo answered on {args.port} (protocols {', '.join(tried)}); check the power "
              "supply and the cable, and that the adapter is in the right mode (TTL / RS-485)", file=sys.stderr)
        return EXIT_FAULT
    return 0


# --- calibrate -------------------------------------------------------------------------------

def cmd_calibrate(args) -> int:
    from dyadbot.bus.calibration import Calibration, calibration_path, check_fits, save_calibration
    from dyadbot.bus.connect import open_robot
    from dyadbot.bus.errors import BusError
    from dyadbot.bus.record import torque_off_all
    from dyadbot.robot import load_robot

    robot = load_robot(args.robot)
    out = Path(args.output) if args.output else calibration_path(robot.name)
    require_port(args.port, daemon_ok=False)
    rb = open_robot(robot, args.port, calibration=None)
    try:
        unconfirmed = torque_off_all(rb)
        if unconfirmed:
            raise BusError(f"{rb.joints.labels(unconfirmed)} did not confirm torque off; check them")
        if not args.yes:
            print(f"Torque is off on {robot.name}. Put every joint in its zero pose (0 rad: see "
                  "docs/hardware.md, 'Calibration'), hold it there, and press Enter.", file=sys.stderr)
            if not sys.stdin.readline():
                raise InputError("calibration cancelled (no input); nothing was written")
        ticks = rb.bus.read_positions_confirmed(rb.joints.ids)
        if ticks is None:
            raise BusError(f"could not read the positions of {robot.name} reliably; hold the joints still "
                           "and check the cable")
    finally:
        rb.close()
    cal = Calibration(robot.name, {j.name: int(ticks[j.id]) for j in robot.joints})
    check_fits(robot, cal, where=f"calibration of {robot.name}")
    path = save_calibration(cal, out)
    for j in robot.joints:
        offset = (ticks[j.id] - j.zero_ticks) * 360.0 / robot.servo.ticks_per_rev
        print(f"{j.name:24s} id {j.id:3d}  zero {ticks[j.id]:5d} ticks  ({offset:+.1f}° from robot.toml)")
    print(f"wrote {path}")
    return 0


# --- record ----------------------------------------------------------------------------------

def cmd_record(args) -> int:
    from dyadbot.bus.connect import open_robot
    from dyadbot.bus.record import record_trajectory
    from dyadbot.robot import load_robot

    robot = load_robot(args.robot)
    out = _output_npz(args.output)
    fps = number(args.fps, "--fps", 1.0, 1000.0)
    duration = number(args.duration, "--duration", 0.05, 24 * 3600.0) if args.duration is not None else None
    require_port(args.port, daemon_ok=False)
    rb = open_robot(robot, args.port)
    show = sys.stderr.isatty() and not args.quiet

    def progress(n: int, t: float) -> None:
        if show and n % 10 == 0:
            print(f"\rrecording {robot.name}: {t:6.1f} s, {n} samples (Ctrl-C stops)", end="",
                  file=sys.stderr, flush=True)

    try:
        if not args.quiet:
            print(f"recording {robot.name} on {args.port}: torque is off, move the joints by hand; "
                  + (f"{duration:g} s" if duration else "Ctrl-C stops"), file=sys.stderr)
        traj, clipped = record_trajectory(rb, fps=fps, duration=duration, on_sample=progress)
    finally:
        rb.close()
        if show:
            print(file=sys.stderr)
    traj.save(out)
    note = f"; {clipped} sample(s) clipped into the joint limits" if clipped else ""
    print(f"wrote {out}: {traj.n_frames} samples over {traj.times[-1]:.2f} s{note}")
    return 0


# --- emulate ---------------------------------------------------------------------------------

def cmd_emulate(args) -> int:
    from dyadbot.bus.emulator import BusEmulator, FaultPlan
    from dyadbot.robot import load_robot

    robot = load_robot(args.robot)
    faults = FaultPlan(drop_rate=number(args.drop, "--drop", 0, 1), corrupt_rate=number(args.corrupt, "--corrupt", 0, 1),
                       late_rate=number(args.late, "--late", 0, 1), seed=args.seed)
    missing = _ids(args.missing) if args.missing else []
    emu = BusEmulator.for_robot(robot, wire_timing=args.wire_timing, faults=faults, missing_ids=missing,
                                model_number=args.model, baudrate=args.baud, realtime=args.realtime)
    stop = threading.Event()
    old = {sig: signal.signal(sig, lambda *_: stop.set()) for sig in (signal.SIGINT, signal.SIGTERM)}
    emu.start()
    try:
        print(emu.path, flush=True)
        print(f"{robot.name}: emulated {robot.bus.protocol} bus, {len(emu.servos)} servos at "
              f"{args.baud or robot.bus.baudrate} baud{' with wire timing' if args.wire_timing else ''} on "
              f"{emu.path}; try `dyadbot play TRAJ --port {robot.name}={emu.path}`. Ctrl-C stops.",
              file=sys.stderr, flush=True)
        end = time.monotonic() + args.duration if args.duration else None
        while not stop.is_set() and (end is None or time.monotonic() < end):
            stop.wait(0.2)
    finally:
        emu.stop()
        for sig, h in old.items():
            signal.signal(sig, h)
    return 0


# --- registration ----------------------------------------------------------------------------

def _bus_args(p) -> None:
    p.add_argument("--timeout-ms", type=float, default=None,
                   help="reply timeout beyond the wire time (default: robot.toml [bus] timeout_ms)")
    p.add_argument("--retries", type=int, default=None, help="read retries per tick (default: robot.toml)")
    p.add_argument("--fault-after-ms", default=None,
                   help="no valid position read for this long stops the robots (default 150)")


def _faults_exit_1(func):
    """A fault found while running (the robots already stopped) → one line, exit code 1."""
    def run(args) -> int:
        from dyadbot.bus.errors import BusFault

        try:
            return func(args)
        except BusFault as e:
            print(f"error: {e}", file=sys.stderr)
            return EXIT_FAULT
    run.__name__ = func.__name__
    return run


def register(sub) -> None:
    p = command(sub, "scan", "Find the servos on a port: protocol, baud rate, id and model.",
                "dyadbot scan --port /dev/ttyUSB0 --ids 1-20", _faults_exit_1(cmd_scan))
    p.add_argument("--port", required=True, help="serial port, e.g. /dev/ttyUSB0")
    p.add_argument("--protocol", choices=("all", *protocols()), default="all")
    p.add_argument("--baud", help="baud rate(s) to try, comma-separated (default: all of each family)")
    p.add_argument("--ids", default="0-252", help="ids to ping for Feetech, e.g. 1-20 (default 0-252)")
    p.add_argument("--timeout-ms", type=float, default=3.0, help="reply timeout per ping (default 3)")
    p.add_argument("--quiet", action="store_true", help="no progress lines")

    p = command(sub, "calibrate", "Record each joint's zero pose into the robot's calibration file.",
                "dyadbot calibrate --robot desk-dxl --port /dev/ttyUSB0", _faults_exit_1(cmd_calibrate))
    p.add_argument("--robot", required=True, help="robot name or path to its robot.toml")
    p.add_argument("--port", required=True, help="serial port of that robot")
    p.add_argument("--yes", action="store_true", help="take the present pose as zero without asking")
    p.add_argument("--output", help="calibration file to write (default: the user config folder)")

    p = command(sub, "play", "Stream a trajectory to servo buses (after a passing MuJoCo check).",
                "dyadbot play talk_traj.npz --port desk-dxl=/dev/ttyUSB0 --port desk-sts=/dev/ttyUSB1", _faults_exit_1(cmd_play))
    p.add_argument("trajectory", help="trajectory file (.npz)")
    trajectory_robots_arg(p)
    p.add_argument("--port", action="append", metavar="ROBOT=WHERE", help=PORT_HELP)
    p.add_argument("--force", action="store_true", help="play even when the MuJoCo check fails")
    p.add_argument("--dry-run", action="store_true", help="stream to emulated buses instead of hardware")
    p.add_argument("--control-rate", default=None,
                   help="control loop rate in Hz (default 100 on a serial bus, 50 through a Reachy Mini "
                        "daemon: its own control loop's rate)")
    p.add_argument("--telemetry", help="write telemetry as JSON lines to this file")
    p.add_argument("--no-stop-other", action="store_true",
                   help="a fault on one robot stops only that robot (default: both)")
    p.add_argument("--realtime", action="store_true",
                   help="run the control threads at real-time priority (needs root or CAP_SYS_NICE)")
    p.add_argument("--quiet", action="store_true", help="no status line and summary")
    _bus_args(p)

    p = command(sub, "record", "Record a trajectory by moving a robot by hand (torque off).",
                "dyadbot record --robot desk-sts --port /dev/ttyUSB1 -o wave.npz --duration 10", _faults_exit_1(cmd_record))
    p.add_argument("--robot", required=True, help="robot name or path to its robot.toml")
    p.add_argument("--port", required=True, help="serial port of that robot")
    p.add_argument("-o", "--output", required=True, help="trajectory file to write (.npz)")
    p.add_argument("--duration", default=None, help="seconds to record (default: until Ctrl-C)")
    p.add_argument("--fps", default="50", help="samples per second (default 50)")
    p.add_argument("--quiet", action="store_true", help="no progress line")

    p = command(sub, "emulate", "Serve a virtual servo bus for a robot on a pseudo-terminal; prints its path.",
                "dyadbot emulate --robot desk-dxl", _faults_exit_1(cmd_emulate))
    p.add_argument("--robot", required=True, help="robot name or path to its robot.toml")
    p.add_argument("--wire-timing", action="store_true", help="delay replies by their time on the wire")
    p.add_argument("--drop", default="0", help="share of replies to drop (0..1)")
    p.add_argument("--corrupt", default="0", help="share of replies to corrupt (0..1)")
    p.add_argument("--late", default="0", help="share of replies to send 50 ms late (0..1)")
    p.add_argument("--seed", type=int, default=0, help="seed of the fault generator")
    p.add_argument("--missing", help="servo ids to leave off the bus, e.g. 7,8")
    p.add_argument("--model", type=int, default=None, help="model number the servos report")
    p.add_argument("--baud", type=int, default=None, help="baud rate of the servos (default robot.toml)")
    p.add_argument("--duration", type=float, default=None, help="serve for this many seconds (default: until Ctrl-C)")
    p.add_argument("--realtime", action="store_true", help="serve at real-time priority (root / CAP_SYS_NICE)")
