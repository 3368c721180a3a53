"""`play_trajectory`: stream a Trajectory to one or more robots, safely, on a shared clock.

Order of work, so that bad input never moves anything: match the trajectory to the robots →
open and verify every bus → read every start pose (inside limits?) → only then arm (torque
on) and start one control thread per bus on one deadline clock. The startup move takes the
same time on every robot, so the trajectory starts together. SIGINT eases to rest (a second
one brakes and holds), SIGTERM brakes and holds; either way torque goes off.
"""

from __future__ import annotations

import contextlib
import signal
import sys
import threading
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from dyadbot.bus.clock import DeadlineClock
from dyadbot.bus.connect import AUTO, RobotBus, open_robot
from dyadbot.bus.errors import BusError
from dyadbot.bus.sampling import ticks_from_track, track_positions
from dyadbot.bus.stop import HOLD, REST, StopControl
from dyadbot.bus.streamer import Plan, RobotResult, RobotStreamer, StreamSettings
from dyadbot.bus.telemetry import TelemetryWriter, status_line
from dyadbot.robot import RobotDescription, load_robot
from dyadbot.trajectory import Trajectory

EXIT_OK, EXIT_FAULT, EXIT_INTERRUPTED = 0, 1, 130


@dataclass
class PlayOptions:
    settings: StreamSettings = field(default_factory=StreamSettings)
    rates: Mapping[str, float] | None = None  # per-robot control rate (Hz) overriding settings
    stop_others_on_fault: bool = True
    telemetry_path: str | Path | None = None  # JSON lines
    telemetry_every_s: float = 1.0
    status: bool | None = None  # live status line on stderr; None = only when stderr is a tty
    handle_signals: bool = True  # SIGINT/SIGTERM → soft stop (main thread only)
    stop_event: threading.Event | None = None  # set it to ease to rest and stop
    calibration: str | Mapping[str, object] = AUTO  # "auto", or robot name → Calibration / None
    timeout_ms: float | None = None  # override robot.toml [bus] timeout_ms
    retries: int | None = None  # override robot.toml [bus] retries
    on_armed: object = None  # callable(streamers) once torque is on (tests inject faults here)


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
                f"stopped ({r.stop_mode or '-'}: {r.stop_reason or '-'}), torque off on "
                f"{len(r.torque_off)}/{len(r.torque_off) + len(r.unanswered)} servos"
            )
        return lines


def _settings_for(opts: PlayOptions, name: str) -> StreamSettings:
    if opts.rates and name in opts.rates:
        return replace(opts.settings, rate_hz=float(opts.rates[name]))
    return opts.settings


def _robots(traj: Trajectory, ports: Mapping[str, str], robots) -> dict[str, RobotDescription]:
    given: dict[str, RobotDescription] = {}
    if isinstance(robots, Mapping):
        given = dict(robots)
    elif robots is not None:
        given = {r.name: r for r in robots}
    out = {}
    for name in ports:
        out[name] = given[name] if name in given else load_robot(name)
    return out


def play_trajectory(traj: Trajectory, ports: Mapping[str, str],
                    robots: Mapping[str, RobotDescription] | Sequence[RobotDescription] | None = None,
                    options: PlayOptions | None = None) -> PlayReport:
    """Stream `traj` to the robots named in `ports` (robot name → serial port path).

    Raises an InputError subclass (BusError, TrajectoryMismatchError, CalibrationError,
    RobotDescriptionError) before anything moves when the input is wrong. Faults while
    running are reported in the returned PlayReport after the robots have been stopped."""
    opts = options or PlayOptions()
    if not ports:
        raise BusError("no port given; name one per robot, e.g. --port desk-dxl=/dev/ttyUSB0")
    descriptions = _robots(traj, ports, robots)
    settings = {name: _settings_for(opts, name) for name in descriptions}
    targets = {name: ticks_from_track(traj.times, track_positions(traj, r), settings[name].dt)
               for name, r in descriptions.items()}

    control = StopControl(opts.stop_others_on_fault)
    opened: list[RobotBus] = []
    try:
        for name, robot in descriptions.items():
            cal = opts.calibration if opts.calibration == AUTO else opts.calibration.get(name, AUTO)  # type: ignore[union-attr]
            opened.append(open_robot(robot, ports[name], calibration=cal, timeout_ms=opts.timeout_ms,
                                     retries=opts.retries))
        streamers = [RobotStreamer(rb, settings[rb.robot.name], control) for rb in opened]
        starts = {st.name: st.read_start_pose() for st in streamers}
        for st in streamers:
            st.check_alarms()
    except BaseException:
        for rb in opened:
            rb.close()
        raise

    startup = max(st.startup_duration(starts[st.name], targets[st.name][0]) for st in streamers)
    plans = {st.name: Plan.build(st.limiter_clamp(starts[st.name]), startup, targets[st.name],
                                 st.settings.dt) for st in streamers}
    warnings = [w for rb in opened for w in rb.bus.warnings]
    with _signals(control, opts.handle_signals):
        armed: list[RobotStreamer] = []
        try:
            for st in streamers:
                armed.append(st)
                st.arm()
            if callable(opts.on_armed):
                opts.on_armed(streamers)
        except BaseException:  # nothing has moved yet: torque off what was armed, close, re-raise
            for st in armed:
                with contextlib.suppress(Exception):
                    st.torque_off()
            for rb in opened:
                rb.close()
            raise
        try:
            _run_threads(streamers, plans, starts, control, opts)
        finally:
            for rb in opened:
                rb.close()
    warnings += sorted({w for st in streamers for w in st.result.warnings})
    report = PlayReport({st.name: st.result for st in streamers}, interrupted=control.interrupted,
                        stop_reason=control.reason, fault=control.first_fault, warnings=warnings)
    errors = [st.result.error for st in streamers if st.result.error is not None]
    if errors:
        raise errors[0]
    return report


