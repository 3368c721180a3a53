"""`run_live`, the live loop: audio source → LiveGenerator → streaming retarget → goal feeds →
servo buses. This module puts the run together and supervises it; the parts are elsewhere
(options, report, compute, telemetry, displays, robots, probes in `dyadbot.live`).

Threads: the audio source's own (a file paced in real time, or PortAudio's callbacks), one
compute thread (features, voice activity, one generator step per window, poses, retarget of
every robot, goals into each robot's `GoalFeed`), and the calling thread, which supervises:
signals, telemetry, the viewer, and the end of the run. The control loops (one
`RobotStreamer` per bus, unchanged safety) run in the bus process (`dyadbot.bus.live_play`),
so that the model's compute never holds a GIL they need.

Goals are due at a **playout delay** after the sound they answer (`dyadbot.live.compute`:
adaptive, moved by at most 2 % so that motion never jumps; `delay_s` fixes it). A goal not
ready by its tick is never played late: the feed blends to the idle motion and back (an "idle" event in telemetry and
on stderr). Every way the run ends goes through the streamers' soft stop and torque off:
the end of the recording (ease to rest), Ctrl-C and SIGTERM (hold), the audio input lost
(ease to rest), a bus fault or a telemetry file that stops taking lines (hold, both robots by default),
an exception in the compute thread (hold, then re-raised).
"""

from __future__ import annotations

import dataclasses
import sys
import time
from collections.abc import Mapping

from dyadbot.bus.feed import FeedEvent
from dyadbot.bus.live_play import RemoteFeed
from dyadbot.bus.play import PlayOptions
from dyadbot.bus.signals import stop_on_signals
from dyadbot.bus.stop import REST
from dyadbot.bus.telemetry import TelemetryWriter
from dyadbot.generator.engine import GenerationSettings
from dyadbot.generator.model import GeneratorModel
from dyadbot.live.compute import Compute, playout_delay
from dyadbot.live.displays import Displays, open_viewer, open_web
from dyadbot.live.generator import LiveGenerator
from dyadbot.live.idle import IdleMotion
from dyadbot.live.latency import LatencyLog
from dyadbot.live.options import LiveOptions
from dyadbot.live.probes import cpu_s, rss_mb
from dyadbot.live.report import LiveReport
from dyadbot.live.robots import open_robots
from dyadbot.live.telemetry import LiveTelemetry
from dyadbot.robot import RobotDescription
from dyadbot.seats import seat_keys
from retarget.streaming import StreamRetargeter

__all__ = ["LiveOptions", "LiveReport", "run_live"]


def run_live(source, model: GeneratorModel, robots: list[RobotDescription], ports: Mapping[str, str],
             settings: GenerationSettings | None = None,
             options: LiveOptions | None = None) -> LiveReport:
    """Drive the robots named in `ports` from `source` until it ends or the run is stopped.

    Person A drives robots[0], person B robots[1]. Raises an InputError before anything
    moves when the input is wrong; faults while running are in the report (after the stop)."""
    opts = options or LiveOptions()
    note = opts.note or _stderr_note
    gen = LiveGenerator(model, settings, sr=source.sr, channels=source.channels,
                        pitch_margin_s=opts.pitch_margin_s)
    delay, adaptive = playout_delay(gen.budget.playout_s, getattr(source, "block", 0) / source.sr, opts)
    play = dataclasses.replace(opts.play, settings=dataclasses.replace(opts.play.settings,
                                                                       rate_hz=opts.rate_hz))
    keys = seat_keys([r.name for r in robots])  # robots are keyed by seat (dyadbot.seats)
    people = {k: i for i, k in enumerate(keys) if k in ports}
    writer = TelemetryWriter(opts.telemetry_path) if opts.telemetry_path else None  # before anything moves
    buses = _open_buses(robots, ports, play, gen, writer)
    log = LatencyLog(source.sr, onsets=opts.onsets)
    report = LiveReport({}, delay)
    feeds = _feeds(robots, people, opts, log, report, note)
    retargeters = {k: StreamRetargeter(robots[i], model.fps, opts.rate_hz) for k, i in people.items()}
    compute = Compute(source, gen, people, retargeters, feeds, log, buses.control, delay,
                      opts.slow_step_s, adaptive)
    displays = _open_displays([robots[i] for i in people.values()], opts, note, buses, writer)
    show = sys.stderr.isatty() if opts.status is None else opts.status
    with stop_on_signals(buses.control, play.handle_signals):
        _start(buses, feeds, displays, writer)
        _supervise(source, buses, feeds, compute, log, displays, writer, show, opts, report)
    if report.error is not None:
        raise report.error
    return report


def _stderr_note(message: str) -> None:
    print(f"note: {message}", file=sys.stderr, flush=True)


def _discard(writer: TelemetryWriter | None) -> None:
    if writer:
        writer.discard()


