"""A growing array of frames addressed by global frame index, trimmed from the front."""

from __future__ import annotations

import numpy as np


class FrameBuffer:
    """Rows [start, end) of a (T, ...) sequence; older rows can be dropped to bound memory."""

    def __init__(self, shape: tuple[int, ...], dtype=np.float32):
        self.data = np.zeros((0, *shape), dtype)
        self.start = 0

    @property
    def end(self) -> int:
        return self.start + len(self.data)

    def append(self, rows: np.ndarray) -> None:
        if len(rows):
            self.data = np.concatenate([self.data, np.asarray(rows, self.data.dtype)])

    def get(self, a: int, b: int) -> np.ndarray:
        if a < self.start or b > self.end or a > b:
            raise IndexError(f"frames {a}..{b} not held (holding {self.start}..{self.end})")
        return self.data[a - self.start:b - self.start]

    def drop_before(self, frame: int) -> None:
        k = min(max(frame - self.start, 0), len(self.data))
        if k > 256 or k == len(self.data):  # copy only now and then
            self.data = self.data[k:].copy()
            self.start += k
