"""Sub-commands for servo hardware: scan, calibrate, play, record, emulate.

Bad input (a port, baud rate, ids, model number, trajectory or calibration that does not
fit) raises an InputError before anything moves: one line, exit code 2. A fault while
running is reported after the robots were stopped and torque went off: exit code 1.
Ctrl-C (or SIGTERM) holds, turns torque off and exits with 130. Every command that opens a
port takes its lock: a port another dyadbot process holds is bad input (exit 2, naming it).
"""

from __future__ import annotations

import os
import signal
import sys
import threading
import time
from pathlib import Path

from dyadbot.cli.common import command, trajectory_robots_arg
from dyadbot.errors import InputError

EXIT_FAULT = 1
PORT_HELP = ("where each robot is: ROBOT=SERIAL_PORT (desk-dxl=/dev/ttyUSB0) or, for a Reachy Mini, "
             "ROBOT=daemon://HOST:PORT (its reachy-mini-daemon); two robots of one name: give ROBOT=... "
             "twice (seats in order) or ROBOT@SEAT=... (seat 0 or 1). Repeatable")


# --- argument helpers ----------------------------------------------------------------------

def _number(value: str, what: str, lo: float, hi: float) -> float:
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise InputError(f"{what} must be a number, got {value!r}") from None
    if not lo <= x <= hi:
        raise InputError(f"{what} {x:g} is outside {lo:g}..{hi:g}")
    return x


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


def require_port(path: str, daemon_ok: bool = True) -> None:
    """A serial port that exists, or (`daemon_ok`) a Reachy Mini daemon (`daemon://HOST:PORT`)
    that answers and runs: checked before any long work, so a wrong one is one line, exit 2."""
    from dyadbot.bus.errors import PortNotFoundError
    from dyadbot.reachy.address import DaemonAddress, is_daemon_address, looks_like_url
    from dyadbot.serial_path import serial_port_problem

    if is_daemon_address(path) and not daemon_ok:
        raise PortNotFoundError(f"--port {path}: this command works on a serial servo bus; a Reachy Mini "
                                "behind its daemon is driven only by play, replay, run and live")
    if is_daemon_address(path):
        from dyadbot.reachy.daemon_client import DaemonClient, require_requests_and_websockets

        address = DaemonAddress.parse(path)
        require_requests_and_websockets()
        client = DaemonClient(address)
        try:
            client.status()
        finally:
            client.close()
        return
    if looks_like_url(path):
        raise PortNotFoundError(f"--port {path}: a Reachy Mini daemon is named daemon://HOST:PORT "
                                "(e.g. daemon://localhost:8000), a servo bus by its serial port")
    if not os.path.exists(path):
        raise PortNotFoundError(
            f"serial port {path} does not exist; plug in the USB adapter and check the name "
            "(`ls /dev/ttyUSB* /dev/ttyACM*`), or try the emulator: `dyadbot emulate --robot NAME`"
        )
    problem = serial_port_problem(path)
    if problem:
        raise PortNotFoundError(problem)


