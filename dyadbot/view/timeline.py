"""The timeline the viewer plays: a clock with play, pause, seek and speed.

The server's loop calls `advance()` at its tick; GUI callbacks (viser's thread pool) call
`play`, `pause`, `seek` and `set_speed`. A lock keeps them consistent, and `version` counts
every change a listener must hear of (the sound's clock is republished then).
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from dataclasses import dataclass

SPEEDS = (0.25, 0.5, 1.0, 2.0)


@dataclass(frozen=True)
class ClockState:
    """One reading of the timeline: time (s), playing or not, speed, change counter."""

    t: float
    playing: bool
    speed: float
    version: int


class Timeline:
    """A clock over [0, duration]; playing stops at the end (the next play starts over)."""

    def __init__(self, duration: float, clock: Callable[[], float] = time.perf_counter):
        if not duration > 0:
            raise ValueError(f"timeline duration must be > 0 s, got {duration}")
        self.duration = float(duration)
        self._clock = clock
        self._lock = threading.Lock()
        self._t = 0.0
        self._playing = False
        self._speed = 1.0
        self._version = 0
        self._last = clock()

    def state(self) -> ClockState:
        with self._lock:
            return ClockState(self._t, self._playing, self._speed, self._version)

    def advance(self) -> ClockState:
        """Move the time on by the wall time since the last call, times the speed."""
        with self._lock:
            now = self._clock()
            if self._playing:
                self._t += (now - self._last) * self._speed
                if self._t >= self.duration:
                    self._t, self._playing = self.duration, False
                    self._version += 1
            self._last = now
            return ClockState(self._t, self._playing, self._speed, self._version)

    def play(self) -> None:
        with self._lock:
            if self._playing:
                return
            if self._t >= self.duration:
                self._t = 0.0
            self._playing, self._last = True, self._clock()
            self._version += 1

    def pause(self) -> None:
        with self._lock:
            if self._playing:
                self._playing = False
                self._version += 1

    def toggle(self) -> bool:
        """Play when paused, pause when playing; returns whether it now plays."""
        if self.state().playing:
            self.pause()
            return False
        self.play()
        return True

    def seek(self, t: float) -> None:
        with self._lock:
            self._t = min(max(float(t), 0.0), self.duration)
            self._last = self._clock()
            self._version += 1

    def set_speed(self, speed: float) -> None:
        if not speed > 0:
            raise ValueError(f"speed must be > 0, got {speed}")
        with self._lock:
            self._speed = float(speed)
            self._version += 1
