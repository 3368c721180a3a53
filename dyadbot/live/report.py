"""`LiveReport`: what a live run did, filled at its end: why it stopped, latency, compute,
each feed and robot; `summary_lines()` for the terminal, `exit_code` for the shell."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from dyadbot.bus.feed import FeedEvent
from dyadbot.bus.play import EXIT_FAULT, EXIT_INTERRUPTED, EXIT_OK
from dyadbot.bus.streamer import RobotResult
from dyadbot.live.latency import LatencyParts, summary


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
