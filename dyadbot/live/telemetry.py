"""The live run's telemetry: once a second a line (JSON lines file, the `--web` page, a status
line on stderr), and a summary record at the end. A telemetry file that stops taking lines
holds the robots: the run ends with that fault."""

from __future__ import annotations

import sys
from collections.abc import Mapping

import numpy as np

from dyadbot.bus.live_play import LiveBuses, RemoteFeed
from dyadbot.bus.telemetry import TelemetryWriter
from dyadbot.live.compute import Compute
from dyadbot.live.latency import LatencyLog, LatencyParts, summary
from dyadbot.live.probes import cpu_s, rss_mb
from dyadbot.live.report import LiveReport


class LiveTelemetry:
    """Writes a telemetry line when one is due (`tick`), and the summary at the end (`close`).
    `rss` is the report's (s since start, MB) list, appended to at every line."""

    def __init__(self, writer: TelemetryWriter | None, buses: LiveBuses, feeds: Mapping[str, RemoteFeed],
                 compute: Compute, log: LatencyLog, *, every_s: float, show: bool, web,
                 t_start: float, cpu0: float, rss: list[tuple[float, float]]):
        self.writer, self.buses, self.feeds, self.compute, self.log = writer, buses, feeds, compute, log
        self.every_s, self.show, self.web = every_s, show, web
        self.t_start, self.cpu0, self.rss = t_start, cpu0, rss
        self.next_at = t_start + every_s
        self.last_parts = 0

    def tick(self, now: float) -> None:
        if now < self.next_at:
            return
        self.next_at = now + self.every_s
        self.rss.append((round(now - self.t_start, 2), round(rss_mb(), 1)))
        recent = self.log.window_parts[self.last_parts:]
        self.last_parts = len(self.log.window_parts)
        line = telemetry_line(self.buses, self.feeds, self.compute, recent, now - self.t_start,
                              (cpu_s() - self.cpu0) / max(now - self.t_start, 1e-9), self.rss[-1][1])
        if self.web is not None:
            self.web.show_telemetry(line)
        failed = self.writer.try_write(line) if self.writer else None
        if failed:  # the robots stop softly; the run ends with that fault
            self.buses.control.stop_for("telemetry", failed)
        if self.show:
            print("\r" + status_text(line)[:200], end="", file=sys.stderr, flush=True)

    def end_status(self) -> None:
        """Ends the status line on stderr (the summary follows on lines of its own)."""
        if self.show:
            print(file=sys.stderr)

    def close(self, report: LiveReport) -> None:
        """The summary record, then the file is closed."""
        if self.writer:
            self.writer.try_write(summary_record(report))
            self.writer.close()


def summary_record(report: LiveReport) -> dict:
    """The telemetry file's last line: the run's totals and how each robot stopped."""
    return {"type": "summary", "wall_s": round(report.wall_s, 2),
            "cpu_cores": round(report.cpu_cores, 3), "steps": report.steps,
            "latency_ms": summary(report.latency), "feeds": report.feeds,
            "rss_mb": report.rss_mb[-1][1], "stop_reason": report.stop_reason,
            "fault": report.fault, "audio_error": report.audio_error,
            "robots": {n: {"torque_off": r.torque_off, "unanswered": r.unanswered,
                           "stop_mode": r.stop_mode} for n, r in report.robots.items()}}


def telemetry_line(buses: LiveBuses, feeds, compute: Compute, recent: list[LatencyParts], t: float,
               cores: float, rss: float) -> dict:
    """One telemetry line: the run's recent compute and latency, each robot's rate and feed."""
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


def status_text(line: dict) -> str:
    """The one-line status on stderr, from a telemetry line."""
    lat = line.get("latency_ms") or {}
    idle = [n for n, r in line["robots"].items() if r["idle"]]
    return (f"live {line['t']:7.1f} s | {line['speaker']} speaks | latency p50 "
            f"{lat.get('p50', 0):.0f} ms | step max {line['step_ms_max'] or 0:.0f} ms | "
            f"{'IDLE ' + ','.join(idle) if idle else 'moving'} | cpu {line['cpu_cores']:.2f} cores")
