"""The live loop: audio source → LiveGenerator → streaming retarget → goal feeds → servo buses.

Threads: the audio source's own (a file paced in real time, or PortAudio's callbacks), one
compute thread (features, voice activity, one generator step per window, poses, retarget of
every robot, goals into each robot's `GoalFeed`), and the calling thread, which supervises:
signals, telemetry, the viewer, and the end of the run. The control loops (one
`RobotStreamer` per bus, unchanged safety) run in the bus process (`dyadbot.bus.live_play`),
so that the model's compute never holds a GIL they need.

Goals are due at a **playout delay** after the sound they answer: what the model's structure
needs (`LiveGenerator.budget.playout_s`) plus one audio block plus an allowance for compute,
which adapts to the 95th percentile of the last ~10 s of compute time (+10 ms, within
`compute_allowance_s`..`max_allowance_s`) and moves by at most 2 % (20 ms per second, goals
repeated or skipped now and then) so that motion never jumps; `delay_s` fixes it. A goal not ready by its tick is never
played late: the feed blends to the idle motion and back (an "idle" event in telemetry and
on stderr). Every way the run ends goes through the streamers' soft stop and torque off:
the end of the recording (ease to rest), Ctrl-C and SIGTERM (hold), the audio input lost
(ease to rest), a bus fault or a telemetry file that stops taking lines (hold, both robots by default),
an exception in the compute thread (hold, then re-raised).
"""

from __future__ import annotations

import dataclasses
import resource
import sys
import threading
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field

import numpy as np

from dyadbot.bus.feed import FeedEvent
from dyadbot.bus.live_play import LiveBuses, RemoteFeed
from dyadbot.bus.play import EXIT_FAULT, EXIT_INTERRUPTED, EXIT_OK, PlayOptions, _signals
from dyadbot.bus.stop import HOLD, REST
from dyadbot.bus.streamer import RobotResult
from dyadbot.bus.telemetry import TelemetryWriter
from dyadbot.generator.assemble import to_poses
from dyadbot.generator.engine import GenerationSettings
from dyadbot.generator.model import GeneratorModel
from dyadbot.live.audio import AudioEnded, AudioInputLost
from dyadbot.live.generator import DEFAULT_PITCH_MARGIN_S, LiveGenerator
from dyadbot.live.idle import IdleMotion
from dyadbot.live.latency import LatencyLog, LatencyParts, summary
from dyadbot.robot import RobotDescription
from dyadbot.seats import seat_keys
from retarget.streaming import StreamRetargeter

SLEW = 0.02  # the playout delay moves by at most 20 ms per second (motion 2 % slower/faster)


@dataclass(frozen=True)
class LiveOptions:
    rate_hz: float = 100.0
    delay_s: float | None = None  # fixed playout delay; None: adaptive (see below)
    compute_allowance_s: float = 0.03  # least share of the adaptive delay for compute
    max_allowance_s: float = 0.3  # most share of the adaptive delay for compute
    blend_s: float = 0.4  # idle ↔ motion blend
    queue_s: float = 5.0  # most goals a feed holds, in seconds
    pitch_margin_s: float = DEFAULT_PITCH_MARGIN_S
    play: PlayOptions = field(default_factory=PlayOptions)  # bus settings, calibration, faults
    telemetry_path: str | None = None
    telemetry_every_s: float = 1.0
    status: bool | None = None  # one-line status on stderr; None: when stderr is a terminal
    note: Callable[[str], None] | None = None  # one-line notes (default: stderr)
    view: bool = False
    web: tuple[str, int] | None = None  # (host, port) of the `--web` page (dyadbot.view.live)
    onsets: tuple[int, ...] = ()  # input samples whose answer latency is measured
    slow_step_s: float = 0.0  # tests: extra seconds per generator step (starved compute)
    on_started: Callable[[LiveBuses], None] | None = None  # tests: once the robots run
    max_s: float | None = None  # ease to rest after this many seconds