def parse_ports(specs: list[str] | None, robot_names: tuple[str, ...]) -> dict[str, str]:
    """['desk-dxl=/dev/ttyUSB0', ...] → {seat key: where} (dyadbot.seats). WHERE is a serial
    port or a Reachy Mini daemon (`daemon://HOST:PORT`). A bare WHERE is allowed for a
    single-robot trajectory; where two robots share a name, `NAME=WHERE` given twice fills
    their seats in order, and `NAME@SEAT=WHERE` names one seat."""
    from dyadbot.bus.errors import BusError, TrajectoryMismatchError
    from dyadbot.seats import seat_keys, seat_of, split_key

    keys = seat_keys(robot_names)
    ports: dict[str, str] = {}
    for spec in specs or []:
        if "=" in spec:
            name, path = (s.strip() for s in spec.split("=", 1))
        elif len(robot_names) == 1:
            name, path = robot_names[0], spec.strip()
        else:
            raise BusError(f"--port {spec!r}: say which robot it drives, e.g. --port "
                           f"{keys[0]}={spec} (the trajectory has {', '.join(keys)})")
        if not name or not path:
            raise BusError(f"--port {spec!r}: expected ROBOT=PATH, e.g. desk-dxl=/dev/ttyUSB0")
        try:
            bare, seat = split_key(name)
        except ValueError as e:
            raise BusError(f"--port {spec!r}: {e}") from None
        if bare not in robot_names:
            raise TrajectoryMismatchError(
                f"--port {spec!r}: the trajectory has no track for robot {bare!r} (it has "
                f"{', '.join(robot_names)}); it was made for other robots — retarget it for {bare}")
        if seat is None and robot_names.count(bare) > 1:  # the next seat of that name, in order
            free = [k for k, n in zip(keys, robot_names, strict=True) if n == bare and k not in ports]
            if not free:
                raise BusError(f"--port names robot {bare!r} more often than the trajectory has seats for it")
            key = free[0]
        else:
            try:
                key = keys[seat_of(name, robot_names)]
            except ValueError as e:
                raise BusError(f"--port {spec!r}: {e}") from None
        if key in ports:
            raise BusError(f"--port names robot {key!r} twice")
        if path in ports.values():
            raise BusError(f"--port {path} is given for two robots; each robot needs its own bus")
        ports[key] = path
    return ports


def _settings(args):
    from dyadbot.bus.streamer import StreamSettings

    rate = _number(getattr(args, "control_rate", None) or 100.0, "--control-rate", 1.0, 1000.0)
    return StreamSettings(rate_hz=rate, realtime=bool(getattr(args, "realtime", False)),
                          fault_after_s=fault_after_arg(args))


def fault_after_arg(args) -> float:
    """--fault-after-ms → seconds (default: the streamer's 150 ms)."""
    from dyadbot.bus.streamer import StreamSettings

    value = getattr(args, "fault_after_ms", None)
    if value is None:
        return StreamSettings().fault_after_s
    return _number(value, "--fault-after-ms", 20, 5000) / 1000.0


def _check(traj, robots) -> None:
    """The MuJoCo check must pass before hardware moves (unless --force)."""
    try:
        from sim.check import check_trajectory
    except ImportError as e:
        raise InputError(f"the MuJoCo check is not available ({e}); pass --force to play without it") from None

    report = check_trajectory(traj, robots)
    if not report.passed:
        reasons = "; ".join(str(r) for r in list(getattr(report, "reasons", []))[:3]) or "see `dyadbot check`"
        raise InputError(f"the MuJoCo check failed ({reasons}); refusing to drive hardware — fix the "
                         "trajectory, or pass --force if you are sure")


# --- play ------------------------------------------------------------------------------------

def play_on_ports(traj, port_specs: list[str] | None, args, robots=None) -> int:
    """Stream an in-memory trajectory to hardware (used by `play` and by `replay --port`).

    `robots`: the robot of each track (default: the installed robots the tracks name; never a
    path from the file). The caller has already run (or skipped) the MuJoCo check."""
    from dyadbot.bus.errors import BusFault
    from dyadbot.bus.play import PlayOptions, play_trajectory
    from dyadbot.robot_choice import robots_for

    robots = robots_for(traj, robots)

    ports = parse_ports(port_specs, traj.robots)
    if not ports:
        raise InputError("give one --port ROBOT=PATH per robot, e.g. --port desk-dxl=/dev/ttyUSB0")
    for path in ports.values():
        require_port(path)
    quiet = bool(getattr(args, "quiet", False))
    telemetry = getattr(args, "telemetry", None)
    if telemetry:
        parent = Path(telemetry).parent
        if str(parent) and not parent.is_dir():
            raise InputError(f"--telemetry {telemetry}: folder {parent} does not exist")
    given_rate = getattr(args, "control_rate", None)
    options = PlayOptions(
        settings=_settings(args),
        daemon_rate_hz=_number(given_rate, "--control-rate", 1.0, 1000.0) if given_rate else None,
        stop_others_on_fault=not getattr(args, "no_stop_other", False),
        telemetry_path=telemetry,
        status=False if quiet else None,
        timeout_ms=getattr(args, "timeout_ms", None),
        retries=getattr(args, "retries", None),
    )
    try:
        report = play_trajectory(traj, ports, robots=robots, options=options)
    except BusFault as e:  # found while arming; torque is off again
        print(f"error: {e}", file=sys.stderr)
        return EXIT_FAULT
    return print_outcome(report, quiet)


