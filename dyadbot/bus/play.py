"""`play_trajectory`: stream a Trajectory to robots on serial buses, safely, on a shared clock.

(`dyadbot.drive.play_trajectory` picks between these buses and Reachy Mini daemons;
`match_seats` and `play_on_buses` are the two halves it calls.)

The control loops run in a bus process of their own (`dyadbot.bus.server`), which owns and
locks the ports; this process feeds and supervises it (`dyadbot.bus.client`). Order of work,
so that bad input never moves anything: match the trajectory to the robots → open the
telemetry file → (bus process) lock, open and verify every bus → read every start pose
(inside limits?) → only then arm (torque on, Bus Watchdog on) and start one control thread
per bus on one deadline clock. The startup move takes the same time on every robot, so the
trajectory starts together. SIGINT and SIGTERM brake and hold, then torque goes off (within
0.5 s); if this process dies, the bus process does the same; if the bus process dies, this
one turns torque off itself.
"""

from __future__ import annotations

import sys
import threading
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path

from dyadbot.bus.client import BusClient
from dyadbot.bus.connect import AUTO
from dyadbot.bus.errors import BusError, TrajectoryMismatchError
from dyadbot.bus.sampling import ticks_from_track, track_positions
from dyadbot.bus.session import SessionSpec, TrajectoryPlan
from dyadbot.bus.signals import stop_on_signals
from dyadbot.bus.stop import REST
from dyadbot.bus.streamer import RobotResult, StreamSettings
from dyadbot.bus.telemetry import TelemetryWriter, print_status_line
from dyadbot.robot import RobotDescription, installed_robot
from dyadbot.seats import seat_keys, seat_of, split_key
from dyadbot.serial_path import is_daemon_address
from dyadbot.trajectory import Trajectory

EXIT_OK, EXIT_FAULT, EXIT_INTERRUPTED = 0, 1, 130


@dataclass
class PlayOptions:
    settings: StreamSettings = field(default_factory=StreamSettings)
    rates: Mapping[str, float] | None = None  # per-robot (seat key) control rate (Hz) overriding settings
    daemon_rate_hz: float | None = None  # Reachy Mini daemons' stream rate (default: their 50 Hz loop)
    stop_others_on_fault: bool = True
    telemetry_path: str | Path | None = None  # JSON lines
    telemetry_every_s: float = 1.0
    status: bool | None = None  # live status line on stderr; None = only when stderr is a tty
    handle_signals: bool = True  # SIGINT/SIGTERM → soft stop (main thread only)
    stop_event: threading.Event | None = None  # set it to ease to rest and stop
    calibration: str | Mapping[str, object] = AUTO  # "auto", or robot name → Calibration / None
    timeout_ms: float | None = None  # override robot.toml [bus] timeout_ms
    retries: int | None = None  # override robot.toml [bus] retries
    on_armed: object = None  # callable(robot names) once torque is on (tests inject faults here)


@dataclass
class PlayReport:
    robots: dict[str, RobotResult]
    interrupted: bool = False
    stop_reason: str = ""
    fault: str | None = None
    warnings: list[str] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        return self.fault is None and not self.interrupted

    @property
    def exit_code(self) -> int:
        return EXIT_FAULT if self.fault else EXIT_INTERRUPTED if self.interrupted else EXIT_OK

    def summary_lines(self) -> list[str]:
        lines = []
        for name, r in self.robots.items():
            t = r.telemetry
            lines.append(
                f"{name} on {r.port}: {r.ticks} ticks at {t.get('rate_hz', 0):.1f} Hz "
                f"(target {t.get('target_hz', 0):.0f}), jitter p50 {t.get('jitter_p50_ms', 0):.2f} ms "
                f"p99 {t.get('jitter_p99_ms', 0):.2f} ms, missed {t.get('missed_deadlines', 0)}, "
                f"retries {t.get('read_retries', 0)}, max error {t.get('error_max_rad', 0):.3f} rad; "
                f"stopped ({r.stop_mode or '-'}: {r.stop_reason or '-'}), " + _off_text(r)
            )
        return lines


