"""Where the time goes between a sound reaching the input and the servo command answering it.

For every motion window the loop records when the audio it was made from had arrived, when
the generator and the retargeter were done, and (from the bus thread) when the window's first
goal left for a servo bus. The latency of a sound at input sample n is split into:

- **audio buffering**: from the sound reaching the input (its nominal capture time) until
  the block holding it was handed to the loop (block size, device and driver buffering);
- **feature look-ahead**: from then until the audio the answering window needs had arrived
  (the rest of the window step, the audio encoder's look-ahead, the feature margin);
- **model step**: features, voice activity and one generator step (and any wait for the
  previous step to finish);
- **retarget**: SMPL-X poses and the streaming retarget of both robots;
- **bus**: from the goals being queued until the first of them is written to a bus (the
  wait for its tick at the fixed playout delay, then the write).

The answering window of a sound is the first window made from audio that contained it.
"""

from __future__ import annotations

import threading
from collections import deque
from dataclasses import dataclass

import numpy as np

from dyadbot.live.audio import AudioBlock

PARTS = ("audio_buffering", "feature_lookahead", "model_step", "retarget", "bus")


@dataclass(frozen=True)
class LatencyParts:
    audio_buffering: float
    feature_lookahead: float
    model_step: float
    retarget: float
    bus: float

    @property
    def total(self) -> float:
        return self.audio_buffering + self.feature_lookahead + self.model_step + self.retarget + self.bus

    def as_ms(self) -> dict[str, float]:
        d = {p: round(getattr(self, p) * 1e3, 2) for p in PARTS}
        d["total"] = round(self.total * 1e3, 2)
        return d


@dataclass
class WindowTiming:
    start: int  # first frame
    n_frames: int
    heard: int  # input samples the window was made from
    delivered: float  # when the block completing them was handed to the loop
    computed: float  # generator done
    retargeted: float  # retarget done, goals queued
    sent: float | None = None  # the first goal of this window left for a bus


def summary(parts: list[LatencyParts]) -> dict:
    """p50 / p95 (ms) of the total and of each part."""
    if not parts:
        return {}
    out = {}
    for name in (*PARTS, "total"):
        v = np.array([p.total if name == "total" else getattr(p, name) for p in parts]) * 1e3
        out[name] = {"p50": round(float(np.percentile(v, 50)), 1),
                     "p95": round(float(np.percentile(v, 95)), 1)}
    return out


class LatencyLog:
    def __init__(self, sr: int, keep_s: float = 30.0, onsets: tuple[int, ...] = ()):
        self.sr = sr
        self.blocks: deque[tuple[int, int, float, float]] = deque()  # (first, end, captured, delivered)
        self.keep = int(keep_s * sr)
        self.windows: deque[WindowTiming] = deque()
        self.window_parts: list[LatencyParts] = []  # per sent window, for its newest sound
        self.pending = sorted(int(n) for n in onsets)
        self.onsets: list[tuple[int, LatencyParts | None]] = []
        self._lock = threading.Lock()

    def block(self, b: AudioBlock) -> None:
        with self._lock:
            self.blocks.append((b.first, b.end, b.captured, b.delivered))
            while self.blocks and self.blocks[0][1] < b.end - self.keep:
                self.blocks.popleft()

    def window(self, start: int, n_frames: int, heard: int, delivered: float, computed: float,
               retargeted: float) -> WindowTiming:
        t = WindowTiming(start, n_frames, heard, delivered, computed, retargeted)
        with self._lock:
            self.windows.append(t)
        return t

    def answered(self, timing: object, at: float) -> None:
        """From a bus thread: a window's first goal left at `at` (the earliest bus counts)."""
        if isinstance(timing, WindowTiming) and (timing.sent is None or at < timing.sent):
            timing.sent = at

    def _captured(self, n: int) -> tuple[float, float] | None:
        """(capture time of sample n, delivery time of its block)."""
        for first, end, captured, delivered in self.blocks:
            if first <= n < end:
                return captured - (end - 1 - n) / self.sr, delivered
        return None

    def _parts(self, n: int, w: WindowTiming) -> LatencyParts | None:
        c = self._captured(n)
        if c is None or w.sent is None:
            return None
        cap, dlv = c
        return LatencyParts(dlv - cap, w.delivered - dlv, w.computed - w.delivered,
                            w.retargeted - w.computed, w.sent - w.retargeted)

    def update(self, done: bool = False) -> None:
        """Resolve windows whose answer is known (call now and then from the supervising
        thread); a window not sent by the time a later one was never will be."""
        with self._lock:
            sent = [k for k, w in enumerate(self.windows) if w.sent is not None]
            upto = len(self.windows) if done else (sent[-1] + 1 if sent else 0)
            for _ in range(upto):
                w = self.windows.popleft()
                if w.sent is None:  # its goals came too late to play: not an answer
                    continue
                while self.pending and self.pending[0] < w.heard:
                    n = self.pending.pop(0)
                    self.onsets.append((n, self._parts(n, w)))
                p = self._parts(w.heard - 1, w)
                if p is not None:
                    self.window_parts.append(p)
                    del self.window_parts[:-100000]
            if done:
                self.onsets += [(n, None) for n in self.pending]
                self.pending = []