@dataclass
class LiveReport:
    robots: dict[str, RobotResult]
    delay_s: float
    interrupted: bool = False
    stop_reason: str = ""
    fault: str | None = None
    audio_error: str | None = None
    error: BaseException | None = None
    ended: bool = False  # the recording was played to its end
    steps: int = 0
    frames: int = 0
    step_s: list[float] = field(default_factory=list)  # compute per generator push with output
    delays_s: list[float] = field(default_factory=list)  # playout delay in force, per window
    latency: list[LatencyParts] = field(default_factory=list)  # per window, its newest sound
    onsets: list[tuple[int, LatencyParts | None]] = field(default_factory=list)
    feeds: dict[str, dict] = field(default_factory=dict)
    events: list[tuple[str, FeedEvent]] = field(default_factory=list)
    wall_s: float = 0.0
    cpu_s: float = 0.0
    rss_mb: list[tuple[float, float]] = field(default_factory=list)  # (s since start, MB)
    warnings: list[str] = field(default_factory=list)

    def _delay_text(self) -> str:
        d = np.array(self.delays_s or [self.delay_s]) * 1e3
        if d.max() - d.min() < 1:
            return f"{d[0]:.0f} ms"
        return f"adaptive, {d.min():.0f}–{d.max():.0f} ms, median {np.median(d):.0f} ms"

    @property
    def cpu_cores(self) -> float:
        return self.cpu_s / self.wall_s if self.wall_s > 0 else 0.0

    @property
    def exit_code(self) -> int:
        if self.fault or self.audio_error:
            return EXIT_FAULT
        return EXIT_INTERRUPTED if self.interrupted else EXIT_OK

    def summary_lines(self) -> list[str]:
        lines = []
        lat = summary(self.latency)
        if lat:
            t = lat["total"]
            lines.append(f"latency, newest sound heard → first servo command: p50 {t['p50']:.0f} ms, "
                         f"p95 {t['p95']:.0f} ms (playout delay {self._delay_text()})")
        if self.step_s:
            s = np.array(self.step_s) * 1e3
            lines.append(f"generator: {self.steps} steps, compute per step p50 {np.percentile(s, 50):.0f} ms "
                         f"p99 {np.percentile(s, 99):.0f} ms; CPU {self.cpu_cores:.2f} cores over "
                         f"{self.wall_s:.1f} s")
        for name, f in self.feeds.items():
            lines.append(f"{name}: {f['goals_played']} goals played, {f['goals_late']} late (dropped), "
                         f"{f['idle_episodes']} idle episode(s), {f['idle_ticks']} idle ticks")
        for name, r in self.robots.items():
            lines.append(f"{name} on {r.port}: {r.ticks} ticks at {r.telemetry.get('rate_hz', 0):.1f} Hz, "
                         f"stopped ({r.stop_mode or '-'}: {r.stop_reason or '-'}), torque off on "
                         f"{len(r.torque_off)}/{len(r.torque_off) + len(r.unanswered)} servos")
        return lines


def _rss_mb() -> float:
    try:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith("VmRSS:"):
                    return int(line.split()[1]) / 1024.0
    except OSError:
        pass
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def _cpu_s() -> float:
    r = resource.getrusage(resource.RUSAGE_SELF)
    return r.ru_utime + r.ru_stime


