"""Who is the speaker at each window step, from both people's speaking flags.

The speaker keeps the role through pauses and overlaps; the role passes to the other person
when they speak alone (they speak, the speaker does not) for `min_turn` consecutive steps,
from the first of those steps. Step flags are the majority of the step's frames. The first
speaker is person A unless B speaks alone first. Decisions are made `min_turn` − 1 steps
late, the same way offline and streaming.
"""

from __future__ import annotations

import numpy as np


def step_flags(flags: np.ndarray, window: int) -> np.ndarray:
    """(2, 4n) frame flags → (2, n) step flags (a step is speech if most of its frames are)."""
    n = flags.shape[1] // window
    return flags[:, : n * window].reshape(2, n, window).mean(axis=2) >= 0.5


class RoleTracker:
    def __init__(self, min_turn: int = 4):
        self.min_turn = max(1, int(min_turn))
        self.speaker = 0
        self.pending: list[tuple[bool, bool]] = []

    def push(self, steps: np.ndarray, final: bool = False) -> list[int]:
        """(2, n) step flags → the speaker of every step that can be decided now."""
        self.pending.extend((bool(a), bool(b)) for a, b in np.asarray(steps, bool).T)
        out: list[int] = []
        p = self.pending
        i = 0
        while i < len(p):
            o = 1 - self.speaker
            if p[i][o] and not p[i][self.speaker]:
                run = 0
                while i + run < len(p) and run < self.min_turn and p[i + run][o] \
                        and not p[i + run][self.speaker]:
                    run += 1
                if run >= self.min_turn:
                    self.speaker = o
                elif i + run == len(p) and not final:
                    break
            out.append(self.speaker)
            i += 1
        self.pending = p[i:]
        return out
