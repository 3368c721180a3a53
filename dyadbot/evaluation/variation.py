"""Variation: how much motion there is, over time and across sampling seeds.

On the upper-body and hand rotations as 6D (`features.gesture_features`, 258 values; for
small rotations a change of an entry ≈ the angle in radians):

- **Var (time)**: for each (clip, person), the standard deviation over that person's frames
  in the role, averaged over the 258 values; then the frame-weighted mean over (clip, person).
  Compare with the ground truth's: too low is frozen motion, too high is jitter.
- **Var (seeds)**: the paper's variation — the same audio generated with N seeds: per frame
  and value the standard deviation across the N samples, averaged over values and the
  role's frames. 0 for anything deterministic; needs `--seeds` ≥ 2.
"""

from __future__ import annotations

import numpy as np


class TimeVariation:
    def __init__(self) -> None:
        self.total, self.frames = 0.0, 0

    def add(self, x: np.ndarray, mask: np.ndarray) -> None:
        """x: (T, D) values of one (clip, person); mask: (T,) the role's frames."""
        sel = np.asarray(x, float)[np.asarray(mask, bool)]
        if len(sel) >= 2:
            self.total += float(sel.std(axis=0).mean()) * len(sel)
            self.frames += len(sel)

    def value(self) -> float:
        return self.total / self.frames if self.frames else float("nan")


class SeedVariation:
    def __init__(self) -> None:
        self.total, self.frames = 0.0, 0

    def add(self, samples: np.ndarray, mask: np.ndarray) -> None:
        """samples: (S, T, D) the same (clip, person) from S seeds; mask: (T,)."""
        samples = np.asarray(samples, float)
        m = np.asarray(mask, bool)
        if samples.shape[0] < 2 or not m.any():
            return
        sd = samples[:, m].std(axis=0)  # (n, D)
        self.total += float(sd.mean(axis=1).sum())
        self.frames += int(m.sum())

    def value(self) -> float:
        return self.total / self.frames if self.frames else float("nan")