class _Compute:
    """The compute thread: source blocks in, goals out."""

    def __init__(self, source, gen: LiveGenerator, people: Mapping[str, int],
                 retargeters: Mapping[str, StreamRetargeter], feeds: Mapping[str, RemoteFeed],
                 log: LatencyLog, control, delay_s: float, slow_step_s: float,
                 adaptive: tuple[float, float, float] | None = None):
        self.source, self.gen, self.people = source, gen, people
        self.retargeters, self.feeds, self.log = retargeters, feeds, log
        self.control, self.delay_s, self.slow = control, delay_s, slow_step_s
        self.adaptive = adaptive  # (structure's part, least and most allowance for compute)
        self.recent: list[float] = []
        self.delays: list[float] = []
        self.stop = threading.Event()
        self.error: BaseException | None = None
        self.audio_error: str | None = None
        self.ended = False
        self.step_s: list[float] = []
        self.frames = 0
        self.speaker = 0
        self.origin: float | None = None
        self.thread = threading.Thread(target=self._run, name="live compute", daemon=True)

    def _run(self) -> None:
        try:
            self.source.start()
            while not self.stop.is_set() and self.control.mode is None:
                try:
                    block = self.source.read(0.1)
                except AudioEnded:
                    self._emit(self.gen.finish(), self.gen.received, time.monotonic(), time.monotonic())
                    self.ended = True
                    return
                if block is None:
                    continue
                self.log.block(block)
                self._origin(block.captured - block.end / self.source.sr)
                t_a = time.monotonic()
                windows, heard = self.gen.push(block.samples)
                if windows and self.slow:
                    time.sleep(self.slow * len(windows))
                self._emit(windows, heard, block.delivered, t_a)
        except AudioInputLost as e:
            self.audio_error = str(e)
            self.control.request(REST, f"audio input lost: {e}")
        except BaseException as e:  # a bug: stop the robots, report it after the stop
            self.error = e
            self.control.request(HOLD, f"internal error in the live loop: {e!r}")
        finally:
            for f in self.feeds.values():
                f.close()

    def _origin(self, estimate: float) -> None:
        """Wall time of the input's sample 0: the least-delayed block's estimate (drift of a
        device clock moves it slowly; only moves of more than 2 ms are passed on)."""
        if self.origin is None or estimate < self.origin - 0.002 or estimate > self.origin + 0.05:
            first = self.origin is None
            self.origin = estimate
            for f in self.feeds.values():
                f.set_origin(estimate + self.delay_s, None if first else SLEW)

    def _adapt(self, took: float) -> None:
        """Adaptive playout delay: the structure's part plus the 95th percentile of the last
        ~10 s of compute (+10 ms), within [min, max]; moved at SLEW so motion never jumps."""
        if self.adaptive is None:
            return
        self.recent.append(took)
        del self.recent[:-75]
        if len(self.recent) < 8:
            return
        base, lo, hi = self.adaptive
        want = base + min(hi, max(lo, float(np.percentile(self.recent, 95)) + 0.010))
        if abs(want - self.delay_s) > 0.005 and self.origin is not None:
            self.delay_s = want
            for f in self.feeds.values():
                f.set_origin(self.origin + want, SLEW)

    def _emit(self, windows, heard: int, delivered: float, t_a: float) -> None:
        if not windows:
            return
        t_b = time.monotonic()
        self.step_s.append(t_b - t_a)
        del self.step_s[:-20000]
        spans = self.gen.engine.spans
        for win in windows:
            chunks = {}
            for name, person in self.people.items():
                poses, expr = to_poses(win.features[person], spans)
                # the speaking flags feed rules with a speaking term (Reachy Mini's antennas)
                chunks[name] = self.retargeters[name].push(poses, expr, win.start,
                                                           win.speaking[person])
            t_c = time.monotonic()
            timing = self.log.window(win.start, win.n_frames, heard, delivered, t_b, t_c)
            for name, c in chunks.items():
                self.feeds[name].put(c.first, c.positions, tag=timing)
            self._adapt(t_c - delivered)
            self.delays.append(self.delay_s)
            del self.delays[:-20000]
            self.frames += win.n_frames
            self.speaker = int(win.speaker[-1])


