"""A deadline schedule on the monotonic clock, shared by every bus of a run.

Tick k is due at t0 + k·dt. `wait` sleeps (never spins: a spinning thread would hold the
GIL away from the other bus) until a tick is due and tells how late it started. A loop
that falls more than `max_lag` periods behind skips the missed ticks instead of bursting
them out, so the robots stay in step with the clock and with each other. `ControlThreads`
runs the control loops of one run (serial buses or Reachy Mini daemons) on one such schedule.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field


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


@dataclass
class ControlThreads:
    """The control loops of one run: one thread per robot, every one on a `DeadlineClock`
    from the same start time, so that the robots keep in step."""

    threads: list[threading.Thread] = field(default_factory=list)
    t0: float | None = None

    def start(self, loops: Mapping[str, tuple[object, Callable[[DeadlineClock], object]]],
              plans: Iterable[object], label: str) -> float:
        """Start `loops` (robot name → (its StreamSettings, its loop taking the clock)) on one
        clock, a moment from now; a plan with `bind_clock` (a live feed) has its goals due on
        that clock. Returns the clock's start time."""
        self.t0 = time.monotonic() + 0.02
        for plan in plans:
            if hasattr(plan, "bind_clock"):
                plan.bind_clock(self.t0)
        for name, (settings, loop) in loops.items():
            clock = DeadlineClock(self.t0, settings.dt, 2.0 if settings.skip_missed else None)
            self.threads.append(threading.Thread(target=loop, args=(clock,), name=f"{label} {name}", daemon=True))
        for th in self.threads:
            th.start()
        return self.t0

    @property
    def started(self) -> bool:
        return bool(self.threads)

    def alive(self) -> bool:
        return any(th.is_alive() for th in self.threads)

    def join(self, timeout: float) -> None:
        """Wait up to `timeout` for the first loop still running to end."""
        alive = [th for th in self.threads if th.is_alive()]
        if alive:
            alive[0].join(timeout)
