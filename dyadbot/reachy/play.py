"""`play_on_daemons`: a Trajectory played on Reachy Minis through their daemons.

Reached through `dyadbot.drive.play_trajectory` when its ports are `daemon://HOST:PORT`
addresses, with the same options, report and exit codes as on serial buses. Each robot's
servo angles are turned into the task-space targets the daemon takes (the stage's forward
kinematics, at the daemon's control rate) before anything is contacted; then
`DaemonSession` opens, starts and runs them. SIGINT and SIGTERM brake and hold, then the
motors go off (handlers restored afterwards); the end of the trajectory and a stop request
ease to rest first.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Mapping
from dataclasses import replace

from dyadbot.bus.play import PlayOptions, PlayReport, run_report
from dyadbot.bus.sampling import ticks_from_track, track_positions
from dyadbot.bus.signals import stop_on_signals
from dyadbot.bus.stop import HOLD, REST
from dyadbot.bus.telemetry import TelemetryWriter, print_status_line
from dyadbot.reachy.driver import DAEMON_RATE_HZ, TaskPlan
from dyadbot.reachy.session import DaemonSession
from dyadbot.reachy.targets import ReachyLayout
from dyadbot.robot import RobotDescription
from dyadbot.trajectory import Trajectory


def play_on_daemons(traj: Trajectory, units: Mapping[str, tuple[int, RobotDescription]],
                    addresses: Mapping[str, str], opts: PlayOptions) -> PlayReport:
    """Play `traj` on the robots `units` (seat key → (seat, robot)) through the daemons at
    `addresses` (seat key → `daemon://HOST:PORT`). Bad input raises before anything moves."""
    settings = {k: replace(opts.settings, rate_hz=float(opts.rates[k]) if opts.rates and k in opts.rates
                           else opts.daemon_rate_hz or DAEMON_RATE_HZ) for k in units}
    plans = {}
    for key, (seat, robot) in units.items():
        q = ticks_from_track(traj.times, track_positions(traj, robot, seat), settings[key].dt)
        plans[key] = TaskPlan(*ReachyLayout.of(robot, key).split(q))
    session = DaemonSession({k: r for k, (_, r) in units.items()}, addresses, settings, opts.stop_others_on_fault)
    writer = TelemetryWriter(opts.telemetry_path) if opts.telemetry_path else None  # before anything moves
    control = session.control
    try:
        with stop_on_signals(control, opts.handle_signals):
            session.open()
            if control.interrupted:  # Ctrl-C while the daemons were reached: nothing moved
                return PlayReport({}, interrupted=True, stop_reason=control.reason, warnings=session.warnings)
            session.start(plans)
            if session.started:
                if callable(opts.on_armed):
                    opts.on_armed(list(units))
                _supervise(session, opts, writer, max(p.n_ticks * settings[k].dt for k, p in plans.items()))
    finally:
        if session.alive():  # an exception here (a callback, a bug) leaves nothing driving
            control.request(HOLD, "an error in dyadbot stopped the run")
            while session.alive():
                session.join(0.1)
        session.close()
        if writer and not session.armed:
            writer.discard()  # nothing moved: no output
        elif writer:
            _write_summaries(writer, session)
            writer.close()
    results = (session.results if session.started  # else: stopped during the start move, motors off
               else {k: r.result for k, r in session.robots.items() if r.armed})
    return run_report(results, control, session.warnings)


def _supervise(session: DaemonSession, opts: PlayOptions, writer: TelemetryWriter | None, total: float) -> None:
    """Until every robot has stopped: stop requests, the status line, telemetry lines."""
    control = session.control
    show = sys.stderr.isatty() if opts.status is None else opts.status
    first = {k: 0 for k in session.robots}
    next_line = time.monotonic() + opts.telemetry_every_s
    try:
        while session.alive():
            session.join(0.05 if show or writer else 0.1)
            if opts.stop_event is not None and opts.stop_event.is_set():
                control.request(REST, "stop requested")
            if show:
                print_status_line({k: r.stats.recent(50) for k, r in session.robots.items()},
                                  time.monotonic() - session.t0, total)
            if writer and time.monotonic() >= next_line:
                next_line += opts.telemetry_every_s
                _write_telemetry(writer, session, first)
    except BaseException:
        control.interrupt("interrupted")
        session.join(5.0)
        raise
    finally:
        if show:
            print(file=sys.stderr)


def _write_telemetry(writer: TelemetryWriter, session: DaemonSession, first: dict[str, int]) -> None:
    """One line per robot since the last; a file that stops taking them stops the robots (hold)."""
    t = time.monotonic() - (session.t0 or time.monotonic())
    for key, r in session.robots.items():
        window = {**r.stats.window(first[key]), **r.counters()}
        first[key] = len(r.stats.starts)
        failed = writer.try_write({"type": "telemetry", "robot": key, "t": round(t, 3), **window})
        if failed:
            session.control.stop_for("telemetry", failed)


def _write_summaries(writer: TelemetryWriter, session: DaemonSession) -> None:
    for key, r in session.results.items():
        writer.try_write({"type": "summary", "robot": key, "completed": r.completed, "fault": r.fault,
                          "stop_mode": r.stop_mode, "stop_reason": r.stop_reason, "motors_off": not r.unanswered,
                          "torque_off": r.torque_off, "unanswered": r.unanswered, "startup_s": session.startup_s,
                          **r.telemetry, **r.bus})