def _off_text(r) -> str:
    """How a robot's stop ended: torque off per servo (a bus), motors off (a daemon)."""
    if is_daemon_address(r.port):
        return "motors off" if r.torque_off and not r.unanswered else "motors NOT confirmed off"
    return f"torque off on {len(r.torque_off)}/{len(r.torque_off) + len(r.unanswered)} servos"


def _settings_for(opts: PlayOptions, name: str) -> StreamSettings:
    if opts.rates and name in opts.rates:
        return replace(opts.settings, rate_hz=float(opts.rates[name]))
    return opts.settings


def _units(traj: Trajectory, ports: Mapping[str, str], robots) -> dict[str, tuple[int, RobotDescription]]:
    """Seat and robot of every key of `ports` (a robot name, or NAME@SEAT where two seats share
    a name: `dyadbot.seats`), re-keyed as the seats' own keys. The robots are the given ones
    (one per track in seat order, or matched by name), else the installed robot of each
    track's name — never a path."""
    names = traj.robots
    per_seat: list[RobotDescription] | None = None
    by_name: dict[str, RobotDescription] = {}
    if isinstance(robots, Mapping):
        by_name = dict(robots)
    elif robots is not None:
        robots = list(robots)
        if [r.name for r in robots] == list(names):
            per_seat = robots
        else:
            by_name = {r.name: r for r in robots}
    keys = seat_keys(names)
    out: dict[str, tuple[int, RobotDescription]] = {}
    for key in ports:
        if split_key(key)[0] not in names:
            raise TrajectoryMismatchError(
                f"the trajectory has no track for robot {split_key(key)[0]!r} (it has {', '.join(names)}); "
                "retarget the motion for it or choose the matching --port names")
        try:
            seat = seat_of(key, names)
        except ValueError as e:
            raise TrajectoryMismatchError(f"port of {key!r}: {e}") from None
        name = names[seat]
        robot = per_seat[seat] if per_seat else by_name[name] if name in by_name else installed_robot(name)
        if keys[seat] in out:
            raise TrajectoryMismatchError(f"two ports are given for {keys[seat]!r}")
        out[keys[seat]] = (seat, robot)
    return out


def _where(ports: Mapping[str, str], traj: Trajectory) -> dict[str, str]:
    """`ports` keyed by the seats' own keys (as `_units` keys them)."""
    keys = seat_keys(traj.robots)
    return {keys[seat_of(k, traj.robots)]: v for k, v in ports.items()}


def match_seats(traj: Trajectory, ports: Mapping[str, str],
                robots: Mapping[str, RobotDescription] | Sequence[RobotDescription] | None = None,
                ) -> tuple[dict[str, tuple[int, RobotDescription]], dict[str, str]]:
    """`ports` (robot name or NAME@SEAT → where) matched to the trajectory's seats: (seat key →
    (seat, robot), seat key → where). Bad input raises before anything is contacted."""
    if not ports:
        raise BusError("no port given; name one per robot, e.g. --port desk-dxl=/dev/ttyUSB0")
    return _units(traj, ports, robots), _where(ports, traj)


def play_trajectory(traj: Trajectory, ports: Mapping[str, str],
                    robots: Mapping[str, RobotDescription] | Sequence[RobotDescription] | None = None,
                    options: PlayOptions | None = None) -> PlayReport:
    """Stream `traj` to the robots named in `ports`: robot name (or NAME@SEAT where two robots
    share a name) → serial port path. Reachy Mini daemons (`daemon://HOST:PORT`) are played by
    `dyadbot.drive.play_trajectory`, which takes either kind.

    Raises an InputError subclass (BusError, TrajectoryMismatchError, CalibrationError,
    RobotDescriptionError, PortBusyError) before anything moves when the input is wrong.
    Faults while running are reported in the returned PlayReport after the robots have been
    stopped."""
    units, ports = match_seats(traj, ports, robots)
    daemons = [k for k, v in ports.items() if is_daemon_address(v)]
    if daemons:
        raise BusError(f"{', '.join(daemons)} on a Reachy Mini daemon: dyadbot.bus plays serial buses; "
                       "play daemons with dyadbot.drive.play_trajectory")
    return play_on_buses(traj, units, ports, options or PlayOptions())