def open_robots(robots: list[RobotDescription], ports: Mapping[str, str], play: PlayOptions):
    """The live loop's handle on the robots: `LiveBuses` (servo buses, through the bus
    process) or, when the ports are Reachy Mini daemons, `dyadbot.reachy.live.DaemonRobots`
    (the same interface). One run drives one kind."""
    from dyadbot.bus.errors import BusError
    from dyadbot.reachy.address import is_daemon_address

    daemons = [k for k, v in ports.items() if is_daemon_address(v)]
    if not daemons:
        return LiveBuses(robots, ports, play)
    if len(daemons) != len(ports):
        raise BusError(f"{', '.join(daemons)} on a Reachy Mini daemon and "
                       f"{', '.join(k for k in ports if k not in daemons)} on a serial port: one run "
                       "drives either daemons or serial buses, not both")
    from dyadbot.reachy.live import DaemonRobots

    return DaemonRobots(robots, ports, play)


def _stderr_note(message: str) -> None:
    print(f"note: {message}", file=sys.stderr, flush=True)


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
    block_s = getattr(source, "block", 0) / source.sr
    base = gen.budget.playout_s + block_s
    delay = opts.delay_s if opts.delay_s is not None else base + opts.compute_allowance_s
    adaptive = None if opts.delay_s is not None else (base, opts.compute_allowance_s,
                                                      opts.max_allowance_s)
    play = dataclasses.replace(opts.play, settings=dataclasses.replace(opts.play.settings,
                                                                       rate_hz=opts.rate_hz))
    keys = seat_keys([r.name for r in robots])  # robots are keyed by seat (dyadbot.seats)
    people = {k: i for i, k in enumerate(keys) if k in ports}
    writer = TelemetryWriter(opts.telemetry_path) if opts.telemetry_path else None  # before anything moves
    try:
        buses = open_robots(robots, ports, play)
        buses.open()
    except BaseException:
        if writer:
            writer.discard()
        raise
    try:
        gen.warm_up()
    except BaseException:
        buses.close()
        if writer:
            writer.discard()
        raise
    idles = {k: IdleMotion(robots[i]) for k, i in people.items()}
    log = LatencyLog(source.sr, onsets=opts.onsets)
    report = LiveReport({}, delay)

    def on_event(name: str):
        def cb(ev: FeedEvent) -> None:
            report.events.append((name, ev))
            note(f"{name}: {ev.detail}")
        return cb

    feeds = {n: RemoteFeed(idles[n], capacity=int(opts.queue_s * opts.rate_hz), blend_s=opts.blend_s,
                           on_event=on_event(n), on_answer=log.answered) for n in people}
    retargeters = {k: StreamRetargeter(robots[i], model.fps, opts.rate_hz) for k, i in people.items()}
    compute = _Compute(source, gen, people, retargeters, feeds, log, buses.control, delay,
                       opts.slow_step_s, adaptive)
    viewer = None
    if opts.view:
        from dyadbot.live.viewer import LiveViewer

        viewer = LiveViewer.open([robots[i] for i in people.values()], note)
    web = None
    if opts.web is not None:  # a taken port is one line before anything moves
        from dyadbot.view.live import LiveWebView
        from dyadbot.view.server import ServeOptions

        try:
            web = LiveWebView.open([robots[i] for i in people.values()],
                                   ServeOptions(host=opts.web[0], port=opts.web[1]), note)
        except BaseException:
            if viewer:
                viewer.close()
            buses.close()
            if writer:
                writer.discard()
            raise
    watched = viewer is not None or web is not None
    show = sys.stderr.isatty() if opts.status is None else opts.status
    control = buses.control
    with _signals(control, play.handle_signals):
        try:
            buses.start(feeds, status_every_s=0.03 if watched else 0.25)
        except BaseException:
            if viewer:
                viewer.close()
            if web:
                web.close()
            if writer:
                writer.discard()
            raise
        t_start, cpu0 = time.monotonic(), _cpu_s()
        report.rss_mb.append((0.0, _rss_mb()))
        compute.thread.start()
        if opts.on_started:
            opts.on_started(buses)
        next_report = t_start + opts.telemetry_every_s
        last_parts = 0
        try:
            while buses.alive():
                buses.join(0.03 if watched else 0.1)
                now = time.monotonic()
                log.update()
                if opts.max_s is not None and now - t_start >= opts.max_s:
                    control.request(REST, f"--duration {opts.max_s:g} s reached")
                if viewer is not None:
                    if viewer.running:
                        q = buses.positions()
                        if q:
                            viewer.show(q)
                    else:
                        control.request(REST, "viewer closed")
                if web is not None:
                    q = buses.positions()
                    if q:
                        web.show(q, compute.speaker if compute.frames else None, buses.present())
                if now >= next_report:
                    next_report = now + opts.telemetry_every_s
                    report.rss_mb.append((round(now - t_start, 2), round(_rss_mb(), 1)))
                    recent = log.window_parts[last_parts:]
                    last_parts = len(log.window_parts)
                    line = _telemetry(buses, feeds, compute, recent, now - t_start,
                                      (_cpu_s() - cpu0) / max(now - t_start, 1e-9), report.rss_mb[-1][1])
                    if web is not None:
                        web.show_telemetry(line)
                    failed = writer.try_write(line) if writer else None
                    if failed:  # the robots stop softly; the run ends with that fault
                        control.faults.setdefault("telemetry", failed)
                        control.request(HOLD, failed)
                    if show:
                        print("\r" + _status(line)[:200], end="", file=sys.stderr, flush=True)
        except BaseException:
            control.interrupted = True
            buses.hold_and_wait("interrupted")
            raise
        finally:
            compute.stop.set()
            compute.thread.join(timeout=5.0)
            source.stop()
            buses.close()
            if viewer is not None:
                viewer.close()
            if web is not None:
                web.close()
            if show:
                print(file=sys.stderr)
            report.wall_s = time.monotonic() - t_start
            report.cpu_s = _cpu_s() - cpu0
            report.rss_mb.append((round(report.wall_s, 2), round(_rss_mb(), 1)))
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
            if writer:
                writer.try_write({"type": "summary", "wall_s": round(report.wall_s, 2),
                              "cpu_cores": round(report.cpu_cores, 3), "steps": report.steps,
                              "latency_ms": summary(report.latency), "feeds": report.feeds,
                              "rss_mb": report.rss_mb[-1][1], "stop_reason": report.stop_reason,
                              "fault": report.fault, "audio_error": report.audio_error,
                              "robots": {n: {"torque_off": r.torque_off, "unanswered": r.unanswered,
                                             "stop_mode": r.stop_mode} for n, r in report.robots.items()}})
                writer.close()
    if report.error is not None:
        raise report.error
    return report


