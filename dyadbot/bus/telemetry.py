"""Run telemetry per robot: achieved rate, period jitter, missed deadlines, retries, and the
error between the commanded and the present position; JSON lines and a one-line status."""

from __future__ import annotations

import contextlib
import json
import os
import sys
from array import array
from dataclasses import dataclass, field

import numpy as np


def _pct(values, q: float) -> float:
    return float(np.percentile(values, q)) if len(values) else 0.0


@dataclass
class TickStats:
    dt: float
    starts: array = field(default_factory=lambda: array("d"))
    errors: array = field(default_factory=lambda: array("d"))  # max |commanded − present| per read, rad
    lateness: array = field(default_factory=lambda: array("d"))  # tick start − its deadline, s
    missed: int = 0  # ticks skipped, or started more than half a period late
    skipped: int = 0  # ticks dropped because the loop fell more than two periods behind
    reads_failed: int = 0
    read_retries: int = 0

    def wait_tick(self, clock, k: int) -> int:
        """Wait on `clock` (a `DeadlineClock`) for tick `k` and count it: ticks the clock had
        to skip are missed, and so is a tick that starts over half a period late. Returns
        the tick that runs (k, or a later one)."""
        k_run, t_start = clock.wait(k)
        if k_run > k:
            self.missed += k_run - k
            self.skipped += k_run - k
        elif t_start - clock.deadline(k) > 0.5 * clock.dt:
            self.missed += 1  # ran, but more than half a period late
        self.starts.append(t_start)
        self.lateness.append(max(0.0, t_start - clock.deadline(k_run)))
        return k_run

    def recent(self, n_ticks: int | None = None) -> dict:
        """Figures over the last `n_ticks` ticks (default: the last second's)."""
        n = int(round(1.0 / self.dt)) if n_ticks is None else n_ticks
        return self.window(max(0, len(self.starts) - n))

    def window(self, first: int = 0) -> dict:
        """Figures over ticks `first`.. (0 = the whole run)."""
        # copies (slices) only: the control thread keeps appending while another thread reads
        starts = np.array(self.starts[first:], dtype=np.float64)
        periods = np.diff(starts)
        jitter = np.abs(periods - self.dt) * 1e3
        span = starts[-1] - starts[0] if len(starts) > 1 else 0.0
        # errors come one per good read: over a window, the reads of its last ticks
        first_err = 0 if first == 0 else max(0, len(self.errors) - (len(self.starts) - first))
        errors = np.array(self.errors[first_err:], dtype=np.float64)
        late = np.array(self.lateness[first:], dtype=np.float64) * 1e3
        return {
            "ticks": int(len(starts)),
            "rate_hz": round(float((len(starts) - 1) / span), 3) if span > 0 else 0.0,
            "target_hz": round(1.0 / self.dt, 3),
            "jitter_p50_ms": round(_pct(jitter, 50), 4),
            "jitter_p99_ms": round(_pct(jitter, 99), 4),
            "jitter_max_ms": round(float(jitter.max()) if len(jitter) else 0.0, 4),
            "lateness_p99_ms": round(_pct(late, 99), 4),
            "missed_deadlines": self.missed,
            "skipped_ticks": self.skipped,
            "reads_failed": self.reads_failed,
            "read_retries": self.read_retries,
            "error_p50_rad": round(_pct(errors, 50), 5),
            "error_max_rad": round(float(errors.max()) if len(errors) else 0.0, 5),
        }


def print_status_line(parts: dict[str, dict], elapsed: float, total: float) -> None:
    """The status line, redrawn in place on stderr (at most 200 characters)."""
    print("\r" + status_line(parts, elapsed, total)[:200], end="", file=sys.stderr, flush=True)


def status_line(parts: dict[str, dict], elapsed: float, total: float) -> str:
    """A one-line live status, e.g. `3.2/10.0 s | desk-dxl 100.0 Hz p99 0.4 ms miss 0 retry 2`."""
    items = [f"{elapsed:5.1f}/{total:.1f} s"]
    for name, w in parts.items():
        items.append(f"{name} {w['rate_hz']:6.1f} Hz p99 {w['jitter_p99_ms']:.2f} ms miss {w['missed_deadlines']}"
                     f" retry {w['read_retries']} err {w['error_max_rad']:.3f}")
    return " | ".join(items)


class TelemetryWriter:
    """JSON lines, one object per line. Opened before any servo is armed, so that a path
    that cannot be written is bad input (nothing moved), never a failure under torque."""

    def __init__(self, path):
        self.path, self.failed = path, False
        self.created = not os.path.exists(path)
        try:
            self.file = open(path, "w", encoding="utf-8")  # noqa: SIM115 - closed in close()
        except OSError as e:
            from dyadbot.errors import InputError

            raise InputError(f"--telemetry {path}: cannot write it ({e.strerror}); give a file in a "
                             "folder you can write to") from None

    def write(self, record: dict) -> None:
        self.file.write(json.dumps(record) + "\n")
        self.file.flush()

    def try_write(self, record: dict) -> str | None:
        """Write, or (once, the first time the file stops taking lines — a full disk, a
        removed drive) return why not, for the caller to stop the robots softly."""
        if self.failed:
            return None
        try:
            self.write(record)
            return None
        except OSError as e:
            self.failed = True
            return (f"the telemetry file {self.path} could not be written ({e.strerror or e}); "
                    "the robots were stopped")

    def close(self) -> None:
        self.file.close()

    def discard(self) -> None:
        """Nothing ran (bad input): close, and remove the file if this writer made it."""
        self.file.close()
        if self.created:
            with contextlib.suppress(OSError):
                os.unlink(self.path)
