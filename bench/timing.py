"""Timing helper shared by the bench scripts (run them as `python bench/<name>.py`)."""

from __future__ import annotations

import time


def best_of(fn, repeats: int = 5) -> float:
    """The fastest of `repeats` wall-clock runs of `fn()`, in seconds (least disturbed by load)."""
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)
