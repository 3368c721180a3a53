"""What every live audio source delivers: blocks of samples stamped with when they arrived.

A source has `sr`, `channels` (1 or 2: person A, person B), `description`, and
`start()`, `read(timeout)`, `stop()`. `read` returns the next `AudioBlock`, `None` when none
came within `timeout`, raises `AudioEnded` at the end of a recording and `AudioInputLost`
when the input stops (a device unplugged). `BlockQueue` is the thread-safe queue the sources
fill from their own thread or PortAudio callback.
"""

from __future__ import annotations

import queue
from dataclasses import dataclass

import numpy as np

from dyadbot.errors import DyadbotError, InputError


class AudioInputError(InputError):
    """An audio device or file that cannot be used (one line, exit code 2)."""


class AudioInputLost(DyadbotError):
    """The audio input stopped while running (device unplugged, stream error)."""


class AudioEnded(Exception):
    """The recording has been played to its end."""


@dataclass(frozen=True)
class AudioBlock:
    samples: np.ndarray  # (channels, n) float32
    first: int  # index of the first sample since the source started
    captured: float  # monotonic time the block's last sample reached the input
    delivered: float  # monotonic time the block was handed over

    @property
    def n(self) -> int:
        return int(self.samples.shape[1])

    @property
    def end(self) -> int:
        return self.first + self.n


_END = object()


class BlockQueue:
    """Blocks from a producer thread to the live loop; the end or a loss is queued in order."""

    def __init__(self, maxsize: int = 0):
        self.q: queue.Queue = queue.Queue(maxsize)

    def put(self, block: AudioBlock) -> None:
        self.q.put(block)

    def end(self) -> None:
        self.q.put(_END)

    def lost(self, message: str) -> None:
        self.q.put(AudioInputLost(message))

    def get(self, timeout: float) -> AudioBlock | None:
        try:
            item = self.q.get(timeout=timeout)
        except queue.Empty:
            return None
        if item is _END:
            self.q.put(_END)  # stays ended
            raise AudioEnded()
        if isinstance(item, AudioInputLost):
            self.q.put(item)
            raise item
        return item
