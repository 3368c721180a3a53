"""The validity rule: bridge short gaps by rotation interpolation, cut at long ones, split long
pieces into clips.

1. A run of invalid frames of at most `max_gap` frames, with valid frames on both sides, is
   filled joint by joint by spherical linear interpolation (slerp) between the last valid frame
   before it and the first valid frame after it; those frames count as valid from then on.
2. Longer runs, and invalid runs at the start or end of a recording, are cut out.
3. Valid pieces shorter than `min_frames` are dropped.
4. A piece longer than `max_frames` is split into the fewest near-equal clips that fit, each
   cut moved (by at most 5 s, and never so far that a clip leaves [min, max]) to the nearest
   frame where nobody speaks.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.spatial.transform import Rotation

from dyadbot import smplx_layout as L

QUIET_SEARCH_FRAMES = 150  # how far (5 s at 30 fps) a split may move to find a quiet frame


def runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """[start, end) of every run of True in a 1-D bool array."""
    m = np.concatenate([[False], np.asarray(mask, bool), [False]])
    edges = np.flatnonzero(m[1:] != m[:-1])
    return [(int(a), int(b)) for a, b in zip(edges[::2], edges[1::2], strict=True)]


def slerp_fill(poses: np.ndarray, before: int, after: int) -> np.ndarray:
    """Frames strictly between `before` and `after` of (T, 165) poses, slerped per joint."""
    n = after - before - 1
    r0 = Rotation.from_rotvec(L.as_joint_rotvecs(poses[before]))
    r1 = Rotation.from_rotvec(L.as_joint_rotvecs(poses[after]))
    step = (r0.inv() * r1).as_rotvec()  # (55, 3): the shortest turn from r0 to r1 per joint
    out = np.empty((n, L.POSE_DIM))
    for k in range(n):
        f = (k + 1) / (n + 1)
        out[k] = (r0 * Rotation.from_rotvec(f * step)).as_rotvec().reshape(-1)
    return out


def bridge(poses: np.ndarray, valid: np.ndarray, max_gap: int) -> tuple[np.ndarray, np.ndarray, int]:
    """(poses, valid, bridged frame count) with every inner gap of at most `max_gap` frames filled."""
    poses = np.array(poses, dtype=np.float64, copy=True)
    valid = np.array(valid, dtype=bool, copy=True)
    bridged = 0
    for a, b in runs(~valid):
        if a == 0 or b == len(valid) or b - a > max_gap:
            continue
        poses[a:b] = slerp_fill(poses, a - 1, b)
        valid[a:b] = True
        bridged += b - a
    return poses, valid, bridged


def split_piece(start: int, end: int, max_frames: int, min_frames: int,
                quiet: np.ndarray) -> list[tuple[int, int]]:
    """[start, end) as clips of at most `max_frames`, cut at quiet frames where that is near."""
    length = end - start
    n = max(1, math.ceil(length / max_frames))
    if n == 1:
        return [(start, end)]
    share = length / n
    reach = int(min(QUIET_SEARCH_FRAMES, (max_frames - share) / 2, (share - min_frames) / 2))
    cuts = [start]
    for k in range(1, n):
        ideal = start + int(round(k * share))
        lo, hi = max(ideal - max(reach, 0), start + 1), min(ideal + max(reach, 0), end - 1)
        candidates = [c for c in range(lo, hi + 1) if quiet[c]]
        cuts.append(min(candidates, key=lambda c: (abs(c - ideal), c)) if candidates else ideal)
    cuts.append(end)
    return list(zip(cuts[:-1], cuts[1:], strict=True))
