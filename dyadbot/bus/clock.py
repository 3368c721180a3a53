"""A deadline schedule on the monotonic clock, shared by every bus of a run.

Tick k is due at t0 + k·dt. `wait` sleeps (never spins: a spinning thread would hold the
GIL away from the other bus) until a tick is due and tells how late it started. A loop
that falls more than `max_lag` periods behind skips the missed ticks instead of bursting
them out, so the robots stay in step with the clock and with each other.
"""

from __future__ import annotations

import time
from dataclasses import dataclass


@dataclass
class DeadlineClock:
    t0: float
    dt: float
    max_lag: float | None = 2.0  # periods; None = never skip (run late ticks back to back)

    @classmethod
    def starting_in(cls, delay: float, dt: float) -> DeadlineClock:
        return cls(time.monotonic() + delay, dt)

    def deadline(self, k: int) -> float:
        return self.t0 + k * self.dt

    def wait(self, k: int) -> tuple[int, float]:
        """Sleep until tick k is due; returns (tick to run, start time). The tick returned is
        later than k when the loop fell behind by more than `max_lag` periods."""
        now = time.monotonic()
        due = self.deadline(k)
        if now < due:
            time.sleep(due - now)
            now = time.monotonic()
        elif self.max_lag is not None and now - due > self.max_lag * self.dt:
            k = int((now - self.t0) / self.dt)
        return k, now

    def now(self) -> float:
        return time.monotonic()
