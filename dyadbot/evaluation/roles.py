"""Who is speaker and who is listener, frame by frame and window by window.

From the ground truth's `speaking` flags (P = 2): at frame t person p is the **speaker** when
p holds the floor and the other does not, the **listener** when the other holds it and p
does not; overlaps and gaps belong to neither. A window is a speaker window of p when p
speaks in at least half its frames (as in training, docs/training.md), a listener window
when p speaks in less than half and the other in at least half. Speaker-only data (P = 1,
e.g. BEAT2) has speaker frames where the person speaks and no listener.
"""

from __future__ import annotations

import numpy as np

ROLES = ("speaker", "listener")


def role_masks(speaking: np.ndarray) -> dict[str, np.ndarray]:
    """(P, T) bool → {"speaker": (P, T), "listener": (P, T)}, P = 1 or 2."""
    s = np.asarray(speaking, bool)
    if s.ndim != 2 or s.shape[0] not in (1, 2):
        raise ValueError(f"speaking flags must be (P, T) with P = 1 or 2, got {s.shape}")
    if s.shape[0] == 1:
        return {"speaker": s.copy(), "listener": np.zeros_like(s)}
    other = s[::-1]
    return {"speaker": s & ~other, "listener": ~s & other}


def role_windows(speaking: np.ndarray, window: int, hop: int) -> list[tuple[int, int, str]]:
    """(person, start, role) of every window of `window` frames (step `hop`) with a role."""
    s = np.asarray(speaking, bool)
    P, T = s.shape
    out = []
    for start in range(0, T - window + 1, hop):
        share = s[:, start:start + window].mean(axis=1)
        for p in range(P):
            if share[p] >= 0.5:
                out.append((p, start, "speaker"))
            elif P == 2 and share[1 - p] >= 0.5:
                out.append((p, start, "listener"))
    return out
