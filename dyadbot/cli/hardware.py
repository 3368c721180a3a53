"""The hardware arguments of every command that drives robots, in one place.

`--port` (serial port or Reachy Mini daemon per robot), the bus settings (`--control-rate`,
`--realtime`, `--fault-after-ms`, `--timeout-ms`, `--retries`, `--telemetry`), the MuJoCo
check before hardware moves, and the end-of-run report. The commands build typed options here
(`play_options`) and pass those on; nothing below the CLI reads the argparse namespace.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

from dyadbot.cli.common import number
from dyadbot.errors import InputError

EXIT_FAULT = 1
PORT_HELP = ("where each robot is: ROBOT=SERIAL_PORT (desk-dxl=/dev/ttyUSB0) or, for a Reachy Mini, "
             "ROBOT=daemon://HOST:PORT (its reachy-mini-daemon); two robots of one name: give ROBOT=... "
             "twice (seats in order) or ROBOT@SEAT=... (seat 0 or 1). Repeatable")


def require_port(path: str, daemon_ok: bool = True) -> None:
    """A serial port that exists, or (`daemon_ok`) a Reachy Mini daemon (`daemon://HOST:PORT`)
    that answers and runs: checked before any long work, so a wrong one is one line, exit 2."""
    from dyadbot.bus.errors import PortNotFoundError
    from dyadbot.reachy.address import DaemonAddress, looks_like_url
    from dyadbot.serial_path import is_daemon_address, serial_port_problem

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


def stream_settings(args):
    """The serial buses' StreamSettings from --control-rate, --realtime, --fault-after-ms."""
    from dyadbot.bus.streamer import StreamSettings

    rate = number(getattr(args, "control_rate", None) or 100.0, "--control-rate", 1.0, 1000.0)
    return StreamSettings(rate_hz=rate, realtime=bool(getattr(args, "realtime", False)),
                          fault_after_s=fault_after_arg(args))


def fault_after_arg(args) -> float:
    """--fault-after-ms → seconds (default: the streamer's 150 ms)."""
    from dyadbot.bus.streamer import StreamSettings

    value = getattr(args, "fault_after_ms", None)
    if value is None:
        return StreamSettings().fault_after_s
    return number(value, "--fault-after-ms", 20, 5000) / 1000.0


def check_before_hardware(traj, robots) -> None:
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


def play_options(args):
    """The PlayOptions of play, replay --port, run --port and demo's hardware arguments, built
    and checked here at the edge, so nothing below reads the argparse namespace."""
    from dyadbot.bus.play import PlayOptions

    quiet = bool(getattr(args, "quiet", False))
    telemetry = getattr(args, "telemetry", None)
    if telemetry:
        parent = Path(telemetry).parent
        if str(parent) and not parent.is_dir():
            raise InputError(f"--telemetry {telemetry}: folder {parent} does not exist")
    given_rate = getattr(args, "control_rate", None)
    return PlayOptions(
        settings=stream_settings(args),
        daemon_rate_hz=number(given_rate, "--control-rate", 1.0, 1000.0) if given_rate else None,
        stop_others_on_fault=not getattr(args, "no_stop_other", False),
        telemetry_path=telemetry,
        status=False if quiet else None,
        timeout_ms=getattr(args, "timeout_ms", None),
        retries=getattr(args, "retries", None),
    )


def play_on_ports(traj, port_specs: list[str] | None, options, robots=None) -> int:
    """Stream an in-memory trajectory to hardware (play, replay --port, run --port) with
    `options` from `play_options`; the exit code.

    `robots`: the robot of each track (default: the installed robots the tracks name; never a
    path from the file). The caller has already run (or skipped) the MuJoCo check."""
    from dyadbot.bus.errors import BusFault
    from dyadbot.drive import play_trajectory
    from dyadbot.robot_choice import robots_for

    robots = robots_for(traj, robots)
    ports = parse_ports(port_specs, traj.robots)
    if not ports:
        raise InputError("give one --port ROBOT=PATH per robot, e.g. --port desk-dxl=/dev/ttyUSB0")
    for path in ports.values():
        require_port(path)
    quiet = options.status is False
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


def finish_on_hardware(traj, report, args, robots=None) -> int:
    """After a check: stream to the `--port`s if any (only when the check passed, or with
    --force), and return the command's exit code (0 pass, 1 check failed)."""
    if getattr(args, "port", None):
        if not report.passed and not getattr(args, "force", False):
            raise InputError("the MuJoCo check failed (see above); refusing to drive hardware. "
                             "Fix the motion or pass --force if you are sure")
        return play_on_ports(traj, args.port, play_options(args), robots)
    return 0 if report.passed else 1
