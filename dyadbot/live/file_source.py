"""A recording played through the live path at real-time pace (tests, demos, CI).

`FileSource("talk.wav")`: a stereo file is person A (left) and B (right), a mono file is
A alone (B listens). The file gets the same checks as `dyadbot generate` (16–48 kHz, at most
two channels, at least 1 s), and, like it, a stereo file whose two channels carry the same
voice (a mono recording saved as stereo) is played as one voice, A talking and B listening,
with one note (a `UserWarning`; `merge_same_voice=False` keeps the two channels). A thread hands out blocks of `block_s` seconds, each at the
moment its last sample would have left a microphone (`captured` is that nominal time, so a
block handed over late counts as audio buffering); `speed` > 1 plays faster (for tests of
the pacing only: live motion needs real time), `loops` plays the file several times in a row.
"""

from __future__ import annotations

import threading
import time
import warnings
from pathlib import Path

import numpy as np

from dyadbot.generator.conversation import (
    SAME_VOICE_MIN_R,
    channel_similarity,
    merge_channels,
    read_checked,
    same_voice_note,
)
from dyadbot.generator.errors import ConversationError
from dyadbot.live.audio import AudioBlock, AudioInputError, BlockQueue


class FileSource:
    def __init__(self, path: str | Path | None = None, block_s: float = 0.01, speed: float = 1.0,
                 loops: int = 1, samples: np.ndarray | None = None, sr: int | None = None,
                 merge_same_voice: bool = True):
        if samples is None:
            if path is None:
                raise AudioInputError("FileSource needs a file or samples")
            try:
                data, rate = read_checked(Path(path))
            except ConversationError as e:
                raise AudioInputError(str(e)) from None
            self.description = f"file {path}"
        else:
            data = np.asarray(samples, np.float32)
            data = data[None] if data.ndim == 1 else data
            rate = int(sr or 16000)
            self.description = "samples"
        if not 0.001 <= block_s <= 0.5:
            raise AudioInputError(f"block size {block_s:g} s is outside 0.001..0.5 s")
        if not speed > 0 or loops < 1:
            raise AudioInputError("speed must be positive and loops at least 1")
        if merge_same_voice and data.shape[0] == 2:
            r, lag = channel_similarity(data[0], data[1], int(rate))
            if abs(r) >= SAME_VOICE_MIN_R:
                data = merge_channels(data[0], data[1], r, lag)[None]
                where = Path(path) if path is not None else Path("samples")
                warnings.warn(same_voice_note(where, r, lag / rate, False), stacklevel=2)
        self.data = np.ascontiguousarray(data, np.float32)
        self.sr, self.channels = int(rate), int(self.data.shape[0])
        self.block = max(1, int(round(block_s * self.sr)))
        self.speed, self.loops = float(speed), int(loops)
        self.total = self.data.shape[1] * self.loops
        self.origin: float | None = None  # monotonic time of sample 0
        self.queue = BlockQueue()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    @property
    def duration_s(self) -> float:
        return self.total / self.sr

    def start(self) -> None:
        self.origin = time.monotonic()
        self._thread = threading.Thread(target=self._play, name="file source", daemon=True)
        self._thread.start()

    def _play(self) -> None:
        n, length = 0, self.data.shape[1]
        while n < self.total and not self._stop.is_set():
            m = min(self.block, self.total - n)
            due = self.origin + (n + m) / (self.sr * self.speed)
            wait = due - time.monotonic()
            if wait > 0 and self._stop.wait(wait):
                break
            idx = (np.arange(n, n + m) % length)
            self.queue.put(AudioBlock(self.data[:, idx], n, due, time.monotonic()))
            n += m
        self.queue.end()

    def read(self, timeout: float = 0.1) -> AudioBlock | None:
        return self.queue.get(timeout)

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