def play_on_buses(traj: Trajectory, units: Mapping[str, tuple[int, RobotDescription]],
                  ports: Mapping[str, str], opts: PlayOptions) -> PlayReport:
    """Play `traj` on the robots `units` (seat key → (seat, robot), from `match_seats`) on the
    serial ports `ports` (seat key → path), in a bus process of their own."""
    settings = {key: _settings_for(opts, key) for key in units}
    targets = {key: ticks_from_track(traj.times, track_positions(traj, r, seat), settings[key].dt)
               for key, (seat, r) in units.items()}
    writer = TelemetryWriter(opts.telemetry_path) if opts.telemetry_path else None  # before anything moves
    spec = SessionSpec([r for _, r in units.values()], dict(ports), settings, opts.stop_others_on_fault,
                       opts.calibration, opts.timeout_ms, opts.retries, keys=list(units))
    client = None
    try:
        client = BusClient(spec)
        with stop_on_signals(client.control, opts.handle_signals):
            client.open()
            if client.control.interrupted:  # Ctrl-C while the buses were verified: nothing moves
                return PlayReport({}, interrupted=True, stop_reason=client.control.reason,
                                  warnings=client.warnings)
            show_status = sys.stderr.isatty() if opts.status is None else opts.status
            t0, total = client.start({n: TrajectoryPlan(t) for n, t in targets.items()},
                                     status_every_s=0.1 if show_status else None,
                                     telemetry_every_s=opts.telemetry_every_s if writer else None)
            if callable(opts.on_armed):
                opts.on_armed(list(units))
            _supervise(client, opts, writer, t0, total or 0.0, show_status)
    finally:
        if client is not None:
            client.close()
        if writer and (client is None or not client.armed):
            writer.discard()  # nothing moved: no output
        elif writer:
            _write_summaries(writer, client)
            writer.close()
    return run_report(client.results, client.control, client.warnings)


def run_report(results: Mapping[str, RobotResult], control, warnings: list[str]) -> PlayReport:
    """How a run that started ended (`results` per robot, its `StopControl`); an exception a
    robot's control loop met is raised instead, after the stop."""
    report = PlayReport(dict(results), interrupted=control.interrupted, stop_reason=control.reason,
                        fault=control.first_fault, warnings=warnings)
    errors = [r.error for r in results.values() if r.error is not None]
    if errors:
        raise errors[0]
    return report


def _supervise(client: BusClient, opts: PlayOptions, writer: TelemetryWriter | None, t0: float,
               total: float, show_status: bool) -> None:
    """Until the run is over: stop requests, the status line, telemetry lines."""
    control = client.control
    try:
        while not client.wait(0.05 if show_status or writer else 0.1):
            if opts.stop_event is not None and opts.stop_event.is_set():
                control.request(REST, "stop requested")
            if show_status and client.status:
                print_status_line({n: v["recent"] for n, v in client.status.items()}, client.status_t, total)
            if writer:
                _write_telemetry(writer, client)
    except BaseException:
        control.interrupt("interrupted")
        client.wait(5.0)
        raise
    finally:
        if show_status:
            print(file=sys.stderr)


def _write_telemetry(writer: TelemetryWriter, client: BusClient) -> None:
    """Telemetry lines as they come; a file that stops taking them stops the robots (hold)."""
    while not client.telemetry.empty():
        t, per_robot = client.telemetry.get()
        for name, w in per_robot.items():
            failed = writer.try_write({"type": "telemetry", "robot": name, "t": round(t, 3), **w})
            if failed:
                client.control.stop_for("telemetry", failed)


def _write_summaries(writer: TelemetryWriter, client: BusClient | None) -> None:
    if client is None:
        return
    _write_telemetry(writer, client)
    for name, r in client.results.items():
        writer.try_write({"type": "summary", "robot": name, "completed": r.completed,
                          "fault": r.fault, "stop_mode": r.stop_mode, "stop_reason": r.stop_reason,
                          "torque_off": r.torque_off, "unanswered": r.unanswered, **r.telemetry, **r.bus})