def _open_buses(robots: list[RobotDescription], ports: Mapping[str, str], play: PlayOptions,
                gen: LiveGenerator, writer: TelemetryWriter | None):
    """Open and verify every bus (nothing moves), then warm the generator up; on any failure
    what was opened is closed and the telemetry file discarded."""
    try:
        buses = open_robots(robots, ports, play)
        buses.open()
    except BaseException:
        _discard(writer)
        raise
    try:
        gen.warm_up()
    except BaseException:
        buses.close()
        _discard(writer)
        raise
    return buses


def _feeds(robots: list[RobotDescription], people: Mapping[str, int], opts: LiveOptions,
           log: LatencyLog, report: LiveReport, note) -> dict[str, RemoteFeed]:
    """One goal feed per robot, idling on its calm idle motion; its events go into the report
    and the notes."""
    def on_event(name: str):
        def cb(ev: FeedEvent) -> None:
            report.events.append((name, ev))
            note(f"{name}: {ev.detail}")
        return cb

    return {n: RemoteFeed(IdleMotion(robots[people[n]]), capacity=int(opts.queue_s * opts.rate_hz),
                          blend_s=opts.blend_s, on_event=on_event(n), on_answer=log.answered)
            for n in people}


def _open_displays(robots: list[RobotDescription], opts: LiveOptions, note, buses,
                   writer: TelemetryWriter | None) -> Displays:
    """The window and the page asked for. The buses are open by now (nothing moves yet): if
    either fails to open (a taken port for the page: one line), what was opened is closed,
    the buses too, and the telemetry file discarded."""
    viewer = None
    try:
        viewer = open_viewer(robots, note) if opts.view else None
        return Displays(viewer, open_web(robots, opts.web, note) if opts.web is not None else None)
    except BaseException:
        if viewer:
            viewer.close()
        buses.close()
        _discard(writer)
        raise


def _start(buses, feeds: Mapping[str, RemoteFeed], displays: Displays,
           writer: TelemetryWriter | None) -> None:
    """Arm every servo and start the control loops (the bus closes itself if that fails)."""
    try:
        buses.start(feeds, status_every_s=0.03 if displays.watched else 0.25)
    except BaseException:
        displays.close()
        _discard(writer)
        raise


def _supervise(source, buses, feeds: Mapping[str, RemoteFeed], compute: Compute, log: LatencyLog,
               displays: Displays, writer: TelemetryWriter | None, show: bool, opts: LiveOptions,
               report: LiveReport) -> None:
    """The calling thread while the robots run: start the compute thread, then until the
    buses stop, the duration, the displays and the telemetry; every way out stops everything
    and fills the report."""
    control = buses.control
    t_start, cpu0 = time.monotonic(), cpu_s()
    report.rss_mb.append((0.0, rss_mb()))
    compute.thread.start()
    if opts.on_started:
        opts.on_started(buses)
    telemetry = LiveTelemetry(writer, buses, feeds, compute, log, every_s=opts.telemetry_every_s,
                              show=show, web=displays.web, t_start=t_start, cpu0=cpu0, rss=report.rss_mb)
    try:
        while buses.alive():
            buses.join(0.03 if displays.watched else 0.1)
            now = time.monotonic()
            log.update()
            if opts.max_s is not None and now - t_start >= opts.max_s:
                control.request(REST, f"--duration {opts.max_s:g} s reached")
            displays.show(buses, compute)
            telemetry.tick(now)
    except BaseException:
        control.interrupted = True
        buses.hold_and_wait("interrupted")
        raise
    finally:
        compute.stop.set()
        compute.thread.join(timeout=5.0)
        source.stop()
        buses.close()
        displays.close()
        telemetry.end_status()
        _fill(report, buses, feeds, compute, log, t_start, cpu0)
        telemetry.close(report)


def _fill(report: LiveReport, buses, feeds: Mapping[str, RemoteFeed], compute: Compute,
          log: LatencyLog, t_start: float, cpu0: float) -> None:
    """The report at the end of the run, from the buses, the compute thread and the log."""
    control = buses.control
    report.wall_s = time.monotonic() - t_start
    report.cpu_s = cpu_s() - cpu0
    report.rss_mb.append((round(report.wall_s, 2), round(rss_mb(), 1)))
    log.update(done=True)
    report.robots = buses.results
    report.interrupted = control.interrupted
    report.stop_reason = control.reason
    report.fault = control.first_fault
    report.audio_error = compute.audio_error
    report.error = compute.error
    report.ended = compute.ended
    report.steps = len(compute.step_s)
    report.frames = compute.frames
    report.step_s = list(compute.step_s)
    report.delays_s = list(compute.delays)
    report.latency = list(log.window_parts)
    report.onsets = list(log.onsets)
    report.feeds = buses.final_feeds or {n: f.stats.as_dict() for n, f in feeds.items()}
    report.warnings = buses.warnings