def print_outcome(report, quiet: bool, lost_input: str | None = None) -> int:
    """A finished run's warnings, summary and how it ended, on stderr → its exit code.

    `lost_input`: the line to print when the run ended because its input went away."""
    for w in report.warnings:
        print(f"warning: {w}", file=sys.stderr)
    if not quiet:
        for line in report.summary_lines():
            print(line, file=sys.stderr)
    if report.fault:
        print(f"error: {report.fault}", file=sys.stderr)
    elif lost_input:
        print(f"error: {lost_input}", file=sys.stderr)
    elif report.interrupted:
        daemons = report.robots and all(str(r.port).startswith("daemon://") for r in report.robots.values())
        print(f"stopped: {report.stop_reason}; {'motors are' if daemons else 'torque is'} off", file=sys.stderr)
    return report.exit_code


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
        _check(traj, robots)
    return play_on_ports(traj, args.port, args, robots)


def _dry_run(traj, args, robots) -> int:
    from dyadbot.bus.emulator import BusEmulator
    from dyadbot.seats import seat_keys

    keys = seat_keys(traj.robots)  # the robot of each seat, by its key (dyadbot.seats)
    names = list(parse_ports(args.port, traj.robots)) if args.port else list(keys)
    if not args.force:  # the same check as on hardware
        _check(traj, robots)
    by_key = dict(zip(keys, robots, strict=True))
    emulators = [BusEmulator.for_robot(by_key[n]).start() for n in names]
    try:
        specs = [f"{n}={e.path}" for n, e in zip(names, emulators, strict=True)]
        if not args.quiet:
            print("dry run: streaming to emulated buses " + ", ".join(specs), file=sys.stderr)
        return play_on_ports(traj, specs, args, robots)
    finally:
        for e in emulators:
            e.stop()


# --- scan ------------------------------------------------------------------------------------

def cmd_scan(args) -> int:
    from dyadbot.bus.scan import scan_port
    from dyadbot.bus.vendors.registry import protocols as known_protocols

    require_port(args.port, daemon_ok=False)
    protocols = known_protocols() if args.protocol == "all" else (args.protocol,)
    bauds = [int(_number(b, "--baud", 1, 10_000_000)) for b in args.baud.split(",")] if args.baud else None
    ids = _ids(args.ids)
    progress = None if args.quiet else (lambda msg: print(f"scanning {msg} ...", file=sys.stderr))
    found = scan_port(args.port, protocols, bauds, ids, timeout_ms=args.timeout_ms, progress=progress)
    for f in found:
        print(f.format())
    if not found:
        print(f"no servo answered on {args.port} (protocols {', '.join(protocols)}); check the power "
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
    fps = _number(args.fps, "--fps", 1.0, 1000.0)
    duration = _number(args.duration, "--duration", 0.05, 24 * 3600.0) if args.duration is not None else None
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
    faults = FaultPlan(drop_rate=_number(args.drop, "--drop", 0, 1), corrupt_rate=_number(args.corrupt, "--corrupt", 0, 1),
                       late_rate=_number(args.late, "--late", 0, 1), seed=args.seed)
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
    p.add_argument("--protocol", choices=("all", "dynamixel2", "feetech_sts"), default="all")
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