def _telemetry(buses: LiveBuses, feeds, compute: _Compute, recent: list[LatencyParts], t: float,
               cores: float, rss: float) -> dict:
    steps = np.array(compute.step_s[-8:]) * 1e3
    lat = summary(recent)
    out = {"type": "live", "t": round(t, 2), "speaker": "AB"[compute.speaker],
           "frames": compute.frames, "cpu_cores": round(cores, 3), "rss_mb": rss,
           "step_ms_max": round(float(steps.max()), 1) if steps.size else None,
           "latency_ms": lat.get("total"), "latency_parts_ms": {k: v["p50"] for k, v in lat.items()
                                                                if k != "total"},
           "robots": {}}
    for name, w in buses.recent().items():
        f = feeds[name]
        out["robots"][name] = {"rate_hz": w.get("rate_hz"), "jitter_p99_ms": w.get("jitter_p99_ms"),
                               "queue": f.depth, "idle": f.starving, **f.stats.as_dict()}
    return out


def _status(line: dict) -> str:
    lat = line.get("latency_ms") or {}
    idle = [n for n, r in line["robots"].items() if r["idle"]]
    return (f"live {line['t']:7.1f} s | {line['speaker']} speaks | latency p50 "
            f"{lat.get('p50', 0):.0f} ms | step max {line['step_ms_max'] or 0:.0f} ms | "
            f"{'IDLE ' + ','.join(idle) if idle else 'moving'} | cpu {line['cpu_cores']:.2f} cores")