def _run_threads(streamers: list[RobotStreamer], plans: dict[str, Plan], starts: dict[str, np.ndarray],
                 control: StopControl, opts: PlayOptions) -> None:
    t0 = time.monotonic() + 0.02  # one start time for every bus
    clocks = {st.name: DeadlineClock(t0, st.settings.dt, 2.0 if st.settings.skip_missed else None)
              for st in streamers}
    threads = [threading.Thread(target=st.run, args=(clocks[st.name], plans[st.name],
                                                     st.limiter_clamp(starts[st.name])),
                                name=f"stream {st.name}", daemon=True) for st in streamers]
    show_status = sys.stderr.isatty() if opts.status is None else opts.status
    writer = TelemetryWriter(opts.telemetry_path) if opts.telemetry_path else None
    total = max(len(plans[st.name].positions) * st.settings.dt for st in streamers)
    old_interval = sys.getswitchinterval()
    sys.setswitchinterval(min(old_interval, 0.0002))  # hand the GIL over quickly between the buses
    for th in threads:
        th.start()
    next_report = time.monotonic() + opts.telemetry_every_s
    first_tick = {st.name: 0 for st in streamers}
    try:
        while any(th.is_alive() for th in threads):
            next(th for th in threads if th.is_alive()).join(timeout=0.1)
            if opts.stop_event is not None and opts.stop_event.is_set():
                control.request(REST, "stop requested")
            now = time.monotonic()
            if show_status:
                parts = {st.name: st.stats.window(max(0, len(st.stats.starts) - 200)) for st in streamers}
                print("\r" + status_line(parts, max(0.0, now - t0), total)[:200], end="",
                      file=sys.stderr, flush=True)
            if writer and now >= next_report:
                next_report = now + opts.telemetry_every_s
                for st in streamers:
                    w = st.stats.window(first_tick[st.name])
                    first_tick[st.name] = len(st.stats.starts)
                    writer.write({"type": "telemetry", "robot": st.name, "t": round(now - t0, 3),
                                  **w, **st.bus.counters.as_dict()})
    except BaseException:
        control.request(HOLD, "interrupted")
        control.interrupted = True
        for th in threads:
            th.join(timeout=5.0)
        raise
    finally:
        sys.setswitchinterval(old_interval)
        if show_status:
            print(file=sys.stderr)
        if writer:
            for st in streamers:
                r = st.result
                writer.write({"type": "summary", "robot": st.name, "completed": r.completed,
                              "fault": r.fault, "stop_mode": r.stop_mode, "stop_reason": r.stop_reason,
                              "torque_off": r.torque_off, "unanswered": r.unanswered,
                              **st.stats.window(), **st.bus.counters.as_dict()})
            writer.close()


@contextlib.contextmanager
def _signals(control: StopControl, enabled: bool):
    """SIGINT → ease to rest (twice → hold); SIGTERM → hold. Restored afterwards."""
    if not enabled or threading.current_thread() is not threading.main_thread():
        yield
        return

    def on_int(signum, frame):
        control.interrupted = True
        control.request(HOLD if control.mode == REST else REST, "interrupted (Ctrl-C)")

    def on_term(signum, frame):
        control.interrupted = True
        control.request(HOLD, "terminated (SIGTERM)")

    old = {sig: signal.signal(sig, h) for sig, h in ((signal.SIGINT, on_int), (signal.SIGTERM, on_term))}
    try:
        yield
    finally:
        for sig, h in old.items():
            signal.signal(sig, h)
